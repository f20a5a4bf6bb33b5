#include "engarde/control/rhc_problem.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace engarde {
namespace {
constexpr double kInf = 1e19;  // IPOPT's "no bound"

// phi3 wherever the attacker's base is, at or behind the camera included (docs/controller.md,
// "phi3 near the camera"). The projection K Pi_0 p / z is kept down to the depth eps (the
// camera's eps_min, the nearest depth a visible point may have, at least 1 mm); below it the
// depth in the projection is replaced by z_e = eps h((z - eps) / eps), h(d) = 1 / (1 - d + d^2):
// z_e > 0 for every z and equal to z in value, slope and curvature at eps, so the pixels stay
// finite and twice differentiable. A barrier B(z) = fp^2 ((eps - z) / eps)^3 below eps (zero,
// with its first two derivatives, at eps) is added, so that a base behind the camera on its
// axis is not mistaken for a centred one: at z = 0 it costs as much as a point 45 deg off the
// axis, and it grows with the depth behind.
struct SoftDepth {
  double z = 0.0, dz = 1.0, ddz = 0.0;  // z_e and its first two derivatives wrt z
  double b = 0.0, db = 0.0, ddb = 0.0;  // the barrier and its first two derivatives, px^2
};
SoftDepth soft_depth(double z, double eps, double fp) {
  SoftDepth s;
  if (z >= eps) {
    s.z = z;
    return s;
  }
  const double d = (z - eps) / eps, q = 1.0 - d + d * d, q1 = 2.0 * d - 1.0;
  s.z = eps / q;
  s.dz = -q1 / (q * q);
  s.ddz = (2.0 * q1 * q1 - 2.0 * q) / (q * q * q) / eps;
  const double c = fp * fp, e = -d;  // e = (eps - z) / eps > 0
  s.b = c * e * e * e;
  s.db = -3.0 * c * e * e / eps;
  s.ddb = 6.0 * c * e / (eps * eps);
  return s;
}

// The (continued) centred pixels of a camera-frame point, their Jacobian wrt p_cam and their
// Hessians wrt p_cam (HP[m] for pixel m), with z_e in place of the depth.
Vec2 soft_project(const PinholeCamera& cam, const Vec3& p, const SoftDepth& sd, Mat23* J,
                  Mat3* HP = nullptr) {
  const double fp = cam.focal_px(), iz = 1.0 / sd.z;
  const Vec2 pix(fp * p.x() * iz, fp * p.y() * iz);
  if (J) {
    *J << fp * iz, 0.0, -fp * p.x() * sd.dz * iz * iz,  //
        0.0, fp * iz, -fp * p.y() * sd.dz * iz * iz;
  }
  if (HP) {
    for (int m = 0; m < 2; ++m) {
      HP[m].setZero();
      HP[m](m, 2) = HP[m](2, m) = -fp * sd.dz * iz * iz;
      HP[m](2, 2) = fp * p[m] * (2.0 * sd.dz * sd.dz * iz * iz * iz - sd.ddz * iz * iz);
    }
  }
  return pix;
}

double depth_eps(const PinholeCamera& cam) { return std::max(cam.eps_min, 1e-3); }
}  // namespace

RhcProblem::RhcProblem(const Scene& scene, const ControllerSettings& settings, RhcUnits units)
    : scene_(scene), settings_(settings), units_(units) {
  N_ = std::max(1, settings_.steps());
  dt_ = settings_.t_disc;
  const int nt = num_targets();
  rows_per_node_ = 2 + nt + 4;
  slacks_per_node_ = 2 + nt + 8;  // box rows are two-sided: one slack per side
  n_ = 6 * N_ + 1 + N_ * slacks_per_node_;
  epigraph_ = 6 * N_ + N_ * rows_per_node_;
  torque_ = settings_.torque_rows;
  m_ = epigraph_ + 2 + (torque_ ? 6 * N_ : 0);
  nnz_ = 6 + 2 * 6 * (N_ - 1)                     // speed rows
         + N_ * (rows_per_node_ * 6 + 2 + nt + 8)  // node rows: 6 joints + their slacks
         + 2 * 7                                   // epigraph rows: Theta_d[N] and s
         + (torque_ ? 6 * (6 + 12 * (N_ - 1)) : 0);  // torque rows: 6 joints of 1 or 2 nodes
  row_kind_.assign(m_, RhcRow::kSpeed);
  for (int k = 1; k <= N_; ++k) {
    const int r0 = 6 * N_ + (k - 1) * rows_per_node_;
    row_kind_[r0] = row_kind_[r0 + 1] = RhcRow::kPlaneSword;
    for (int i = 0; i < nt; ++i) row_kind_[r0 + 2 + i] = RhcRow::kPlaneTarget;
    for (int i = 0; i < 4; ++i) row_kind_[r0 + 2 + nt + i] = RhcRow::kBox;
  }
  row_kind_[epigraph_] = row_kind_[epigraph_ + 1] = RhcRow::kEpigraph;
  for (int r = first_torque_row(); r < m_; ++r) row_kind_[r] = RhcRow::kTorque;
  att_base_.assign(N_ + 1, Vec3::Zero());
  att_tip_.assign(N_ + 1, Vec3::Zero());
  att_foible_.assign(N_ + 1, Vec3::Zero());
  att_heading_.assign(N_ + 1, Vec3::Zero());
  nodes_.resize(N_ + 1);
  x_cache_.assign(n_, 0.0);
  sg_.assign(m_, 0.0);
  sgl_.assign(m_, 0.0);
  sgu_.assign(m_, 0.0);
  sxl_.assign(n_, 0.0);
  sxu_.assign(n_, 0.0);
  sx_.assign(n_, 0.0);
}

