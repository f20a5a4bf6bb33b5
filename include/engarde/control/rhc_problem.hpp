#pragma once
/// @file rhc_problem.hpp
/// @brief The discretised optimal control problem of paper eq. (rhc) as a nonlinear program:
/// values, exact first derivatives, bounds and the sparsity pattern, with no solver attached.
/// `Rhc` (rhc.hpp) hands it to IPOPT; tests call it directly to check every derivative against
/// finite differences and the KKT conditions at the optimum.
///
/// Transcription (docs/controller.md):
///  - nodes k = 0..N, N = T_con / T_disc; node 0 is the measured state and is not a variable;
///  - variables x = [Theta_d[1] .. Theta_d[N] (rad, 6 each), s (epigraph of phi1), slacks];
///    the piecewise-constant input is u[k] = (Theta_d[k+1] - Theta_d[k]) / T_disc, so
///    Theta_d[k+1] = Theta_d[k] + T_disc u[k] holds exactly and every nonlinear constraint at
///    node k depends on Theta_d[k] alone (a block-diagonal Jacobian);
///  - the attacker is predicted with constant u_a, Theta_a[k] = Theta_a(t) + k T_disc u_a, or with
///    u_a decaying at the time constant T_a (ControllerSettings::attacker_decay):
///    Theta_a[k] = Theta_a(t) + T_a (1 - exp(-k T_disc / T_a)) u_a;
///  - joint bounds are variable bounds; speed bounds are linear rows; the blocking-plane
///    (eq. hbp_cons) and box (eq. hbox_cons) rows are imposed at nodes 1..N; phi1 enters through
///    two epigraph rows at node N.
/// Every cost and constraint row is expressed in the unit system `RhcUnits` (mm, s, rad, px by
/// default), in which the paper's gamma values of Table I are read.
#include <vector>

#include "engarde/control/rhc.hpp"
#include "engarde/control/settings.hpp"
#include "engarde/model/scene.hpp"

namespace engarde {

/// @brief The unweighted cost terms of eq. (rhc) at one point, in RhcUnits.
struct RhcCostTerms {
  double phi1 = 0.0;    ///< |z_d^T (tip_a - base_a)| at t_f, eq. (phi1), mm
  double phi2 = 0.0;    ///< sum_j h_bp(p_j) at t_f, eq. (phi2) without |.| (or its node mean), mm
  /// int phi3 dtau, eq. (phi3), px^2 s (continued below the camera's eps_min)
  double phi3 = 0.0;
  double effort = 0.0;  ///< int ||u_d||^2 dtau, (rad/s)^2 s
  double slack = 0.0;   ///< sum of slacks (0 unless the slack problem), mm
  double epigraph = 0.0;  ///< the epigraph variable s >= phi1, mm
  /// The parry formulation's meeting term: the node mean of the squared distance between the
  /// attacker's foible and the defender's forte, mm^2 (0 in the paper's formulation)
  double meet = 0.0;
  /// The parry formulation's orientation term: the node mean of (z_d . v)^2, v the unit
  /// direction of the attacker's predicted tip motion (0 in the paper's formulation)
  double orient = 0.0;
  /// T_disc ||u_0 - u_applied||^2 in the effort's units: the first command's change from the
  /// command being executed (controller.gamma_rate)
  double rate = 0.0;
};

/// @brief Meaning of each constraint row, for reports and tests.
enum class RhcRow {
  kSpeed,       ///< (Theta_d[k+1] - Theta_d[k]) / T_disc in [-u_max, u_max], rad/s
  kPlaneSword,  ///< h_bp(attacker tip or base) >= 0, mm (eq. hbp_cons)
  kPlaneTarget, ///< h_bp(target) <= 0, mm (eq. hbp_cons)
  kBox,         ///< b_min <= h_box <= b_max, mm (eq. hbox_cons)
  kEpigraph,    ///< s -+ z_d^T (tip_a - base_a) >= 0, mm (phi1 epigraph)
  /// controller.torque_rows: 1e3 [M (u_k - qdot)]_j / torque_max_j within
  /// ((k + 1/2) T_disc + servo_lead) (+-torque_max_j - bias_j) / torque_max_j, ms
  kTorque,
};

/// @brief The NLP. Built once for a scene and settings (all storage allocated in the
/// constructor); `set_state` loads one cycle's measurement and prediction; the evaluation
/// functions then allocate nothing. Evaluations at the same x share one kinematics pass.
class RhcProblem {
 public:
  RhcProblem(const Scene& scene, const ControllerSettings& settings, RhcUnits units = {});

  /// @brief Fix node 0 (Theta_d(t)) and predict the attacker over the horizon from the estimate.
  void set_state(const RhcInput& in);
  /// @brief Slack mode: the blocking-plane and box rows get L1-penalised slacks (weight
  /// settings.slack_weight per mm). Off: the slacks are fixed at zero by their bounds.
  void set_slack(bool on) { slack_ = on; }
  bool slack() const { return slack_; }

