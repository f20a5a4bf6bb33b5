// The structured interior-point QP solver (qp_block_tridiagonal.hpp) against independent
// references: the unconstrained optimum from a dense LDL^T solve, and on seeded random problems
// the KKT conditions of the convex QP (which prove optimality), checked with dense algebra
// that shares nothing with the solver. Seed: --gtest_random_seed or QP_TEST_SEED.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "engarde/control/qp_block_tridiagonal.hpp"
#include "sanitized_build.hpp"

namespace engarde {
namespace {

unsigned seed() {
  const char* s = std::getenv("QP_TEST_SEED");
  return s ? static_cast<unsigned>(std::atoi(s)) : 20260511u;
}

// Dense copies of the QP for the reference checks.
struct Dense {
  Eigen::MatrixXd H, A;
  Eigen::VectorXd g, lo, hi, w, xlo, xhi;
};

Dense densify(const BlockTridiagonalQp& qp) {
  const int N = qp.blocks(), n = 6 * N + 1, m = qp.num_rows();
  Dense d;
  d.H = Eigen::MatrixXd::Zero(n, n);
  d.g = Eigen::VectorXd::Zero(n);
  d.xlo.resize(n);
  d.xhi.resize(n);
  for (int k = 0; k < N; ++k) {
    d.H.block<6, 6>(6 * k, 6 * k) = qp.H_diag[k];
    if (k + 1 < N) {
      d.H.block<6, 6>(6 * (k + 1), 6 * k) = qp.H_sub[k];
      d.H.block<6, 6>(6 * k, 6 * (k + 1)) = qp.H_sub[k].transpose();
    }
    d.g.segment<6>(6 * k) = qp.g[k];
    d.xlo.segment<6>(6 * k) = qp.x_lo[k];
    d.xhi.segment<6>(6 * k) = qp.x_hi[k];
  }
  d.H(n - 1, n - 1) = qp.H_ss;
  d.g[n - 1] = qp.g_s;
  d.xlo[n - 1] = qp.s_lo;
  d.xhi[n - 1] = qp.s_hi;
  d.A = Eigen::MatrixXd::Zero(m, n);
  d.lo.resize(m);
  d.hi.resize(m);
  d.w.resize(m);
  for (int r = 0; r < m; ++r) {
    const auto& R = qp.rows[r];
    d.A.block<1, 6>(r, 6 * R.block) = R.a.transpose();
    if (R.next) d.A.block<1, 6>(r, 6 * (R.block + 1)) = R.b.transpose();
    d.A(r, n - 1) = R.c;
    d.lo[r] = R.lo;
    d.hi[r] = R.hi;
    d.w[r] = R.weight;
  }
  return d;
}

Eigen::VectorXd solution(const BlockTridiagonalQp& qp) {
  const int N = qp.blocks();
  Eigen::VectorXd x(6 * N + 1);
  for (int k = 0; k < N; ++k) x.segment<6>(6 * k) = qp.x[k];
  x[6 * N] = qp.s;
  return x;
}

Mat6 random_spd(std::mt19937& rng, double scale) {
  std::normal_distribution<double> n(0.0, 1.0);
  Mat6 B;
  for (int i = 0; i < 36; ++i) B(i / 6, i % 6) = n(rng);
  return scale * (B * B.transpose() / 6.0 + 0.1 * Mat6::Identity());
}

// A random feasible problem of the shape the controller builds: node rows, rows coupling two
// neighbouring blocks, rows on the last block and the border, bounds; some rows elastic.
void random_problem(std::mt19937& rng, int N, int rows_per_block, bool elastic, bool infeasible,
                    BlockTridiagonalQp* qp) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Eigen::VectorXd xf(6 * N + 1);  // a point satisfying every row and bound
  for (int i = 0; i < xf.size(); ++i) xf[i] = 0.5 * n(rng);
  xf[6 * N] = std::abs(xf[6 * N]) + 0.5;
  for (int k = 0; k < N; ++k) {
    qp->H_diag[k] = random_spd(rng, 1.0 + 10.0 * u(rng));
    qp->g[k] = 5.0 * Vec6::NullaryExpr([&] { return n(rng); });
    qp->x_lo[k] = Vec6::Constant(-1.0).cwiseMin(xf.segment<6>(6 * k) - Vec6::Constant(0.1));
    qp->x_hi[k] = Vec6::Constant(1.0).cwiseMax(xf.segment<6>(6 * k) + Vec6::Constant(0.1));
  }
  // Off-diagonal coupling as in the effort term: -c I, with the diagonal raised to keep H > 0.
  for (int k = 0; k + 1 < N; ++k) {
    const double c = 0.5 * u(rng);
    qp->H_sub[k] = -c * Mat6::Identity();
    qp->H_diag[k] += c * Mat6::Identity();
    qp->H_diag[k + 1] += c * Mat6::Identity();
  }
  qp->H_ss = 0.0;  // s enters linearly, as the epigraph variable does
  qp->g_s = 0.3;
  qp->s_lo = 0.0;
  qp->s_hi = 1e19;
  int r = 0;
  for (int k = 0; k < N; ++k)
    for (int j = 0; j < rows_per_block; ++j, ++r) {
      auto& R = qp->rows[r];
      R = {};
      R.block = k;
      R.a = Vec6::NullaryExpr([&] { return n(rng); });
      R.next = (j % 3 == 1) && k + 1 < N;
      if (R.next) R.b = Vec6::NullaryExpr([&] { return n(rng); });
      R.c = (k == N - 1 && j < 2) ? 1.0 : 0.0;
      double v = R.a.dot(xf.segment<6>(6 * k)) + R.c * xf[6 * N];
      if (R.next) v += R.b.dot(xf.segment<6>(6 * (k + 1)));
      const int kind = j % 4;
      R.lo = kind == 1 ? -1e19 : v - 0.2 * u(rng);
      R.hi = kind == 0 ? 1e19 : v + 0.2 * u(rng) + (kind == 3 ? 0.0 : 1.0);
      if (infeasible && j == 0) R.lo = v + 50.0;  // no bounded x reaches it
      R.weight = elastic && (j % 2 == 0) ? 30.0 : 0.0;
    }
}

struct Kkt {
  double stationarity = 0, primal = 0, dual_sign = 0, complementarity = 0;
};

// KKT of the convex (elastic) QP at the returned x and y, the bound multipliers recovered from
// the stationarity residual z = H x + g - A^T y: z_i (x_i - lo_i) and -z_i (hi_i - x_i) vanish
// wherever z_i pushes towards that bound. Elastic rows: |y_r| <= w_r; hard rows: lo <= a^T x <= hi; a row's multiplier
// is nonzero only at an active side (or, elastic, at a violated one with |y| = w).
Kkt check(const BlockTridiagonalQp& qp) {
  const Dense d = densify(qp);
  const Eigen::VectorXd x = solution(qp);
  const Eigen::VectorXd y = Eigen::Map<const Eigen::VectorXd>(qp.y.data(), qp.num_rows());
  const Eigen::VectorXd z = d.H * x + d.g - d.A.transpose() * y;
  Kkt k;
  for (int i = 0; i < x.size(); ++i) {
    // z_i > 0 pushes against the lower bound, z_i < 0 against the upper: each times its
    // distance to that bound must vanish (approximate complementarity of an interior point).
    const double zp = std::max(0.0, z[i]), zm = std::max(0.0, -z[i]);
    const double dl = std::min(1e3, x[i] - d.xlo[i]), du = std::min(1e3, d.xhi[i] - x[i]);
    k.stationarity = std::max({k.stationarity, zp * dl, zm * du});
    k.primal = std::max({k.primal, d.xlo[i] - x[i], x[i] - d.xhi[i]});
  }
  const Eigen::VectorXd v = d.A * x;
  for (int r = 0; r < v.size(); ++r) {
    const double below = d.lo[r] - v[r], above = v[r] - d.hi[r];
    if (d.w[r] > 0) {
      k.dual_sign = std::max(k.dual_sign, std::abs(y[r]) - d.w[r]);
      // Violated only where the price is paid in full: the violation times the part of the
      // price not paid must vanish, as the other complementarity products do. (A threshold on
      // the violation alone, then w - |y| small, fails for an interior point whose violation is
      // just above the threshold: there w - |y| ~ (mean complementarity) / violation.)
      if (below > 0) k.complementarity = std::max(k.complementarity, below * (d.w[r] - y[r]));
      if (above > 0) k.complementarity = std::max(k.complementarity, above * (d.w[r] + y[r]));
    } else {
      k.primal = std::max({k.primal, below, above});
    }
    if (y[r] > 0) k.complementarity = std::max(k.complementarity, y[r] * std::max(0.0, -below));
    if (y[r] < 0) k.complementarity = std::max(k.complementarity, -y[r] * std::max(0.0, -above));
  }
  return k;
}

TEST(BlockTridiagonalQp, UnconstrainedMatchesDenseSolve) {
  std::mt19937 rng(seed());
  const int N = 7;
  BlockTridiagonalQp qp(N, 0);
  for (int k = 0; k < N; ++k) {
    qp.H_diag[k] = random_spd(rng, 2.0) + Mat6::Identity();
    qp.g[k] = Vec6::NullaryExpr([&] { return std::normal_distribution<double>(0, 1)(rng); });
  }
  // Positive definite by construction: x^T H x >= sum_k (lambda_min(H_kk) - |S_{k-1}| - |S_k|)
  // |x_k|^2 for the coupling blocks S_k, so each diagonal block gets the norms of its two
  // neighbours' couplings on top (the Frobenius norm bounds the spectral one).
  for (int k = 0; k + 1 < N; ++k) {
    qp.H_sub[k] = 0.3 * random_spd(rng, 1.0);
    const double c = qp.H_sub[k].norm();
    qp.H_diag[k] += c * Mat6::Identity();
    qp.H_diag[k + 1] += c * Mat6::Identity();
  }
  qp.H_ss = 2.0;
  qp.g_s = -1.0;
  qp.s_lo = -1e19;
  const Dense d = densify(qp);
  ASSERT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(d.H).eigenvalues().minCoeff(), 0.0);
  const QpSummary s = qp.solve({});
  ASSERT_EQ(s.status, QpStatus::kSolved) << to_string(s.status);
  const Eigen::VectorXd ref = d.H.ldlt().solve(-d.g);
  EXPECT_LT((solution(qp) - ref).lpNorm<Eigen::Infinity>(), 1e-7);
  EXPECT_NEAR(s.objective, 0.5 * ref.dot(d.H * ref) + d.g.dot(ref), 1e-8);
}

