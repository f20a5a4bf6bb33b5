#include "engarde/simulation/contact.hpp"

#include <algorithm>
#include <cmath>

namespace engarde {

double segment_distance(const BladeSegment& a, const BladeSegment& b) {
  double s = 0, t = 0;
  return segment_distance(a, b, &s, &t);
}

double segment_distance(const BladeSegment& a, const BladeSegment& b, double* s_out, double* t_out) {
  // Closest points of two segments (Ericson, Real-Time Collision Detection, 5.1.9). Written out
  // here: Eigen has no segment-segment query and the routine is twenty lines.
  const Vec3 d1 = a.tip - a.base, d2 = b.tip - b.base, r = a.base - b.base;
  const double A = d1.squaredNorm(), E = d2.squaredNorm(), F = d2.dot(r);
  double s = 0, t = 0;
  const double eps = 1e-15;
  *s_out = 0.0;
  *t_out = 0.0;
  if (A <= eps && E <= eps) return r.norm();
  if (A <= eps) {
    t = std::clamp(F / E, 0.0, 1.0);
  } else {
    const double C = d1.dot(r);
    if (E <= eps) {
      s = std::clamp(-C / A, 0.0, 1.0);
    } else {
      const double B = d1.dot(d2), den = A * E - B * B;
      s = den > eps ? std::clamp((B * F - C * E) / den, 0.0, 1.0) : 0.0;
      t = (B * s + F) / E;
      if (t < 0) {
        t = 0;
        s = std::clamp(-C / A, 0.0, 1.0);
      } else if (t > 1) {
        t = 1;
        s = std::clamp((B - C) / A, 0.0, 1.0);
      }
    }
  }
  *s_out = s;
  *t_out = t;
  return ((a.base + s * d1) - (b.base + t * d2)).norm();
}

BladeTouch blade_touch(double t, const BladeSegment& defender, const BladeSegment& attacker) {
  double sd = 0, sa = 0;
  segment_distance(defender, attacker, &sd, &sa);
  return {t, sd * (defender.tip - defender.base).norm(), sa * (attacker.tip - attacker.base).norm()};
}

double point_segment_distance(const Vec3& p, const BladeSegment& s) {
  const Vec3 d = s.tip - s.base;
  const double L2 = d.squaredNorm();
  const double u = L2 > 0 ? std::clamp((p - s.base).dot(d) / L2, 0.0, 1.0) : 0.0;
  return (p - (s.base + u * d)).norm();
}

namespace {

// Earliest t in [a, b] with d(t) < threshold. With |d'| <= L, d(t) >= max(da - L (t - a),
// db - L (b - t)), whose minimum over the interval is (da + db - L (b - a)) / 2: when that is
// above the threshold the interval is clear; otherwise bisect, earlier half first.
std::optional<double> search(const std::function<double(double)>& d, double a, double b, double da,
                             double db, double L, double threshold, double tolerance) {
  if (da < threshold) return a;
  if (0.5 * (da + db - L * (b - a)) >= threshold) return std::nullopt;
  if (b - a <= tolerance) return db < threshold ? std::optional<double>(b) : std::nullopt;
  const double m = 0.5 * (a + b), dm = d(m);
  if (auto r = search(d, a, m, da, dm, L, threshold, tolerance)) return r;
  return search(d, m, b, dm, db, L, threshold, tolerance);
}

}  // namespace

std::optional<double> first_crossing(const std::function<double(double)>& distance, double t0,
                                     double t1, double speed_bound, double threshold,
                                     double tolerance) {
  return search(distance, t0, t1, distance(t0), distance(t1), speed_bound, threshold, tolerance);
}

}  // namespace engarde
