#include "engarde/control/qp_block_tridiagonal.hpp"

#include <algorithm>
#include <cmath>

namespace engarde {
namespace {

// 6x6 Cholesky and triangular solves written out: Eigen's generic triangular solvers take a
// blocked path that costs several times more than these loops at this size.
bool chol6(const Mat6& M, Mat6* Lp) {
  Mat6& L = *Lp;
  for (int j = 0; j < 6; ++j) {
    double d = M(j, j);
    for (int k = 0; k < j; ++k) d -= L(j, k) * L(j, k);
    if (!(d > 0.0)) return false;
    const double ljj = std::sqrt(d), inv = 1.0 / ljj;
    L(j, j) = ljj;
    for (int i = j + 1; i < 6; ++i) {
      double v = M(i, j);
      for (int k = 0; k < j; ++k) v -= L(i, k) * L(j, k);
      L(i, j) = v * inv;
    }
    for (int i = 0; i < j; ++i) L(i, j) = 0.0;
  }
  return true;
}

// v <- L^{-1} v
inline void fwd6(const Mat6& L, double* v) {
  for (int i = 0; i < 6; ++i) {
    double x = v[i];
    for (int k = 0; k < i; ++k) x -= L(i, k) * v[k];
    v[i] = x / L(i, i);
  }
}

// v <- L^{-T} v
inline void bwd6(const Mat6& L, double* v) {
  for (int i = 5; i >= 0; --i) {
    double x = v[i];
    for (int k = i + 1; k < 6; ++k) x -= L(k, i) * v[k];
    v[i] = x / L(i, i);
  }
}

}  // namespace

const char* to_string(QpStatus s) {
  switch (s) {
    case QpStatus::kSolved: return "solved";
    case QpStatus::kMaxIterations: return "max_iterations";
    case QpStatus::kNumericalFailure: return "numerical_failure";
  }
  return "unknown";
}

bool QpOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* m) {
    if (error) *error = m;
    return false;
  };
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!(complementarity_tol > 0 && primal_tol > 0 && dual_tol > 0))
    return fail("tolerances must be > 0");
  if (!(step_to_boundary > 0 && step_to_boundary < 1)) return fail("step_to_boundary in (0, 1)");
  if (!(init_slack > 0 && init_dual > 0)) return fail("init_slack and init_dual must be > 0");
  return true;
}

BlockTridiagonalQp::BlockTridiagonalQp(int blocks, int rows_) : N_(std::max(1, blocks)) {
  H_diag.assign(N_, Mat6::Zero());
  H_sub.assign(N_ - 1, Mat6::Zero());
  g.assign(N_, Vec6::Zero());
  x_lo.assign(N_, Vec6::Constant(-1e19));
  x_hi.assign(N_, Vec6::Constant(1e19));
  rows.assign(rows_, Row{});
  x.assign(N_, Vec6::Zero());
  y.assign(rows_, 0.0);
  elastic.assign(rows_, 0.0);
  rs_.assign(2 * rows_, Side{});
  act_r_.reserve(2 * rows_);
  act_b_.reserve(2 * (kB * N_ + 1));
  bs_.assign(2 * (kB * N_ + 1), Side{});
  rv_.assign(rows_, 0.0);
  dv_.assign(rows_, 0.0);
  rp_.assign(2 * rows_, 0.0);
  rsig_.assign(2 * rows_, 0.0);
  bp_.assign(2 * (kB * N_ + 1), 0.0);
  rd_.assign(N_, Vec6::Zero());
  M_diag_.assign(N_, Mat6::Zero());
  M_sub_.assign(N_ - 1, Mat6::Zero());
  L_sub_.assign(N_ - 1, Mat6::Zero());
  L_diag_.assign(N_, Mat6::Zero());
  sparse_j_.assign(rows_, -1);
  m_border_.assign(N_, Vec6::Zero());
  z_border_.assign(N_, Vec6::Zero());
  rhs_.assign(N_, Vec6::Zero());
  dx_.assign(N_, Vec6::Zero());
}

