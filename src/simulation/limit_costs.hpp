#pragma once
/// @file limit_costs.hpp
/// @brief The physical limit's two least-squares costs (physical_limit.cpp): the closest the
/// defender's blade can come to the attacker's over the joint-by-joint box (BladeGapCost) and
/// over the coupled bound (CoupledGapCost). Internal to the library; here so that a test checks
/// their Jacobians against finite differences.
#include <ceres/ceres.h>

#include "engarde/model/arm.hpp"
#include "engarde/simulation/contact.hpp"

namespace engarde::limit_costs {

constexpr int kFree = 5;  // joints 1-5 move the blade; joint 6 spins it on its own axis

// The distance between a point of the defender's blade and a point of the attacker's:
// r(q, s, w) = (base_d + s (tip_d - base_d))(q) - (base_a + w (tip_a - base_a)).
// Minimising |r|^2 over q in the box and s, w in [0, 1] is the closest the blades can come: a
// smooth bound-constrained least-squares problem although the segment distance itself is not.
class BladeGapCost final : public ceres::SizedCostFunction<3, kFree + 2> {
 public:
  BladeGapCost(const Arm& defender, const BladeSegment& attacker, const double& q6)
      : arm_(defender), att_(attacker), q6_(q6) {}
  bool Evaluate(double const* const* x, double* r, double** jac) const override {
    Vec6 q;
    for (int i = 0; i < kFree; ++i) q[i] = x[0][i];
    q[5] = q6_;
    const double s = x[0][kFree], w = x[0][kFree + 1];
    const SwordPoints p = sword_points(arm_, q);
    const Vec3 pd = p.base + s * (p.tip - p.base);
    const Vec3 pa = att_.base + w * (att_.tip - att_.base);
    Eigen::Map<Vec3> residual(r);
    residual = pd - pa;
    if (jac && jac[0]) {
      Eigen::Map<Eigen::Matrix<double, 3, kFree + 2, Eigen::RowMajor>> J(jac[0]);
      J.leftCols<kFree>() = ((1 - s) * p.d_base + s * p.d_tip).leftCols<kFree>();
      J.col(kFree) = p.tip - p.base;
      J.col(kFree + 1) = -(att_.tip - att_.base);
    }
    return true;
  }

 private:
  const Arm& arm_;
  const BladeSegment& att_;
  const double& q6_;
};

// f(t) over the coupled bound (CoupledBound, physical_limit.hpp): q = q0 + M0^-1 p with p within its reach (the
// variables' bounds), the same blade gap as BladeGapCost, and the joint-by-joint box (its joint
// limits included) as a penalty, kBoxPenalty m per rad outside it. The closest approach found
// then lies in the coupled bound and about in the box: the pose the two bounds allow together.
// Ceres takes bounds on variables only, and the box is not one in p; a pose that leaves the box
// a little and comes closer only makes f(t) smaller, which keeps it a bound.
constexpr double kBoxPenalty = 2.0;

class CoupledGapCost final : public ceres::SizedCostFunction<3 + kFree, kJoints + 2> {
 public:
  CoupledGapCost(const Arm& defender, const BladeSegment& attacker, const Vec6& q0,
                 const Mat6& m0_inv, const Vec6& lo, const Vec6& hi)
      : arm_(defender), att_(attacker), q0_(q0), m0_inv_(m0_inv), lo_(lo), hi_(hi) {}
  bool Evaluate(double const* const* x, double* r, double** jac) const override {
    const Vec6 q = q0_ + m0_inv_ * Eigen::Map<const Vec6>(x[0]);
    const double s = x[0][kJoints], w = x[0][kJoints + 1];
    const SwordPoints p = sword_points(arm_, q);
    Eigen::Map<Vec3> gap(r);
    gap = p.base + s * (p.tip - p.base) - (att_.base + w * (att_.tip - att_.base));
    Vec6 side = Vec6::Zero();  // +1 above the box, -1 below, per joint
    for (int i = 0; i < kFree; ++i) {
      const double above = q[i] - hi_[i], below = lo_[i] - q[i];
      r[3 + i] = above > 0 ? kBoxPenalty * above : below > 0 ? -kBoxPenalty * below : 0.0;
      side[i] = above > 0 ? 1.0 : below > 0 ? -1.0 : 0.0;
    }
    if (jac && jac[0]) {
      Eigen::Map<Eigen::Matrix<double, 3 + kFree, kJoints + 2, Eigen::RowMajor>> J(jac[0]);
      J.setZero();
      J.topLeftCorner<3, kJoints>() = ((1 - s) * p.d_base + s * p.d_tip) * m0_inv_;
      J.block<3, 1>(0, kJoints) = p.tip - p.base;
      J.block<3, 1>(0, kJoints + 1) = -(att_.tip - att_.base);
      for (int i = 0; i < kFree; ++i)
        if (side[i] != 0.0) J.block<1, kJoints>(3 + i, 0) = kBoxPenalty * m0_inv_.row(i);
    }
    return true;
  }

 private:
  const Arm& arm_;
  const BladeSegment& att_;
  const Vec6& q0_;
  const Mat6& m0_inv_;
  const Vec6& lo_;
  const Vec6& hi_;
};

}  // namespace engarde::limit_costs