void RhcProblem::set_state(const RhcInput& in) {
  q0_ = in.q_defender;
  v0_ = in.qdot_defender;
  u_applied_ = in.u_applied.allFinite() ? in.u_applied : Vec6::Zero();
  set_inertia(in.inertia);
  // Attacker prediction: u_a held over [t, t + T_con] (section V), or decaying with the time
  // constant T_a (ControllerSettings::attacker_decay): Theta_a + T_a (1 - exp(-tau / T_a)) u_a.
  ArmFrames af;
  const double ta = settings_.attacker_decay;
  for (int k = 0; k <= N_; ++k) {
    const double tau = k * dt_;
    const Vec6 qa = in.q_attacker + (ta > 0.0 ? ta * -std::expm1(-tau / ta) : tau) * in.qdot_attacker;
    forward_kinematics(scene_.attacker, qa, &af);
    const SwordPoints sp = sword_points(scene_.attacker, af);
    att_base_[k] = sp.base;
    att_tip_[k] = sp.tip;
    att_foible_[k] = sp.base + settings_.parry_foible * (sp.tip - sp.base);
    if (meets() && settings_.parry_push > 0.0 && !scene_.targets.empty()) {
      // Aim beyond the foible, away from the nearest target across the attacker's blade: the
      // defender's blade presses the attacker's off the line (docs/controller.md, "parry").
      const Vec3 e = (sp.tip - sp.base).normalized();
      const Vec3* nearest = &scene_.targets[0];
      for (const Vec3& tg : scene_.targets)
        if ((tg - att_foible_[k]).norm() < (*nearest - att_foible_[k]).norm()) nearest = &tg;
      Vec3 n = att_foible_[k] - *nearest;
      n -= n.dot(e) * e;
      if (n.norm() > 1e-9) att_foible_[k] += settings_.parry_push * n.normalized();
    }
  }
  // The unit direction of the predicted tip motion at each node (zero when the tip stands), for
  // the parry formulation's orientation term only.
  for (int k = 0; orients() && k <= N_; ++k) {
    const Vec3 d = k < N_ ? att_tip_[k + 1] - att_tip_[k] : att_tip_[k] - att_tip_[k - 1];
    att_heading_[k] = d.norm() > 1e-9 ? Vec3(d.normalized()) : Vec3::Zero();
  }
  forward_kinematics(scene_.defender, q0_, &nodes_[0].frames);
  cache_valid_ = false;
}

Vec6 RhcProblem::q_at(const double* x, int k) const {
  if (k == 0) return q0_;
  return Eigen::Map<const Vec6>(x + q_index(k, 0));
}

bool RhcProblem::update(const double* x) {
  if (cache_valid_ && std::memcmp(x, x_cache_.data(), sizeof(double) * 6 * N_) == 0)
    return cache_ok_;
  std::memcpy(x_cache_.data(), x, sizeof(double) * n_);
  cache_valid_ = true;
  cache_ok_ = true;
  for (int k = 0; k <= N_; ++k) {
    Node& nd = nodes_[k];
    if (k > 0) forward_kinematics(scene_.defender, q_at(x, k), &nd.frames);
    // phi3, eq. (phi3): the attacker's base in the camera, K Pi_0 G_cam^{-1} G_a p_b / depth,
    // continued below the depth eps (soft_depth). Not evaluated at all when gamma3 = 0.
    if (settings_.gamma3 == 0.0) continue;
    const CameraPoint cp = to_camera(scene_, nd.frames, att_base_[k]);
    nd.depth = cp.p_cam.z();
    const SoftDepth sd = soft_depth(nd.depth, depth_eps(scene_.camera), scene_.camera.focal_px());
    Mat23 J;
    nd.pix = soft_project(scene_.camera, cp.p_cam, sd, &J);
    nd.dpix = J * cp.d_qd;
    nd.barrier = sd.b;
    nd.dbarrier = sd.db * cp.d_qd.row(2).transpose();
    // Only a non-finite x (or state) can make the model undefined now.
    if (!nd.pix.allFinite() || !nd.dpix.allFinite() || !std::isfinite(nd.barrier))
      cache_ok_ = false;
  }
  return cache_ok_;
}

double RhcProblem::axis_row(const ArmFrames& f, int c, const Vec3& p, Vec6* grad) const {
  // f = a_c^T (p - o_d) with a_c a column of the sword frame's rotation, o_d its origin.
  // Turning joint i about z_i (through o_i) moves both: d a_c = z_i x a_c, d o_d = z_i x (o_d - o_i),
  // which sum to  d f / d theta_i = z_i . (a_c x (p - o_i)).
  const Pose& G = f.frames[kJoints];
  const Vec3 a = G.linear().col(c);
  const double L = units_.per_m;
  if (grad) {
    for (int i = 1; i <= kJoints; ++i) (*grad)[i - 1] = L * f.axis(i).dot(a.cross(p - f.origin(i)));
  }
  return L * a.dot(p - G.translation());
}

