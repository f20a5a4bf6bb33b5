// The physics referee's MuJoCo model (docs/referee.md, "What is simulated"): the MJCF written
// from the scenario (PhysicsWorld::mjcf), the lean model made from it, and the per-process cache
// of compiled models. Split from physics_world.cpp, which steps the world.
#include "engarde/simulation/physics_world.hpp"

#include <mujoco/mujoco.h>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <memory>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "physics_model.hpp"

namespace engarde {
namespace {

using physics_detail::kPrefix;

// Numbers in the MJCF exactly: the shortest text that reads back as the same double
// (std::to_chars), so MuJoCo's frames equal the DH model's to rounding (tests/physics_world_test.cpp
// checks 1e-9 m). It gives the same model as printing 17 digits, several times faster: the text
// is made for every world (it is the compiled model's key).
thread_local int tl_digits = 0;  // mjcf(s, digits): 0 the shortest exact text, else %.<digits>g
std::string num(double v) {
  char b[40];
  if (tl_digits > 0) {
    std::snprintf(b, sizeof b, "%.*g", tl_digits, v);
    return b;
  }
  const auto r = std::to_chars(b, b + sizeof b, v);
  return std::string(b, r.ptr);
}
std::string vec3(const Vec3& v) { return num(v.x()) + " " + num(v.y()) + " " + num(v.z()); }
std::string quat(const Mat3& R) {
  Eigen::Quaterniond q(R);
  q.normalize();
  return num(q.w()) + " " + num(q.x()) + " " + num(q.y()) + " " + num(q.z());
}

// Joint i's fixed transform from frame i-1, without the joint angle: the modified DH
// g_i(theta) = Rx(alpha) Tx(a) Rz(offset) Tz(d) Rz(theta) (Rz(theta) and Tz(d) commute), so
// the body frame is this transform and the MuJoCo hinge turns about its z axis.
Pose dh_fixed(const DhRow& r) {
  Pose g = Pose::Identity();
  g.rotate(Eigen::AngleAxisd(r.alpha, Vec3::UnitX()));
  g.translate(Vec3(r.a, 0, 0));
  g.rotate(Eigen::AngleAxisd(r.theta_offset, Vec3::UnitZ()));
  g.translate(Vec3(0, 0, r.d));
  return g;
}

// Blades: contype/conaffinity so that only the defender's and the attacker's blade collide
// (links and blades of one arm never do). Friction: sim.blade_friction (steel on steel).
// solref: contact time constant sim.contact_time_ms, critically damped (MuJoCo asks for at
// least two steps; validate() checks it).
// inertials: a model compiled from this scene's full text (with the link capsules); its links'
// inertial frames, masses and inertias are written instead of the link capsules (lean_text).
void write_arm(std::ostringstream& os, const Scenario& s, int side, const mjModel* inertials) {
  const Arm& arm = side == 0 ? s.scene.defender : s.scene.attacker;
  const ArmModel& m = arm.model;
  const ArmDynamics& dyn = m.dynamics;
  const std::string p = kPrefix[side];
  const std::string r = num(dyn.link_radius);
  os << "  <body name=\"" << p << "_base\" pos=\"" << vec3(arm.base.translation()) << "\" quat=\""
     << quat(arm.base.linear()) << "\">\n";
  for (int i = 0; i < kJoints; ++i) {
    const Pose g = dh_fixed(m.dh[i]);
    os << std::string(2 * i + 4, ' ') << "<body name=\"" << p << "_link" << i + 1 << "\" pos=\""
       << vec3(g.translation()) << "\" quat=\"" << quat(g.linear()) << "\">\n";
    const std::string in(2 * i + 6, ' ');
    os << in << "<joint name=\"" << p << "_j" << i + 1
       << "\" type=\"hinge\" axis=\"0 0 1\" limited=\"true\" range=\"" << num(-m.q_max[i]) << " "
       << num(m.q_max[i]) << "\"/>\n";
    // The link: from this joint's frame to the next one's (an L when the next row has both a
    // and d), its mass shared by length; a sphere when the next frame coincides (the wrist).
    Vec3 corner = Vec3::Zero(), end = Vec3::Zero();
    if (i + 1 < kJoints) {
      const DhRow& n = m.dh[i + 1];
      corner = Vec3(n.a, 0, 0);
      end = corner + n.d * Vec3(0, -std::sin(n.alpha), std::cos(n.alpha));
    }
    const double l1 = corner.norm(), l2 = (end - corner).norm(), mass = dyn.link_mass[i];
    auto capsule = [&](const Vec3& a, const Vec3& b, double mk) {
      os << in << "<geom type=\"capsule\" fromto=\"" << vec3(a) << " " << vec3(b) << "\" size=\"" << r
         << "\" mass=\"" << num(mk) << "\"/>\n";
    };
    if (inertials) {
      const std::string name = p + "_link" + std::to_string(i + 1);
      const int b = mj_name2id(inertials, mjOBJ_BODY, name.c_str());
      if (b < 0) throw std::logic_error("PhysicsWorld: no body " + name + " in the full model");
      const mjtNum* ip = inertials->body_ipos + 3 * b;
      const mjtNum* iq = inertials->body_iquat + 4 * b;
      const mjtNum* I = inertials->body_inertia + 3 * b;
      os << in << "<inertial pos=\"" << num(ip[0]) << " " << num(ip[1]) << " " << num(ip[2]) << "\" quat=\""
         << num(iq[0]) << " " << num(iq[1]) << " " << num(iq[2]) << " " << num(iq[3]) << "\" mass=\""
         << num(inertials->body_mass[b]) << "\" diaginertia=\"" << num(I[0]) << " " << num(I[1]) << " "
         << num(I[2]) << "\"/>\n";
    } else if (l1 + l2 < 1e-9) {
      os << in << "<geom type=\"sphere\" size=\"" << r << "\" mass=\"" << num(mass) << "\"/>\n";
    } else {
      if (l1 > 1e-9) capsule(Vec3::Zero(), corner, mass * l1 / (l1 + l2));
      if (l2 > 1e-9) capsule(corner, end, mass * l2 / (l1 + l2));
    }
    if (i + 1 == kJoints) {
      const std::string L = num(m.sword_length);
      os << in << "<geom name=\"" << p << "_blade\" type=\"capsule\" fromto=\"0 0 0 0 0 " << L
         << "\" size=\"" << num(std::max(s.sim.blade_radius, 1e-4)) << "\" mass=\""
         << num(dyn.sword_mass) << "\" contype=\"" << (side == 0 ? 1 : 2) << "\" conaffinity=\""
         << (side == 0 ? 2 : 1)
         << "\" condim=\"3\" friction=\"" << num(s.sim.blade_friction)
         << " 0.005 0.0001\" solref=\"" << num(s.sim.contact_time) << " 1\"/>\n";
      os << in << "<site name=\"" << p << "_blade_base\" pos=\"0 0 0\"/>\n";
      os << in << "<site name=\"" << p << "_blade_tip\" pos=\"0 0 " << L << "\"/>\n";
    }
  }
  for (int i = kJoints - 1; i >= 0; --i) os << std::string(2 * i + 4, ' ') << "</body>\n";
  os << "  </body>\n";
}

// The MJCF text: with the link capsules (inertials == nullptr: mjcf), or with the inertials of
// a model compiled from that text in their place (lean_text).
std::string mjcf_text(const Scenario& s, int digits, const mjModel* inertials) {
  struct Restore {
    int digits;
    ~Restore() { tl_digits = digits; }
  } restore{tl_digits};
  tl_digits = digits;
  std::ostringstream os;
  const int n = std::max(1, static_cast<int>(std::ceil(s.sim.dt / s.sim.physics_dt - 1e-9)));
  // No scenario name in the text: the runs of a study (every variant of every attack of one
  // scene) share one compiled model (ModelCache, keyed by the text) and one acceleration bound.
  os << "<mujoco model=\"engarde\">\n"
     << "  <compiler angle=\"radian\" inertiafromgeom=\"" << (inertials ? "false" : "true") << "\"/>\n"
     // Semi-implicit Euler at sim.dt / n; the servos are computed in code between
     // mj_step1 and mj_step2 (PhysicsWorld::advance).
     << "  <option timestep=\"" << num(s.sim.dt / n)
     << "\" gravity=\"0 0 -9.81\" integrator=\"Euler\"/>\n"
     // Sizes for what can happen: the two blades touch in at most a few points (4 rows each,
     // pyramidal friction) and the 12 joint limits; MuJoCo's default stack (10 MB for this
     // model) would be zeroed by every mj_makeData, which cost more than the run's physics.
     << "  <size njmax=\"64\" nconmax=\"16\" nstack=\"100000\"/>\n"
     << "  <default><geom contype=\"0\" conaffinity=\"0\" rgba=\"0.7 0.7 0.7 1\"/></default>\n"
     << "  <worldbody>\n";
  write_arm(os, s, 0, inertials);
  write_arm(os, s, 1, inertials);
  for (size_t i = 0; i < s.scene.targets.size(); ++i)
    os << "  <site name=\"target" << i << "\" pos=\"" << vec3(s.scene.targets[i]) << "\" size=\""
       << num(s.sim.hit_radius) << "\" rgba=\"0.6 0 0.6 0.5\"/>\n";
  os << "  </worldbody>\n  <actuator>\n";
  for (int side = 0; side < 2; ++side) {
    const Vec6& tmax = (side == 0 ? s.scene.defender : s.scene.attacker).model.dynamics.torque_max;
    for (int i = 0; i < kJoints; ++i)
      os << "    <motor name=\"" << kPrefix[side] << "_m" << i + 1 << "\" joint=\"" << kPrefix[side]
         << "_j" << i + 1 << "\" gear=\"1\" ctrllimited=\"true\" ctrlrange=\"" << num(-tmax[i]) << " "
         << num(tmax[i]) << "\"/>\n";
  }
  os << "  </actuator>\n</mujoco>\n";
  return os.str();
}

}  // namespace

std::string PhysicsWorld::mjcf(const Scenario& s, int digits) { return mjcf_text(s, digits, nullptr); }

namespace {

// Compiling the MJCF (mj_loadXML: parse, compile, inertias) costs about 10 ms, more than 100
// simulated milliseconds of the world far apart; the runs of a study share a few models (the
// variants of one scene), so each process keeps the last compiled ones, keyed by their text,
// and every world gets its own copy (mj_copyModel, microseconds): it sets its own time step.
class ModelCache {
 public:
  ~ModelCache() {
    for (auto& e : entries_) mj_deleteModel(e.second);
  }
  // A new model the caller owns (mj_deleteModel), built by `build` or copied from the cache,
  // where `key` identifies it.
  mjModel* copy(const std::string& key, const std::function<mjModel*()>& build) {
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto& e : entries_)
      if (e.first == key) return mj_copyModel(nullptr, e.second);
    mjModel* m = build();
    if (entries_.size() >= kEntries) {
      mj_deleteModel(entries_.front().second);
      entries_.erase(entries_.begin());
    }
    entries_.emplace_back(key, m);
    return mj_copyModel(nullptr, m);
  }

