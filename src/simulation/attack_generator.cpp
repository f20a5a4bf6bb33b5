#include "engarde/simulation/attack_generator.hpp"

#include <random>

#include "engarde/simulation/simulator.hpp"

namespace engarde {

std::vector<std::vector<AttackSegment>> generate_attacks(const Scenario& base,
                                                         const AttackGeneratorOptions& o) {
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> uni(-1.0, 1.0), time(o.hit_min, o.hit_max);
  std::uniform_int_distribution<size_t> pick(0, base.scene.targets.size() - 1);
  const ArmModel& m = base.scene.attacker.model;
  const Vec6 umax = o.speed_fraction * m.qdot_max;
  std::vector<std::vector<AttackSegment>> out;
  const int max_tries = 200 * o.count + 1000;
  for (int attempt = 0; attempt < max_tries && static_cast<int>(out.size()) < o.count; ++attempt) {
    const Vec3 target = base.scene.targets[pick(rng)];
    const double T = time(rng);
    Vec6 u = Vec6::Zero();
    for (int i = 0; i < 5; ++i) u[i] = 0.6 * umax[i] * uni(rng);
    // Damped Gauss-Newton on tip(q0 + u T) = target over joints 1-5: 3 equations, 5 unknowns,
    // so the random start picks one member of a 2-parameter family of attacks.
    bool converged = false;
    for (int it = 0; it < 30; ++it) {
      const SwordPoints p = sword_points(base.scene.attacker, base.attacker_q0 + u * T);
      const Vec3 r = p.tip - target;
      if (r.norm() < 2e-3) {
        converged = true;
        break;
      }
      const Eigen::Matrix<double, 3, 5> J = p.d_tip.leftCols<5>() * T;
      const Eigen::Matrix3d A = J * J.transpose() + 1e-6 * Eigen::Matrix3d::Identity();
      u.head<5>() -= J.transpose() * A.ldlt().solve(r);
      u = u.cwiseMax(-umax).cwiseMin(umax);
    }
    if (!converged) continue;
    // Keep it only if it stays within the joint limits and really hits, undefended, in time.
    bool in_limits = true;
    for (double t = 0; t <= T; t += 0.01)
      in_limits = in_limits && within_joint_limits(m, base.attacker_q0 + u * t);
    if (!in_limits) continue;
    Scenario s = base;
    s.attack = {AttackSegment{0.0, u}};
    s.sim.end = std::max(s.sim.end, o.hit_max + 0.01);
    const auto hit = undefended_hit_time(s);
    if (!hit || *hit < o.hit_min || *hit > o.hit_max) continue;
    out.push_back(s.attack);
  }
  if (static_cast<int>(out.size()) < o.count)
    throw ScenarioError("attacks: found only " + std::to_string(out.size()) + " of " +
                        std::to_string(o.count) +
                        " attacks that reach a target undefended; check scene.targets_m");
  return out;
}

}  // namespace engarde