  int steps() const { return N_; }
  /// @brief Whether the torque rows are laid out (controller.torque_rows), and the first one:
  /// row first_torque_row() + 6 k + j bounds step k's joint j.
  bool has_torque_rows() const { return torque_; }
  int first_torque_row() const { return epigraph_ + 2; }
  /// @brief The row layout: rows 0 .. 6N - 1 are the speed rows (step k's joint j at 6 k + j),
  /// node k's (1..N) plane and box rows start at 6 N + (k - 1) rows_per_node(), the two
  /// epigraph rows at epigraph_row(), then the torque rows.
  int rows_per_node() const { return rows_per_node_; }
  int epigraph_row() const { return epigraph_; }
  int num_variables() const { return n_; }
  int num_constraints() const { return m_; }
  int nnz_jacobian() const { return nnz_; }
  /// @brief Nonzeros of the lower triangle of the Lagrangian Hessian: a 6x6 block per node and
  /// the effort term's coupling of neighbouring nodes (the slacks and s enter linearly).
  int nnz_hessian() const { return 21 * N_ + 6 * (N_ - 1); }
  int num_targets() const { return static_cast<int>(scene_.targets.size()); }

  /// @brief Index of Theta_d[k]_j in x, k = 1..N, j = 0..5.
  int q_index(int k, int j) const { return 6 * (k - 1) + j; }
  int s_index() const { return 6 * N_; }
  int first_slack() const { return 6 * N_ + 1; }
  RhcRow row_kind(int row) const { return row_kind_[row]; }
  /// @brief The recovery solve's L1 price per mm of slack variable i (>= first_slack()):
  /// settings.box_slack_weight for a box row's slack, settings.slack_weight for the others.
  double slack_price(int i) const {
    const int local = (i - first_slack()) % slacks_per_node_;
    return local >= 2 + num_targets() ? settings_.box_slack_weight : settings_.slack_weight;
  }

  /// @brief Variable and row bounds (IPOPT's convention, +-1e19 for none).
  void bounds(double* x_l, double* x_u, double* g_l, double* g_u) const;
  /// @brief Row and column of every Jacobian nonzero (0-based), nnz_jacobian() each.
  void jacobian_structure(int* rows, int* cols) const;

  /// @brief Total cost of eq. (rhc) with the gammas, plus the slack penalty in slack mode.
  /// Defined everywhere (phi3 is continued smoothly at and behind the camera,
  /// docs/controller.md); returns false only for a non-finite x.
  bool cost(const double* x, double* f);
  bool cost_gradient(const double* x, double* grad);
  bool constraints(const double* x, double* g);
  bool jacobian_values(const double* x, double* values);
  /// @brief The unweighted terms at x, phi3 included even when gamma3 = 0 (then computed here,
  /// for the report, while cost() and its derivatives skip it).
  RhcCostTerms terms(const double* x) { return terms(x, true); }
  /// @brief Lower-triangle pattern of the Lagrangian Hessian, nnz_hessian() entries.
  void hessian_structure(int* rows, int* cols) const;
  /// @brief Exact Hessian of obj_factor * cost + lambda^T constraints (lower triangle, in the
  /// order of hessian_structure), from second derivatives of the kinematics.
  bool lagrangian_hessian(const double* x, double obj_factor, const double* lambda,
                          double* values);

  /// @brief Largest violation of the hard problem at x (slacks ignored), each row in its unit
  /// (mm, rad/s), joint bounds in rad.
  double max_violation(const double* x);

  /// @brief Starting point from a command sequence: integrate from node 0, clamp each command
  /// to the speed and joint bounds, set s = |phi1| and the slacks to what makes the rows hold.
  void x_from_commands(const std::vector<Vec6>& u, double* x);
  /// @brief Commands u[k] = (Theta_d[k+1] - Theta_d[k]) / T_disc, rad/s.
  void commands_from_x(const double* x, std::vector<Vec6>* u) const;

  /// @brief Pixel position of the attacker's sword base at node k (0..N) for the plan x.
  Vec2 base_pixels(const double* x, int k);
  /// @brief The predicted attacker sword base / tip at node k, world, m.
  const Vec3& attacker_base(int k) const { return att_base_[k]; }
  const Vec3& attacker_tip(int k) const { return att_tip_[k]; }
  /// @brief The predicted attacker's blade point the parry formulation meets at node k, m.
  const Vec3& attacker_foible(int k) const { return att_foible_[k]; }
  /// @brief Whether the parry formulation's meeting term is in the cost.
  bool meets() const {
    return settings_.formulation == RhcFormulation::kParry && settings_.gamma_meet != 0.0;
  }
  const Vec6& q0() const { return q0_; }
  const Scene& scene() const { return scene_; }
  const ControllerSettings& settings() const { return settings_; }
  const RhcUnits& units() const { return units_; }

