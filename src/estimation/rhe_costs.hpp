#pragma once
// Internal to the RHE (rhe_problem.cpp builds the problem from them, rhe.cpp solves it): the
// Ceres cost functions of the RHE (docs/estimator.md).
// Units: angles rad, velocities rad/s, time in the cost's unit (ms) inside the weights.
#include <ceres/ceres.h>

#include <cmath>

#include "observation.hpp"

namespace engarde::rhe_detail {

using estimation_detail::FrameModel;
using estimation_detail::StoredFrame;
using Mat66R = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;
using Vec6CMap = Eigen::Map<const Vec6>;
using Vector12 = Eigen::Matrix<double, 12, 1>;
using Matrix12 = Eigen::Matrix<double, 12, 12>;

// One frame of the window as the cost sees it; refilled by load_window, read by FrameCost.
struct Slot {
  bool active = false;
  double dt = 0.0;      // tau_k - (t - T_obs), s
  double sqrt_w = 0.0;  // sqrt(h lambda_k), sqrt(ms)
  const StoredFrame* frame = nullptr;
};

// What every cost function needs, fixed at construction.
struct Shared {
  const Scene* scene = nullptr;
  const estimation_detail::SwordKinematics* kin = nullptr;
  double sqrt_penalty = 0.0;  // sqrt(penalty_weight)
  double eps_min = 0.05;      // m
  double z_floor = 0.025;     // m, projection floor (observation.hpp)
  // Robust loss rho(s) on a point's squared pixel error s (px^2); null: rho(s) = s (eq. (rhe)).
  const ceres::LossFunction* loss = nullptr;
  // Arrival formulation: each point's pixel error times its confidence (observation.hpp,
  // point_weights), so its noise is sigma / confidence; false: every point weighs 1 (eq. (rhe)).
  bool weigh_confidence = false;
};

// The robust loss as a residual: for a point's pixel error e (px), s = |e|^2, the residual
// g(s) e with g = sqrt(rho(s) / s) has |g e|^2 = rho(s), so the cost is exactly sum rho and its
// gradient exact; Gauss-Newton on g e is Ceres' own approximation up to its curvature correction.
// Writes g e and d(g e)/d e = g I + 2 g'(s) e e^T. Without a loss, g = 1.
inline void robust_error(const ceres::LossFunction* loss, const Vec2& e, Vec2* r, Eigen::Matrix2d* dr) {
  if (!loss) {
    *r = e;
    *dr = Eigen::Matrix2d::Identity();
    return;
  }
  const double s = e.squaredNorm();
  double rho[3];
  loss->Evaluate(s, rho);
  double g, dg;
  if (s < 1e-6) {  // below 1e-3 px: rho(s) = s + rho''(0) s^2 / 2 + ..., g = 1 + rho''(0) s / 4
    // + O(s^2) (the closed form cancels: rho is a log or a square root of nearly s)
    g = 1.0 + 0.25 * rho[2] * s;
    dg = 0.25 * rho[2];
  } else {
    g = std::sqrt(rho[0] / s);
    dg = (rho[1] * s - rho[0]) / (2.0 * g * s * s);
  }
  *r = g * e;
  *dr = g * Eigen::Matrix2d::Identity() + 2.0 * dg * e * e.transpose();
}

// The robust cost rho(|e|^2) of one point (|e|^2 without a loss).
inline double robust_cost(const ceres::LossFunction* loss, const Vec2& e) {
  const double s = e.squaredNorm();
  if (!loss) return s;
  double rho[3];
  loss->Evaluate(s, rho);
  return rho[0];
}

// Residuals of one frame (eq. (rhe) integrand at tau_k), Theta_a(tau_k) = xi + dt u_a:
//   r[0:2] = sqrt(h lambda_k) g(|c_t e_t|^2) c_t e_t,  e_t = q^_t - p^_t,
//   r[2:4] = same for the base (zero if not seen),
//   r[4], r[5] = sqrt(mu) max(0, eps_min - [q_j]_z) for tip and base seen (depth constraint);
// g = 1 without a robust loss (robust_error), c_j = 1 without confidence weights (else the
// point's confidence, so the loss sees the error in units of the point's own noise).
class FrameCost final : public ceres::SizedCostFunction<6, 6, 6> {
 public:
  FrameCost(const Shared* shared, const Slot* slot) : sh_(shared), slot_(slot) {}

  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    Eigen::Map<Vec6> r(residuals);
    r.setZero();
    Mat66R J = Mat66R::Zero();  // d r / d Theta_a
    if (slot_->active) {
      const Vec6 qa = Vec6CMap(p[0]) + slot_->dt * Vec6CMap(p[1]);
      FrameModel m;
      const bool want_j = jacobians && (jacobians[0] || jacobians[1]);
      estimation_detail::model_frame(*sh_->scene, *sh_->kin, *slot_->frame, qa, sh_->z_floor,
                                     want_j, &m);
      const SwordPixels& obs = slot_->frame->pixels;
      const double w = slot_->sqrt_w, mu = sh_->sqrt_penalty;
      const estimation_detail::PointWeights c = estimation_detail::point_weights(obs, sh_->weigh_confidence);
      Vec2 re;
      Eigen::Matrix2d dre;
      if (obs.tip_seen) {
        robust_error(sh_->loss, c.tip * (m.tip_px - obs.tip), &re, &dre);
        r.segment<2>(0) = w * re;
        if (want_j) J.block<2, 6>(0, 0) = (w * c.tip) * dre * m.tip_J;
        if (m.tip_cam.z() < sh_->eps_min) {
          r[4] = mu * (sh_->eps_min - m.tip_cam.z());
          J.row(4) = -mu * m.tip_dz;
        }
      }
      if (obs.base_seen) {
        robust_error(sh_->loss, c.base * (m.base_px - obs.base), &re, &dre);
        r.segment<2>(2) = w * re;
        if (want_j) J.block<2, 6>(2, 0) = (w * c.base) * dre * m.base_J;
        if (m.base_cam.z() < sh_->eps_min) {
          r[5] = mu * (sh_->eps_min - m.base_cam.z());
          J.row(5) = -mu * m.base_dz;
        }
      }
    }
    if (jacobians) {
      if (jacobians[0]) Eigen::Map<Mat66R>{jacobians[0]} = J;
      if (jacobians[1]) Eigen::Map<Mat66R>{jacobians[1]} = slot_->dt * J;
    }
    return true;
  }