TEST(BlockTridiagonalQp, RandomProblemsSatisfyKkt) {
  std::mt19937 rng(seed());
  std::vector<int> iterations;
  for (int trial = 0; trial < 40; ++trial) {
    const int N = 1 + trial % 20;
    const bool elastic = trial % 2 == 1;
    BlockTridiagonalQp qp(N, 8 * N);
    random_problem(rng, N, 8, elastic, false, &qp);
    const QpSummary s = qp.solve({});
    ASSERT_EQ(s.status, QpStatus::kSolved)
        << "trial " << trial << " seed " << seed() << ": " << to_string(s.status) << " after "
        << s.iterations << " iterations, residuals " << s.primal_residual << " / "
        << s.dual_residual << " / " << s.complementarity;
    EXPECT_LE(s.iterations, 30) << "trial " << trial;
    iterations.push_back(s.iterations);
    const Kkt k = check(qp);
    EXPECT_LT(k.stationarity, 1e-5) << "trial " << trial;
    EXPECT_LT(k.primal, 1e-7) << "trial " << trial;
    EXPECT_LT(k.dual_sign, 1e-6) << "trial " << trial;
    EXPECT_LT(k.complementarity, 1e-5) << "trial " << trial;
  }
  std::sort(iterations.begin(), iterations.end());
  std::printf("interior-point iterations: median %d, max %d\n", iterations[iterations.size() / 2],
              iterations.back());
}