void RhcProblem::bounds(double* x_l, double* x_u, double* g_l, double* g_u) const {
  const ArmModel& m = scene_.defender.model;
  for (int k = 1; k <= N_; ++k)
    for (int j = 0; j < 6; ++j) {
      x_l[q_index(k, j)] = -m.q_max[j];
      x_u[q_index(k, j)] = m.q_max[j];
    }
  x_l[s_index()] = 0.0;
  x_u[s_index()] = kInf;
  for (int i = first_slack(); i < n_; ++i) {
    x_l[i] = 0.0;
    x_u[i] = slack_ ? kInf : 0.0;  // fixed at zero outside slack mode
  }
  const double speed = units_.per_rad / units_.per_s;
  const bool funnel = settings_.formulation == RhcFormulation::kParry;
  for (int k = 0; k < N_; ++k)
    for (int j = 0; j < 6; ++j) {
      double lo = -m.qdot_max[j], hi = m.qdot_max[j];
      if (funnel && std::isfinite(m.qddot_max[j])) {
        // The parry formulation's speed funnel: step k's mean speed is within reach of the
        // measured velocity at qddot_max, (k + 1/2) T_disc after node 0 (docs/controller.md).
        const double v0 = std::clamp(v0_[j], lo, hi), reach = m.qddot_max[j] * (k + 0.5) * dt_;
        lo = std::max(lo, v0 - reach);
        hi = std::min(hi, v0 + reach);
      }
      g_l[6 * k + j] = lo * speed;
      g_u[6 * k + j] = hi * speed;
    }
  const int nt = num_targets();
  const double L = units_.per_m;
  for (int k = 1; k <= N_; ++k) {
    const int r0 = 6 * N_ + (k - 1) * rows_per_node_;
    // eq. (hbp_cons): the attacker's tip and base on the positive side, every target on the
    // non-positive side, at least target_margin from the plane.
    g_l[r0] = g_l[r0 + 1] = 0.0;
    g_u[r0] = g_u[r0 + 1] = kInf;
    for (int i = 0; i < nt; ++i) {
      g_l[r0 + 2 + i] = -kInf;
      g_u[r0 + 2 + i] = -settings_.target_margin * L;
    }
    // eq. (hbox_cons) as decided in docs/controller.md: [G_d^{-1} G_a p_j]_{y,z} in the box.
    for (int j = 0; j < 2; ++j)
      for (int c = 0; c < 2; ++c) {
        g_l[r0 + 2 + nt + 2 * j + c] = settings_.b_min[c] * L;
        g_u[r0 + 2 + nt + 2 * j + c] = settings_.b_max[c] * L;
      }
  }
  g_l[epigraph_] = g_l[epigraph_ + 1] = 0.0;
  g_u[epigraph_] = g_u[epigraph_ + 1] = kInf;
  // The torque rows (controller.torque_rows): the change of momentum from the measured
  // velocity that joint j's torque, less the bias it must hold, gives in the time up to the
  // step's middle plus the servo's lead. Open without the arm's inertia.
  const Vec6& tmax = m.dynamics.torque_max;
  for (int k = 0; torque_ && k < N_; ++k)
    for (int j = 0; j < 6; ++j) {
      const int r = first_torque_row() + 6 * k + j;
      if (!inertia_known_) {
        g_l[r] = -kInf;
        g_u[r] = kInf;
        continue;
      }
      const double reach = 1e3 * ((k + 0.5) * dt_ + settings_.servo_lead) / tmax[j];
      g_l[r] = std::min(0.0, -tmax[j] - torque_bias_[j]) * reach;
      g_u[r] = std::max(0.0, tmax[j] - torque_bias_[j]) * reach;
    }
}

void RhcProblem::set_inertia(const ArmInertia& in) {
  if (!torque_) return;  // no rows: nothing reads it
  inertia_known_ = in.known && in.mass.allFinite() && in.bias.allFinite();
  torque_bias_ = inertia_known_ ? in.bias : Vec6::Zero();
  torque_rows_.setZero();
  torque_off_.setZero();
  if (!inertia_known_) return;
  const ArmModel& m = scene_.defender.model;
  // Rows 1e3 M / torque_max per unit of speed; the measured velocity, within the speed limits
  // (so that holding it keeps every row), is the constant part.
  const Vec6 v0 = v0_.cwiseMax(-m.qdot_max).cwiseMin(m.qdot_max);
  for (int j = 0; j < 6; ++j) torque_rows_.row(j) = (1e3 / m.dynamics.torque_max[j]) * in.mass.row(j);
  torque_off_ = torque_rows_ * v0;
}

void RhcProblem::jacobian_structure(int* rows, int* cols) const {
  int e = 0;
  auto put = [&](int r, int c) {
    rows[e] = r;
    cols[e] = c;
    ++e;
  };
  for (int k = 0; k < N_; ++k)
    for (int j = 0; j < 6; ++j) {
      if (k > 0) put(6 * k + j, q_index(k, j));
      put(6 * k + j, q_index(k + 1, j));
    }
  const int nt = num_targets();
  for (int k = 1; k <= N_; ++k) {
    const int r0 = 6 * N_ + (k - 1) * rows_per_node_;
    const int s0 = first_slack() + (k - 1) * slacks_per_node_;
    for (int r = 0; r < rows_per_node_; ++r) {
      for (int j = 0; j < 6; ++j) put(r0 + r, q_index(k, j));
      if (r < 2 + nt) {
        put(r0 + r, s0 + r);
      } else {
        const int b = r - 2 - nt;
        put(r0 + r, s0 + 2 + nt + 2 * b);      // sigma_lo
        put(r0 + r, s0 + 2 + nt + 2 * b + 1);  // sigma_hi
      }
    }
  }
  for (int r = epigraph_; r < epigraph_ + 2; ++r) {
    for (int j = 0; j < 6; ++j) put(r, q_index(N_, j));
    put(r, s_index());
  }
  for (int k = 0; torque_ && k < N_; ++k)
    for (int j = 0; j < 6; ++j) {
      const int r = first_torque_row() + 6 * k + j;
      if (k > 0)
        for (int i = 0; i < 6; ++i) put(r, q_index(k, i));
      for (int i = 0; i < 6; ++i) put(r, q_index(k + 1, i));
    }
}