 private:
  const Shared* sh_;
  const Slot* slot_;
};

// alpha1 integral of eq. (rhe) with constant u_a: alpha1 T_obs ||u_a||^2 in (px^2 ms) with u_a
// in rad/ms, i.e. r = sqrt(alpha1 T_obs[ms]) * time_unit * u_a[rad/s].
class VelocityCost final : public ceres::SizedCostFunction<6, 6> {
 public:
  explicit VelocityCost(double scale) : c_(scale) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    Eigen::Map<Vec6>{residuals} = c_ * Vec6CMap(p[0]);
    if (jacobians && jacobians[0]) Eigen::Map<Mat66R>{jacobians[0]} = c_ * Mat66R::Identity();
    return true;
  }

 private:
  double c_;
};

// Bounds of eq. (rhe): Theta_a(tau) in [-Theta_max, Theta_max] on the window and u_a in
// [-u_max, u_max]. Theta_a is linear in tau, so the angle bound holds on the whole window iff it
// holds at both ends, xi and xi + T_obs u_a. Each bound is a one-sided quadratic penalty
// r = sqrt(mu) * (distance outside the bound), zero inside: smooth (C1), and unable to move a
// minimiser that satisfies the bounds, even one on a bound (Example 1's u_3 = -u_max,3).
//   r[0:6] start angles, r[6:12] end angles (rad), r[12:18] T_obs * u_a (rad).
// Ceres' own parameter bounds were tried first: its projected trust-region steps stall for
// tens of iterations when the optimum lies on a bound, so they are not used.
class BoundsCost final : public ceres::SizedCostFunction<18, 6, 6> {
 public:
  BoundsCost(const Shared* shared, const Vec6& q_max, const Vec6& u_max, double t_obs)
      : sh_(shared), q_max_(q_max), u_max_(u_max), t_obs_(t_obs) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    const Vec6CMap xi(p[0]), u(p[1]);
    const Vec6 q_end = xi + t_obs_ * u;
    Eigen::Map<Eigen::Matrix<double, 18, 1>> r(residuals);
    Eigen::Matrix<double, 18, 6, Eigen::RowMajor> Jx, Ju;
    Jx.setZero();
    Ju.setZero();
    const double mu = sh_->sqrt_penalty;
    // Writes the hinge of value v against [-lim, lim], scaled by s, into row `row`.
    auto hinge = [&](int row, double v, double lim, double s, double* dv) {
      const double over = v - lim, under = v + lim;
      r[row] = over > 0.0 ? mu * s * over : under < 0.0 ? mu * s * under : 0.0;
      *dv = (over > 0.0 || under < 0.0) ? mu * s : 0.0;
    };
    for (int i = 0; i < kJoints; ++i) {
      double d;
      hinge(i, xi[i], q_max_[i], 1.0, &d);
      Jx(i, i) = d;
      hinge(6 + i, q_end[i], q_max_[i], 1.0, &d);
      Jx(6 + i, i) = d;
      Ju(6 + i, i) = t_obs_ * d;
      hinge(12 + i, u[i], u_max_[i], t_obs_, &d);
      Ju(12 + i, i) = d;
    }
    if (jacobians) {
      if (jacobians[0]) Eigen::Map<Eigen::Matrix<double, 18, 6, Eigen::RowMajor>>{jacobians[0]} = Jx;
      if (jacobians[1]) Eigen::Map<Eigen::Matrix<double, 18, 6, Eigen::RowMajor>>{jacobians[1]} = Ju;
    }
    return true;
  }

 private:
  const Shared* sh_;
  Vec6 q_max_, u_max_;
  double t_obs_;
};

// The arrival cost of the window (arrival formulation): || S (x - xbar) ||^2 with x = (xi, u_a),
// xbar the previous estimate propagated to this window's start and S^T S its information in
// cost units (px^2 ms per rad^2, ...). Both are set per solve (ArrivalPrior).
struct ArrivalPrior {
  Vector12 mean = Vector12::Zero();
  Eigen::Matrix<double, 12, 12, Eigen::RowMajor> sqrt_info =
      Eigen::Matrix<double, 12, 12, Eigen::RowMajor>::Zero();
};

class ArrivalCost final : public ceres::SizedCostFunction<12, 6, 6> {
 public:
  explicit ArrivalCost(const ArrivalPrior* prior) : prior_(prior) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    Vector12 d;
    d << Vec6CMap(p[0]), Vec6CMap(p[1]);
    d -= prior_->mean;
    Eigen::Map<Vector12>{residuals} = prior_->sqrt_info * d;
    using J126 = Eigen::Matrix<double, 12, 6, Eigen::RowMajor>;
    if (jacobians) {
      if (jacobians[0]) Eigen::Map<J126>{jacobians[0]} = prior_->sqrt_info.leftCols<6>();
      if (jacobians[1]) Eigen::Map<J126>{jacobians[1]} = prior_->sqrt_info.rightCols<6>();
    }
    return true;
  }

 private:
  const ArrivalPrior* prior_;
};

}  // namespace engarde::rhe_detail