// shift_rows is the first-order change of the solution when row bounds move: on random
// problems of the controller's shape, moving every row's bounds by ~1e-4 and solving again
// from scratch lands where x + shift_rows() says, while the zero shift leaves x where it is.
// Both solves stop at 1e-10 (at the default tolerances x itself is uncertain by up to 4e-4
// along the flat directions of some degenerate problems, more than the shift moves it; much
// tighter, the factor's tight sides weigh ~1e13 and the solve loses the digits). Measured over
// QP_TEST_SEED 1..30: error / change median 1.3e-5 .. 6.5e-5; the 90th percentile up to 0.23
// (the trials where the shift changes the active set, which a first-order change cannot see).
TEST(BlockTridiagonalQp, ShiftRowsPredictsTheShiftedSolution) {
  std::mt19937 rng(seed());
  std::normal_distribution<double> n(0.0, 1.0);
  QpOptions tight;
  tight.complementarity_tol = 1e-10;
  tight.primal_tol = tight.dual_tol = 1e-10;
  tight.max_iterations = 80;
  std::vector<double> ratios;
  for (int trial = 0; trial < 20; ++trial) {
    const int N = 2 + trial % 19;
    BlockTridiagonalQp qp(N, 8 * N);
    random_problem(rng, N, 8, trial % 2 == 1, false, &qp);
    ASSERT_EQ(qp.solve(tight).status, QpStatus::kSolved) << "trial " << trial;
    const Eigen::VectorXd x0 = solution(qp);
    std::vector<double> zero(qp.num_rows(), 0.0), shift(qp.num_rows());
    ASSERT_TRUE(qp.shift_rows(zero.data()));
    EXPECT_LT((solution(qp) - x0).lpNorm<Eigen::Infinity>(), 1e-14) << "trial " << trial;
    for (double& v : shift) v = 1e-4 * n(rng);
    ASSERT_TRUE(qp.shift_rows(shift.data()));
    const Eigen::VectorXd predicted = solution(qp);
    for (int r = 0; r < qp.num_rows(); ++r) {
      auto& R = qp.rows[r];
      if (R.lo > -1e18) R.lo -= shift[r];
      if (R.hi < 1e18) R.hi -= shift[r];
    }
    ASSERT_EQ(qp.solve(tight).status, QpStatus::kSolved) << "trial " << trial;
    const Eigen::VectorXd exact = solution(qp);
    const double change = (exact - x0).lpNorm<Eigen::Infinity>();
    const double error = (exact - predicted).lpNorm<Eigen::Infinity>();
    ASSERT_GT(change, 1e-6) << "trial " << trial << ": the shift must move the solution";
    ratios.push_back(error / change);
  }
  std::sort(ratios.begin(), ratios.end());
  std::printf("shift_rows error / change: median %.2e, 90th percentile %.2e, largest %.2e\n",
              ratios[ratios.size() / 2], ratios[ratios.size() * 9 / 10], ratios.back());
  EXPECT_LT(ratios[ratios.size() / 2], 1e-3);
  EXPECT_LT(ratios[ratios.size() * 9 / 10], 0.5);
}

