#pragma once
/// @file contact.hpp
/// @brief Blade contact and target hits (SPEC 3.5). Blades are segments with a radius. A check
/// between two simulation states sweeps the blades through the interval, so a fast blade cannot
/// pass through the other between steps.
#include <functional>
#include <optional>

#include "engarde/model/types.hpp"

namespace engarde {

/// @brief A blade as a segment from base to tip, m.
struct BladeSegment {
  Vec3 base = Vec3::Zero(), tip = Vec3::Zero();
};

/// @brief Shortest distance between two segments (closest points, clamped), m.
double segment_distance(const BladeSegment& a, const BladeSegment& b);
/// @brief The same, with the closest points' parameters: a.base + s (a.tip - a.base) and
/// b.base + t (b.tip - b.base), s and t in [0, 1].
double segment_distance(const BladeSegment& a, const BladeSegment& b, double* s, double* t);
/// @brief Where two blades touch: their closest points' distances from each blade's base (the
/// hand end), m, at `time`, s (docs/referee.md, "Where the blades met").
struct BladeTouch {
  double time = 0.0;
  double defender = 0.0;  ///< m along the defender's blade from its base
  double attacker = 0.0;  ///< m along the attacker's blade from its base
};
/// @brief The touch of the two blades at time t: where their closest points lie along each.
BladeTouch blade_touch(double t, const BladeSegment& defender, const BladeSegment& attacker);

/// @brief Shortest distance from a point to a segment, m.
double point_segment_distance(const Vec3& p, const BladeSegment& s);

/// @brief First time in [t0, t1] at which `distance(t)` falls below `threshold`, or nothing.
/// `distance` is evaluated at chosen times; `speed_bound` bounds |d distance / dt| on the
/// interval. The interval is bisected until the bound proves it clear (conservative
/// advancement), so contacts shorter than a step are found to within `tolerance` seconds.
std::optional<double> first_crossing(const std::function<double(double)>& distance, double t0,
                                     double t1, double speed_bound, double threshold,
                                     double tolerance = 1e-5);

}  // namespace engarde
