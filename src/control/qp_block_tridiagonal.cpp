// The block-tridiagonal QP's data: its options, the storage its constructor allocates, and the
// objective and row values at a point. The interior-point method is in qp_interior_point.cpp,
// the normal equations and their block Cholesky factorisation in qp_normal_equations.cpp.
#include "engarde/control/qp_block_tridiagonal.hpp"

#include <algorithm>

namespace engarde {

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
  if (!(centring_floor >= 0 && centring_floor < 1)) return fail("centring_floor in [0, 1)");
  if (stall_iterations < 0 || stall_iterations > kMaxStallIterations)
    return fail("stall_iterations in [0, kMaxStallIterations]");
  if (!(stall_centring > 0 && stall_centring <= 1)) return fail("stall_centring in (0, 1]");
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
  const int nv = kB * N_ + 1, sides = 2 * rows_ + 2 * nv;
  src_.assign(sides, 0);
  orig_.assign(sides, 0);
  pair_.assign(sides, 0);
  for (std::vector<double>* a : {&sgn_, &beta_, &t_, &lam_, &dt_, &dlam_, &rp_, &it_, &ilam_,
                                 &iD_, &rt_, &rho_, &warm_lam_, &warm_sig_})
    a->assign(sides, 0.0);
  for (std::vector<double>* a : {&sig_, &mu_, &dsig_, &dmu_, &w_, &rsig_, &isig_, &imu_, &rmu_})
    a->assign(2 * rows_, 0.0);
  for (std::vector<double>* a : {&v_, &dv_, &sum_y_, &sum_w_, &sum_q_}) a->assign(rows_ + nv, 0.0);
  on_.assign(sides, 0);
  rd_.assign(N_, Vec6::Zero());
  M_diag_.assign(N_, Mat6::Zero());
  M_sub_.assign(N_ - 1, Mat6::Zero());
  L_sub_.assign(N_ - 1, Mat6::Zero());
  L_diag_.assign(N_, Mat6::Zero());
  L_inv_diag_.assign(N_, Vec6::Zero());
  sparse_j_.assign(rows_, -1);
  live_.assign(rows_, 0);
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

// v = [a_r^T xx (+ c_r ss) per row; xx; ss], the values that the sides' e are taken from (for
// the rows with a side only: the others' entries are not read).
void BlockTridiagonalQp::row_values(const std::vector<Vec6>& xx, double ss,
                                    std::vector<double>* vp) const {
  std::vector<double>& v = *vp;
  const int m = num_rows();
  for (int i = 0; i < n_live_; ++i) {
    const int r = live_[i];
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
    v[r] = val;
  }
  for (int k = 0; k < N_; ++k)
    for (int j = 0; j < kB; ++j) v[m + kB * k + j] = xx[k][j];
  v[m + kB * N_] = ss;
}

}  // namespace engarde