// shift_rows needs solve()'s factor: before any solve there is none, and x stays.
TEST(BlockTridiagonalQp, ShiftRowsWithoutASolveRefuses) {
  std::mt19937 rng(seed());
  BlockTridiagonalQp qp(3, 24);
  random_problem(rng, 3, 8, false, false, &qp);
  std::vector<double> shift(qp.num_rows(), 1e-3);
  EXPECT_FALSE(qp.shift_rows(shift.data()));
}

// An elastic row that no x within the bounds can satisfy: the QP stays solvable, the row's
// multiplier reaches its price, and the violation is the least the bounds allow.
TEST(BlockTridiagonalQp, ElasticRowAbsorbsInfeasibility) {
  std::mt19937 rng(seed() + 1);
  for (int trial = 0; trial < 10; ++trial) {
    const int N = 3 + trial;
    BlockTridiagonalQp qp(N, 8 * N);
    random_problem(rng, N, 8, true, true, &qp);
    const QpSummary s = qp.solve({});
    ASSERT_EQ(s.status, QpStatus::kSolved)
        << "trial " << trial << ": " << to_string(s.status) << " after " << s.iterations
        << " iterations, residuals " << s.primal_residual << " / " << s.dual_residual << " / "
        << s.complementarity;
    EXPECT_GT(s.elastic_sum, 1.0);
    const Kkt k = check(qp);
    EXPECT_LT(k.stationarity, 1e-5) << "trial " << trial;
    EXPECT_LT(k.primal, 1e-7) << "trial " << trial;
    EXPECT_LT(k.dual_sign, 1e-6) << "trial " << trial;
    EXPECT_LT(k.complementarity, 1e-5) << "trial " << trial;
    EXPECT_NEAR(std::abs(qp.y[0]), qp.rows[0].weight, 1e-6) << "trial " << trial;
  }
}

