#pragma once
// The physics referee's MuJoCo model (src/simulation/physics_model.cpp), for PhysicsWorld.
#include "engarde/io/scenario.hpp"

struct mjModel_;

namespace engarde::physics_detail {

/// Body, joint and geom names start with "d" for the defender's arm, "a" for the attacker's.
inline constexpr const char* kPrefix[2] = {"d", "a"};

/// A new model the caller owns (mj_deleteModel): the scenario's world compiled from
/// PhysicsWorld::mjcf(s), lean (the links' inertials without the link capsules) or not, copied
/// from the process's cache of compiled models. Throws std::runtime_error when MuJoCo rejects it.
mjModel_* make_model(const Scenario& s, bool lean);

}  // namespace engarde::physics_detail
