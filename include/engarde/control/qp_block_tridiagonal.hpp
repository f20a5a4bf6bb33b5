#pragma once
/// @file qp_block_tridiagonal.hpp
/// @brief A convex QP whose Hessian is block tridiagonal (6x6 blocks, one per horizon node)
/// bordered by one scalar variable, with rows that touch one node or two neighbouring nodes and
/// the border, solved by a primal-dual interior-point method (Mehrotra predictor-corrector).
///
///   min  1/2 x^T H x + g^T x + sum_i w_i sigma_i
///   s.t. lo_r <= a_r^T x (+ sigma_r) (- sigma'_r) <= hi_r   (rows; sigma >= 0 only if w_r > 0)
///        x_lo <= x <= x_hi                                   (bounds)
///
/// x = [x_0 .. x_{N-1} (6 each), s]. A row r touches block k_r (coefficients a_r), optionally
/// block k_r + 1 (b_r) and the border s (c_r). Rows with a weight w_r > 0 are elastic: each
/// side may be violated by sigma >= 0 at the price w_r sigma (an L1 penalty, Fletcher's Sl1QP),
/// so the QP stays feasible whenever the hard rows and the bounds are.
///
/// Why our own solver: the real-time SQP (rhc_sqp.hpp) solves one such QP per iteration and
/// the cycle has a budget of well under a millisecond. Debian 12 packages no structure-exploiting
/// QP solver (no OSQP, qpOASES, HPIPM, acados); IPOPT with MUMPS spends 2-3 ms per iteration on
/// a general sparse factorisation (docs/controller.md). Here the normal matrix
/// H + A^T D^{-1} A keeps the 6x6 block-tridiagonal structure plus the border, so one
/// factorisation is N fixed-size 6x6 Cholesky factorisations (~20k flops for N = 20) with no
/// symbolic analysis and no allocation. All storage is allocated by the constructor.
#include <string>
#include <vector>

#include "engarde/model/types.hpp"

namespace engarde {


enum class QpStatus {
  kSolved,            ///< residuals and complementarity below the tolerances
  kMaxIterations,     ///< stopped at the iteration limit (the last iterate is returned)
  kNumericalFailure,  ///< the normal matrix lost positive definiteness or a value is not finite
};
const char* to_string(QpStatus s);

struct QpOptions {
  int max_iterations = 40;
  /// Stop when the mean complementarity is below this and the residuals below the next two.
  double complementarity_tol = 1e-9;
  double primal_tol = 1e-8;  ///< row / bound residual, in the rows' units
  double dual_tol = 1e-8;    ///< dual residual relative to 1 + |g|_inf
  double step_to_boundary = 0.995;  ///< fraction-to-the-boundary rule
  double infinity = 1e18;           ///< |bound| at or above this means "no bound"
  /// @brief The centring target sigma mu is at least this fraction of the stopping
  /// complementarity, complementarity_tol (1 + |g|_inf) (qp_interior_point.cpp says why).
  double centring_floor = 0.1;
  /// @brief A side of a row or bound starts with slack max(value, init_slack) and multiplier
  /// init_dual / slack.
  double init_slack = 1.0;
  double init_dual = 1.0;
  /// @brief When the mean complementarity has not halved over this many iterations (0: never),
  /// the next corrector is a pure centring step to stall_centring x its value, without
  /// Mehrotra's second-order term (qp_interior_point.cpp says why).
  int stall_iterations = 6;
  static constexpr int kMaxStallIterations = 8;  ///< stall_iterations is at most this
  double stall_centring = 0.3;
  /// @brief Start from the previous solve's multipliers (sequences of similar QPs, as the SQP
  /// solves), each slack and multiplier at least warm_floor.
  bool warm_start = false;
  double warm_floor = 1e-2;
  bool IsValid(std::string* error) const;
};

struct QpSummary {
  QpStatus status = QpStatus::kNumericalFailure;
  int iterations = 0;
  double objective = 0.0;     ///< 1/2 x^T H x + g^T x + sum w sigma
  double primal_residual = 0.0, dual_residual = 0.0, complementarity = 0.0;
  double elastic_sum = 0.0;   ///< sum of the elastic violations sigma at the solution
  double elastic_cost = 0.0;  ///< sum of each row's weight times its elastic violation
  /// |g|_inf: the relative tests take the dual residual over 1 + |g| and the complementarity
  /// against complementarity_tol (1 + |g|).
  double gradient_norm = 0.0;
};

class BlockTridiagonalQp {
 public:
  static constexpr int kB = 6;  ///< block size
  /// @param blocks N, the number of 6-blocks; @param rows the number of rows.
  BlockTridiagonalQp(int blocks, int rows);

  // ---- Problem data, written by the caller before solve() -------------------------------
  struct Row {
    int block = 0;            ///< k_r
    bool next = false;        ///< also touches block k_r + 1 through b
    Vec6 a = Vec6::Zero();    ///< coefficients on x_{k_r}
    Vec6 b = Vec6::Zero();    ///< coefficients on x_{k_r + 1} (when next)
    double c = 0.0;           ///< coefficient on s
    double lo = 0.0, hi = 0.0;  ///< bounds; +-infinity (see QpOptions) for none
    double weight = 0.0;      ///< L1 price of violating the row (0: hard)
  };
  std::vector<Mat6> H_diag;  ///< N diagonal blocks (symmetric, full)
  std::vector<Mat6> H_sub;   ///< N-1 blocks H(k+1, k)
  double H_ss = 0.0;         ///< curvature of s (s has no coupling in H)
  std::vector<Vec6> g;       ///< N gradient blocks
  double g_s = 0.0;
  std::vector<Vec6> x_lo, x_hi;  ///< N bound blocks
  double s_lo = 0.0, s_hi = 1e19;
  std::vector<Row> rows;

