#include "engarde/simulation/physical_limit.hpp"

#include <ceres/ceres.h>

#include "engarde/simulation/physics_world.hpp"
#include "limit_costs.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <mutex>
#include <random>
#include <string>

namespace engarde {
namespace {

using limit_costs::BladeGapCost;
using limit_costs::CoupledGapCost;
using limit_costs::kFree;

BladeSegment blade_of(const Arm& arm, const Vec6& q) {
  const SwordPoints p = sword_points(arm, q);
  return {p.base, p.tip};
}

// Ends a local solve as soon as the blades are close enough: feasibility is all f(t) needs then.
class StopBelow final : public ceres::IterationCallback {
 public:
  explicit StopBelow(const double& half_sq) : half_sq_(half_sq) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& it) override {
    return it.cost < half_sq_ ? ceres::SOLVER_TERMINATE_SUCCESSFULLY : ceres::SOLVER_CONTINUE;
  }

 private:
  const double& half_sq_;
};

// The local solves of f(t), both bounds': Levenberg-Marquardt with bounds, dense normal
// Cholesky, at most 15 iterations, ended early by `stop` once the blades are close enough.
ceres::Solver::Options local_solve_options(StopBelow* stop) {
  ceres::Solver::Options o;
  o.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  o.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  o.max_num_iterations = 15;
  o.function_tolerance = 1e-8;
  o.gradient_tolerance = 1e-12;
  o.parameter_tolerance = 1e-8;
  o.num_threads = 1;
  o.logging_type = ceres::SILENT;
  o.minimizer_progress_to_stdout = false;
  o.callbacks.push_back(stop);
  return o;
}

// One Ceres problem built once and re-solved from many starts with changing bounds.
class ReachSolver {
 public:
  explicit ReachSolver(const Arm& defender)
      : arm_(defender), cost_(new BladeGapCost(arm_, att_, q6_)), stop_(half_sq_) {
    problem_.AddResidualBlock(cost_, nullptr, x_);
    options_ = local_solve_options(&stop_);
  }

  ClosestReach solve(const Vec6& lo, const Vec6& hi, const BladeSegment& attacker, const Vec6* warm,
                     int random_starts, std::mt19937_64& rng, double stop_below) {
    att_ = attacker;
    q6_ = 0.5 * (lo[5] + hi[5]);
    half_sq_ = stop_below > 0 ? 0.5 * stop_below * stop_below : -1.0;
    // Ceres wants lower < upper; a joint that cannot move yet gets a sliver of width.
    for (int i = 0; i < kFree; ++i) {
      const double l = lo[i], h = std::max(hi[i], lo[i] + 1e-12);
      problem_.SetParameterLowerBound(x_, i, l);
      problem_.SetParameterUpperBound(x_, i, h);
    }
    for (int i = kFree; i < kFree + 2; ++i) {
      problem_.SetParameterLowerBound(x_, i, 0.0);
      problem_.SetParameterUpperBound(x_, i, 1.0);
    }
    ClosestReach best;
    best.distance = INFINITY;
    auto clamp = [&](const Vec6& q) { return q.cwiseMax(lo).cwiseMin(hi); };
    auto consider = [&](const Vec6& q_box) {
      const Vec6 q = clamp(q_box);
      const double d = segment_distance(blade_of(arm_, q), att_);
      if (d < best.distance) best.distance = d, best.q = q;
    };
    auto run_from = [&](const Vec6& start) {
      const Vec6 q = clamp(start);
      double s = 0, w = 0;
      segment_distance(blade_of(arm_, q), att_, &s, &w);
      for (int i = 0; i < kFree; ++i) x_[i] = q[i];
      x_[kFree] = s;
      x_[kFree + 1] = w;
      consider(q);
      if (best.distance <= stop_below) return;
      ceres::Solver::Summary summary;
      ceres::Solve(options_, &problem_, &summary);
      ++best.solves;
      Vec6 qs = q;
      for (int i = 0; i < kFree; ++i) qs[i] = x_[i];
      consider(qs);  // the exact segment distance at the solution (<= |r|)
    };
    const Vec6 centre = 0.5 * (lo + hi);
    if (warm) run_from(*warm);
    if (best.distance > stop_below) run_from(centre);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int k = 0; k < random_starts && best.distance > stop_below; ++k) {
      Vec6 q = centre;
      for (int i = 0; i < kFree; ++i) q[i] = lo[i] + u(rng) * (hi[i] - lo[i]);
      run_from(q);
    }
    return best;
  }

