// Derivatives of the RHC nonlinear program (paper eq. (rhc)) against central finite differences:
// every cost term's gradient, every constraint row's gradient, and the Lagrangian Hessian, at
// seeded random states and plans. Seed: ENGARDE_TEST_SEED.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "engarde/control/rhc_problem.hpp"
#include "test_support.hpp"

namespace engarde::test {
namespace {

// A random but meaningful state: both arms near their guard, the attacker moving, and a plan that
// wanders around the defender's start within the speed bounds.
struct RandomCase {
  RhcInput in;
  std::vector<double> x;
};

RandomCase random_case(RhcProblem& p, std::mt19937& rng, bool slack) {
  const Scenario& sc = example1();
  std::normal_distribution<double> n(0.0, 1.0);
  RandomCase c;
  for (int j = 0; j < 6; ++j) {
    c.in.q_defender[j] = sc.defender_q0[j] + 0.2 * n(rng);
    c.in.q_attacker[j] = sc.attacker_q0[j] + 0.2 * n(rng);
    c.in.qdot_attacker[j] = 3.0 * n(rng);
    c.in.u_applied[j] = 2.0 * n(rng);  // the command being executed (controller.gamma_rate)
    c.in.qdot_defender[j] = 2.0 * n(rng);
  }
  // A random inertia (symmetric positive definite) and bias, for controller.torque_rows.
  Mat6 a;
  for (int i = 0; i < 36; ++i) a.data()[i] = 0.3 * n(rng);
  c.in.inertia.mass = a * a.transpose() + 0.05 * Mat6::Identity();
  for (int j = 0; j < 6; ++j) c.in.inertia.bias[j] = 3.0 * n(rng);
  c.in.inertia.known = true;
  p.set_state(c.in);
  p.set_slack(slack);
  std::vector<Vec6> u(p.steps());
  for (Vec6& uk : u)
    for (int j = 0; j < 6; ++j) uk[j] = 2.0 * n(rng);
  c.x.assign(p.num_variables(), 0.0);
  p.x_from_commands(u, c.x.data());
  // Perturb s and the slacks too, so their (linear) columns are exercised.
  std::uniform_real_distribution<double> uni(0.5, 5.0);
  for (int i = p.s_index(); i < p.num_variables(); ++i)
    if (slack || i == p.s_index()) c.x[i] += uni(rng);
  return c;
}

ControllerSettings weights(double g1, double g2, double g3, double g4) {
  ControllerSettings s = example1().controller;
  s.gamma1 = g1;
  s.gamma2 = g2;
  s.gamma3 = g3;
  s.gamma4 = g4;
  return s;
}

// Relative error with the scale of the row: |a - b|_inf / max(|b|_inf, floor).
double rel(const Eigen::VectorXd& a, const Eigen::VectorXd& b, double floor) {
  return (a - b).lpNorm<Eigen::Infinity>() / std::max(b.lpNorm<Eigen::Infinity>(), floor);
}

// Step sizes: joint angles in rad, s and slacks in mm.
double step(const RhcProblem& p, int i) { return i < p.s_index() ? 1e-6 : 1e-4; }

// The exact Lagrangian Hessian at x as a dense symmetric matrix (false from the problem: empty).
Eigen::MatrixXd dense_hessian(RhcProblem& p, const std::vector<double>& x, double obj_factor,
                              const std::vector<double>& lambda) {
  const int n = p.num_variables(), nh = p.nnz_hessian();
  std::vector<int> hr(nh), hc(nh);
  p.hessian_structure(hr.data(), hc.data());
  std::vector<double> vals(nh);
  if (!p.lagrangian_hessian(x.data(), obj_factor, lambda.data(), vals.data()))
    return Eigen::MatrixXd();
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(n, n);
  for (int e = 0; e < nh; ++e) {
    H(hr[e], hc[e]) += vals[e];
    if (hr[e] != hc[e]) H(hc[e], hr[e]) += vals[e];
  }
  return H;
}

// Central differences of a vector function of x, one column per variable (steps as above).
template <class F>
Eigen::MatrixXd difference_columns(const RhcProblem& p, const std::vector<double>& x, F f) {
  const int n = p.num_variables();
  Eigen::MatrixXd D;
  for (int i = 0; i < n; ++i) {
    std::vector<double> a = x, b = x;
    const double h = step(p, i);
    a[i] += h;
    b[i] -= h;
    const Eigen::VectorXd col = (f(a) - f(b)) / (2 * h);
    if (i == 0) D.resize(col.size(), n);
    D.col(i) = col;
  }
  return D;
}

void check_cost_gradient(const ControllerSettings& s, const char* term, bool slack) {
  std::mt19937 rng(test_seed());
  RhcProblem p(example1().scene, s);
  for (int trial = 0; trial < 5; ++trial) {
    RandomCase c = random_case(p, rng, slack);
    const int n = p.num_variables();
    Eigen::VectorXd g(n), fd(n);
    ASSERT_TRUE(p.cost_gradient(c.x.data(), g.data()));
    for (int i = 0; i < n; ++i) {
      std::vector<double> a = c.x, b = c.x;
      const double h = step(p, i);
      a[i] += h;
      b[i] -= h;
      double fa = 0.0, fb = 0.0;
      ASSERT_TRUE(p.cost(a.data(), &fa));
      ASSERT_TRUE(p.cost(b.data(), &fb));
      fd[i] = (fa - fb) / (2 * h);
    }
    EXPECT_LT(rel(g, fd, 1e-3), 1e-6) << term << " trial " << trial << " seed " << test_seed();
    // The term must actually be present, or the check proves nothing.
    EXPECT_GT(g.lpNorm<Eigen::Infinity>(), 0.0) << term;
  }
}

// phi1 = |z_d^T (tip_a - base_a)| at t_f enters the cost as gamma1 s, linear in the epigraph
// variable s; all its nonlinearity is in the two epigraph rows s -+ v, v = z_d^T (tip_a - base_a)
// in mm, through the defender's sword axis z_d(Theta_d[N]). At random states where |v| is well
// away from 0 (|.| smooth there) and every gamma is on: phi1 as reported against v computed from
// the kinematics here; d phi1 / dx, i.e. sign(v) times the +v row's Jacobian, against central
// differences of the reported phi1; and the rows' exact Hessian (obj_factor 0, multipliers on
// the two epigraph rows only, unequal) against differences of their Jacobian. Seen failing
// with the Hessian's multiplier lambda[m-1] - lambda[m-2] written as a sum (the weights-(1,0,0,0)
// gradient test it replaces could not fail: that cost is linear in s).
TEST(RhcProblem, Phi1ValueGradientAndHessianMatchFiniteDifferences) {
  std::mt19937 rng(test_seed() + 3);
  RhcProblem p(example1().scene, example1().controller);
  const int n = p.num_variables(), m = p.num_constraints(), nnz = p.nnz_jacobian();
  const int N = p.steps();
  std::vector<int> jr(nnz), jc(nnz);
  p.jacobian_structure(jr.data(), jc.data());
  // The epigraph rows' Jacobian (dense n-vectors) at x.
  auto rows = [&](const std::vector<double>& x, Eigen::VectorXd* lo, Eigen::VectorXd* hi) {
    std::vector<double> vals(nnz);
    p.jacobian_values(x.data(), vals.data());
    lo->setZero(n);
    hi->setZero(n);
    for (int e = 0; e < nnz; ++e) {
      if (jr[e] == m - 2) (*lo)[jc[e]] += vals[e];
      if (jr[e] == m - 1) (*hi)[jc[e]] += vals[e];
    }
  };
  int checked = 0;
  for (int trial = 0; trial < 20 && checked < 4; ++trial) {
    RandomCase c = random_case(p, rng, false);
    // v from the kinematics, independently of the problem's own evaluation.
    const Vec6 qN = Eigen::Map<const Vec6>(c.x.data() + p.q_index(N, 0));
    const Vec3 zd = sword_frame(example1().scene.defender, qN).linear().col(2);
    const Vec6 qa = c.in.q_attacker + (N * example1().controller.t_disc) * c.in.qdot_attacker;
    const SwordPoints a = sword_points(example1().scene.attacker, qa);
    const double v = 1e3 * zd.dot(a.tip - a.base);
    if (std::abs(v) < 20.0) continue;  // |v| not smooth within the differences' reach
    ++checked;
    EXPECT_NEAR(p.terms(c.x.data()).phi1, std::abs(v), 1e-9 * (1.0 + std::abs(v)));
    Eigen::VectorXd lo, hi;
    rows(c.x, &lo, &hi);
    Eigen::VectorXd both = lo + hi;  // the rows are s - v and s + v
    EXPECT_EQ(both[p.s_index()], 2.0);
    both[p.s_index()] = 0.0;
    EXPECT_LT(both.lpNorm<Eigen::Infinity>(), 1e-12);
    const Eigen::VectorXd fd = difference_columns(p, c.x, [&](const std::vector<double>& x) {
      return Eigen::VectorXd::Constant(1, p.terms(x.data()).phi1);
    }).transpose();
    // d phi1 / dx = sign(v) dv / dx, dv / dx = the +v row's Jacobian without its s entry.
    Eigen::VectorXd grad = hi;
    grad[p.s_index()] = 0.0;
    grad *= v > 0 ? 1.0 : -1.0;
    EXPECT_GT(grad.lpNorm<Eigen::Infinity>(), 1.0) << "phi1 must depend on Theta_d[N]";
    EXPECT_LT(rel(grad, fd, 1e-3), 1e-6) << "trial " << trial;
    // Hessian of lambda_lo (s - v) + lambda_hi (s + v): (lambda_hi - lambda_lo) d^2 v.
    std::vector<double> lambda(m, 0.0);
    lambda[m - 2] = 0.3;
    lambda[m - 1] = 1.7;
    const Eigen::MatrixXd H = dense_hessian(p, c.x, 0.0, lambda);
    ASSERT_EQ(H.rows(), n);
    const Eigen::MatrixXd Hfd = difference_columns(p, c.x, [&](const std::vector<double>& x) {
      Eigen::VectorXd lo, hi;
      rows(x, &lo, &hi);
      return Eigen::VectorXd(lambda[m - 2] * lo + lambda[m - 1] * hi);
    });
    EXPECT_GT(H.lpNorm<Eigen::Infinity>(), 1.0) << "v is curved in Theta_d[N]";
    EXPECT_LT((H - Hfd).lpNorm<Eigen::Infinity>() / Hfd.lpNorm<Eigen::Infinity>(), 1e-6)
        << "trial " << trial;
  }
  EXPECT_GE(checked, 4) << "too few states with |v| >= 20 mm";
}
TEST(RhcProblem, Phi2GradientMatchesFiniteDifferences) {
  check_cost_gradient(weights(0, 1, 0, 0), "phi2", false);
}
TEST(RhcProblem, RunningPhi2GradientMatchesFiniteDifferences) {
  ControllerSettings s = weights(0, 1, 0, 0);
  s.phi2_running = true;
  check_cost_gradient(s, "phi2 at every node", false);
}
TEST(RhcProblem, Phi3GradientMatchesFiniteDifferences) {
  check_cost_gradient(weights(0, 0, 1, 0), "phi3", false);
}
TEST(RhcProblem, EffortGradientMatchesFiniteDifferences) {
  check_cost_gradient(weights(0, 0, 0, 1), "effort", false);
}
TEST(RhcProblem, CommandRateGradientMatchesFiniteDifferences) {
  ControllerSettings s = weights(0, 0, 0, 0);
  s.gamma_rate = 1.0;
  check_cost_gradient(s, "command rate", false);
}
TEST(RhcProblem, SlackCostGradientMatchesFiniteDifferences) {
  check_cost_gradient(weights(1e-2, 1, 1e-4, 1e-4), "all terms + slack penalty", true);
}

// Every constraint row's gradient, row by row against central differences of the rows.
TEST(RhcProblem, ConstraintJacobianMatchesFiniteDifferences) {
  for (int variant = 0; variant < 3; ++variant) {
    const bool slack = variant == 1, torque = variant == 2;
    std::mt19937 rng(test_seed() + variant);
    ControllerSettings settings = example1().controller;
    settings.torque_rows = torque;
    RhcProblem p(example1().scene, settings);
    const int n = p.num_variables(), m = p.num_constraints(), nnz = p.nnz_jacobian();
    std::vector<int> rows(nnz), cols(nnz);
    p.jacobian_structure(rows.data(), cols.data());
    for (int trial = 0; trial < 3; ++trial) {
      RandomCase c = random_case(p, rng, slack);
      std::vector<double> vals(nnz);
      ASSERT_TRUE(p.jacobian_values(c.x.data(), vals.data()));
      Eigen::MatrixXd J = Eigen::MatrixXd::Zero(m, n), Jfd(m, n);
      for (int e = 0; e < nnz; ++e) J(rows[e], cols[e]) += vals[e];
      for (int i = 0; i < n; ++i) {
        std::vector<double> a = c.x, b = c.x;
        const double h = step(p, i);
        a[i] += h;
        b[i] -= h;
        Eigen::VectorXd ga(m), gb(m);
        p.constraints(a.data(), ga.data());
        p.constraints(b.data(), gb.data());
        Jfd.col(i) = (ga - gb) / (2 * h);
      }
      int kinds_seen[6] = {0, 0, 0, 0, 0, 0};
      for (int r = 0; r < m; ++r) {
        const Eigen::VectorXd a = J.row(r).transpose(), b = Jfd.row(r).transpose();
        EXPECT_LT(rel(a, b, 1e-3), 1e-6) << "row " << r << " kind "
                                         << static_cast<int>(p.row_kind(r)) << " slack " << slack;
        ++kinds_seen[static_cast<int>(p.row_kind(r))];
      }
      // Every kind of row (speed, plane-sword, plane-target, box, epigraph, and the torque
      // rows when on) was checked.
      for (int k = 0; k < 5; ++k) EXPECT_GT(kinds_seen[k], 0);
      EXPECT_EQ(kinds_seen[static_cast<int>(RhcRow::kTorque)], torque ? 6 * p.steps() : 0);
      // No nonzero outside the declared pattern: the dense FD Jacobian is zero there.
      Eigen::MatrixXd mask = Eigen::MatrixXd::Zero(m, n);
      for (int e = 0; e < nnz; ++e) mask(rows[e], cols[e]) = 1.0;
      EXPECT_LT((Jfd.array() * (1.0 - mask.array())).abs().maxCoeff(), 1e-6);
    }
  }
}

// Exact Hessian of the Lagrangian against differences of its gradient, with random multipliers.
void check_lagrangian_hessian(const ControllerSettings& settings) {
  std::mt19937 rng(test_seed() + 7);
  RhcProblem p(example1().scene, settings);
  const int n = p.num_variables(), m = p.num_constraints(), nnz = p.nnz_jacobian();
  std::vector<int> jr(nnz), jc(nnz);
  p.jacobian_structure(jr.data(), jc.data());
  std::normal_distribution<double> nd(0.0, 1.0);
  for (int trial = 0; trial < 3; ++trial) {
    RandomCase c = random_case(p, rng, false);
    std::vector<double> lambda(m);
    for (double& l : lambda) l = nd(rng);
    const double obj_factor = 0.7;
    // grad_x L = obj_factor grad f + J^T lambda.
    auto grad_lagrangian = [&](const std::vector<double>& x) {
      Eigen::VectorXd g(n);
      std::vector<double> vals(nnz);
      p.cost_gradient(x.data(), g.data());
      g *= obj_factor;
      p.jacobian_values(x.data(), vals.data());
      for (int e = 0; e < nnz; ++e) g[jc[e]] += lambda[jr[e]] * vals[e];
      return g;
    };
    const Eigen::MatrixXd H = dense_hessian(p, c.x, obj_factor, lambda);
    ASSERT_EQ(H.rows(), n);
    const Eigen::MatrixXd Hfd = difference_columns(p, c.x, grad_lagrangian);
    for (int i = 0; i < n; ++i) {
      const Eigen::VectorXd a = H.col(i), b = Hfd.col(i);
      // Differences of analytic gradients: second-order accurate, rounding ~1e-10 relative.
      EXPECT_LT(rel(a, b, 1e-2), 1e-6) << "column " << i << " trial " << trial;
    }
  }
}

TEST(RhcProblem, LagrangianHessianMatchesFiniteDifferences) {
  check_lagrangian_hessian(example1().controller);
}
TEST(RhcProblem, LagrangianHessianWithRunningPhi2MatchesFiniteDifferences) {
  ControllerSettings s = example1().controller;
  s.phi2_running = true;
  check_lagrangian_hessian(s);
}

TEST(RhcProblem, LagrangianHessianWithTheTorqueRowsMatchesFiniteDifferences) {
  ControllerSettings s = example1().controller;
  s.torque_rows = true;
  check_lagrangian_hessian(s);
}

// controller.torque_rows: step k's row j is the change of joint j's momentum from the measured
// velocity, 1e3 [M (u_k - qdot)]_j / torque_max_j (ms), within what joint j's torque less the
// bias gives in (k + 1/2) T_disc + servo_lead; 0 is always inside (holding the velocity keeps
// every row); without the arm's inertia the rows are open.
TEST(RhcProblem, TorqueRowsAreTheMomentumTheTorquesGiveInTime) {
  const Scenario& sc = example1();
  ControllerSettings s = sc.controller;
  s.torque_rows = true;
  s.servo_lead = 0.01;
  RhcProblem p(sc.scene, s);
  std::mt19937 rng(test_seed());
  RandomCase c = random_case(p, rng, false);
  c.in.inertia.bias[4] = 50.0;  // more than joint 5's torque: the bounds still hold 0
  c.in.qdot_defender[5] = 100.0;  // beyond joint 6's speed limit: measured from the limit
  p.set_state(c.in);
  const int n = p.num_variables(), m = p.num_constraints(), r0 = p.first_torque_row();
  ASSERT_EQ(m - r0, 6 * p.steps());
  std::vector<double> xl(n), xu(n), gl(m), gu(m), g(m);
  p.bounds(xl.data(), xu.data(), gl.data(), gu.data());
  p.constraints(c.x.data(), g.data());
  std::vector<Vec6> u;
  p.commands_from_x(c.x.data(), &u);
  const ArmModel& am = sc.scene.defender.model;
  const Vec6 v0 = c.in.qdot_defender.cwiseMax(-am.qdot_max).cwiseMin(am.qdot_max);
  const Vec6& tmax = am.dynamics.torque_max;
  for (int k = 0; k < p.steps(); ++k) {
    const Vec6 dp = c.in.inertia.mass * (u[k] - v0);
    for (int j = 0; j < 6; ++j) {
      const int r = r0 + 6 * k + j;
      EXPECT_EQ(p.row_kind(r), RhcRow::kTorque);
      EXPECT_NEAR(g[r], 1e3 * dp[j] / tmax[j], 1e-9 * (1.0 + std::abs(g[r]))) << k << " " << j;
      const double t = 1e3 * ((k + 0.5) * s.t_disc + s.servo_lead) / tmax[j];
      EXPECT_NEAR(gl[r], std::min(0.0, -tmax[j] - c.in.inertia.bias[j]) * t, 1e-12);
      EXPECT_NEAR(gu[r], std::max(0.0, tmax[j] - c.in.inertia.bias[j]) * t, 1e-12);
      EXPECT_LE(gl[r], 0.0);
      EXPECT_GE(gu[r], 0.0);
    }
  }
  // Joint 5's bias beyond its torque: the side it pushes to is closed, the other open.
  EXPECT_LT(gl[r0 + 4], -1.0);
  EXPECT_EQ(gu[r0 + 4], 0.0);
  // Without the arm's inertia the rows are open and zero.
  c.in.inertia.known = false;
  p.set_state(c.in);
  p.bounds(xl.data(), xu.data(), gl.data(), gu.data());
  p.constraints(c.x.data(), g.data());
  for (int r = r0; r < m; ++r) {
    EXPECT_LT(gl[r], -1e18);
    EXPECT_GT(gu[r], 1e18);
    EXPECT_EQ(g[r], 0.0);
  }
  // The default lays out no torque rows.
  RhcProblem plain(sc.scene, sc.controller);
  EXPECT_FALSE(plain.has_torque_rows());
  EXPECT_EQ(plain.first_torque_row(), plain.num_constraints());
}

TEST(RhcProblem, LagrangianHessianWithTheCommandRateMatchesFiniteDifferences) {
  ControllerSettings s = example1().controller;
  s.gamma_rate = 300.0;
  check_lagrangian_hessian(s);
}

// controller.gamma_rate prices T_disc ||u_0 - u_applied||^2 in the effort's units: exactly the
// effort of a plan whose first command is u_0 - u_applied and whose other commands are zero.
TEST(RhcProblem, CommandRateIsTheFirstCommandsChangeFromTheExecutedOne) {
  ControllerSettings s = example1().controller;
  s.gamma_rate = 1.0;
  RhcProblem p(example1().scene, s);
  RhcInput in;
  in.q_defender = example1().defender_q0;
  in.q_attacker = example1().attacker_q0;
  in.u_applied << 1.0, -2.0, 0.0, 0.5, 0.0, 3.0;
  p.set_state(in);
  std::vector<Vec6> u(p.steps(), Vec6::Constant(0.7));
  u[0] << 0.5, -1.0, 1.0, 0.0, -0.5, 0.0;
  std::vector<double> x(p.num_variables());
  p.x_from_commands(u, x.data());
  const double rate = p.terms(x.data()).rate;
  std::vector<Vec6> change(p.steps(), Vec6::Zero());
  change[0] = u[0] - in.u_applied;
  in.u_applied.setZero();
  p.set_state(in);
  p.x_from_commands(change, x.data());
  const RhcCostTerms only_change = p.terms(x.data());
  EXPECT_GT(rate, 0.0);
  EXPECT_NEAR(rate, only_change.effort, 1e-9 * only_change.effort);
  // A plan that keeps the command being executed pays nothing.
  in.u_applied = u[0];
  p.set_state(in);
  p.x_from_commands(u, x.data());
  EXPECT_NEAR(p.terms(x.data()).rate, 0.0, 1e-12);
}

// controller.box_slack_weight: in the recovery solve a box row's slack costs box_slack_weight
// per mm and a blocking-plane row's slack_weight; the cost gradient says the same.
TEST(RhcProblem, BoxSlacksArePricedByTheirOwnWeight) {
  ControllerSettings s = example1().controller;
  s.slack_weight = 1000.0;
  s.box_slack_weight = 7.0;
  RhcProblem p(example1().scene, s);
  RhcInput in;
  in.q_defender = example1().defender_q0;
  in.q_attacker = example1().attacker_q0;
  p.set_state(in);
  p.set_slack(true);
  std::vector<double> x(p.num_variables()), grad(p.num_variables());
  p.x_from_commands(std::vector<Vec6>(p.steps(), Vec6::Constant(0.3)), x.data());
  std::fill(x.begin() + p.first_slack(), x.end(), 0.0);
  double f0 = 0.0;
  ASSERT_TRUE(p.cost(x.data(), &f0));
  ASSERT_TRUE(p.cost_gradient(x.data(), grad.data()));
  const int nt = p.num_targets(), per_node = 2 + nt + 8;
  int box = 0, plane = 0;
  for (int i = p.first_slack(); i < p.num_variables(); ++i) {
    const bool is_box = (i - p.first_slack()) % per_node >= 2 + nt;
    std::vector<double> y = x;
    y[i] = 2.0;  // mm
    double f = 0.0;
    ASSERT_TRUE(p.cost(y.data(), &f));
    const double price = is_box ? 7.0 : 1000.0;
    EXPECT_NEAR(f - f0, 2.0 * price, 1e-9 * price) << "slack " << i;
    EXPECT_DOUBLE_EQ(grad[i], price) << "slack " << i;
    EXPECT_DOUBLE_EQ(p.slack_price(i), price) << "slack " << i;
    (is_box ? box : plane) += 1;
  }
  EXPECT_EQ(box, 8 * p.steps());             // two-sided rows for tip and base, y and z
  EXPECT_EQ(plane, (2 + nt) * p.steps());    // the attacker's two ends and every target
}

// The parry formulation's meeting term (controller.formulation = "parry"): its gradient alone
// (every other gamma 0), with the push off the line, and the Hessian with every term on.
ControllerSettings parry(double gamma_meet, double push) {
  ControllerSettings s = weights(0, 0, 0, 0);
  s.formulation = RhcFormulation::kParry;
  s.gamma_meet = gamma_meet;
  s.parry_push = push;
  return s;
}
TEST(RhcProblem, ParryMeetingGradientMatchesFiniteDifferences) {
  check_cost_gradient(parry(1e-2, 0.0), "meet", false);
  check_cost_gradient(parry(1e-2, 0.1), "meet, pushed", false);
  ControllerSettings orient = parry(0.0, 0.0);
  orient.gamma_orient = 10.0;
  check_cost_gradient(orient, "orient", false);
}
TEST(RhcProblem, LagrangianHessianOfTheParryFormulationMatchesFiniteDifferences) {
  ControllerSettings s = example1().controller;
  s.formulation = RhcFormulation::kParry;
  s.parry_push = 0.1;
  s.gamma_orient = 10.0;
  check_lagrangian_hessian(s);
}

// The meeting term is the squared distance between the attacker's foible (predicted) and the
// defender's forte, averaged over the nodes: computed here from the kinematics.
TEST(RhcProblem, ParryMeetingTermIsTheForteToFoibleDistance) {
  std::mt19937 rng(test_seed() + 3);
  const ControllerSettings s = parry(1.0, 0.0);
  RhcProblem p(example1().scene, s);
  RandomCase c = random_case(p, rng, false);
  double mean = 0.0;
  for (int k = 1; k <= p.steps(); ++k) {
    const Vec6 q = Eigen::Map<const Vec6>(c.x.data() + p.q_index(k, 0));
    const SwordPoints sp = sword_points(example1().scene.defender, q);
    const Vec3 forte = sp.base + s.parry_forte * (sp.tip - sp.base).normalized();
    const SwordPoints at = sword_points(example1().scene.attacker,
                                        c.in.q_attacker + (k * s.t_disc) * c.in.qdot_attacker);
    const Vec3 foible = at.base + s.parry_foible * (at.tip - at.base);
    mean += (1e3 * (forte - foible)).squaredNorm() / p.steps();
  }
  EXPECT_NEAR(p.terms(c.x.data()).meet, mean, 1e-9 * mean);
  EXPECT_GT(mean, 0.0);
  // The paper's formulation has no meeting term.
  RhcProblem paper(example1().scene, weights(0, 0, 0, 0));
  paper.set_state(c.in);
  EXPECT_EQ(paper.terms(c.x.data()).meet, 0.0);
}

// The parry formulation's speed funnel: step k's speed rows lie within qddot_max (k + 1/2)
// T_disc of the measured velocity (and within the speed limits); the paper's are the limits.
TEST(RhcProblem, ParrySpeedRowsAreTheAccelerationFunnel) {
  Scene scene = example1().scene;
  scene.defender.model.qddot_max = Vec6::Constant(50.0);
  ControllerSettings s = parry(1e-2, 0.0);
  RhcProblem p(scene, s);
  RhcInput in;
  in.q_defender = example1().defender_q0;
  in.q_attacker = example1().attacker_q0;
  in.qdot_defender << 1.0, -2.0, 0.0, 0.5, 0.0, 100.0;  // joint 6 beyond its speed limit
  p.set_state(in);
  const int n = p.num_variables(), m = p.num_constraints();
  std::vector<double> xl(n), xu(n), gl(m), gu(m);
  p.bounds(xl.data(), xu.data(), gl.data(), gu.data());
  const Vec6& umax = scene.defender.model.qdot_max;
  for (int k = 0; k < p.steps(); ++k)
    for (int j = 0; j < 6; ++j) {
      const double v0 = std::clamp(in.qdot_defender[j], -umax[j], umax[j]);
      const double reach = 50.0 * (k + 0.5) * s.t_disc;
      EXPECT_NEAR(gl[6 * k + j], std::max(-umax[j], v0 - reach), 1e-12) << k << " " << j;
      EXPECT_NEAR(gu[6 * k + j], std::min(umax[j], v0 + reach), 1e-12) << k << " " << j;
      EXPECT_LE(gl[6 * k + j], gu[6 * k + j]);
    }
  // A start point from commands outside the funnel is clamped into it.
  std::vector<double> x(n), g(m);
  p.x_from_commands(std::vector<Vec6>(p.steps(), Vec6::Constant(-6.0)), x.data());
  p.constraints(x.data(), g.data());
  for (int r = 0; r < 6 * p.steps(); ++r) {
    EXPECT_GE(g[r], gl[r] - 1e-9) << r;
    EXPECT_LE(g[r], gu[r] + 1e-9) << r;
  }
  RhcProblem paper(scene, weights(0, 0, 0, 0));
  paper.set_state(in);
  paper.bounds(xl.data(), xu.data(), gl.data(), gu.data());
  for (int k = 0; k < paper.steps(); ++k)
    for (int j = 0; j < 6; ++j) EXPECT_EQ(gu[6 * k + j], umax[j]);
}

// controller.phi3 (rhc_phi3.cpp): the "ends" and "midpoint" terms' gradients and Hessians
// against finite differences, as the paper's "base" above.
TEST(RhcProblem, Phi3EndsAndMidpointGradientsMatchFiniteDifferences) {
  for (Phi3Kind kind : {Phi3Kind::kEnds, Phi3Kind::kMidpoint}) {
    ControllerSettings s = weights(0, 0, 1, 0);
    s.phi3 = kind;
    check_cost_gradient(s, to_string(kind), false);
  }
}
TEST(RhcProblem, Phi3HessiansMatchFiniteDifferences) {
  for (Phi3Kind kind : {Phi3Kind::kBase, Phi3Kind::kEnds, Phi3Kind::kMidpoint}) {
    SCOPED_TRACE(to_string(kind));
    ControllerSettings s = weights(0, 0, 1, 0);
    s.phi3 = kind;
    check_lagrangian_hessian(s);
  }
}
// "base" is the paper's eq. (phi3): int ||pixel of the base||^2; "ends" the mean of the tip's and
// the base's; "midpoint" the pixel of the blade's midpoint.
TEST(RhcProblem, Phi3KindsAreTheirFormulas) {
  std::mt19937 rng(test_seed() + 11);
  double phi3[3];
  RandomCase c;
  for (Phi3Kind kind : {Phi3Kind::kBase, Phi3Kind::kEnds, Phi3Kind::kMidpoint}) {
    ControllerSettings s = weights(0, 0, 1, 0);
    s.phi3 = kind;
    RhcProblem p(example1().scene, s);
    std::mt19937 r(rng);  // the same case for each kind
    c = random_case(p, r, false);
    phi3[static_cast<int>(kind)] = p.terms(c.x.data()).phi3;
    // Against the pixels from the camera model directly.
    double expect = 0.0;
    for (int k = 1; k <= p.steps(); ++k) {
      ArmFrames f;
      forward_kinematics(p.scene().defender, Eigen::Map<const Vec6>(c.x.data() + p.q_index(k, 0)), &f);
      auto pix2 = [&](const Vec3& w) {
        return p.scene().camera.project(to_camera(p.scene(), f, w).p_cam).squaredNorm();
      };
      const Vec3 &tip = p.attacker_tip(k), &base = p.attacker_base(k);
      const double v = kind == Phi3Kind::kBase   ? pix2(base)
                       : kind == Phi3Kind::kEnds ? 0.5 * (pix2(tip) + pix2(base))
                                                 : pix2(0.5 * (tip + base));
      expect += p.settings().t_disc * v;
      if (kind == Phi3Kind::kBase) {
        EXPECT_NEAR(p.base_pixels(c.x.data(), k).squaredNorm(), pix2(base), 1e-9 * (1 + pix2(base)));
      }
    }
    EXPECT_NEAR(phi3[static_cast<int>(kind)], expect, 1e-9 * expect) << to_string(kind);
  }
  EXPECT_NE(phi3[0], phi3[1]);
  EXPECT_NE(phi3[0], phi3[2]);
}

// phi3 at and behind the camera (docs/controller.md, "phi3 near the camera"): the camera moved
// along its optical axis so that the attacker's base at t_f is at a chosen depth, well behind,
// in the camera plane, between it and eps_min, and in front. Everywhere the cost is defined,
// its gradient and the Lagrangian Hessian (phi3 alone, obj_factor 1, no multipliers) match
// central differences, and phi3 grows as the camera moves on past the base. Seen failing with
// the barrier's gradient left out (at the three depths below eps_min, not at 0.3 m).
Scene camera_moved(const Scene& base, const RhcProblem& p, const double* x, double depth) {
  Scene s = base;
  ArmFrames f;
  forward_kinematics(s.defender, Eigen::Map<const Vec6>(x + p.q_index(p.steps(), 0)), &f);
  const double now = to_camera(s, f, p.attacker_base(p.steps())).p_cam.z();
  s.camera_mount.translation() += s.camera_mount.linear().col(2) * (now - depth);
  return s;
}

TEST(RhcProblem, Phi3IsSmoothAtAndBehindTheCamera) {
  std::mt19937 rng(test_seed() + 11);
  const ControllerSettings phi3 = weights(0, 0, 1, 0);
  RhcProblem probe(example1().scene, phi3);
  const RandomCase c = random_case(probe, rng, false);
  double last_phi3 = -1.0;
  for (double depth : {0.3, 0.03, 0.0, -0.3}) {  // m; eps_min = 0.05
    RhcProblem p(camera_moved(example1().scene, probe, c.x.data(), depth), phi3);
    p.set_state(c.in);
    const int n = p.num_variables();
    double f = 0.0;
    ASSERT_TRUE(p.cost(c.x.data(), &f)) << "depth " << depth;
    ASSERT_TRUE(std::isfinite(f)) << "depth " << depth;
    const double phi3_now = p.terms(c.x.data()).phi3;
    EXPECT_GT(phi3_now, last_phi3) << "depth " << depth << ": the camera moved on past the base";
    last_phi3 = phi3_now;
    Eigen::VectorXd g(n);
    ASSERT_TRUE(p.cost_gradient(c.x.data(), g.data()));
    const Eigen::VectorXd fd = difference_columns(p, c.x, [&](const std::vector<double>& x) {
      double fx = 0.0;
      EXPECT_TRUE(p.cost(x.data(), &fx));
      return Eigen::VectorXd::Constant(1, fx);
    }).transpose();
    const Eigen::MatrixXd H = dense_hessian(p, c.x, 1.0, std::vector<double>(p.num_constraints()));
    ASSERT_EQ(H.rows(), n);
    const Eigen::MatrixXd Hfd = difference_columns(p, c.x, [&](const std::vector<double>& x) {
      Eigen::VectorXd gx(n);
      p.cost_gradient(x.data(), gx.data());
      return gx;
    });
    EXPECT_LT(rel(g, fd, 1e-3), 1e-6) << "depth " << depth;
    EXPECT_GT(g.lpNorm<Eigen::Infinity>(), 0.0);
    EXPECT_LT((H - Hfd).lpNorm<Eigen::Infinity>() / std::max(1e-3, Hfd.lpNorm<Eigen::Infinity>()),
              1e-6)
        << "depth " << depth;
  }
}

// With gamma3 = 0 (the paper's comparison case) phi3 is not evaluated in the cost and its
// derivatives: a camera that sees the base from behind changes neither, and nothing fails; the
// report (terms) still has phi3, finite. Seen failing with the old rule restored (an evaluation
// with the base within 1 mm of the camera plane, or behind it, fails whatever gamma3).
TEST(RhcProblem, Phi3IsSkippedWhenGamma3IsZero) {
  std::mt19937 rng(test_seed() + 13);
  const ControllerSettings off = weights(1e-2, 1, 0, 1e-4);
  RhcProblem probe(example1().scene, off);
  const RandomCase c = random_case(probe, rng, false);
  RhcProblem behind(camera_moved(example1().scene, probe, c.x.data(), -0.2), off);
  behind.set_state(c.in);
  const int n = probe.num_variables();
  double fa = 0.0, fb = 0.0;
  ASSERT_TRUE(probe.cost(c.x.data(), &fa));
  ASSERT_TRUE(behind.cost(c.x.data(), &fb));
  EXPECT_EQ(fa, fb);
  Eigen::VectorXd ga(n), gb(n);
  ASSERT_TRUE(probe.cost_gradient(c.x.data(), ga.data()));
  ASSERT_TRUE(behind.cost_gradient(c.x.data(), gb.data()));
  EXPECT_EQ((ga - gb).lpNorm<Eigen::Infinity>(), 0.0);
  const double reported = behind.terms(c.x.data()).phi3;
  EXPECT_TRUE(std::isfinite(reported));
  EXPECT_GT(reported, probe.terms(c.x.data()).phi3) << "the base behind the camera costs more";
}

// The transcription: u[k] = (Theta[k+1] - Theta[k]) / T_disc reproduces the commands it was
// built from, and x_from_commands clamps commands to the speed bounds.
// controller.attacker_decay: the plans' attacker at node k is Theta_a + T_a (1 - exp(-tau / T_a))
// u_a, tau = k T_disc (the constant-velocity line Theta_a + tau u_a with T_a = 0, the paper's):
// it leaves along that line and falls short of it, reaching 0.47 of the line at the end
// of the default horizon with the default 60 ms.
TEST(RhcProblem, TheAttackersPredictionDecaysWithItsTimeConstant) {
  std::mt19937 rng(test_seed() + 12);
  for (double ta : {0.0, 0.06}) {
    ControllerSettings s = example1().controller;
    s.attacker_decay = ta;
    s.t_con = 0.104;
    s.t_disc = 0.008;
    RhcProblem p(example1().scene, s);
    std::mt19937 r(rng);  // the same case for both
    const RandomCase c = random_case(p, r, false);
    for (int k = 0; k <= p.steps(); ++k) {
      const double tau = k * s.t_disc, reach = ta > 0 ? ta * (1 - std::exp(-tau / ta)) : tau;
      const SwordPoints sp = sword_points(example1().scene.attacker, c.in.q_attacker + reach * c.in.qdot_attacker);
      EXPECT_LT((p.attacker_tip(k) - sp.tip).norm(), 1e-12) << ta << " " << k;
      EXPECT_LT((p.attacker_base(k) - sp.base).norm(), 1e-12) << ta << " " << k;
    }
    if (ta > 0) {
      const double end = ta * (1 - std::exp(-s.t_con / ta)) / s.t_con;
      EXPECT_GT(end, 0.45);
      EXPECT_LT(end, 0.5);
    }
  }
}

TEST(RhcProblem, CommandsRoundTripAndClamp) {
  RhcProblem p(example1().scene, example1().controller);
  RhcInput in;
  in.q_defender = example1().defender_q0;
  in.q_attacker = example1().attacker_q0;
  p.set_state(in);
  std::vector<Vec6> u(p.steps(), Vec6::Constant(0.5)), back;
  u[3][2] = 100.0;  // far beyond u_max
  std::vector<double> x(p.num_variables());
  p.x_from_commands(u, x.data());
  p.commands_from_x(x.data(), &back);
  ASSERT_EQ(back.size(), u.size());
  EXPECT_NEAR(back[0][0], 0.5, 1e-12);
  EXPECT_NEAR(back[3][2], example1().scene.defender.model.qdot_max[2], 1e-9);
}

}  // namespace
}  // namespace engarde::test