bool RhcProblem::cost(const double* x, double* f) {
  if (!update(x)) return false;
  const RhcCostTerms t = terms(x, false);
  *f = settings_.gamma1 * t.epigraph + settings_.gamma2 * t.phi2 + settings_.gamma3 * t.phi3 +
       settings_.gamma4 * t.effort + settings_.gamma_meet * t.meet +
       settings_.gamma_orient * t.orient + settings_.gamma_rate * t.rate;
  for (int i = first_slack(); i < n_; ++i) *f += slack_price(i) * x[i];
  return true;
}

RhcCostTerms RhcProblem::terms(const double* x, bool phi3_always) {
  RhcCostTerms t;
  if (!update(x)) {
    t.phi3 = std::numeric_limits<double>::infinity();
  }
  const ArmFrames& fN = nodes_[N_].frames;
  // phi1, eq. (phi1): |z_d^T (tip_a - base_a)| at t_f.
  const Vec3 zd = fN.frames[kJoints].linear().col(2);
  t.phi1 = units_.per_m * std::abs(zd.dot(att_tip_[N_] - att_base_[N_]));
  t.epigraph = x[s_index()];
  // phi2, eq. (phi2), absolute values dropped: h_bp >= 0 at both ends (eq. hbp_cons). At t_f
  // (the paper), or averaged over nodes 1..N with controller.phi2_running.
  for (int k = 1; k <= N_; ++k)
    if (const double w = phi2_weight(k); w != 0.0)
      t.phi2 += w * (axis_row(nodes_[k].frames, 0, att_tip_[k], nullptr) +
                     axis_row(nodes_[k].frames, 0, att_base_[k], nullptr));
  if (meets())
    for (int k = 1; k <= N_; ++k) t.meet += meet_node(k, nullptr) / N_;
  if (orients())
    for (int k = 1; k <= N_; ++k) t.orient += orient_node(k, nullptr) / N_;
  const double dtu = dt_ * units_.per_s;
  if (std::isfinite(t.phi3)) {
    // Running cost, right Riemann sum over nodes 1..N (node 0 is fixed by the measurement).
    if (settings_.phi3 != Phi3Kind::kBase) {  // controller.phi3 beyond the paper (rhc_phi3.cpp)
      if (settings_.gamma3 != 0.0 || phi3_always)
        for (int k = 1; k <= N_; ++k) t.phi3 += dtu * phi3_node(k, nullptr, nullptr);
    } else if (settings_.gamma3 != 0.0) {
      for (int k = 1; k <= N_; ++k)
        t.phi3 += dtu * (nodes_[k].pix.squaredNorm() + nodes_[k].barrier);
    } else if (phi3_always) {
      for (int k = 1; k <= N_; ++k) t.phi3 += dtu * phi3_integrand(k);
    }
  }
  // Effort: int ||u_d||^2 is exact for piecewise-constant u_d.
  const double c = units_.per_rad / (dt_ * units_.per_s);
  for (int k = 0; k < N_; ++k) t.effort += dtu * (c * (q_at(x, k + 1) - q_at(x, k))).squaredNorm();
  // The command rate: the first step's speed (q[1] - q[0]) / T_disc against the one executed.
  t.rate = dtu * (c * (q_at(x, 1) - q0_ - dt_ * u_applied_)).squaredNorm();
  for (int i = first_slack(); i < n_; ++i) t.slack += x[i];
  return t;
}