 private:
  static constexpr size_t kEntries = 8;
  std::mutex mutex_;
  std::vector<std::pair<std::string, mjModel*>> entries_;
};

// Loads an MJCF text; the caller owns the model.
mjModel* compile(const std::string& xml) {
  // Loaded from memory through MuJoCo's virtual file system (mjVFS is ~2 MB: on the heap).
  auto vfs = std::make_unique<mjVFS>();
  mj_defaultVFS(vfs.get());
  const char* name = "engarde.xml";
  if (mj_makeEmptyFileVFS(vfs.get(), name, static_cast<int>(xml.size())) != 0)
    throw std::runtime_error("MuJoCo: cannot make the model file in the VFS");
  const int f = mj_findFileVFS(vfs.get(), name);
  std::memcpy(vfs->filedata[f], xml.data(), xml.size());
  char error[1000] = "";
  mjModel* m = mj_loadXML(name, vfs.get(), error, sizeof error);
  mj_deleteVFS(vfs.get());
  if (!m) throw std::runtime_error(std::string("MuJoCo rejected the generated model: ") + error);
  return m;
}

ModelCache& model_cache() {
  static ModelCache cache;
  return cache;
}

}  // namespace

namespace physics_detail {

mjModel* make_model(const Scenario& s, bool lean) {
  // The lean model: the link capsules give the links' masses and inertias (MuJoCo's compiler,
  // from the full text), and the simulated model carries those inertials and only the blades'
  // geoms. The link capsules never collide, but mj_kinematics would place each of them at every
  // step; the inertials are the same doubles (written exactly), so the dynamics are too.
  const std::string xml = PhysicsWorld::mjcf(s);
  if (!lean) return model_cache().copy(xml, [&] { return compile(xml); });
  return model_cache().copy(xml + "<!-- lean -->", [&] {
    mjModel* full = compile(xml);
    std::string text;
    try {
      text = mjcf_text(s, 0, full);
    } catch (...) {
      mj_deleteModel(full);
      throw;
    }
    mj_deleteModel(full);
    return compile(text);
  });
}
}  // namespace physics_detail
}  // namespace engarde
