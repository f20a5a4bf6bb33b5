#pragma once
// Helpers shared by the controller tests and benchmark: the oracle closed loop (true attacker
// state fed to the RHC every T_int), with contact and hit from the simulator's geometry.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "engarde/control/rhc.hpp"
#include "engarde/io/scenario.hpp"
#include "engarde/simulation/contact.hpp"

namespace engarde::test {

/// Whether every command of `plan` is within the arm's speed limits, up to `tol` rad/s.
inline bool within_speed_limits(const ArmModel& m, const Plan& plan, double tol) {
  return std::all_of(plan.u.begin(), plan.u.end(), [&](const Vec6& u) {
    return ((u.cwiseAbs() - m.qdot_max).array() <= tol).all();
  });
}

/// The RHC's input at time t with the attacker's TRUE state and the defender at qd.
inline RhcInput oracle_input(const Scenario& sc, double t, const Vec6& qd) {
  RhcInput in;
  in.time = t;
  in.q_defender = qd;
  in.q_attacker = sc.attacker_q(t);
  in.qdot_attacker = sc.attack_qdot(t);
  return in;
}

struct ClosedLoopResult {
  double contact_time = std::numeric_limits<double>::infinity();  ///< s, blades within 10 mm
  double hit_time = std::numeric_limits<double>::infinity();      ///< s, attacker within 20 mm
  double min_blade_distance = std::numeric_limits<double>::infinity();  ///< m
  int solves = 0, optimal = 0, suboptimal = 0, slack = 0, shifted = 0, stopped = 0;
  double max_solve_time = 0.0;  ///< s
  std::vector<double> solve_times;
  std::vector<Vec6> q_defender;  ///< at every solve
};

/// Oracle loop: solve every t_int with the attacker's TRUE state, apply the plan for t_int,
/// integrate the defender exactly (piecewise-constant velocities), and check contact (blade
/// segment distance < contact_m) and hit (attacker blade within hit_m of a target) every
/// check_dt. Stops at the first contact or hit, or at t_end.
inline ClosedLoopResult run_oracle(const Scenario& sc, const ControllerSettings& cs,
                                   double t_int = 15e-3, double t_end = 0.3,
                                   double contact_m = 10e-3, double hit_m = 20e-3,
                                   double check_dt = 0.5e-3, const RhcOptions& opt = {},
                                   bool verbose = false) {
  Rhc rhc(sc.scene, cs, opt);
  ClosedLoopResult r;
  Vec6 qd = sc.defender_q0;
  double t = 0.0;
  const int sub = static_cast<int>(std::lround(t_int / check_dt));
  while (t < t_end - 1e-12) {
    const RhcInput in = oracle_input(sc, t, qd);
    RhcSummary sum;
    const Plan& plan = rhc.solve(in, &sum);
    r.q_defender.push_back(qd);
    ++r.solves;
    r.solve_times.push_back(sum.wall_time);
    r.max_solve_time = std::max(r.max_solve_time, sum.wall_time);
    if (verbose) std::printf("  t=%5.1f ms %s\n", t * 1e3, sum.BriefReport().c_str());
    switch (sum.status) {
      case RhcStatus::kOptimal: ++r.optimal; break;
      case RhcStatus::kSuboptimal: ++r.suboptimal; break;
      case RhcStatus::kSlack: ++r.slack; break;
      case RhcStatus::kShifted: ++r.shifted; break;
      case RhcStatus::kStopped: ++r.stopped; break;
    }
    for (int i = 0; i < sub; ++i) {
      // Exact integration: the command is constant on each check step (check_dt divides T_disc).
      qd += check_dt * plan.command_at(t + (i + 0.5) * check_dt);
      const double tc = t + (i + 1) * check_dt;
      const SwordPoints d = sword_points(sc.scene.defender, qd);
      const SwordPoints a = sword_points(sc.scene.attacker, sc.attacker_q(tc));
      const double dist = segment_distance(BladeSegment{d.base, d.tip}, BladeSegment{a.base, a.tip});
      r.min_blade_distance = std::min(r.min_blade_distance, dist);
      if (dist < contact_m) {
        r.contact_time = tc;
        return r;
      }
      for (const Vec3& p : sc.scene.targets)
        if (point_segment_distance(p, BladeSegment{a.base, a.tip}) < hit_m) {
          r.hit_time = tc;
          return r;
        }
    }
    t += t_int;
  }
  return r;
}

}  // namespace engarde::test