bool RhcProblem::cost_gradient(const double* x, double* grad) {
  if (!update(x)) return false;
  std::fill(grad, grad + n_, 0.0);
  const ControllerSettings& s = settings_;
  const double dtu = dt_ * units_.per_s;
  const double c = units_.per_rad / (dt_ * units_.per_s);
  // gamma4 int ||u||^2: d/dq[k] of dtu c^2 (||q[k]-q[k-1]||^2 + ||q[k+1]-q[k]||^2).
  for (int k = 1; k <= N_; ++k) {
    Vec6 g = 2.0 * dtu * c * c * (q_at(x, k) - q_at(x, k - 1));
    if (k < N_) g -= 2.0 * dtu * c * c * (q_at(x, k + 1) - q_at(x, k));
    g *= s.gamma4;
    // gamma_rate T_disc ||u_0 - u_applied||^2 curves q[1] only (q[0] is the measurement).
    if (k == 1) g += s.gamma_rate * 2.0 * dtu * c * c * (q_at(x, 1) - q0_ - dt_ * u_applied_);
    // gamma3 phi3 at node k: dtu * 2 pix^T dpix.
    // (+ the barrier's gradient below the depth eps).
    if (s.phi3 != Phi3Kind::kBase) {  // controller.phi3 beyond the paper (rhc_phi3.cpp)
      if (s.gamma3 != 0.0) {
        Vec6 g3;
        phi3_node(k, &g3, nullptr);
        g += s.gamma3 * dtu * g3;
      }
    } else {
      g += s.gamma3 * dtu *
           (2.0 * (nodes_[k].pix.transpose() * nodes_[k].dpix).transpose() + nodes_[k].dbarrier);
    }
    Eigen::Map<Vec6>(grad + q_index(k, 0)) += g;
  }
  // gamma2 phi2 at t_f (or at every node, phi2_running).
  for (int k = 1; k <= N_; ++k) {
    const double w = phi2_weight(k);
    if (w == 0.0) continue;
    Vec6 gt, gb;
    axis_row(nodes_[k].frames, 0, att_tip_[k], &gt);
    axis_row(nodes_[k].frames, 0, att_base_[k], &gb);
    Eigen::Map<Vec6>(grad + q_index(k, 0)) += s.gamma2 * w * (gt + gb);
  }
  // gamma_meet times the node mean of the meeting distance (parry formulation).
  if (meets())
    for (int k = 1; k <= N_; ++k) {
      Vec6 gm;
      meet_node(k, &gm);
      Eigen::Map<Vec6>(grad + q_index(k, 0)) += (s.gamma_meet / N_) * gm;
    }
  if (orients())
    for (int k = 1; k <= N_; ++k) {
      Vec6 go;
      orient_node(k, &go);
      Eigen::Map<Vec6>(grad + q_index(k, 0)) += (s.gamma_orient / N_) * go;
    }
  // gamma1 phi1 through its epigraph variable.
  grad[s_index()] = s.gamma1;
  for (int i = first_slack(); i < n_; ++i) grad[i] = slack_price(i);
  return true;
}

bool RhcProblem::constraints(const double* x, double* g) {
  const bool ok = update(x);
  const double c = units_.per_rad / (dt_ * units_.per_s);
  for (int k = 0; k < N_; ++k)
    Eigen::Map<Vec6>(g + 6 * k) = c * (q_at(x, k + 1) - q_at(x, k));
  const int nt = num_targets();
  for (int k = 1; k <= N_; ++k) {
    const ArmFrames& f = nodes_[k].frames;
    const int r0 = 6 * N_ + (k - 1) * rows_per_node_;
    const double* sl = x + first_slack() + (k - 1) * slacks_per_node_;
    // eq. (hbp_cons), with slacks (zero outside slack mode).
    g[r0] = axis_row(f, 0, att_tip_[k], nullptr) + sl[0];
    g[r0 + 1] = axis_row(f, 0, att_base_[k], nullptr) + sl[1];
    for (int i = 0; i < nt; ++i) g[r0 + 2 + i] = axis_row(f, 0, scene_.targets[i], nullptr) - sl[2 + i];
    // eq. (hbox_cons): y_d and z_d coordinates of the attacker's tip and base.
    const Vec3* ends[2] = {&att_tip_[k], &att_base_[k]};
    for (int j = 0; j < 2; ++j)
      for (int a = 0; a < 2; ++a) {
        const int b = 2 * j + a;
        g[r0 + 2 + nt + b] = axis_row(f, 1 + a, *ends[j], nullptr) + sl[2 + nt + 2 * b] -
                             sl[2 + nt + 2 * b + 1];
      }
  }
  // phi1 epigraph: s >= v and s >= -v, v = z_d^T (tip_a - base_a) at t_f, mm.
  const Vec3 zd = nodes_[N_].frames.frames[kJoints].linear().col(2);
  const double v = units_.per_m * zd.dot(att_tip_[N_] - att_base_[N_]);
  g[epigraph_] = x[s_index()] - v;
  g[epigraph_ + 1] = x[s_index()] + v;
  for (int k = 0; torque_ && k < N_; ++k)
    Eigen::Map<Vec6>(g + first_torque_row() + 6 * k) =
        torque_rows_ * ((q_at(x, k + 1) - q_at(x, k)) / dt_) - torque_off_;
  return ok;
}

bool RhcProblem::jacobian_values(const double* x, double* values) {
  const bool ok = update(x);
  int e = 0;
  const double c = units_.per_rad / (dt_ * units_.per_s);
  for (int k = 0; k < N_; ++k)
    for (int j = 0; j < 6; ++j) {
      if (k > 0) values[e++] = -c;
      values[e++] = c;
    }
  const int nt = num_targets();
  Vec6 gr;
  for (int k = 1; k <= N_; ++k) {
    const ArmFrames& f = nodes_[k].frames;
    auto row = [&](int axis, const Vec3& p, double s_lo, double s_hi, bool two) {
      axis_row(f, axis, p, &gr);
      for (int j = 0; j < 6; ++j) values[e++] = gr[j];
      values[e++] = s_lo;
      if (two) values[e++] = s_hi;
    };
    row(0, att_tip_[k], 1.0, 0.0, false);
    row(0, att_base_[k], 1.0, 0.0, false);
    for (int i = 0; i < nt; ++i) row(0, scene_.targets[i], -1.0, 0.0, false);
    const Vec3* ends[2] = {&att_tip_[k], &att_base_[k]};
    for (int j = 0; j < 2; ++j)
      for (int a = 0; a < 2; ++a) row(1 + a, *ends[j], 1.0, -1.0, true);
  }
  // d v / d theta_i = (z_i x z_d) . d = z_i . (z_d x d).
  const ArmFrames& fN = nodes_[N_].frames;
  const Vec3 zd = fN.frames[kJoints].linear().col(2);
  const Vec3 zxd = zd.cross(att_tip_[N_] - att_base_[N_]);
  Vec6 dv;
  for (int i = 1; i <= kJoints; ++i) dv[i - 1] = units_.per_m * fN.axis(i).dot(zxd);
  for (int sgn : {-1, 1}) {
    for (int j = 0; j < 6; ++j) values[e++] = sgn * dv[j];
    values[e++] = 1.0;
  }
  for (int k = 0; torque_ && k < N_; ++k)
    for (int j = 0; j < 6; ++j) {
      if (k > 0)
        for (int i = 0; i < 6; ++i) values[e++] = -torque_rows_(j, i) / dt_;
      for (int i = 0; i < 6; ++i) values[e++] = torque_rows_(j, i) / dt_;
    }
  return ok;
}