 private:
  struct Node {
    ArmFrames frames;
    Vec2 pix = Vec2::Zero();  // attacker base, centred px
    Eigen::Matrix<double, 2, 6> dpix = Eigen::Matrix<double, 2, 6>::Zero();
    double depth = 1.0;
    double barrier = 0.0;          // phi3's barrier below the camera's eps_min, px^2
    Vec6 dbarrier = Vec6::Zero();  // its gradient wrt Theta_d
  };
  bool update(const double* x);
  // Load the arm's inertia at node 0 into the torque rows (set_state; after v0_).
  void set_inertia(const ArmInertia& in);
  RhcCostTerms terms(const double* x, bool phi3_always);
  // Node k's phi3 integrand (||pix||^2 + barrier, px^2) from its frames, without the cache: for
  // reports when gamma3 = 0, where update() skips the camera.
  double phi3_integrand(int k) const;
  // Weight of node k (1..N) in phi2: 1 at N only (eq. phi2), or 1/N at every node.
  double phi2_weight(int k) const {
    const bool running = settings_.phi2_running || settings_.formulation == RhcFormulation::kParry;
    return running ? 1.0 / N_ : (k == N_ ? 1.0 : 0.0);
  }
  Vec6 q_at(const double* x, int k) const;
  // a_c^T (p - o_d) and its gradient wrt Theta_d (eqs. hbp_cons, hbox_cons), in mm.
  double axis_row(const ArmFrames& f, int c, const Vec3& p, Vec6* grad) const;
  // A weighted sum of the Hessians wrt Theta_d of a . (p - o) (point) or a . p (direction) for
  // axes a fixed to one link. Each Hessian is bilinear in a and p - o_i (rhc_problem.cpp), so
  // the sum needs only P = sum c a p^T and abar = sum over the points of c a: one evaluation
  // for all of a node's rows instead of one per row.
  struct AxisHessianSum {
    Mat3 P = Mat3::Zero();
    Vec3 abar = Vec3::Zero();
    void add(double c, const Vec3& a, const Vec3& p, bool point) {
      P.noalias() += (c * a) * p.transpose();
      if (point) abar += c * a;
    }
  };
  // phi3 at node k (1..N) as controller.phi3 asks (rhc_phi3.cpp): px^2, with its gradient and
  // Hessian wrt Theta_d[k] when asked. Reads the node's frames cached by update().
  double phi3_node(int k, Vec6* grad, Eigen::Matrix<double, 6, 6>* hess) const;
  // ||pixel of world point p||^2 for the defender at frames f, with gradient and Hessian wrt
  // Theta_d; a point at or behind the camera (depth <= 1 mm) gives 0.
  double phi3_point(const ArmFrames& f, const Vec3& p, Vec6* grad,
                    Eigen::Matrix<double, 6, 6>* hess) const;
  // The sum's Hessian, unscaled (m).
  Eigen::Matrix<double, 6, 6> axis_hessian(const ArmFrames& f, int link,
                                           const AxisHessianSum& sum) const;

  Scene scene_;
  ControllerSettings settings_;
  RhcUnits units_;
  int N_ = 0, n_ = 0, m_ = 0, nnz_ = 0, rows_per_node_ = 0, slacks_per_node_ = 0;
  int epigraph_ = 0;  // the first of the two epigraph rows (the torque rows follow them)
  bool torque_ = false;
  // controller.torque_rows, from the defender's dynamics at node 0: whether they were given, the
  // bias torques the bounds keep room for, and step k's row j as
  // 1e3 / torque_max_j [M (q[k+1] - q[k]) / T_disc]_j - torque_off_[j].
  bool inertia_known_ = false;
  Vec6 torque_bias_ = Vec6::Zero();
  Mat6 torque_rows_ = Mat6::Zero();
  Vec6 torque_off_ = Vec6::Zero();
  double dt_ = 0.0;
  bool slack_ = false;
  Vec6 q0_ = Vec6::Zero();
  Vec6 u_applied_ = Vec6::Zero();  // the command being executed at node 0 (gamma_rate), rad/s
  Vec6 v0_ = Vec6::Zero();  // measured joint velocity at node 0 (the parry formulation's funnel)
  // The meeting term at node k (1..N), unweighted (mm^2), with its gradient wrt Theta_d[k]
  // (mm^2/rad) when asked; `rows` and `gn` (when given) get its Hessian: the axis terms
  // scaled by `c` and the Gauss-Newton part c 2 sum g g^T.
  double meet_node(int k, Vec6* grad, double c = 0.0, AxisHessianSum* rows = nullptr,
                   Eigen::Matrix<double, 6, 6>* gn = nullptr) const;
  // The orientation term at node k, unweighted, with its gradient; `rows` and `gn` as above.
  double orient_node(int k, Vec6* grad, double c = 0.0, AxisHessianSum* rows = nullptr,
                     Eigen::Matrix<double, 6, 6>* gn = nullptr) const;
  bool orients() const {
    return settings_.formulation == RhcFormulation::kParry && settings_.gamma_orient != 0.0;
  }
  std::vector<Vec3> att_base_, att_tip_, att_foible_, att_heading_;  // nodes 0..N
  std::vector<Node> nodes_;               // nodes 0..N
  std::vector<RhcRow> row_kind_;
  std::vector<double> x_cache_;
  std::vector<double> sg_, sgl_, sgu_, sxl_, sxu_, sx_;  // scratch for max_violation, x_from_commands
  bool cache_valid_ = false, cache_ok_ = false;
};

}  // namespace engarde