 private:
  const Arm& arm_;
  BladeSegment att_;
  double q6_ = 0.0, half_sq_ = -1.0;
  double x_[kFree + 2] = {0};
  BladeGapCost* cost_;  // owned by problem_
  StopBelow stop_;
  ceres::Problem problem_;
  ceres::Solver::Options options_;
};

// The coupled bound's f(t), as ReachSolver's: one Ceres problem re-solved with changing bounds.
class CoupledReachSolver {
 public:
  CoupledReachSolver(const Arm& defender, const CoupledBound& bound, const Vec6& q0)
      : arm_(defender), bound_(bound), q0_(q0), stop_(half_sq_) {
    problem_.AddResidualBlock(new CoupledGapCost(arm_, att_, q0_, bound_.m0_inv, lo_, hi_), nullptr, x_);
    options_ = local_solve_options(&stop_);
  }

  // The closest approach with p within its reach after moving time `tau` and q about in
  // [lo, hi]; `starts` are poses (projected into p's reach), tried in order.
  ClosestReach solve(double tau, const Vec6& lo, const Vec6& hi, const BladeSegment& attacker,
                     const std::vector<Vec6>& starts, int random_starts, std::mt19937_64& rng,
                     double stop_below) {
    att_ = attacker;
    lo_ = lo, hi_ = hi;
    half_sq_ = stop_below > 0 ? 0.5 * stop_below * stop_below : -1.0;
    Vec6 R;
    for (int j = 0; j < kJoints; ++j) {
      R[j] = bound_.p.displacement(j, tau, bound_.speed);
      problem_.SetParameterLowerBound(x_, j, -R[j]);
      problem_.SetParameterUpperBound(x_, j, std::max(R[j], -R[j] + 1e-12));
    }
    for (int i = kJoints; i < kJoints + 2; ++i) {
      problem_.SetParameterLowerBound(x_, i, 0.0);
      problem_.SetParameterUpperBound(x_, i, 1.0);
    }
    ClosestReach best;
    best.distance = INFINITY;
    auto pose = [&](const Vec6& p) { return Vec6(q0_ + bound_.m0_inv * p); };
    auto consider = [&](const Vec6& p) {
      const Vec6 q = pose(p);
      const double d = segment_distance(blade_of(arm_, q), att_);
      if (d < best.distance) best.distance = d, best.q = q;
    };
    auto run_from = [&](const Vec6& p_start) {
      const Vec6 p = p_start.cwiseMax(-R).cwiseMin(R);
      double s = 0, w = 0;
      segment_distance(blade_of(arm_, pose(p)), att_, &s, &w);
      for (int j = 0; j < kJoints; ++j) x_[j] = p[j];
      x_[kJoints] = s;
      x_[kJoints + 1] = w;
      consider(p);
      if (best.distance <= stop_below) return;
      ceres::Solver::Summary summary;
      ceres::Solve(options_, &problem_, &summary);
      ++best.solves;
      consider(Eigen::Map<const Vec6>(x_));
    };
    for (const Vec6& q : starts) {
      if (best.distance <= stop_below) break;
      run_from(bound_.m0 * (q - q0_));
    }
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int k = 0; k < random_starts && best.distance > stop_below; ++k) {
      Vec6 p;
      for (int j = 0; j < kJoints; ++j) p[j] = u(rng) * R[j];
      run_from(p);
    }
    return best;
  }

 private:
  const Arm& arm_;
  const CoupledBound& bound_;
  const Vec6& q0_;
  BladeSegment att_;
  Vec6 lo_ = Vec6::Zero(), hi_ = Vec6::Zero();
  double half_sq_ = -1.0;
  double x_[kJoints + 2] = {0};
  StopBelow stop_;
  ceres::Problem problem_;
  ceres::Solver::Options options_;
};

}  // namespace