double RhcProblem::max_violation(const double* x) {
  std::vector<double>&g = sg_, &gl = sgl_, &gu = sgu_, &xl = sxl_, &xu = sxu_;
  const bool was = slack_;
  slack_ = false;
  bounds(xl.data(), xu.data(), gl.data(), gu.data());
  slack_ = was;
  // Evaluate the rows without the slacks: the hard problem's violation.
  std::vector<double>& x0 = sx_;
  std::copy(x, x + n_, x0.begin());
  std::fill(x0.begin() + first_slack(), x0.end(), 0.0);
  constraints(x0.data(), g.data());
  double v = 0.0;
  for (int i = 0; i < m_; ++i) v = std::max({v, gl[i] - g[i], g[i] - gu[i]});
  for (int i = 0; i < 6 * N_; ++i)
    v = std::max({v, xl[i] - x[i], x[i] - xu[i]});
  return v;
}

void RhcProblem::x_from_commands(const std::vector<Vec6>& u, double* x) {
  const ArmModel& m = scene_.defender.model;
  std::vector<double>&g = sg_, &gl = sgl_, &gu = sgu_, &xl = sxl_, &xu = sxu_;
  bounds(xl.data(), xu.data(), gl.data(), gu.data());
  // Each command clamped to its speed row (the speed limits, and the parry formulation's funnel).
  const double speed = units_.per_rad / units_.per_s;
  Vec6 q = q0_;
  for (int k = 0; k < N_; ++k) {
    Vec6 uk = k < static_cast<int>(u.size()) ? u[k] : Vec6::Zero();
    for (int j = 0; j < 6; ++j) {
      const double lo = gl[6 * k + j] / speed, hi = gu[6 * k + j] / speed;
      double v = std::isfinite(uk[j]) ? std::clamp(uk[j], lo, hi) : std::clamp(0.0, lo, hi);
      const double next = std::clamp(q[j] + dt_ * v, -m.q_max[j], m.q_max[j]);
      q[j] = next;
    }
    Eigen::Map<Vec6>(x + q_index(k + 1, 0)) = q;
  }
  std::fill(x + s_index(), x + n_, 0.0);
  // Evaluate rows with zero slacks and choose s and the slacks so that every row holds.
  constraints(x, g.data());
  const double v = g[epigraph_ + 1] - x[s_index()];  // g = s + v with s = 0
  x[s_index()] = std::abs(v) + 1.0;            // strictly inside the epigraph
  if (!slack_) return;
  const int nt = num_targets();
  for (int k = 1; k <= N_; ++k) {
    const int r0 = 6 * N_ + (k - 1) * rows_per_node_;
    double* sl = x + first_slack() + (k - 1) * slacks_per_node_;
    // A violated row gets the slack that puts it 1 mm inside; a satisfied row none.
    for (int r = 0; r < 2; ++r) sl[r] = g[r0 + r] < 0.0 ? 1.0 - g[r0 + r] : 0.0;
    for (int i = 0; i < nt; ++i) sl[2 + i] = g[r0 + 2 + i] > 0.0 ? g[r0 + 2 + i] + 1.0 : 0.0;
    for (int b = 0; b < 4; ++b) {
      const double h = g[r0 + 2 + nt + b], lo = gl[r0 + 2 + nt + b], hi = gu[r0 + 2 + nt + b];
      sl[2 + nt + 2 * b] = h < lo ? lo - h + 1.0 : 0.0;
      sl[2 + nt + 2 * b + 1] = h > hi ? h - hi + 1.0 : 0.0;
    }
  }
}

void RhcProblem::commands_from_x(const double* x, std::vector<Vec6>* u) const {
  u->resize(N_);
  for (int k = 0; k < N_; ++k) (*u)[k] = (q_at(x, k + 1) - q_at(x, k)) / dt_;
}

double RhcProblem::phi3_integrand(int k) const {
  const CameraPoint cp = to_camera(scene_, nodes_[k].frames, att_base_[k]);
  const SoftDepth sd = soft_depth(cp.p_cam.z(), depth_eps(scene_.camera), scene_.camera.focal_px());
  return soft_project(scene_.camera, cp.p_cam, sd, nullptr).squaredNorm() + sd.b;
}

