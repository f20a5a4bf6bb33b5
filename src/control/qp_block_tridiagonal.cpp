#include "engarde/control/qp_block_tridiagonal.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <type_traits>

namespace engarde {
namespace {

// 6x6 Cholesky written out: Eigen's generic one takes a blocked path that costs several times
// more than these loops at this size. It reads the lower triangle of M only (its upper triangle
// may be stale), writes the lower triangle of L and the reciprocals of its diagonal, inv, which
// the rest of the factor multiplies by instead of dividing.
bool chol6(const Mat6& M, Mat6* Lp, Vec6* inv) {
  Mat6& L = *Lp;
  for (int j = 0; j < 6; ++j) {
    double d = M(j, j);
    for (int k = 0; k < j; ++k) d -= L(j, k) * L(j, k);
    if (!(d > 0.0)) return false;
    // 1 / sqrt(d) as sqrt(d) (1 / d), so that the square root and the division run side by
    // side: each column waits for the one before, so this is on the factor's serial path.
    const double ljj = std::sqrt(d), inv_j = ljj * (1.0 / d);
    L(j, j) = ljj;
    (*inv)[j] = inv_j;
    for (int i = j + 1; i < 6; ++i) {
      double v = M(i, j);
      for (int k = 0; k < j; ++k) v -= L(i, k) * L(j, k);
      L(i, j) = v * inv_j;
    }
  }
  return true;
}

// S = B L^{-T} for a Cholesky factor L (lower triangle, inv the reciprocals of its diagonal),
// i.e. S L^T = B, one column c at a time:
//   S(:, c) = (B(:, c) - sum_{i<c} L(c, i) S(:, i)) / L(c, c),
// the operations of a forward substitution on each row of B, on whole columns (three SSE2
// pairs) and without transposing.
inline void solve_right_lt(const Mat6& L, const Vec6& inv, const Mat6& B, Mat6* Sp) {
  Mat6& S = *Sp;
  for (int c = 0; c < 6; ++c) {
    Vec6 v = B.col(c);
    for (int i = 0; i < c; ++i) v -= L(c, i) * S.col(i);
    S.col(c) = v * inv[c];
  }
}

// The diagonal blocks of the normal matrix are updated on their lower triangle only: chol6 reads
// nothing else. Columns S and S + 1 take rows S..5, an even start, so each update is whole SSE2
// pairs (12 instead of 18 for a full block); the entry (S, S + 1) above the diagonal comes along
// and is never read. Here M += u v^T.
template <int S>
inline void add_outer_lower_cols(const Vec6& u, const Vec6& v, Mat6* M) {
  M->col(S).template tail<6 - S>() += u.template tail<6 - S>() * v[S];
  M->col(S + 1).template tail<6 - S>() += u.template tail<6 - S>() * v[S + 1];
}
inline void add_outer_lower(const Vec6& u, const Vec6& v, Mat6* M) {
  add_outer_lower_cols<0>(u, v, M);
  add_outer_lower_cols<2>(u, v, M);
  add_outer_lower_cols<4>(u, v, M);
}

// M -= L L^T on the lower triangle, as above.
template <int S>
inline void sub_gram_lower_cols(const Mat6& L, Mat6* M) {
  M->col(S).template tail<6 - S>().noalias() -=
      L.template bottomRows<6 - S>() * L.row(S).transpose();
  M->col(S + 1).template tail<6 - S>().noalias() -=
      L.template bottomRows<6 - S>() * L.row(S + 1).transpose();
}
inline void sub_gram_lower(const Mat6& L, Mat6* M) {
  sub_gram_lower_cols<0>(L, M);
  sub_gram_lower_cols<2>(L, M);
  sub_gram_lower_cols<4>(L, M);
}

// The block triangular solves run along a serial chain (see solve_tridiagonal), so what counts
// in them is latency, not arithmetic. A v and A^T v for a full A, the terms of A v summed as a
// tree (one multiplication and three additions deep instead of six):
inline Vec6 mul6(const Mat6& A, const Vec6& v) {
  return (A.col(0) * v[0] + A.col(1) * v[1]) + (A.col(2) * v[2] + A.col(3) * v[3]) +
         (A.col(4) * v[4] + A.col(5) * v[5]);
}
inline Vec6 mul6t(const Mat6& A, const Vec6& v) {
  Vec6 y;
  for (int i = 0; i < 6; ++i) y[i] = A.col(i).dot(v);  // independent dot products
  return y;
}

// x = L^{-1} u and x = L^{-T} u by substitution, inv the reciprocals of L's diagonal (a division
// per row would add ~13 cycles each to the chain). Two rows at a time: the pair's 2x2 diagonal
// block, then the pair's terms out of the rows still to solve on whole SSE2 pairs, so that each
// row waits for one pair update rather than for a sum over all the rows before it. (Explicit
// inverses of the L_k would shorten the chain further, but are less accurate once the normal
// matrix is ill-conditioned, late in the interior-point iterations: over QP_TEST_SEED 1..1000,
// qp_block_tridiagonal_test's QPs then end in a numerical failure for 115 seeds instead of 46.)
inline void fwd6(const Mat6& L, const Vec6& inv, Vec6 u, Vec6* xp) {
  Vec6& x = *xp;
  x[0] = u[0] * inv[0];
  x[1] = (u[1] - L(1, 0) * x[0]) * inv[1];
  u.tail<4>() -= L.col(0).tail<4>() * x[0] + L.col(1).tail<4>() * x[1];
  x[2] = u[2] * inv[2];
  x[3] = (u[3] - L(3, 2) * x[2]) * inv[3];
  u.tail<2>() -= L.col(2).tail<2>() * x[2] + L.col(3).tail<2>() * x[3];
  x[4] = u[4] * inv[4];
  x[5] = (u[5] - L(5, 4) * x[4]) * inv[5];
}
inline void bwd6(const Mat6& L, const Vec6& inv, Vec6 u, Vec6* xp) {
  Vec6& x = *xp;
  x[5] = u[5] * inv[5];
  x[4] = (u[4] - L(5, 4) * x[5]) * inv[4];
  u.head<4>() -= L.row(4).head<4>().transpose() * x[4] + L.row(5).head<4>().transpose() * x[5];
  x[3] = u[3] * inv[3];
  x[2] = (u[2] - L(3, 2) * x[3]) * inv[2];
  u.head<2>() -= L.row(2).head<2>().transpose() * x[2] + L.row(3).head<2>().transpose() * x[3];
  x[1] = u[1] * inv[1];
  x[0] = (u[0] - L(1, 0) * x[1]) * inv[0];
}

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

constexpr int kStallMemory = 8;  // QpOptions::stall_iterations is at most this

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
  if (!(centring_floor >= 0 && centring_floor < 1)) return fail("centring_floor in [0, 1)");
  if (stall_iterations < 0 || stall_iterations > kStallMemory)
    return fail("stall_iterations in [0, 8]");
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

// v = [a_r^T xx (+ c_r ss) per row; xx; ss], the values that the sides' e are taken from.
void BlockTridiagonalQp::row_values(const std::vector<Vec6>& xx, double ss,
                                    std::vector<double>* vp) const {
  std::vector<double>& v = *vp;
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
    v[r] = val;
  }
  for (int k = 0; k < N_; ++k)
    for (int j = 0; j < kB; ++j) v[m + kB * k + j] = xx[k][j];
  v[m + kB * N_] = ss;
}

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
  for (int r = 0; r < m; ++r) {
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
  for (int r = 0; r < m; ++r) {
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
  const int m = num_rows();
  for (int r = 0; r < m; ++r) {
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
  for (int r = 0; r < m; ++r) {
    sum.elastic_sum += elastic[r];
    sum.objective += rows[r].weight * elastic[r];
  }
  sum.objective += quadratic_objective();
  for (int p = 0; p < n_; ++p) warm_lam_[orig_[p]] = lam_[p];
  for (int p = 0; p < ne_; ++p) warm_sig_[orig_[p]] = sig_[p];
  warm_valid_ = sum.status != QpStatus::kNumericalFailure;
  return sum;
}

}  // namespace engarde
