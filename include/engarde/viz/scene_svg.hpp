#pragma once
/// @file scene_svg.hpp
/// @brief Line drawings of the scene (arms, swords, targets, camera view cone) written directly
/// as SVG: they are a handful of projected segments, for which a plotting library buys nothing.
#include <string>
#include <vector>

#include "engarde/io/scenario.hpp"

namespace engarde {

/// @brief One instant to draw: both arms' joint angles (rad), and a caption.
struct SceneSnapshot {
  Vec6 q_defender = Vec6::Zero();
  Vec6 q_attacker = Vec6::Zero();
  std::string caption;
  /// @brief The estimated attacker sword (world, m), drawn dashed when `has_estimate`.
  bool has_estimate = false;
  Vec3 estimate_base = Vec3::Zero(), estimate_tip = Vec3::Zero();
};

/// @brief Snapshots in columns, an inclined view on top and a lateral view below (paper
/// Figs. 3-4): attacker sword blue, defender sword red, targets purple, camera cone grey, the
/// estimated attacker sword dashed light blue; a 200 mm scale bar in each row. Each panel is a
/// `<g class='panel' data-row='R' data-col='C'>` (tests count them).
std::string scene_svg(const Scenario& s, const std::vector<SceneSnapshot>& snaps,
                      const std::string& title);

/// @brief How far beyond the attacker's deepest sword point the view cone is drawn, m.
inline constexpr double kViewConeMargin_m = 0.15;
/// @brief The shortest view cone drawn (when the attacker's sword is behind the camera), m.
inline constexpr double kViewConeMinDepth_m = 0.3;

/// @brief Depth (along the camera's optical axis) of the view cone drawn for `snap`, m: the
/// deepest point of the attacker's true and estimated sword plus kViewConeMargin_m, at least
/// kViewConeMinDepth_m, so a sword point in view is drawn inside the cone.
double view_cone_depth(const Scenario& s, const SceneSnapshot& snap);

/// @brief The scene at Theta_0 from the two views, written to `path` (SVG) and beside it as PNG
/// (same stem, `.png`, through rsvg-convert); returns both paths. Throws plot::FigureError
/// after the SVG is written when the PNG cannot be made.
std::vector<std::string> write_scene_svg(const Scenario& s, const std::string& path);

}  // namespace engarde