double RhcProblem::meet_node(int k, Vec6* grad, double c, AxisHessianSum* rows,
                             Eigen::Matrix<double, 6, 6>* gn) const {
  // ||P - (o_d + z_f a_2)||^2 = h_0^2 + h_1^2 + (h_2 - z_f)^2 with h_c = a_c . (P - o_d) in the
  // sword frame (orthonormal), P the attacker's foible, z_f the forte (mm). Each h_c is an axis
  // row, so its derivatives are axis_row's and its curvature an axis Hessian.
  const ArmFrames& f = nodes_[k].frames;
  const Vec3& P = att_foible_[k];
  const double zf = settings_.parry_forte * units_.per_m;
  double v = 0.0;
  if (grad) grad->setZero();
  for (int a = 0; a < 3; ++a) {
    Vec6 g;
    const double r = axis_row(f, a, P, (grad || gn) ? &g : nullptr) - (a == 2 ? zf : 0.0);
    v += r * r;
    if (grad) *grad += 2.0 * r * g;
    if (rows) rows->add(c * 2.0 * r, f.frames[kJoints].linear().col(a), P, true);
    if (gn) *gn += c * 2.0 * g * g.transpose();
  }
  return v;
}

double RhcProblem::orient_node(int k, Vec6* grad, double c, AxisHessianSum* rows,
                               Eigen::Matrix<double, 6, 6>* gn) const {
  // r = z_d . v for a fixed direction v: d r / d theta_i = (z_i x z_d) . v = z_i . (z_d x v).
  const ArmFrames& f = nodes_[k].frames;
  const Vec3 a = f.frames[kJoints].linear().col(2), &v = att_heading_[k];
  const double r = a.dot(v);
  Vec6 g;
  for (int i = 1; i <= kJoints; ++i) g[i - 1] = f.axis(i).dot(a.cross(v));
  if (grad) *grad = 2.0 * r * g;
  if (rows) rows->add(c * 2.0 * r, a, v, false);
  if (gn) *gn += c * 2.0 * g * g.transpose();
  return r * r;
}

Vec2 RhcProblem::base_pixels(const double* x, int k) {
  update(x);
  if (settings_.gamma3 != 0.0) return nodes_[k].pix;
  // Not kept by update() when phi3 is off: projected here.
  const CameraPoint cp = to_camera(scene_, nodes_[k].frames, att_base_[k]);
  return soft_project(scene_.camera, cp.p_cam,
                      soft_depth(cp.p_cam.z(), depth_eps(scene_.camera), scene_.camera.focal_px()),
                      nullptr);
}

}  // namespace engarde

namespace engarde {

Eigen::Matrix<double, 6, 6> RhcProblem::axis_hessian(const ArmFrames& f, int link,
                                                     const AxisHessianSum& sum) const {
  // One term, a . w with w = p - o_i (point) or p (direction): d/d theta_i = z_i . (a x w).
  // Differentiating again by theta_l: a turns (d a = z_l x a); for l < i, z_i turns
  // (d z_i = z_l x z_i) and o_i moves (d o_i = z_l x (o_i - o_l)); joints beyond i move
  // neither. So, with M = a w^T,
  //   H_il = z_i . ((z_l x a) x w) + [l < i] ((z_l x z_i) . (a x w) - z_i . (a x (z_l x (o_i - o_l))))
  //        = z_i^T M z_l - (z_i . z_l) tr M + [l < i] (z_l^T M z_i - z_i^T M z_l
  //          - z_i . (a x (z_l x (o_i - o_l))))
  // (vector triple product and Binet-Cauchy), linear in M and in a: a weighted sum of terms is
  // the same expression with M_i = P - abar o_i^T and abar (AxisHessianSum).
  Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
  for (int i = 1; i <= link; ++i) {
    const Vec3 zi = f.axis(i), oi = f.origin(i);
    const Mat3 Mi = sum.P - sum.abar * oi.transpose();
    const double tr = Mi.trace();
    const Vec3 Mt_zi = Mi.transpose() * zi, M_zi = Mi * zi;
    for (int l = 1; l <= link; ++l) {
      const Vec3 zl = f.axis(l);
      const double zMz = Mt_zi.dot(zl);
      double h = zMz - zi.dot(zl) * tr;
      if (l < i) h += zl.dot(M_zi) - zMz - zi.dot(sum.abar.cross(zl.cross(oi - f.origin(l))));
      H(i - 1, l - 1) = h;
    }
  }
  return H;
}

void RhcProblem::hessian_structure(int* rows, int* cols) const {
  int e = 0;
  for (int k = 1; k <= N_; ++k) {
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c <= r; ++c) {
        rows[e] = q_index(k, r);
        cols[e] = q_index(k, c);
        ++e;
      }
    if (k < N_)
      for (int j = 0; j < 6; ++j) {
        rows[e] = q_index(k + 1, j);
        cols[e] = q_index(k, j);
        ++e;
      }
  }
}