double default_reaction_time(const Scenario& s) { return s.reaction_time(); }

void AccelerationBound::tabulate(const Vec6& speed, double horizon) {
  reach.clear();
  if (qddot.empty() && servo_rate <= 0) return;
  const long n = static_cast<long>(std::ceil((horizon + lead) / step)) + 2;
  reach.reserve(static_cast<size_t>(n));
  Vec6 psi = Vec6::Zero(), d = Vec6::Zero();
  size_t stretch = 0;
  reach.push_back(d);
  for (long k = 0; k < n; ++k) {
    const double tau = k * step - lead;  // moving time at the start of this grid step
    while (stretch + 1 < until.size() && tau >= until[stretch]) ++stretch;
    for (int i = 0; i < kJoints; ++i) {
      const double V = speed[i];
      double rate = INFINITY;
      if (!qddot.empty()) rate = qddot[stretch][i];
      if (servo_rate > 0 && tau < servo_until) rate = std::min(rate, servo_rate * (V - psi[i]));
      psi[i] = std::isfinite(rate) ? std::min(V, psi[i] + step * rate) : V;
      d[i] += step * psi[i];
    }
    reach.push_back(d);
  }
}

double AccelerationBound::displacement(int i, double tau, const Vec6& speed) const {
  if (tau <= 0) return 0.0;
  const double V = speed[i];
  if (reach.empty()) return V * tau;
  const double x = (tau + lead) / step;
  const size_t k = static_cast<size_t>(std::ceil(x));  // the table is increasing: round up
  if (k < reach.size()) return reach[k][i];
  return reach.back()[i] + V * (tau + lead - (reach.size() - 1) * step);
}

void reachable_box(const ArmModel& m, const Vec6& q0, double t, double reaction, Vec6* lo, Vec6* hi,
                   const AccelerationBound* acc) {
  const double moving = std::max(0.0, t - reaction);
  for (int i = 0; i < kJoints; ++i) {
    const double reach = acc ? acc->displacement(i, moving, m) : m.qdot_max[i] * moving;
    (*lo)[i] = std::max(q0[i] - reach, -m.q_max[i]);
    (*hi)[i] = std::min(q0[i] + reach, m.q_max[i]);
  }
  (*lo)[5] = (*hi)[5] = q0[5];
}

