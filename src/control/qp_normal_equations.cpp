// The normal equations of the block-tridiagonal QP's interior-point step: building
// M = H + A^T D^{-1} A on its 6x6 block-tridiagonal structure and the border, its block
// Cholesky factorisation, and the solves with the factor (qp_block_tridiagonal.hpp).
#include <array>
#include <cmath>

#include "engarde/control/qp_block_tridiagonal.hpp"
#include "qp_dense6.hpp"

namespace engarde {
namespace {

using namespace dense6;

// T v = r for R right-hand sides at once (v holds r on entry), with the block Cholesky factor
// T = L L^T given by L[k] = L_k, inv[k] the reciprocals of its diagonal and S[k] = L(k + 1, k):
// forward y_k = L_k^{-1} (r_k - S_{k-1} y_{k-1}), then back v_k = L_k^{-T} (y_k - S_k^T v_{k+1}).
// Each right-hand side is one serial chain through the blocks (block k waits for block k - 1
// going forward, for k + 1 going back) and through the rows of each block, so one alone leaves
// most of the arithmetic units idle. Two independent right-hand sides taken in the same block
// step overlap their chains and cost little more than one.
template <int R>
void solve_tridiagonal(const Mat6* L, const Vec6* inv, const Mat6* S, int N,
                       std::array<Vec6*, R> v) {
  for (int i = 0; i < R; ++i) fwd6(L[0], inv[0], v[i][0], &v[i][0]);
  for (int k = 1; k < N; ++k)
    for (int i = 0; i < R; ++i)
      fwd6(L[k], inv[k], v[i][k] - mul6(S[k - 1], v[i][k - 1]), &v[i][k]);
  for (int i = 0; i < R; ++i) bwd6(L[N - 1], inv[N - 1], v[i][N - 1], &v[i][N - 1]);
  for (int k = N - 2; k >= 0; --k)
    for (int i = 0; i < R; ++i)
      bwd6(L[k], inv[k], v[i][k] - mul6t(S[k], v[i][k + 1]), &v[i][k]);
}

}  // namespace

// The normal equations M [dx; ds] = r in one pass over the rows: r = -r_d + sum_sides sgn a rho / D
// and, when Matrix (the predictor; the corrector reuses its factor), M = H + sum_sides a a^T / D
// in M_* (factor() overwrites it; the diagonal blocks' upper triangles are not kept up to date).
template <bool Matrix>
void BlockTridiagonalQp::build_normal() {
  const int m = num_rows();
  for (int k = 0; k < N_; ++k) {
    rhs_[k] = -rd_[k];
    if constexpr (Matrix) {
      M_diag_[k] = H_diag[k];
      if (k + 1 < N_) M_sub_[k] = H_sub[k];
      m_border_[k].setZero();
    }
  }
  rhs_s_ = -rd_s_;
  if constexpr (Matrix) m_ss_ = H_ss;
  for (int i = 0; i < n_live_; ++i) {
    const int r = live_[i];
    const Row& R = rows[r];
    const double q = sum_q_[r];
    // The matrix takes every row with sides (w > 0), the right-hand side alone those with
    // q != 0; a row without sides has w = q = 0.
    const double w = Matrix ? sum_w_[r] : q;
    if (w == 0.0) continue;
    const int k = R.block;
    const int j = sparse_j_[r];
    if (j >= 0) {  // a row on one joint (speed rows): scalars
      rhs_[k][j] += q * R.a[j];
      if (R.next) rhs_[k + 1][j] += q * R.b[j];
      if constexpr (Matrix) {
        M_diag_[k](j, j) += w * R.a[j] * R.a[j];
        if (R.next) {
          M_diag_[k + 1](j, j) += w * R.b[j] * R.b[j];
          M_sub_[k](j, j) += w * R.b[j] * R.a[j];
        }
      }
      continue;
    }
    rhs_[k] += q * R.a;
    if (R.next) rhs_[k + 1] += q * R.b;
    rhs_s_ += q * R.c;
    if constexpr (Matrix) {
      const Vec6 wa = w * R.a;
      add_outer_lower(wa, R.a, &M_diag_[k]);
      if (R.next) {
        const Vec6 wb = w * R.b;
        add_outer_lower(wb, R.b, &M_diag_[k + 1]);
        M_sub_[k].noalias() += wb * R.a.transpose();
      }
      if (R.c != 0.0) {
        m_border_[k] += (w * R.c) * R.a;
        if (R.next) m_border_[k + 1] += (w * R.c) * R.b;
        m_ss_ += w * R.c * R.c;
      }
    }
  }
  for (int k = 0; k < N_; ++k)
    for (int j = 0; j < kB; ++j) {
      rhs_[k][j] += sum_q_[m + kB * k + j];
      if constexpr (Matrix) M_diag_[k](j, j) += sum_w_[m + kB * k + j];
    }
  rhs_s_ += sum_q_[m + kB * N_];
  if constexpr (Matrix) m_ss_ += sum_w_[m + kB * N_];
}

// Block Cholesky of the block-tridiagonal part T = L L^T, with the reciprocals of each L_k's
// diagonal for the solves; the border is taken by its Schur complement in solve_normal().
bool BlockTridiagonalQp::factor() {
  for (int k = 0; k < N_; ++k) {
    if (k > 0) sub_gram_lower(L_sub_[k - 1], &M_diag_[k]);
    if (!chol6(M_diag_[k], &L_diag_[k], &L_inv_diag_[k])) return false;
    if (k + 1 < N_) solve_right_lt(L_diag_[k], L_inv_diag_[k], M_sub_[k], &L_sub_[k]);
  }
  return true;
}

// Solve M [dx; ds] = [rhs; rhs_s] with the factor: ds = (rhs_s - m_border^T T^{-1} rhs) / schur
// and T dx = rhs - ds m_border, with z_border = T^{-1} m_border and the Schur complement
// schur = m_ss - m_border^T z_border. The predictor, the first solve with a new factor, needs
// z_border too; its right-hand side is known by then, so both share one pass over the blocks
// (their serial chains overlap, see solve_tridiagonal) instead of taking one pass each. False
// when the Schur complement is not positive.
bool BlockTridiagonalQp::solve_normal(bool predictor) {
  for (int k = 0; k < N_; ++k) dx_[k] = rhs_[k];
  if (predictor) {
    for (int k = 0; k < N_; ++k) z_border_[k] = m_border_[k];
    solve_tridiagonal<2>(L_diag_.data(), L_inv_diag_.data(), L_sub_.data(), N_,
                         {z_border_.data(), dx_.data()});
    double bz = 0.0;
    for (int k = 0; k < N_; ++k) bz += m_border_[k].dot(z_border_[k]);
    schur_ = m_ss_ - bz;
    if (!(schur_ > 0.0 && std::isfinite(schur_))) return false;
  } else {
    solve_tridiagonal<1>(L_diag_.data(), L_inv_diag_.data(), L_sub_.data(), N_, {dx_.data()});
  }
  double by = 0.0;
  for (int k = 0; k < N_; ++k) by += m_border_[k].dot(dx_[k]);
  ds_ = (rhs_s_ - by) / schur_;
  for (int k = 0; k < N_; ++k) dx_[k] -= ds_ * z_border_[k];
  return true;
}

// Both variants are called from the interior-point method (qp_interior_point.cpp).
template void BlockTridiagonalQp::build_normal<true>();
template void BlockTridiagonalQp::build_normal<false>();

}  // namespace engarde