bool RhcProblem::lagrangian_hessian(const double* x, double obj_factor, const double* lambda,
                                    double* values) {
  if (!update(x)) return false;
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  const ControllerSettings& s = settings_;
  const double L = units_.per_m;
  const double dtu = dt_ * units_.per_s;
  const double c = units_.per_rad / (dt_ * units_.per_s);
  const double e2 = obj_factor * s.gamma4 * 2.0 * dtu * c * c;  // effort curvature per node pair
  const int nt = num_targets();
  int e = 0;
  for (int k = 1; k <= N_; ++k) {
    const ArmFrames& f = nodes_[k].frames;
    const Mat3 Rd = f.frames[kJoints].linear();
    Mat6 H = Mat6::Zero();
    // Effort: ||q[k]-q[k-1]||^2 and ||q[k+1]-q[k]||^2 both curve q[k].
    H.diagonal().setConstant(k < N_ ? 2.0 * e2 : e2);
    if (k == 1) H.diagonal().array() += obj_factor * s.gamma_rate * 2.0 * dtu * c * c;  // the command rate
    if (s.phi3 != Phi3Kind::kBase && s.gamma3 != 0.0 && obj_factor != 0.0) {
      // controller.phi3 beyond the paper (rhc_phi3.cpp).
      Mat6 Hphi3;
      phi3_node(k, nullptr, &Hphi3);
      H += obj_factor * s.gamma3 * dtu * Hphi3;
    }
    // phi3, eq. (phi3): ||pix||^2 = 2 dpix^T dpix + 2 sum_m pix_m d^2 pix_m.
    if (s.phi3 == Phi3Kind::kBase && s.gamma3 != 0.0 && obj_factor != 0.0) {
      const CameraPoint cp = to_camera(scene_, f, att_base_[k]);
      const Pose Gc = scene_.camera_pose(f);
      const SoftDepth sd =
          soft_depth(cp.p_cam.z(), depth_eps(scene_.camera), scene_.camera.focal_px());
      Mat23 JP;
      Mat3 HP[2];  // the (continued) projection's curvature, fp * p_m / z_e
      soft_project(scene_.camera, cp.p_cam, sd, &JP, HP);
      Mat6 Hpix[2];
      for (int m = 0; m < 2; ++m) {
        AxisHessianSum cam;
        for (int r = 0; r < 3; ++r) cam.add(JP(m, r), Gc.linear().col(r), att_base_[k], true);
        Hpix[m] = axis_hessian(f, 3, cam);
      }
      for (int m = 0; m < 2; ++m) Hpix[m] += cp.d_qd.transpose() * HP[m] * cp.d_qd;
      Mat6 Hphi3 = 2.0 * (nodes_[k].dpix.transpose() * nodes_[k].dpix +
                          nodes_[k].pix[0] * Hpix[0] + nodes_[k].pix[1] * Hpix[1]);
      if (sd.db != 0.0) {
        // The barrier: B'' dz dz^T + B' d^2 z, the depth's own Hessian as an axis Hessian.
        AxisHessianSum depth;
        depth.add(sd.db, Gc.linear().col(2), att_base_[k], true);
        const Vec6 dz = cp.d_qd.row(2).transpose();
        Hphi3 += sd.ddb * dz * dz.transpose() + axis_hessian(f, 3, depth);
      }
      H += obj_factor * s.gamma3 * dtu * Hphi3;
    }
    // Every other term is an axis of the defender's sword frame against a point or direction,
    // summed into one evaluation (in m; scaled by L at the end).
    AxisHessianSum rows;
    // phi2: gamma2 w_k (h_bp(tip) + h_bp(base)), w_k = 1 at t_f only, or 1/N everywhere.
    if (const double w = phi2_weight(k); w != 0.0 && obj_factor != 0.0 && s.gamma2 != 0.0) {
      rows.add(obj_factor * s.gamma2 * w, Rd.col(0), att_tip_[k], true);
      rows.add(obj_factor * s.gamma2 * w, Rd.col(0), att_base_[k], true);
    }
    // The meeting term (parry formulation): its axis terms join the sum, in mm per m.
    if (meets() && obj_factor != 0.0) {
      Mat6 gn = Mat6::Zero();
      meet_node(k, nullptr, obj_factor * s.gamma_meet / N_, &rows, &gn);
      H += gn;
    }
    // The orientation term: a direction row, unitless, so its axis terms are divided by L
    // before the sum is scaled by L.
    if (orients() && obj_factor != 0.0) {
      Mat6 gn = Mat6::Zero();
      orient_node(k, nullptr, obj_factor * s.gamma_orient / N_ / L, &rows, &gn);
      H += gn * L;
    }
    // Constraint rows at node k (eqs. hbp_cons, hbox_cons).
    const int r0 = 6 * N_ + (k - 1) * rows_per_node_;
    rows.add(lambda[r0], Rd.col(0), att_tip_[k], true);
    rows.add(lambda[r0 + 1], Rd.col(0), att_base_[k], true);
    for (int i = 0; i < nt; ++i) rows.add(lambda[r0 + 2 + i], Rd.col(0), scene_.targets[i], true);
    const Vec3* ends[2] = {&att_tip_[k], &att_base_[k]};
    for (int j = 0; j < 2; ++j)
      for (int a = 0; a < 2; ++a)
        rows.add(lambda[r0 + 2 + nt + 2 * j + a], Rd.col(1 + a), *ends[j], true);
    // phi1 epigraph rows s -+ v, v = z_d . (tip_a - base_a).
    if (k == N_)
      rows.add(lambda[epigraph_ + 1] - lambda[epigraph_], Rd.col(2), att_tip_[k] - att_base_[k], false);
    H += L * axis_hessian(f, 6, rows);
    // Lower triangle; the analytic blocks are symmetric up to rounding, so average.
    for (int r = 0; r < 6; ++r)
      for (int cc = 0; cc <= r; ++cc) values[e++] = 0.5 * (H(r, cc) + H(cc, r));
    if (k < N_)
      for (int j = 0; j < 6; ++j) values[e++] = -e2;
  }
  return true;
}

}  // namespace engarde