namespace {

// The stretches of moving time over which the physics bounds hold one acceleration (s): each
// bound is sampled over the poses and speeds the velocity limits allow by the stretch's end, so
// short stretches give tight bounds. Steps of kFirstStretch up to kEvenStretches of moving time,
// where the earliest blocks come (with doubling stretches the coupled bound's J1 was 3.2 times
// larger over 40-80 ms than over 20-40 ms), then doubling up to sim.end. Measured on the
// baselines: the median earliest block 70.5 ms with doubling from 5 ms, 73.5 ms with these.
constexpr double kFirstStretch = 0.005;
constexpr double kEvenStretches = 0.100;
double next_stretch(double until) {
  return until + 1e-12 < kEvenStretches ? until + kFirstStretch : 2 * until;
}

// The physics referee's two bounds, untabulated: they depend on the world, Theta_0, the servo,
// sim.end and the reaction, not on the attack, so they are computed once per process for them
// (a study's attacks share them) from one set of samples, and only the tables are made per run.
struct PhysicsBounds {
  AccelerationBound box;
  CoupledBound coupled;
};

PhysicsBounds physics_bounds(const Scenario& s, const PhysicalLimitOptions& o) {
  const ArmModel& m = s.scene.defender.model;
  char num[64];
  std::string key = PhysicsWorld::mjcf(s);
  for (double v : {s.sim.end, s.sim.dt, s.sim.servo_hz, o.reaction, o.acceleration_margin,
                   static_cast<double>(o.acceleration_samples), static_cast<double>(o.seed)}) {
    std::snprintf(num, sizeof num, "%.17g,", v);
    key += num;
  }
  for (int i = 0; i < kJoints; ++i) std::snprintf(num, sizeof num, "%.17g,", s.defender_q0[i]), key += num;
  static std::mutex mutex;
  static std::map<std::string, PhysicsBounds> known;
  {
    std::lock_guard<std::mutex> lock(mutex);
    auto it = known.find(key);
    if (it != known.end()) return it->second;
  }
  PhysicsBounds out;
  AccelerationBound& box = out.box;
  CoupledBound& coupled = out.coupled;
  PhysicsWorld world(s, PhysicsWorld::Stepping::kFine);
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const Vec6& tmax = m.dynamics.torque_max;
  // Stretches up to sim.end, which no horizon passes.
  const double last = std::max(s.sim.end - o.reaction, kFirstStretch);
  // The servo's velocity loop, for MuJoCo's longest step h (semi-implicit Euler: the speed
  // after k steps is V (1 - (1 - w h)^k), as fast as the continuous loop at -ln(1 - w h) / h,
  // and each step moves at its end speed: the table is led by h).
  const double h = world.longest_step(s.sim.dt);
  const double w = 2.0 * kPi * s.sim.servo_hz;
  const bool servo = w * h < 1.0;
  if (servo) box.servo_rate = -std::log(1.0 - w * h) / h, box.lead = h;
  coupled.p.lead = h;  // each step moves at its end speed (no servo term: see CoupledBound)
  bool servo_holds = servo;
  Mat6 M;
  Vec6 bias;
  world.dynamics(Side::kDefender, s.defender_q0, Vec6::Zero(), &M, &bias);
  coupled.m0 = M;
  coupled.m0_inv = M.inverse();
  coupled.speed = M.cwiseAbs() * m.qdot_max;
  Vec6 bound = Vec6::Zero(), pbound = Vec6::Zero();
  double start = 0.0;
  for (double until = kFirstStretch;; until = std::min(next_stretch(until), last)) {
    // Every pose the defender can have by then lies in the velocity-limited box (joint 6 too:
    // it turns the wrist's inertia when the blade is not symmetric about its axis), and while
    // the servo loop holds its speeds are within V (1 - exp(-w (until + h))).
    const Vec6 lo = (s.defender_q0 - m.qdot_max * until).cwiseMax(-m.q_max);
    const Vec6 hi = (s.defender_q0 + m.qdot_max * until).cwiseMin(m.q_max);
    const double share = servo_holds ? 1.0 - std::exp(-box.servo_rate * (until + h)) : 1.0;
    double bias_share = 0.0;  // the largest |bias_j| / torque_max_j in this stretch
    for (int k = 0; k <= o.acceleration_samples; ++k) {
      Vec6 q = s.defender_q0, qdot = Vec6::Zero();  // the first sample: the guard, at rest
      if (k > 0)
        for (int i = 0; i < kJoints; ++i) {
          q[i] = lo[i] + u(rng) * (hi[i] - lo[i]);
          qdot[i] = (2 * u(rng) - 1) * share * m.qdot_max[i];
        }
      world.dynamics(Side::kDefender, q, qdot, &M, &bias);
      const Mat6 Minv = M.inverse();
      bound = bound.cwiseMax(o.acceleration_margin * (Minv.cwiseAbs() * tmax + (Minv * bias).cwiseAbs()));
      const Mat6 T = coupled.m0 * Minv;  // p'' = M0 qddot = T (tau - bias)
      pbound = pbound.cwiseMax(o.acceleration_margin * (T.cwiseAbs() * tmax + (T * bias).cwiseAbs()));
      bias_share = std::max(bias_share, bias.cwiseAbs().cwiseQuotient(tmax).maxCoeff());
    }
    // The servo asks s w (v - qdot) with s in [0, 1] only while the bias forces alone are within
    // the torque limits (else a torque clips and the arm goes where the clipped torque sends it).
    if (servo_holds && bias_share * o.acceleration_margin >= 1.0) {
      servo_holds = false;
      box.servo_until = start;
    }
    box.bias_share = std::max(box.bias_share, bias_share);
    box.until.push_back(until);
    box.qddot.push_back(bound);
    coupled.p.until.push_back(until);
    coupled.p.qddot.push_back(pbound);
    start = until;
    if (until >= last) break;
  }
  if (servo_holds) box.servo_until = INFINITY;
  std::lock_guard<std::mutex> lock(mutex);
  if (known.size() >= 16) known.clear();
  known.emplace(key, out);
  return out;
}

}  // namespace

