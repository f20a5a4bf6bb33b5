// The primal-dual interior-point method (Mehrotra predictor-corrector) of the
// block-tridiagonal QP (qp_block_tridiagonal.hpp): the per-side passes (residuals, reduced
// right-hand sides, step recovery), the iteration and its stopping test, and shift_rows; the
// normal equations it solves are in qp_normal_equations.cpp.
#include "engarde/control/qp_block_tridiagonal.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <type_traits>

namespace engarde {
namespace {

// The per-side passes take the sides [begin, end) two at a time: with W = 2 each operation of
// the fixed-size Eigen expressions is one SSE2 instruction, without a loop; an odd last side
// goes alone (W = 1). Elastic tells the body whether the sides are elastic, at compile time.
template <int W>
using Lanes = Eigen::Array<double, W, 1>;

// Always inlined, so that a body inlined too keeps the pass's running sums in registers.
template <bool Elastic, class Body>
__attribute__((always_inline)) inline void for_sides(int begin, int end, Body&& body) {
  int p = begin;
  constexpr std::bool_constant<Elastic> elastic;
  for (; p + 2 <= end; p += 2) body(std::integral_constant<int, 2>{}, elastic, p);
  if (p < end) body(std::integral_constant<int, 1>{}, elastic, p);
}

template <int W>
Eigen::Map<const Lanes<W>> at(const std::vector<double>& a, int p) {
  return Eigen::Map<const Lanes<W>>(a.data() + p);
}

// Stored element by element: a store of doubles, which the compiler knows cannot change the
// vectors' own pointers (Eigen's SIMD stores may alias anything, so every array's address
// would be loaded again after each one).
template <int W>
void put(std::vector<double>* a, int p, const Lanes<W>& v) {
  for (int l = 0; l < W; ++l) (*a)[p + l] = v[l];
}

// The value of each side's row or variable.
template <int W>
Lanes<W> gather(const std::vector<double>& v, const std::vector<int>& src, int p) {
  Lanes<W> g;
  for (int l = 0; l < W; ++l) g[l] = v[src[p + l]];
  return g;
}

// sum[src] = the sides' terms summed per row or variable: an upper side whose lower exists
// (pair) adds the lower's term, which *lower carries from the previous side.
template <int W>
void scatter(const Lanes<W>& term, const std::vector<int>& src, const std::vector<char>& pair,
             int p, double* lower, std::vector<double>* sum) {
  for (int l = 0; l < W; ++l) {
    (*sum)[src[p + l]] = pair[p + l] ? *lower + term[l] : term[l];
    *lower = term[l];
  }
}

constexpr int kStallMemory = QpOptions::kMaxStallIterations;

}  // namespace

// Primal residuals of every side, the elastic dual residuals and the dual residual blocks.
BlockTridiagonalQp::ResidualSums BlockTridiagonalQp::residuals() {
  const int m = num_rows();
  row_values(x, s, &v_);
  Lanes<2> rp_max = Lanes<2>::Zero(), rsig_max = Lanes<2>::Zero(), comp = Lanes<2>::Zero();
  double y_lo = 0.0;
  auto body = [&](auto lanes, auto elastic, int p) {
    constexpr int W = decltype(lanes)::value;
    using A = Lanes<W>;
    const A sgn = at<W>(sgn_, p), t = at<W>(t_, p), lam = at<W>(lam_, p);
    const A e = sgn * gather<W>(v_, src_, p) - at<W>(beta_, p);
    A rp;
    if constexpr (decltype(elastic)::value) {
      const A sig = at<W>(sig_, p), mu = at<W>(mu_, p);
      rp = e + sig - t;
      const A rsig = at<W>(w_, p) - lam - mu;
      put<W>(&rsig_, p, rsig);
      rsig_max.head<W>() = rsig_max.head<W>().max(rsig.abs());
      comp.head<W>() += t * lam + sig * mu;
    } else {
      rp = e - t;
      comp.head<W>() += t * lam;
    }
    put<W>(&rp_, p, rp);
    rp_max.head<W>() = rp_max.head<W>().max(rp.abs());
    // y_r = lam_lo - lam_hi per row, z_i likewise per variable.
    scatter<W>(sgn * lam, src_, pair_, p, &y_lo, &sum_y_);
  };
  for_sides<true>(0, ne_, body);
  for_sides<false>(ne_, n_, body);
  ResidualSums sums;
  sums.rp = rp_max.maxCoeff();
  sums.rsig = rsig_max.maxCoeff();
  sums.comp = comp.sum();
  // r_d = H x + g - sum_r y_r a_r - (z_lo - z_hi).
  for (int k = 0; k < N_; ++k) {
    rd_[k] = H_diag[k] * x[k] + g[k];
    if (k > 0) rd_[k].noalias() += H_sub[k - 1] * x[k - 1];
    if (k + 1 < N_) rd_[k].noalias() += H_sub[k].transpose() * x[k + 1];
  }
  rd_s_ = H_ss * s + g_s;
  for (int i = 0; i < n_live_; ++i) {
    const int r = live_[i];
    const Row& R = rows[r];
    const double yr = sum_y_[r];
    y[r] = yr;
    if (yr == 0.0) continue;
    const int j = sparse_j_[r];
    if (j >= 0) {
      rd_[R.block][j] -= yr * R.a[j];
      if (R.next) rd_[R.block + 1][j] -= yr * R.b[j];
      continue;
    }
    rd_[R.block] -= yr * R.a;
    if (R.next) rd_[R.block + 1] -= yr * R.b;
    rd_s_ -= yr * R.c;
  }
  for (int k = 0; k < N_; ++k)
    for (int j = 0; j < kB; ++j) rd_[k][j] -= sum_y_[m + kB * k + j];
  rd_s_ -= sum_y_[m + kB * N_];
  return sums;
}

// For every side: D = t/lam + sig/mu and the reduced right-hand side
// rho = -r_p + (sig/mu) r_sig + r_mu/mu - r_t/lam, with r_t = t lam - tau (+ dt_aff dlam_aff in
// the corrector) and r_mu likewise; and, per row and variable, the sums of 1/D and sgn rho/D
// that build_normal() takes. Corrector is a template parameter so that each pass is compiled
// without the other's branches and loads.
template <bool Corrector>
void BlockTridiagonalQp::side_rhs(double tau) {
  double q_lo = 0.0, w_lo = 0.0;
  auto body = [&](auto lanes, auto elastic, int p) {
    constexpr int W = decltype(lanes)::value;
    using A = Lanes<W>;
    const A t = at<W>(t_, p), lam = at<W>(lam_, p);
    // The predictor sets the reciprocals; the corrector (same iterate) reuses them. Divisions
    // bound this pass: a hard side takes two (1/D = lam/t) instead of three, and none waits for
    // another (1/D = lam mu / (t mu + sig lam) for an elastic side, not 1/(t/lam + sig/mu)).
    A ilam, iD;
    if constexpr (!Corrector) {
      const A it = t.inverse();
      ilam = lam.inverse();
      if constexpr (decltype(elastic)::value) {
        const A sig = at<W>(sig_, p), mu = at<W>(mu_, p);
        put<W>(&isig_, p, sig.inverse());
        put<W>(&imu_, p, mu.inverse());
        iD = lam * mu * (t * mu + sig * lam).inverse();
      } else {
        iD = lam * it;
      }
      put<W>(&it_, p, it);
      put<W>(&ilam_, p, ilam);
      put<W>(&iD_, p, iD);
    } else {
      ilam = at<W>(ilam_, p);
      iD = at<W>(iD_, p);
    }
    A rt = t * lam - tau;
    if constexpr (Corrector) rt += at<W>(dt_, p) * at<W>(dlam_, p);
    put<W>(&rt_, p, rt);
    A rho = -at<W>(rp_, p) - rt * ilam;
    if constexpr (decltype(elastic)::value) {
      const A sig = at<W>(sig_, p), imu = at<W>(imu_, p);
      A rmu = sig * at<W>(mu_, p) - tau;
      if constexpr (Corrector) rmu += at<W>(dsig_, p) * at<W>(dmu_, p);
      put<W>(&rmu_, p, rmu);
      rho += sig * imu * at<W>(rsig_, p) + rmu * imu;
    }
    put<W>(&rho_, p, rho);
    scatter<W>(at<W>(sgn_, p) * rho * iD, src_, pair_, p, &q_lo, &sum_q_);
    if constexpr (!Corrector) scatter<W>(iD, src_, pair_, p, &w_lo, &sum_w_);
  };
  for_sides<true>(0, ne_, body);
  for_sides<false>(ne_, n_, body);
}

// The Newton step of the QP whose row bounds moved, taken at its solution (all residuals
// zero but the moved sides'): a side's e = sgn a^T x - beta grows by sgn shift when its bound
// moves by -shift, so rho = -sgn shift and the side adds sgn a rho / D = -shift a / D to the
// normal equations' right-hand side; per row, -shift_r a_r times the sum of its sides' 1/D.
bool BlockTridiagonalQp::shift_rows(const double* shift) {
  if (!factor_valid_) return false;
  if (!factor_at_solution_) {
    // The last factor is the last iteration's, taken before its step: refactor at the
    // solution, whose tight sides weigh ~1/complementarity and follow the shift closely.
    residuals();
    side_rhs<false>(0.0);
    build_normal<true>();
    factor_valid_ = factor() && solve_normal(true);
    if (!factor_valid_) return false;
    factor_at_solution_ = true;
  }
  for (int k = 0; k < N_; ++k) rhs_[k].setZero();
  rhs_s_ = 0.0;
  for (int i = 0; i < n_live_; ++i) {
    const int r = live_[i];
    const double q = -shift[r] * sum_w_[r];
    if (q == 0.0) continue;
    const Row& R = rows[r];
    rhs_[R.block] += q * R.a;
    if (R.next) rhs_[R.block + 1] += q * R.b;
    rhs_s_ += q * R.c;
  }
  solve_normal(false);
  bool finite = std::isfinite(ds_);
  for (int k = 0; k < N_; ++k) finite = finite && dx_[k].allFinite();
  if (!finite) return false;
  for (int k = 0; k < N_; ++k) x[k] += dx_[k];
  s += ds_;
  return true;
}

// Side steps from the primal step: dlam = (rho - sgn a^T dx) / D, then dt, dsig, dmu; with the
// sums that give the step length and the complementarity along the step.
BlockTridiagonalQp::StepSums BlockTridiagonalQp::recover() {
  row_values(dx_, ds_, &dv_);
  Lanes<2> fall = Lanes<2>::Zero(), lin = Lanes<2>::Zero(), quad = Lanes<2>::Zero();
  // Inlined by force (GCC keeps this body out of line): the sums then stay in registers
  // instead of being stored and loaded again on every pair of sides.
  auto body = [&](auto lanes, auto elastic, int p) __attribute__((always_inline)) {
    constexpr int W = decltype(lanes)::value;
    using A = Lanes<W>;
    const A t = at<W>(t_, p), lam = at<W>(lam_, p);
    const A dlam = (at<W>(rho_, p) - at<W>(sgn_, p) * gather<W>(dv_, src_, p)) * at<W>(iD_, p);
    const A dt = (-at<W>(rt_, p) - t * dlam) * at<W>(ilam_, p);
    put<W>(&dlam_, p, dlam);
    put<W>(&dt_, p, dt);
    // -dv / v for every slack and multiplier v.
    fall.head<W>() = fall.head<W>().max(-dt * at<W>(it_, p)).max(-dlam * at<W>(ilam_, p));
    lin.head<W>() += t * dlam + dt * lam;
    quad.head<W>() += dt * dlam;
    if constexpr (decltype(elastic)::value) {
      const A sig = at<W>(sig_, p), mu = at<W>(mu_, p), imu = at<W>(imu_, p);
      const A isig = at<W>(isig_, p), rmu = at<W>(rmu_, p);
      const A dsig = sig * imu * (dlam - at<W>(rsig_, p)) - rmu * imu;
      const A dmu = (-rmu - mu * dsig) * isig;
      put<W>(&dsig_, p, dsig);
      put<W>(&dmu_, p, dmu);
      fall.head<W>() = fall.head<W>().max(-dsig * isig).max(-dmu * imu);
      lin.head<W>() += sig * dmu + dsig * mu;
      quad.head<W>() += dsig * dmu;
    }
  };
  for_sides<true>(0, ne_, body);
  for_sides<false>(ne_, n_, body);
  StepSums sums;
  sums.fall = fall.maxCoeff();
  sums.lin = lin.sum();
  sums.quad = quad.sum();
  return sums;
}

void BlockTridiagonalQp::step(double alpha) {
  for (int k = 0; k < N_; ++k) x[k] += alpha * dx_[k];
  s += alpha * ds_;
  for (int p = 0; p < n_; ++p) {
    t_[p] += alpha * dt_[p];
    lam_[p] += alpha * dlam_[p];
  }
  for (int p = 0; p < ne_; ++p) {
    sig_[p] += alpha * dsig_[p];
    mu_[p] += alpha * dmu_[p];
  }
}

void BlockTridiagonalQp::initialise(const QpOptions& o) {
  const double inf = o.infinity;
  for (int k = 0; k < N_; ++k) x[k] = Vec6::Zero().cwiseMax(x_lo[k]).cwiseMin(x_hi[k]);
  s = std::min(std::max(0.0, s_lo), s_hi);
  const int m = num_rows(), nv = kB * N_ + 1;
  for (int r = 0; r < m; ++r) {
    // A row on a single joint index j in its block(s) and not on s takes a scalar path.
    const Row& R = rows[r];
    int j = -1, count = 0;
    for (int i = 0; i < kB; ++i)
      if (R.a[i] != 0.0 || (R.next && R.b[i] != 0.0)) j = i, ++count;
    sparse_j_[r] = count == 1 && R.c == 0.0 ? j : -1;
  }
  const bool warm = o.warm_start && warm_valid_;
  // A row whose sides changed has no usable warm multipliers.
  for (int r = 0; r < m; ++r) {
    const bool lo = rows[r].lo > -inf, hi = rows[r].hi < inf;
    if (lo != bool(on_[2 * r]) || hi != bool(on_[2 * r + 1]))
      warm_lam_[2 * r] = warm_lam_[2 * r + 1] = 0.0;
    on_[2 * r] = lo;
    on_[2 * r + 1] = hi;
  }
  // The rows with a side; the others (both bounds infinite) enter nothing, and their
  // multipliers stay zero.
  n_live_ = 0;
  for (int r = 0; r < m; ++r)
    if (on_[2 * r] || on_[2 * r + 1]) live_[n_live_++] = r;
  std::fill(y.begin(), y.end(), 0.0);
  for (int i = 0; i < nv; ++i) {
    const double lo = i < kB * N_ ? x_lo[i / kB][i % kB] : s_lo;
    const double hi = i < kB * N_ ? x_hi[i / kB][i % kB] : s_hi;
    on_[2 * m + 2 * i] = lo > -inf;
    on_[2 * m + 2 * i + 1] = hi < inf;
  }
  // The layout: elastic row sides, hard row sides, bound sides.
  int p = 0;
  auto add = [&](int src, double sgn, double beta, int orig, double weight) {
    src_[p] = src;
    pair_[p] = sgn < 0.0 && p > 0 && src_[p - 1] == src;
    sgn_[p] = sgn;
    beta_[p] = beta;
    orig_[p] = orig;
    if (weight > 0.0) w_[p] = weight;
    ++p;
  };
  for (int pass = 0; pass < 2; ++pass) {
    for (int r = 0; r < m; ++r) {
      const Row& R = rows[r];
      if ((R.weight > 0.0) != (pass == 0)) continue;
      if (on_[2 * r]) add(r, 1.0, R.lo, 2 * r, R.weight);
      if (on_[2 * r + 1]) add(r, -1.0, -R.hi, 2 * r + 1, R.weight);
    }
    if (pass == 0) ne_ = p;
  }
  for (int i = 0; i < nv; ++i) {
    const double lo = i < kB * N_ ? x_lo[i / kB][i % kB] : s_lo;
    const double hi = i < kB * N_ ? x_hi[i / kB][i % kB] : s_hi;
    if (on_[2 * m + 2 * i]) add(m + i, 1.0, lo, 2 * m + 2 * i, 0.0);
    if (on_[2 * m + 2 * i + 1]) add(m + i, -1.0, -hi, 2 * m + 2 * i + 1, 0.0);
  }
  n_ = p;
  // The per-side passes write the sums of the rows and variables that have sides; the others
  // stay zero.
  for (std::vector<double>* a : {&sum_y_, &sum_w_, &sum_q_}) std::fill(a->begin(), a->end(), 0.0);

  row_values(x, s, &v_);
  for (p = 0; p < n_; ++p) {
    const double e = sgn_[p] * v_[src_[p]] - beta_[p];
    const bool elastic = p < ne_;
    double& t = t_[p];
    double& lam = lam_[p];
    if (warm) {
      // From the last solve's multipliers, kept away from zero so the method can re-centre.
      t = std::max(e, o.warm_floor);
      lam = std::max(warm_lam_[orig_[p]], o.warm_floor);
      if (elastic) {
        lam = std::min(lam, 0.5 * w_[p]);
        mu_[p] = w_[p] - lam;
        sig_[p] = std::max(o.warm_floor - e, std::max(warm_sig_[orig_[p]], o.warm_floor));
      }
      continue;
    }
    t = std::max(e, o.init_slack);
    lam = o.init_dual / t;
    if (elastic) {
      // Dual feasible for the elastic variable (lam + mu = w), and e + sig - t = 0 where the
      // side is violated.
      lam = std::min(lam, 0.5 * w_[p]);
      mu_[p] = w_[p] - lam;
      sig_[p] = std::max(o.init_slack - e, o.init_dual / mu_[p]);
    }
  }
}

QpSummary BlockTridiagonalQp::solve(const QpOptions& o) {
  QpSummary sum;
  factor_valid_ = factor_at_solution_ = false;
  initialise(o);
  double gnorm = std::abs(g_s);
  for (int k = 0; k < N_; ++k) gnorm = std::max(gnorm, g[k].lpNorm<Eigen::Infinity>());
  sum.gradient_norm = gnorm;
  double wmax = 0.0;
  for (const Row& R : rows) wmax = std::max(wmax, R.weight);
  const int nc = n_ + ne_;  // complementarity pairs
  const double centring_floor = o.centring_floor * o.complementarity_tol * (1.0 + gnorm);
  sum.status = QpStatus::kMaxIterations;
  double mu_past[kStallMemory] = {};  // the mean complementarity of the last iterations
  for (int it = 0; it <= o.max_iterations; ++it) {
    const ResidualSums res = residuals();
    // Convergence test on the current iterate.
    const double rp = res.rp;
    double rdual = res.rsig / (1.0 + wmax);
    for (int k = 0; k < N_; ++k)
      rdual = std::max(rdual, rd_[k].lpNorm<Eigen::Infinity>() / (1.0 + gnorm));
    rdual = std::max(rdual, std::abs(rd_s_) / (1.0 + gnorm));
    const double mu = nc ? res.comp / nc : 0.0;
    sum.iterations = it;
    sum.primal_residual = rp;
    sum.dual_residual = rdual;
    sum.complementarity = mu;
    if (!std::isfinite(rp) || !std::isfinite(rdual) || !std::isfinite(mu)) {
      sum.status = QpStatus::kNumericalFailure;
      break;
    }
    if (rp <= o.primal_tol && rdual <= o.dual_tol && mu <= o.complementarity_tol * (1.0 + gnorm)) {
      sum.status = QpStatus::kSolved;
      break;
    }
    if (it == o.max_iterations) break;
    // Predictor (affine scaling, tau = 0).
    side_rhs<false>(0.0);
    build_normal<true>();
    factor_valid_ = factor() && solve_normal(true);
    if (!factor_valid_) {
      sum.status = QpStatus::kNumericalFailure;
      break;
    }
    const StepSums aff = recover();
    // The largest step keeping every slack and multiplier positive, and the complementarity
    // there: sum (t + a dt)(lam + a dlam) expanded in a.
    const double a_aff = aff.fall > 1.0 ? 1.0 / aff.fall : 1.0;
    const double mu_aff = nc ? (res.comp + a_aff * (aff.lin + a_aff * aff.quad)) / nc : 0.0;
    const double ratio = mu > 0.0 ? mu_aff / mu : 0.0;
    const double sigma = ratio * ratio * ratio;
    // Corrector with centring sigma mu and Mehrotra's second-order term; same factor.
    // The centring target has a floor just below the stopping complementarity: past it the
    // pairs t lam shrink to ~1e-15 while nothing is gained, the normal matrix's diagonal spans
    // 1e20 and more, and the dual residual stalls above its tolerance until the factorisation
    // breaks down. Measured on qp_block_tridiagonal_test's infeasible elastic QPs
    // (QP_TEST_SEED 1..200): 10 numerical failures at complementarity 1e-14, dual residual
    // 2e-8 .. 3e-7 without the floor, none with it; baselines (40 attacks): 135 -> 127 QP
    // iterations per SQP solve, median.
    // A stall guard: Mehrotra's heuristic can cycle. QP_TEST_SEED=199 (trial 21 of
    // RandomProblemsSatisfyKkt, `StalledComplementarityIsCentred`) repeats a 4-cycle from
    // iteration 26 on, one narrow two-sided row's value swinging between its two sides with
    // steps of 0.45-0.74 and the mean complementarity back at 5.5e-4 every fourth iteration,
    // to the iteration limit. When it has not halved over stall_iterations, one pure
    // centring step breaks the cycle. On 40 baselines attacks the guard takes 2.4 % of the
    // controller's interior-point iterations (5275 of 215 778), with the same QP iterations
    // per SQP solve (median 89), the same cycles within 1 % and the same statuses.
    const int window = o.stall_iterations;
    const bool stalled =
        window > 0 && it >= window && mu > 0.5 * mu_past[(it - window) % kStallMemory];
    mu_past[it % kStallMemory] = mu;
    if (stalled)
      side_rhs<false>(std::max(o.stall_centring * mu, centring_floor));
    else
      side_rhs<true>(std::max(sigma * mu, centring_floor));
    build_normal<false>();
    solve_normal(false);
    // Fraction to the boundary: every slack and multiplier keeps 1 - step_to_boundary of itself.
    const double fall = recover().fall, frac = o.step_to_boundary;
    step(fall > frac ? frac / fall : 1.0);
  }
  const int m = num_rows();
  std::fill(elastic.begin(), elastic.end(), 0.0);
  for (int p = 0; p < ne_; ++p) elastic[src_[p]] += sig_[p];
  sum.elastic_sum = 0.0;
  sum.elastic_cost = 0.0;
  for (int r = 0; r < m; ++r) {
    sum.elastic_sum += elastic[r];
    sum.elastic_cost += rows[r].weight * elastic[r];
  }
  sum.objective += sum.elastic_cost;
  sum.objective += quadratic_objective();
  for (int p = 0; p < n_; ++p) warm_lam_[orig_[p]] = lam_[p];
  for (int p = 0; p < ne_; ++p) warm_sig_[orig_[p]] = sig_[p];
  warm_valid_ = sum.status != QpStatus::kNumericalFailure;
  return sum;
}

}  // namespace engarde
