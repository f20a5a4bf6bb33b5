#pragma once
// Internal to src/estimation/rhe.cpp: the RHE's own Levenberg-Marquardt (estimator.solver =
// "lm", the default; docs/estimator.md). The window's problem has 12 parameters (xi_6 held) and
// a few dozen residuals, so one iteration is a few microseconds of kinematics and one 12 x 12
// Cholesky; what a Ceres solve adds around it (building the program, the evaluator and the
// linear solver, ~300 heap allocations) cost more than the iterations. This one allocates
// nothing: the normal equations are accumulated block by block.
#include <Eigen/Cholesky>
#include <Eigen/Core>

#include <algorithm>
#include <cmath>

namespace engarde::rhe_detail {

struct LmOptions {
  int max_iterations = 50;
  double function_tolerance = 1e-10;   // relative cost decrease to stop
  double gradient_tolerance = 1e-14;   // gradient max-norm to stop
  double parameter_tolerance = 1e-10;  // relative step size to stop
  int held = 5;                        // the parameter held (xi_6; -1: none)
};

enum class LmTermination { kConverged, kNoConvergence, kFailure };

struct LmReport {
  int iterations = 0;  // successful and unsuccessful steps, as Ceres counts them
  double initial_cost = 0.0, final_cost = 0.0;  // sum of squared residuals
  LmTermination termination = LmTermination::kNoConvergence;
};

inline const char* to_string(LmTermination t) {
  return t == LmTermination::kConverged ? "CONVERGENCE" : t == LmTermination::kFailure ? "FAILURE" : "NO_CONVERGENCE";
}

// Minimise sum ||r(x)||^2 from *x. eval(x, H, g) returns the cost at x (+inf when a residual
// is not finite) and fills the Gauss-Newton normal equations H = J^T J and g = J^T r there. The step solves (H + mu D) dx = -g, D = diag(H) clamped as
// Ceres does, with Ceres' default radius and its update of mu.
template <class Eval>
LmReport levenberg_marquardt(Eval&& eval, Eigen::Matrix<double, 12, 1>* x, const LmOptions& o) {
  using V = Eigen::Matrix<double, 12, 1>;
  using M = Eigen::Matrix<double, 12, 12>;
  LmReport rep;
  M H;
  V g;
  double cost = eval(*x, &H, &g);
  rep.initial_cost = rep.final_cost = cost;
  if (!std::isfinite(cost)) {
    rep.termination = LmTermination::kFailure;
    return rep;
  }
  double mu = 1e-4, nu = 2.0;  // Ceres: initial trust region radius 1e4, mu = 1 / radius
  auto hold = [&](M* h, V* v) {
    if (o.held < 0) return;
    h->row(o.held).setZero();
    h->col(o.held).setZero();
    (*h)(o.held, o.held) = 1.0;
    (*v)[o.held] = 0.0;
  };
  hold(&H, &g);
  Eigen::LDLT<M> ldlt;
  while (rep.iterations < o.max_iterations) {
    if (g.lpNorm<Eigen::Infinity>() <= o.gradient_tolerance) {
      rep.termination = LmTermination::kConverged;
      break;
    }
    M A = H;
    const V d = H.diagonal().cwiseMax(1e-6).cwiseMin(1e32);
    A.diagonal() += mu * d;
    ldlt.compute(A);
    const V dx = -ldlt.solve(g);
    ++rep.iterations;
    if (!dx.allFinite()) {
      rep.termination = LmTermination::kFailure;
      break;
    }
    if (dx.norm() <= o.parameter_tolerance * (x->norm() + o.parameter_tolerance)) {
      rep.termination = LmTermination::kConverged;
      break;
    }
    // The trial point's normal equations with its cost: most steps near the optimum are
    // taken, and then nothing is evaluated twice.
    const V xn = *x + dx;
    M Hn;
    V gn;
    const double cn = eval(xn, &Hn, &gn);
    // The model's decrease: -(2 g^T dx + dx^T H dx) of sum r^2.
    const double predicted = -(2.0 * g.dot(dx) + dx.dot(H * dx));
    const double rho = predicted > 0.0 ? (cost - cn) / predicted : -1.0;
    if (std::isfinite(cn) && cn < cost && rho > 1e-3) {
      const double decrease = cost - cn;
      *x = xn;
      cost = cn;
      const double r = 2.0 * rho - 1.0;
      mu *= std::max(1.0 / 3.0, 1.0 - r * r * r);
      nu = 2.0;
      if (decrease <= o.function_tolerance * (cost + decrease)) {
        rep.termination = LmTermination::kConverged;
        break;
      }
      H = Hn;
      g = gn;
      hold(&H, &g);
    } else {
      mu *= nu;
      nu *= 2.0;
      if (!(mu < 1e32)) {
        rep.termination = LmTermination::kFailure;
        break;
      }
    }
  }
  rep.final_cost = cost;
  return rep;
}

}  // namespace engarde::rhe_detail