AccelerationBound limit_acceleration(const Scenario& s, double horizon, const PhysicalLimitOptions& o) {
  const ArmModel& m = s.scene.defender.model;
  AccelerationBound out;
  if (!o.acceleration) return out;
  if (s.sim.referee == Referee::kTouch) {
    if (m.qddot_max.allFinite()) {
      out.until = {INFINITY}, out.qddot = {m.qddot_max};
      out.lead = 0.5 * s.sim.dt;
      out.tabulate(m, horizon - o.reaction);
    }
    return out;
  }
  out = physics_bounds(s, o).box;
  out.tabulate(m, horizon - o.reaction);
  return out;
}

CoupledBound limit_coupling(const Scenario& s, double horizon, const PhysicalLimitOptions& o) {
  if (!o.acceleration || !o.coupled || s.sim.referee == Referee::kTouch) return {};
  CoupledBound out = physics_bounds(s, o).coupled;
  out.p.tabulate(out.speed, horizon - o.reaction);
  return out;
}

bool CoupledBound::contains(const Vec6& q0, const Vec6& q, double tau, double tol) const {
  const Vec6 pq = m0 * (q - q0);
  for (int j = 0; j < kJoints; ++j) {
    const double r = p.displacement(j, tau, speed);
    if (std::abs(pq[j]) > r * (1 + tol) + tol) return false;
  }
  return true;
}

double blade_speed_bound(const ArmModel& m, const Vec6& u_abs) {
  // A blade point p moves at |sum_i u_i z_i x (p - o_i)| <= sum_i |u_i| |p - o_i|, and
  // |p - o_i| is at most the length of the chain from o_i to the tip: the DH offsets
  // (|a_{k-1}| + |d_k|, k > i) plus the sword. Joint 6 turns the blade about its own axis.
  double v = 0.0;
  for (int i = 0; i < kFree; ++i) {
    double reach = m.sword_length;
    for (int k = i + 1; k < kJoints; ++k) reach += std::abs(m.dh[k].a) + std::abs(m.dh[k].d);
    v += std::abs(u_abs[i]) * reach;
  }
  return v;
}

ClosestReach closest_reach(const Arm& defender, const Vec6& lo, const Vec6& hi,
                           const BladeSegment& attacker, const Vec6* warm, int random_starts,
                           unsigned seed, double stop_below) {
  ReachSolver solver(defender);
  std::mt19937_64 rng(seed);
  return solver.solve(lo, hi, attacker, warm, random_starts, rng, stop_below);
}

AttackerPath attacker_path(const Scenario& s, double horizon) {
  AttackerPath out;
  for (const AttackSegment& seg : s.attack) out.speed = out.speed.cwiseMax(seg.qdot.cwiseAbs());
  if (s.sim.referee != Referee::kPhysics) return out;
  out.dt = s.sim.dt;
  out.speed.setZero();
  PhysicsWorld world(s);
  out.q.push_back(world.q(Side::kAttacker));
  for (long k = 0; k * out.dt <= horizon; ++k) {
    world.advance(Vec6::Zero(), out.dt);  // the defender holds its guard
    out.q.push_back(world.q(Side::kAttacker));
    out.speed = out.speed.cwiseMax(world.qdot(Side::kAttacker).cwiseAbs())
                    .cwiseMax((out.q.back() - out.q[out.q.size() - 2]).cwiseAbs() / out.dt);
  }
  return out;
}