double BlockTridiagonalQp::quadratic_objective() const {
  double f = 0.5 * H_ss * s * s + g_s * s;
  for (int k = 0; k < N_; ++k) {
    f += x[k].dot(0.5 * (H_diag[k] * x[k]) + g[k]);
    if (k + 1 < N_) f += x[k + 1].dot(H_sub[k] * x[k]);
  }
  return f;
}

double BlockTridiagonalQp::row_value(int r) const {
  const Row& R = rows[r];
  double v = R.a.dot(x[R.block]) + R.c * s;
  if (R.next) v += R.b.dot(x[R.block + 1]);
  return v;
}

void BlockTridiagonalQp::row_values(const std::vector<Vec6>& xx, double ss,
                                    std::vector<double>* v) const {
  const int m = num_rows();
  for (int r = 0; r < m; ++r) {
    const Row& R = rows[r];
    const int j = sparse_j_[r];
    double val;
    if (j >= 0) {
      val = R.a[j] * xx[R.block][j];
      if (R.next) val += R.b[j] * xx[R.block + 1][j];
    } else {
      val = R.a.dot(xx[R.block]) + R.c * ss;
      if (R.next) val += R.b.dot(xx[R.block + 1]);
    }
    (*v)[r] = val;
  }
}

// Primal residuals of every side, the elastic dual residuals and the dual residual blocks.
void BlockTridiagonalQp::residuals(const QpOptions&) {
  const int m = num_rows();
  row_values(x, s, &rv_);
  for (int r = 0; r < m; ++r) {
    const Row& R = rows[r];
    for (int side = 0; side < 2; ++side) {
      const Side& S = rs_[2 * r + side];
      if (!S.on) continue;
      const double e = side == 0 ? rv_[r] - R.lo : R.hi - rv_[r];
      rp_[2 * r + side] = e + (S.elastic ? S.sig : 0.0) - S.t;
      rsig_[2 * r + side] = S.elastic ? R.weight - S.lam - S.mu : 0.0;
    }
  }
  const int nv = kB * N_ + 1;
  for (int i = 0; i < nv; ++i) {
    const double xi = i < kB * N_ ? x[i / kB][i % kB] : s;
    const double lo = i < kB * N_ ? x_lo[i / kB][i % kB] : s_lo;
    const double hi = i < kB * N_ ? x_hi[i / kB][i % kB] : s_hi;
    if (bs_[2 * i].on) bp_[2 * i] = xi - lo - bs_[2 * i].t;
    if (bs_[2 * i + 1].on) bp_[2 * i + 1] = hi - xi - bs_[2 * i + 1].t;
  }
  // r_d = H x + g - sum_r y_r a_r - (z_lo - z_hi).
  for (int k = 0; k < N_; ++k) {
    rd_[k] = H_diag[k] * x[k] + g[k];
    if (k > 0) rd_[k].noalias() += H_sub[k - 1] * x[k - 1];
    if (k + 1 < N_) rd_[k].noalias() += H_sub[k].transpose() * x[k + 1];
  }
  rd_s_ = H_ss * s + g_s;
  for (int r = 0; r < m; ++r) {
    const Row& R = rows[r];
    const double yr = (rs_[2 * r].on ? rs_[2 * r].lam : 0.0) -
                      (rs_[2 * r + 1].on ? rs_[2 * r + 1].lam : 0.0);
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
  for (int i = 0; i < nv; ++i) {
    const double z = (bs_[2 * i].on ? bs_[2 * i].lam : 0.0) -
                     (bs_[2 * i + 1].on ? bs_[2 * i + 1].lam : 0.0);
    if (i < kB * N_)
      rd_[i / kB][i % kB] -= z;
    else
      rd_s_ -= z;
  }
}

// For every side: D = t/lam + sig/mu and the reduced right-hand side
// rho = -r_p + (sig/mu) r_sig + r_mu/mu - r_t/lam, with r_t = t lam - tau (+ dt_aff dlam_aff in
// the corrector) and r_mu likewise.
void BlockTridiagonalQp::side_rhs(double tau, bool corrector) {
  // The predictor sets D and the reciprocals; the corrector (same iterate) reuses them.
  auto one = [&](Side& S, double rp, double rsig) {
    if (!corrector) {
      S.ilam = 1.0 / S.lam;
      S.D = S.t * S.ilam;
      if (S.elastic) {
        S.imu = 1.0 / S.mu;
        S.D += S.sig * S.imu;
      }
      S.iD = 1.0 / S.D;
    }
    S.rt = S.t * S.lam - tau + (corrector ? S.dt * S.dlam : 0.0);
    S.rho = -rp - S.rt * S.ilam;
    if (S.elastic) {
      S.rmu = S.sig * S.mu - tau + (corrector ? S.dsig * S.dmu : 0.0);
      S.rsig = rsig;
      S.rho += S.sig * S.imu * rsig + S.rmu * S.imu;
    }
  };
  for (int i : act_r_) one(rs_[i], rp_[i], rsig_[i]);
  for (int i : act_b_) one(bs_[i], bp_[i], 0.0);
}

// Normal matrix M = H + sum_sides a a^T / D, assembled in M_* (factor() overwrites it).
void BlockTridiagonalQp::build_matrix() {
  const int m = num_rows();
  for (int k = 0; k < N_; ++k) {
    M_diag_[k] = H_diag[k];
    if (k + 1 < N_) M_sub_[k] = H_sub[k];
    m_border_[k].setZero();
  }
  m_ss_ = H_ss;
  for (int r = 0; r < m; ++r) {
    const Row& R = rows[r];
    const Side &lo = rs_[2 * r], &hi = rs_[2 * r + 1];
    double w = 0.0;
    if (lo.on) w += lo.iD;
    if (hi.on) w += hi.iD;
    if (w == 0.0) continue;
    const int k = R.block;
    const int j = sparse_j_[r];
    if (j >= 0) {  // a row on one joint (speed rows): three scalars
      M_diag_[k](j, j) += w * R.a[j] * R.a[j];
      if (R.next) {
        M_diag_[k + 1](j, j) += w * R.b[j] * R.b[j];
        M_sub_[k](j, j) += w * R.b[j] * R.a[j];
      }
      continue;
    }
    M_diag_[k].noalias() += (w * R.a) * R.a.transpose();
    if (R.next) {
      M_diag_[k + 1].noalias() += (w * R.b) * R.b.transpose();
      M_sub_[k].noalias() += (w * R.b) * R.a.transpose();
    }
    if (R.c != 0.0) {
      m_border_[k] += (w * R.c) * R.a;
      if (R.next) m_border_[k + 1] += (w * R.c) * R.b;
      m_ss_ += w * R.c * R.c;
    }
  }
  const int nv = kB * N_ + 1;
  for (int i = 0; i < nv; ++i) {
    const Side &lo = bs_[2 * i], &hi = bs_[2 * i + 1];
    double w = 0.0;
    if (lo.on) w += lo.iD;
    if (hi.on) w += hi.iD;
    if (i < kB * N_)
      M_diag_[i / kB](i % kB, i % kB) += w;
    else
      m_ss_ += w;
  }
}

// Right-hand side of the normal equations: -r_d + sum_sides sgn a rho / D.
void BlockTridiagonalQp::build_rhs() {
  const int m = num_rows();
  for (int k = 0; k < N_; ++k) rhs_[k] = -rd_[k];
  rhs_s_ = -rd_s_;
  for (int r = 0; r < m; ++r) {
    const Row& R = rows[r];
    const Side &lo = rs_[2 * r], &hi = rs_[2 * r + 1];
    double q = 0.0;
    if (lo.on) q += lo.rho * lo.iD;
    if (hi.on) q -= hi.rho * hi.iD;
    if (q == 0.0) continue;
    const int j = sparse_j_[r];
    if (j >= 0) {
      rhs_[R.block][j] += q * R.a[j];
      if (R.next) rhs_[R.block + 1][j] += q * R.b[j];
      continue;
    }
    rhs_[R.block] += q * R.a;
    if (R.next) rhs_[R.block + 1] += q * R.b;
    rhs_s_ += q * R.c;
  }
  const int nv = kB * N_ + 1;
  for (int i = 0; i < nv; ++i) {
    const Side &lo = bs_[2 * i], &hi = bs_[2 * i + 1];
    double q = 0.0;
    if (lo.on) q += lo.rho * lo.iD;
    if (hi.on) q -= hi.rho * hi.iD;
    if (i < kB * N_)
      rhs_[i / kB][i % kB] += q;
    else
      rhs_s_ += q;
  }
}

// Block Cholesky of the block-tridiagonal part T = L L^T; the border by its Schur complement.
bool BlockTridiagonalQp::factor() {
  for (int k = 0; k < N_; ++k) {
    if (k > 0) M_diag_[k].noalias() -= L_sub_[k - 1] * L_sub_[k - 1].transpose();
    if (!chol6(M_diag_[k], &L_diag_[k])) return false;
    if (k + 1 < N_) {
      // L_sub = M_sub L_k^{-T}: row i of L_sub solves L_k l = (row i of M_sub)^T.
      Mat6 t = M_sub_[k].transpose();
      for (int i = 0; i < 6; ++i) fwd6(L_diag_[k], t.col(i).data());
      L_sub_[k] = t.transpose();
    }
  }
  for (int k = 0; k < N_; ++k) z_border_[k] = m_border_[k];
  solve_tridiagonal(&z_border_);
  double bz = 0.0;
  for (int k = 0; k < N_; ++k) bz += m_border_[k].dot(z_border_[k]);
  schur_ = m_ss_ - bz;
  return schur_ > 0.0 && std::isfinite(schur_);
}

void BlockTridiagonalQp::solve_tridiagonal(std::vector<Vec6>* v) const {
  std::vector<Vec6>& r = *v;
  for (int k = 0; k < N_; ++k) {
    if (k > 0) r[k].noalias() -= L_sub_[k - 1] * r[k - 1];
    fwd6(L_diag_[k], r[k].data());
  }
  for (int k = N_ - 1; k >= 0; --k) {
    if (k + 1 < N_) r[k].noalias() -= L_sub_[k].transpose() * r[k + 1];
    bwd6(L_diag_[k], r[k].data());
  }
}

// Solve M [dx; ds] = [rhs; rhs_s] with the factor.
void BlockTridiagonalQp::solve_normal() {
  for (int k = 0; k < N_; ++k) dx_[k] = rhs_[k];
  solve_tridiagonal(&dx_);
  double by = 0.0;
  for (int k = 0; k < N_; ++k) by += m_border_[k].dot(dx_[k]);
  ds_ = (rhs_s_ - by) / schur_;
  for (int k = 0; k < N_; ++k) dx_[k] -= ds_ * z_border_[k];
}

// Side steps from the primal step: dlam = (rho - sgn a^T dx) / D, then dt, dsig, dmu.
void BlockTridiagonalQp::recover() {
  row_values(dx_, ds_, &dv_);
  auto one = [](Side& S, double sgn_adx) {
    S.dlam = (S.rho - sgn_adx) * S.iD;
    S.dt = (-S.rt - S.t * S.dlam) * S.ilam;
    if (S.elastic) {
      S.dsig = S.sig * S.imu * (S.dlam - S.rsig) - S.rmu * S.imu;
      S.dmu = (-S.rmu - S.mu * S.dsig) / S.sig;
    }
  };
  const int m = num_rows();
  for (int r = 0; r < m; ++r) {
    if (rs_[2 * r].on) one(rs_[2 * r], dv_[r]);
    if (rs_[2 * r + 1].on) one(rs_[2 * r + 1], -dv_[r]);
  }
  const int nv = kB * N_ + 1;
  for (int i = 0; i < nv; ++i) {
    const double d = i < kB * N_ ? dx_[i / kB][i % kB] : ds_;
    if (bs_[2 * i].on) one(bs_[2 * i], d);
    if (bs_[2 * i + 1].on) one(bs_[2 * i + 1], -d);
  }
}

// Largest alpha in (0, 1] keeping every slack and multiplier above (1 - frac) of its value.
double BlockTridiagonalQp::max_step(double frac) const {
  double a = 1.0;
  auto lim = [&](double v, double dv) {
    if (dv < 0.0) a = std::min(a, -frac * v / dv);
  };
  auto one = [&](const Side& S) {
    if (!S.on) return;
    lim(S.t, S.dt);
    lim(S.lam, S.dlam);
    if (S.elastic) {
      lim(S.sig, S.dsig);
      lim(S.mu, S.dmu);
    }
  };
  for (int i : act_r_) one(rs_[i]);
  for (int i : act_b_) one(bs_[i]);
  return a;
}

double BlockTridiagonalQp::mean_complementarity(double alpha) const {
  double sum = 0.0;
  int n = 0;
  auto one = [&](const Side& S) {
    if (!S.on) return;
    sum += (S.t + alpha * S.dt) * (S.lam + alpha * S.dlam);
    ++n;
    if (S.elastic) {
      sum += (S.sig + alpha * S.dsig) * (S.mu + alpha * S.dmu);
      ++n;
    }
  };
  for (int i : act_r_) one(rs_[i]);
  for (int i : act_b_) one(bs_[i]);
  return n ? sum / n : 0.0;
}

void BlockTridiagonalQp::initialise(const QpOptions& o) {
  const double inf = o.infinity;
  for (int k = 0; k < N_; ++k) x[k] = Vec6::Zero().cwiseMax(x_lo[k]).cwiseMin(x_hi[k]);
  s = std::min(std::max(0.0, s_lo), s_hi);
  const int m = num_rows();
  for (int r = 0; r < m; ++r) {
    // A row on a single joint index j in its block(s) and not on s takes a scalar path.
    const Row& R = rows[r];
    int j = -1, count = 0;
    for (int i = 0; i < kB; ++i)
      if (R.a[i] != 0.0 || (R.next && R.b[i] != 0.0)) j = i, ++count;
    sparse_j_[r] = count == 1 && R.c == 0.0 ? j : -1;
  }
  row_values(x, s, &rv_);
  const bool warm = o.warm_start && warm_valid_;
  auto start = [&](Side& S, double e, double weight) {
    if (warm && S.on) {
      // From the last solve's multipliers, kept away from zero so the method can re-centre.
      S.t = std::max(e, o.warm_floor);
      S.lam = std::max(S.lam, o.warm_floor);
      S.dt = S.dlam = S.dsig = S.dmu = 0.0;
      if (S.elastic) {
        S.lam = std::min(S.lam, 0.5 * weight);
        S.mu = weight - S.lam;
        S.sig = std::max(o.warm_floor - e, std::max(S.sig, o.warm_floor));
      }
      return;
    }
    S.t = std::max(e, o.init_slack);
    S.lam = o.init_dual / S.t;
    S.dt = S.dlam = S.dsig = S.dmu = 0.0;
    if (S.elastic) {
      // Dual feasible for the elastic variable (lam + mu = w), and e + sig - t = 0 where the
      // side is violated.
      S.lam = std::min(S.lam, 0.5 * weight);
      S.mu = weight - S.lam;
      S.sig = std::max(o.init_slack - e, o.init_dual / S.mu);
    }
  };

  for (int r = 0; r < m; ++r) {
    const Row& R = rows[r];
    Side &lo = rs_[2 * r], &hi = rs_[2 * r + 1];
    const bool was_lo = lo.on, was_hi = hi.on;
    lo.on = R.lo > -inf;
    hi.on = R.hi < inf;
    if (lo.on != was_lo || hi.on != was_hi) lo.lam = hi.lam = 0.0;  // no usable warm value
    lo.elastic = hi.elastic = R.weight > 0.0;
    if (lo.on) start(lo, rv_[r] - R.lo, R.weight);
    if (hi.on) start(hi, R.hi - rv_[r], R.weight);
  }
  const int nv = kB * N_ + 1;
  for (int i = 0; i < nv; ++i) {
    const double xi = i < kB * N_ ? x[i / kB][i % kB] : s;
    const double lo = i < kB * N_ ? x_lo[i / kB][i % kB] : s_lo;
    const double hi = i < kB * N_ ? x_hi[i / kB][i % kB] : s_hi;
    Side &L = bs_[2 * i], &U = bs_[2 * i + 1];
    L.on = lo > -inf;
    U.on = hi < inf;
    L.elastic = U.elastic = false;
    if (L.on) start(L, xi - lo, 0.0);
    if (U.on) start(U, hi - xi, 0.0);
  }
  act_r_.clear();
  act_b_.clear();
  for (int r = 0; r < 2 * m; ++r)
    if (rs_[r].on) act_r_.push_back(r);
  for (int b = 0; b < 2 * nv; ++b)
    if (bs_[b].on) act_b_.push_back(b);
}

QpSummary BlockTridiagonalQp::solve(const QpOptions& o) {
  QpSummary sum;
  initialise(o);
  double gnorm = std::abs(g_s);
  for (int k = 0; k < N_; ++k) gnorm = std::max(gnorm, g[k].lpNorm<Eigen::Infinity>());
  double wmax = 0.0;
  for (const Row& R : rows) wmax = std::max(wmax, R.weight);
  sum.status = QpStatus::kMaxIterations;
  for (int it = 0; it <= o.max_iterations; ++it) {
    residuals(o);
    // Convergence test on the current iterate.
    double rp = 0.0, rdual = 0.0;
    for (int i : act_r_) {
      rp = std::max(rp, std::abs(rp_[i]));
      if (rs_[i].elastic) rdual = std::max(rdual, std::abs(rsig_[i]) / (1.0 + wmax));
    }
    for (int i : act_b_) rp = std::max(rp, std::abs(bp_[i]));
    for (int k = 0; k < N_; ++k) rdual = std::max(rdual, rd_[k].lpNorm<Eigen::Infinity>() / (1.0 + gnorm));
    rdual = std::max(rdual, std::abs(rd_s_) / (1.0 + gnorm));
    const double mu = mean_complementarity(0.0);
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
    side_rhs(0.0, false);
    build_matrix();
    build_rhs();
    if (!factor()) {
      sum.status = QpStatus::kNumericalFailure;
      break;
    }
    solve_normal();
    recover();
    const double a_aff = max_step(1.0);
    const double mu_aff = mean_complementarity(a_aff);
    const double ratio = mu > 0.0 ? mu_aff / mu : 0.0;
    const double sigma = ratio * ratio * ratio;
    // Corrector with centring sigma mu and Mehrotra's second-order term; same factor.
    side_rhs(sigma * mu, true);
    build_rhs();
    solve_normal();
    recover();
    const double a = max_step(o.step_to_boundary);
    for (int k = 0; k < N_; ++k) x[k] += a * dx_[k];
    s += a * ds_;
    auto step = [a](Side& S) {
      if (!S.on) return;
      S.t += a * S.dt;
      S.lam += a * S.dlam;
      if (S.elastic) {
        S.sig += a * S.dsig;
        S.mu += a * S.dmu;
      }
    };
    for (int i : act_r_) step(rs_[i]);
    for (int i : act_b_) step(bs_[i]);
  }
  const int m = num_rows();
  sum.elastic_sum = 0.0;
  for (int r = 0; r < m; ++r) {
    const Side &lo = rs_[2 * r], &hi = rs_[2 * r + 1];
    elastic[r] = (lo.on && lo.elastic ? lo.sig : 0.0) + (hi.on && hi.elastic ? hi.sig : 0.0);
    sum.elastic_sum += elastic[r];
    sum.objective += rows[r].weight * elastic[r];
  }
  sum.objective += quadratic_objective();
  warm_valid_ = sum.status != QpStatus::kNumericalFailure;
  return sum;
}

}  // namespace engarde
