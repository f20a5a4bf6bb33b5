#pragma once
// Internal to src/estimation: the RHE's state, shared by its two trades. rhe_problem.cpp
// assembles the Ceres problem of eq. (rhe) once and loads each window (frames, weights, arrival
// cost) into it; rhe.cpp keeps the frame buffer, solves, tests for divergence and keeps the
// solution and estimate.
#include <ceres/ceres.h>

#include <deque>
#include <limits>
#include <memory>
#include <vector>

#include "engarde/estimation/rhe.hpp"
#include "observation.hpp"
#include "rhe_costs.hpp"

namespace engarde {

struct RheEstimator::Impl {
  using ArrivalCost = rhe_detail::ArrivalCost;
  using ArrivalPrior = rhe_detail::ArrivalPrior;
  using BoundsCost = rhe_detail::BoundsCost;
  using FrameCost = rhe_detail::FrameCost;
  using Matrix12 = rhe_detail::Matrix12;
  using Shared = rhe_detail::Shared;
  using Slot = rhe_detail::Slot;
  using StoredFrame = estimation_detail::StoredFrame;
  using VelocityCost = rhe_detail::VelocityCost;

  Scene scene;
  RheOptions opt;
  estimation_detail::SwordKinematics kin;
  Shared shared;

  // Frame ring buffer, oldest at `head`.
  std::vector<StoredFrame> ring;
  int head = 0, count = 0;
  double newest = -std::numeric_limits<double>::infinity();
  estimation_detail::RejectCounts rejected;

  // Ceres problem, built once. Slots live in a deque so their addresses stay put when grown.
  std::deque<Slot> slots;
  std::vector<FrameCost*> frame_costs;  // owned by the problem
  VelocityCost* velocity_cost = nullptr;
  BoundsCost* bounds_cost = nullptr;
  ArrivalCost* arrival_cost = nullptr;  // arrival formulation only
  ArrivalPrior arrival;                 // the loaded window's arrival cost
  std::unique_ptr<ceres::LossFunction> loss;
  double xi[6] = {0}, u[6] = {0};       // parameter blocks
  ceres::Problem problem;
  ceres::Solver::Options solver_options;
  ceres::Solver::Summary solver_summary;

  // Last solution (or warm start) and estimate.
  bool have_solution = false;
  bool recovering = false;  // the last solve diverged: the next one also tries the prior
  double t0_sol = 0.0;
  Vec6 xi_sol = Vec6::Zero(), u_sol = Vec6::Zero();
  AttackerEstimate est;
  Matrix12 arrival_info = Matrix12::Zero();  // arrival.sqrt_info^T arrival.sqrt_info
  // Arrival formulation: the arrival information (cost units) the last solve used, at t0_sol,
  // and the end of its window; arrival_reset: the next arrival is the prior's information
  // around the current estimate (after a diverged update, as the EKF resets its covariance).
  Matrix12 info_sol = Matrix12::Zero();
  double t_sol = 0.0;
  bool arrival_reset = false;

  // Statistics of the loaded window.
  int window_frames_used = 0, window_both = 0;
  double window_t0 = 0.0;

  // Problem assembly (rhe_problem.cpp).
  /// Builds the Ceres problem: parameter blocks, the velocity, bounds and arrival costs, and
  /// one frame cost per slot of a window.
  Impl(const Scene& sc, const RheOptions& o);
  bool arrival_formulation() const { return opt.formulation == RheFormulation::kArrival; }
  // Quadrature weight of a frame, h in the cost's time unit (ms).
  double h_units() const { return opt.frame_period / opt.time_unit; }
  Matrix12 prior_info() const;
  void set_arrival(const Vector12& mean, const Matrix12& info);
  void build_arrival(double t0);
  void grow_slots(int n);
  const StoredFrame& frame(int i) const { return ring[(head + i) % opt.capacity]; }
  int load_window(double t);
  double rms_px(const Vec6& x, const Vec6& v, int* points, double* robust = nullptr) const;
  template <typename F>
  void for_each_block(const RheEstimator::Vector12& x, bool want_jacobians, F&& f) const;

  // Solve and bookkeeping (rhe.cpp).
  void reset_estimate();
  AttackerEstimate predict(double t) const;
  void initial_guess(double t0, Vec6* xi0, Vec6* u0, bool cold = false) const;
};

}  // namespace engarde