Vec6 AttackerPath::at(const Scenario& s, double t) const {
  if (q.empty()) return s.attacker_q(t);
  const double x = std::max(0.0, t / dt);
  const size_t k = static_cast<size_t>(x);
  if (k + 1 >= q.size()) return q.back();
  const double f = x - static_cast<double>(k);
  return (1 - f) * q[k] + f * q[k + 1];
}

PhysicalLimit physical_limit(const Scenario& s, std::optional<double> hit_time,
                             const PhysicalLimitOptions& o) {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  PhysicalLimit out;
  const Arm& def = s.scene.defender;
  const Arm& att = s.scene.attacker;
  const double threshold = 2.0 * s.sim.blade_radius;
  out.horizon = hit_time ? *hit_time : s.sim.end;
  out.acceleration = limit_acceleration(s, out.horizon, o);
  // Where the attacker's blade is. Touch: its script. Physics: its servo follows the script only
  // as its torques allow (a generated attack's arm lags it by up to 0.15 rad), and before the
  // blades meet nothing the defender does reaches it (the two arms are separate trees), so it
  // moves as in the undefended replay: recorded every sim.dt, linear in between (the chord of a
  // 1 ms step is within a_max dt^2 / 8, some 1e-4 rad, of the arc). After the replay's own first
  // contact the path is the still guard's, but the still guard meets the blade there, so the
  // search never goes past it.
  const AttackerPath path = attacker_path(s, out.horizon);
  // Lipschitz constant of f(t): the attacker's blade (its fastest joint speeds: the script's, or
  // the replay's) plus the fastest any defender's blade can move within the speed limits.
  const double L = blade_speed_bound(att.model, path.speed) + blade_speed_bound(def.model, def.model.qdot_max) + 1e-6;

  out.coupled = limit_coupling(s, out.horizon, o);
  ReachSolver solver(def);
  CoupledReachSolver coupled(def, out.coupled, s.defender_q0);
  std::mt19937_64 rng(o.seed);
  Vec6 warm = s.defender_q0, coupled_warm = s.defender_q0, lo, hi;
  std::vector<Vec6> starts;
  double t = std::max(0.0, o.reaction);
  double clear = t;  // f > threshold is proven on [reaction, clear)
  while (out.evaluations < 200000) {  // a finite L ends it long before; never loop forever
    reachable_box(def.model, s.defender_q0, t, o.reaction, &lo, &hi, &out.acceleration);
    const BladeSegment attacker = blade_of(att, path.at(s, t));
    ClosestReach c = solver.solve(lo, hi, attacker, &warm, o.random_starts, rng, threshold);
    ++out.evaluations;
    out.local_solves += c.solves;
    warm = c.q;
    if (out.coupled.active()) {
      // Each bound holds every pose the arm can have, so the closer of the two approaches is
      // no closer than the arm can come: f(t) is the larger, and its witness the coupled one's.
      starts = {coupled_warm, c.q, s.defender_q0};
      const ClosestReach k = coupled.solve(t - o.reaction, lo, hi, attacker, starts,
                                           o.random_starts, rng, threshold);
      out.local_solves += k.solves;
      coupled_warm = k.q;
      if (k.distance > c.distance || c.distance <= threshold) c = k;
    }
    if (c.distance <= threshold) {
      out.blockable = true;
      out.earliest_block = std::min(clear, t);
      out.witness_time = t;
      out.witness_q = c.q;
      out.witness_distance = c.distance;
      break;
    }
    if (t >= out.horizon) break;  // the hit instant itself was the last chance
    // |f'| <= L, so f stays above the threshold for (f - threshold) / L more.
    clear = t + (c.distance - threshold) / L;
    if (clear > out.horizon) break;
    t = std::min(std::max(clear, t + o.tolerance), out.horizon);
  }
  out.wall_time = std::chrono::duration<double>(Clock::now() - start).count();
  return out;
}

}  // namespace engarde