// The infeasible elastic QPs of the SQP's cold starts, many at once: none lost to a late
// numerical failure. Without QpOptions::centring_floor 6-7 of these 2000 failed with the
// complementarity at ~1e-14 and the dual residual stalled at 2e-8 .. 3e-7. A few (about 1 in
// 300) still reach the iteration limit, with the complementarity near 1e-4; the SQP takes such
// a QP's last iterate.
TEST(BlockTridiagonalQp, ManyInfeasibleElasticProblemsAllSolve) {
  std::mt19937 rng(seed() + 2);
  const int trials = test::kSanitized ? 300 : 2000;  // 2000: 0.25 s in Release, 17 s with ASan
  int failed = 0, limited = 0;
  for (int trial = 0; trial < trials; ++trial) {
    const int N = 3 + trial % 10;
    BlockTridiagonalQp qp(N, 8 * N);
    random_problem(rng, N, 8, true, true, &qp);
    const QpSummary s = qp.solve({});
    limited += s.status == QpStatus::kMaxIterations;
    if (s.status != QpStatus::kNumericalFailure) continue;
    ++failed;
    ADD_FAILURE() << "trial " << trial << ": numerical failure after " << s.iterations
                  << " iterations, residuals " << s.primal_residual << " / " << s.dual_residual
                  << " / " << s.complementarity;
  }
  EXPECT_EQ(failed, 0);
  EXPECT_LE(limited, trials / 100) << limited << " of " << trials << " at the iteration limit";
}

TEST(QpOptions, IsValid) {
  std::string err;
  EXPECT_TRUE(QpOptions{}.IsValid(&err));
  QpOptions o;
  o.step_to_boundary = 1.0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_FALSE(err.empty());
  o = QpOptions{};
  o.centring_floor = 1.0;  // at the stopping complementarity itself the method cannot stop
  EXPECT_FALSE(o.IsValid(&err));
  o = QpOptions{};
  o.stall_iterations = 9;  // more than the solver remembers
  EXPECT_FALSE(o.IsValid(&err));
  o = QpOptions{};
  o.stall_centring = 0.0;
  EXPECT_FALSE(o.IsValid(&err));
}

// The stall guard (QpOptions::stall_iterations). Trial 21 of RandomProblemsSatisfyKkt under
// QP_TEST_SEED=199 is a convex QP on which Mehrotra's predictor-corrector cycles: one narrow
// two-sided row swings between its sides and the mean complementarity returns to 5.5e-4 every
// fourth iteration until the iteration limit. With the guard it is solved, and to the KKT
// conditions; without it, it is not.
TEST(BlockTridiagonalQp, StalledComplementarityIsCentred) {
  std::mt19937 rng(199);
  for (int trial = 0; trial < 22; ++trial) {
    const int N = 1 + trial % 20;
    BlockTridiagonalQp qp(N, 8 * N);
    random_problem(rng, N, 8, trial % 2 == 1, false, &qp);
    if (trial < 21) continue;  // the draws of RandomProblemsSatisfyKkt's earlier trials
    QpOptions off;
    off.stall_iterations = 0;
    const QpSummary cycled = qp.solve(off);
    EXPECT_EQ(cycled.status, QpStatus::kMaxIterations);
    EXPECT_GT(cycled.complementarity, 1e-4);
    const QpSummary s = qp.solve({});
    ASSERT_EQ(s.status, QpStatus::kSolved) << s.iterations << " iterations, complementarity "
                                           << s.complementarity;
    EXPECT_LE(s.iterations, 30);
    const Kkt k = check(qp);
    EXPECT_LT(k.stationarity, 1e-5);
    EXPECT_LT(k.primal, 1e-7);
    EXPECT_LT(k.dual_sign, 1e-6);
    EXPECT_LT(k.complementarity, 1e-5);
  }
}

}  // namespace
}  // namespace engarde