  // ---- Solution --------------------------------------------------------------------------
  std::vector<Vec6> x;  ///< N blocks
  double s = 0.0;
  /// @brief Row multipliers y_r = lambda_lo - lambda_hi: at the optimum H x + g = sum_r y_r a_r
  /// + bound multipliers (y_r > 0 where the lower side is active).
  std::vector<double> y;
  std::vector<double> elastic;  ///< sigma_lo + sigma_hi per row

  int blocks() const { return N_; }
  int num_rows() const { return static_cast<int>(rows.size()); }

  /// @brief Solve from x = 0 (clipped into the bounds). Allocates nothing.
  QpSummary solve(const QpOptions& options);

  /// @brief a_r^T x of row r at the stored solution.
  double row_value(int r) const;
  /// @brief 1/2 x^T H x + g^T x at the stored x, s (without the elastic term).
  double quadratic_objective() const;

  /// @brief After solve(): move the stored solution x, s by its first-order change when every
  /// row's bounds move by -shift[r] (lo - shift, hi - shift), at the active set and scaling of
  /// the solution: one factorisation there (on the first call after a solve) and one solve
  /// with it per call, no interior-point iteration. The SQP polishes feasibility with it (a
  /// second-order correction without a second QP). Sides
  /// the solution holds tight (large multiplier over slack) follow the shift, loose ones do
  /// not constrain the change. Returns false, leaving x and s, when solve() left no factor
  /// (numerical failure, or solved at its starting point) or the change is not finite.
  bool shift_rows(const double* shift);

 private:
  // One side of a row or bound: e = sgn (a^T x) - beta, with e + sigma - t = 0, slack t >= 0 and
  // multiplier lam >= 0; elastic sides also carry sigma >= 0 with multiplier mu (lam + mu = w).
  // Only the sides that exist (finite bound) are stored, as a structure of arrays in the order:
  // elastic row sides [0, ne_), then hard row sides, then bound sides up to n_, a row's or
  // variable's lower side just before its upper. Elastic quantities exist for [0, ne_) only.
  // Each pass over the sides is one loop that reads every array it needs once, two sides at a
  // time in one SIMD register.
  struct ResidualSums {
    double rp = 0, rsig = 0;  // largest |e + sigma - t| and |w - lam - mu|
    double comp = 0;          // sum of t lam + sigma mu
  };
  struct StepSums {
    double fall = 0;           // largest -dv / v over the slacks and multipliers v
    double lin = 0, quad = 0;  // sums of t dlam + dt lam and of dt dlam, elastic pairs too
  };
  void initialise(const QpOptions& o);
  void row_values(const std::vector<Vec6>& xx, double ss, std::vector<double>* v) const;
  ResidualSums residuals();
  template <bool Corrector>
  void side_rhs(double tau);
  template <bool Matrix>
  void build_normal();
  bool factor();
  bool solve_normal(bool predictor);
  StepSums recover();
  void step(double alpha);

  int N_;
  bool warm_valid_ = false;
  bool factor_valid_ = false;  // L_*, z_border_, schur_ and sum_w_ are the last predictor's
  bool factor_at_solution_ = false;  // ... and were taken at the returned x (shift_rows)
  int n_ = 0, ne_ = 0;
  std::vector<int> src_;     // per side: its row r, or m + its variable, in v_ and dv_
  std::vector<int> orig_;    // per side: 2 r + upper, or 2 m + 2 i + upper (warm store, on_)
  std::vector<char> pair_;   // per side: the upper side of a row or variable whose lower exists
  std::vector<double> sgn_, beta_;  // e = sgn_ v_[src_] - beta_ (sgn_ = +1 lower, -1 upper)
  std::vector<double> t_, lam_, dt_, dlam_;
  std::vector<double> rp_;                          // e + sigma - t
  std::vector<double> it_, ilam_, iD_, rt_, rho_;   // 1/t, 1/lam, 1/D, r_t, rho (see side_rhs)
  std::vector<double> sig_, mu_, dsig_, dmu_, w_;   // elastic sides only
  std::vector<double> rsig_, isig_, imu_, rmu_;     // elastic: w - lam - mu, 1/sig, 1/mu, r_mu
  // Per row r, then per variable (m + i): row values of x and of the step (then x and the
  // step themselves), and the sums over the item's sides of sgn lam, 1/D and sgn rho / D.
  std::vector<double> v_, dv_, sum_y_, sum_w_, sum_q_;
  // Warm-start store across solves, by orig_ index: the last multipliers and elastic
  // violations, and which sides existed.
  std::vector<double> warm_lam_, warm_sig_;
  std::vector<char> on_;
  std::vector<Vec6> rd_;  // dual residual blocks
  double rd_s_ = 0;
  // Normal matrix (factor() updates M_diag_ in place), its block Cholesky factor T = L L^T
  // (diagonal blocks L_diag_, the reciprocals of their diagonals L_inv_diag_, and L_sub_[k] =
  // L(k + 1, k)), border, right-hand side, step.
  std::vector<Mat6> M_diag_, M_sub_, L_diag_, L_sub_;
  std::vector<Vec6> L_inv_diag_;
  std::vector<int> sparse_j_;  // per row: the one joint index it touches, or -1
  std::vector<int> live_;      // the rows with at least one side, n_live_ of them
  int n_live_ = 0;
  std::vector<Vec6> m_border_, z_border_, rhs_, dx_;
  double m_ss_ = 0, schur_ = 0, rhs_s_ = 0, ds_ = 0;
};

}  // namespace engarde
