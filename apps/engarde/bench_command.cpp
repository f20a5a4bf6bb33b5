// engarde bench: replay every estimate-and-plan cycle of a scenario or a study variant and time
// it (docs/performance.md). Each run is simulated in closed loop first (the cycles' states are
// recorded: the defender's joint angles and the camera frames each cycle received); then every
// cycle is re-solved in order by a fresh estimator and controller, timed one by one, with the
// heap allocations counted, and the same RhcInput is also solved by IPOPT from a cold start as
// the reference (cost within 1 %, constraints, and the time ratio, all in the same run). The
// real-time defaults are also compared with the converged references on the same cycles (the
// converged SQP on the same RhcInput, the RHE solved to convergence by Ceres on the same
// frames), and each attack is also run with the other compute delays (issue 19).
#include <malloc.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench_figures.hpp"
#include "commands.hpp"
#include "engarde/report/run_output.hpp"
#include "engarde/viz/gnuplot.hpp"
#include "engarde/control/rhc.hpp"
#include "engarde/estimation/estimator.hpp"
#include "engarde/io/defender_config.hpp"
#include "engarde/io/study.hpp"
#include "engarde/simulation/metrics.hpp"
#include "engarde/simulation/simulator.hpp"
#include "alloc_counter.hpp"

namespace engarde::cli {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }
// The calling thread's CPU time, s: what a core spent on it, without the time other processes
// had the core (the wall time under load).
double thread_cpu() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

struct Sample {
  std::vector<double> v;
  void add(double x) { v.push_back(x); }
  Distribution d() const { return distribution(v); }
};

std::string row(const char* name, const Sample& s, double scale, const char* unit) {
  const Distribution d = s.d();
  char buf[200];
  std::snprintf(buf, sizeof(buf), "  %-34s %9.3f %9.3f %9.3f  %s  (n = %d)\n", name, d.median * scale,
                d.p99 * scale, d.max * scale, unit, d.count);
  return buf;
}

// Frames each cycle received, rebuilt from the recorded trajectory: a frame exposed at step k
// reaches the estimator at step k + latency; a cycle at step c takes the frames delivered at
// steps in (previous cycle, c]. Dropped frames are recorded with nothing seen and skipped
// (a kept frame with nothing seen is skipped too: it carries no observation).
std::vector<std::vector<Frame>> frames_per_cycle(const Scenario& s, const RunResult& r) {
  const double dt = s.sim.dt;
  const long cycle_every = std::max(1L, std::lround(s.defender.t_int / dt));
  const long latency = std::lround(s.camera.latency / dt);
  std::vector<std::vector<Frame>> out(r.cycles.size());
  for (size_t k = 0; k < r.trajectory.size(); ++k) {
    const TrajectoryRow& row = r.trajectory[k];
    if (!row.frame || (!row.pixels.tip_seen && !row.pixels.base_seen)) continue;
    const long deliver = static_cast<long>(k) + latency;
    const long cycle = (deliver + cycle_every - 1) / cycle_every;  // first cycle at or after it
    if (cycle >= static_cast<long>(out.size())) continue;
    Frame f;
    f.time = row.t;
    f.q_defender = row.qd;
    f.pixels = row.pixels;
    out[cycle].push_back(f);
  }
  return out;
}

}  // namespace

int bench_command(const std::string& path, const std::vector<Override>& sets, const BenchOptions& o) {
  // --out is checked before the runs, which can take minutes.
  if (!o.out.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.out, ec);
    if (ec || !std::filesystem::is_directory(o.out)) {
      std::cerr << "error: --out " << o.out << ": cannot create the folder ("
                << (ec ? ec.message() : "a file of that name exists") << ")\n";
      return 2;
    }
  }
  // A study (with [attacks]) or a single scenario.
  std::vector<Scenario> runs;
  std::string label;
  if (is_study_file(path)) {
    StudySpec spec = load_study(path);
    // --set applies to every run's scenario, after the study's and the variant's own keys.
    for (StudyVariant& v : spec.variants) v.set.insert(v.set.end(), sets.begin(), sets.end());
    int variant = -1;
    for (size_t i = 0; i < spec.variants.size(); ++i)
      if (spec.variants[i].name == o.variant) variant = static_cast<int>(i);
    if (variant < 0) {
      std::cerr << "error: " << path << ": no variant named \"" << o.variant << "\"\n";
      return 2;
    }
    for (StudyRun& r : expand_study(spec))
      if (r.variant == variant && (o.attacks <= 0 || r.attack < o.attacks)) runs.push_back(r.scenario);
    label = spec.name + " (variant " + o.variant + ")";
  } else {
    runs.push_back(load_scenario(path, sets));
    label = runs.back().name;
  }
  for (Scenario& s : runs) {
    if (o.solver == "sqp") s.controller.solver = RhcSolver::kSqp;
    if (o.solver == "ipopt") s.controller.solver = RhcSolver::kIpopt;
  }
  const bool sqp = runs.front().controller.solver == RhcSolver::kSqp;
  const int every = o.ipopt_every > 0 ? o.ipopt_every : 0;

  Sample rhe, rhc, cycle, ipopt, ratio, iters, qp_iters, ipopt_iters, allocs_rhe, allocs_rhc;
  Sample sim_ms, undefended_ms, loop_cycle_ms;
  Sample rhe_cpu, rhc_cpu, cycle_cpu, rhe_iters;
  // The converged references on the same cycles: the SQP to convergence (20 iterations, the cold
  // retry) on the same RhcInput, the RHE solved by Ceres to convergence on the same frames.
  Sample sqp_ref_ms, sqp_ref_ratio, rhe_ref_ms, rhe_ref_ratio, rhe_ref_tip_mm;
  int cycles = 0, compared = 0, within = 0, blocked = 0, blocked_measured = 0, hits = 0;
  int blocked_free = 0, overruns = 0, loop_cycles = 0;  // compute_delay = "none"; budget overruns
  int optimal = 0, suboptimal = 0, slack = 0, shifted = 0, stopped = 0, qp_refused = 0;
  double worst_violation = 0.0, replay_mismatch = 0.0, replay_command_mismatch = 0.0;
  std::vector<BenchCycle> records;
  const auto t_all = Clock::now();
  for (size_t ri = 0; ri < runs.size(); ++ri) {
    const Scenario& s = runs[ri];
    // 1. The closed loop as a study runs it, timed whole; the undefended replay alone.
    SimOptions so;
    so.record_trajectory = true;
    so.physical_limit = false;  // timed on its own: bench/physical_limit_bench.cpp
    auto t0 = Clock::now();
    const RunResult r = simulate(s, so);
    const double t_sim = since(t0);
    t0 = Clock::now();
    (void)undefended_hit_time(s);
    undefended_ms.add(since(t0) * 1e3);
    double t_cycles = 0.0;
    for (const CycleRecord& c : r.cycles) t_cycles += c.cycle_time, loop_cycle_ms.add(c.cycle_time * 1e3);
    sim_ms.add((t_sim - t_cycles) * 1e3);  // the simulator's own cost, with the replay
    blocked += r.outcome == Outcome::kBlocked;
    hits += r.outcome == Outcome::kHit;
    overruns += r.compute_overruns;
    loop_cycles += static_cast<int>(r.cycles.size());
    if (o.measured_delay) {
      // The same attack with the other delays: the plan after the measured wall time, and
      // (unless the scenario already says so) at the cycle's time, compute taken as free.
      SimOptions sq;
      sq.record_trajectory = false;
      sq.replay_undefended = false;
      Scenario sm = s;
      sm.sim.compute_delay = ComputeDelay::kMeasured;
      blocked_measured += simulate(sm, sq).outcome == Outcome::kBlocked;
      if (s.sim.compute_delay == ComputeDelay::kNone) {
        blocked_free += r.outcome == Outcome::kBlocked;
      } else {
        sm.sim.compute_delay = ComputeDelay::kNone;
        blocked_free += simulate(sm, sq).outcome == Outcome::kBlocked;
      }
    }

    // 2. Replay every cycle in order with a fresh estimator and controller.
    if (s.defender.mode != DefenderMode::kRhc) continue;
    const auto frames = frames_per_cycle(s, r);
    std::unique_ptr<Estimator> est = make_estimator(s);
    Rhc controller(s.scene, s.controller);
    ControllerSettings ref = s.controller;
    ref.solver = RhcSolver::kIpopt;
    ref.max_iterations = 1000;
    ref.max_cpu_time = 10.0;
    // The reference converges to IPOPT's tol: its acceptable-level stop (acceptable_iter,
    // reported as suboptimal) is off, so that "IPOPT's optimum" is one.
    RhcOptions ref_options;
    ref_options.acceptable_iter = 0;
    Rhc reference(s.scene, ref, ref_options);
    // The converged SQP, when the controller is the SQP stopped short of it.
    ControllerSettings converged = s.controller;
    converged.sqp_iterations = 20;
    converged.sqp_cold_retry = true;
    const bool sqp_ref = sqp && (s.controller.sqp_iterations < 20 || !s.controller.sqp_cold_retry);
    std::unique_ptr<Rhc> sqp_reference = sqp_ref ? std::make_unique<Rhc>(s.scene, converged) : nullptr;
    // The RHE to convergence with Ceres, when the estimator is the RHE solved otherwise.
    EstimatorSettings rhe_converged = s.estimator;
    rhe_converged.solver = RheSolver::kCeres;
    rhe_converged.max_iterations = 50;
    const bool rhe_ref = s.estimator.kind == EstimatorKind::kRhe &&
                         (s.estimator.solver != RheSolver::kCeres || s.estimator.max_iterations < 50);
    std::unique_ptr<Estimator> est_reference =
        rhe_ref ? make_estimator(s.scene, rhe_converged, s.camera) : nullptr;
    const long cycle_every = std::max(1L, std::lround(s.defender.t_int / s.sim.dt));
    const Vec6& umax = s.scene.defender.model.qdot_max;
    EstimatorSummary es, res;
    RhcSummary cs, rs, qs;
    for (size_t c = 0; c < r.cycles.size(); ++c) {
      const double t = r.cycles[c].step.time;
      const size_t k = std::min(r.trajectory.size() - 1, static_cast<size_t>(c * cycle_every));
      for (const Frame& f : frames[c]) est->add_frame(f);
      unsigned long long a0 = alloc_counter::count();
      double c1 = thread_cpu();
      auto t1 = Clock::now();
      const AttackerEstimate e = est->update(t, &es);
      const double t_rhe = since(t1);
      const double cpu_rhe = thread_cpu() - c1;
      allocs_rhe.add(static_cast<double>(alloc_counter::count() - a0));
      if (est_reference) {
        for (const Frame& f : frames[c]) est_reference->add_frame(f);
        t1 = Clock::now();
        const AttackerEstimate er = est_reference->update(t, &res);
        const double t_ref = since(t1);
        rhe_ref_ms.add(t_ref * 1e3);
        rhe_ref_ratio.add(t_ref / std::max(1e-9, t_rhe));
        rhe_ref_tip_mm.add(1e3 * (er.tip - e.tip).norm());
      }
      replay_mismatch = std::max(replay_mismatch, (e.q - r.cycles[c].step.estimate.q).cwiseAbs().maxCoeff());
      RhcInput in;
      in.time = t;
      in.q_defender = r.trajectory[k].qd;
      in.q_attacker = e.q;
      in.qdot_attacker = e.qdot;
      // The command being executed, as the Defender gave it (controller.gamma_rate): the last
      // one it sent the arm before the cycle (DefenderStep::applied). The measured velocity
      // (the parry formulation's funnel) is not recorded, so stays zero.
      in.u_applied = r.cycles[c].step.applied;
      a0 = alloc_counter::count();
      c1 = thread_cpu();
      t1 = Clock::now();
      controller.solve(in, &cs);
      const double t_rhc = since(t1);
      const double cpu_rhc = thread_cpu() - c1;
      allocs_rhc.add(static_cast<double>(alloc_counter::count() - a0));
      // The same problem as the closed loop's: the same first command (rad/s).
      const Vec6 u_first = controller.plan().command_at(t).cwiseMax(-umax).cwiseMin(umax);
      replay_command_mismatch =
          std::max(replay_command_mismatch, (u_first - r.cycles[c].step.command).cwiseAbs().maxCoeff());
      if (sqp_reference) {
        t1 = Clock::now();
        sqp_reference->solve(in, &qs);
        const double t_ref = since(t1);
        sqp_ref_ms.add(t_ref * 1e3);
        sqp_ref_ratio.add(t_ref / std::max(1e-9, t_rhc));
      }
      rhe.add(t_rhe * 1e3);
      rhc.add(t_rhc * 1e3);
      cycle.add((t_rhe + t_rhc) * 1e3);
      rhe_cpu.add(cpu_rhe * 1e3);
      rhc_cpu.add(cpu_rhc * 1e3);
      cycle_cpu.add((cpu_rhe + cpu_rhc) * 1e3);
      rhe_iters.add(es.iterations);
      iters.add(cs.iterations);
      qp_iters.add(cs.qp_iterations);
      optimal += cs.status == RhcStatus::kOptimal;
      suboptimal += cs.status == RhcStatus::kSuboptimal;
      slack += cs.status == RhcStatus::kSlack;
      shifted += cs.status == RhcStatus::kShifted;
      if (o.list_misses && cs.status == RhcStatus::kShifted)
        std::fprintf(stderr, "fallback: run %zu cycle %zu (t = %.1f ms): %s\n", ri, c, in.time * 1e3,
                     cs.BriefReport().c_str());
      stopped += cs.status == RhcStatus::kStopped;
      qp_refused += cs.qp_refused;
      ++cycles;
      BenchCycle rec;
      rec.run = static_cast<int>(ri);
      rec.cycle = static_cast<int>(c);
      rec.time_ms = in.time * 1e3;
      rec.rhe_ms = t_rhe * 1e3;
      rec.rhc_ms = t_rhc * 1e3;
      rec.rhe_cpu_ms = cpu_rhe * 1e3;
      rec.rhc_cpu_ms = cpu_rhc * 1e3;
      rec.rhe_iterations = es.iterations;
      rec.rhe_status = es.status;
      rec.iterations = cs.iterations;
      rec.qp_iterations = cs.qp_iterations;
      rec.status = cs.status;
      rec.cost = cs.cost;
      rec.violation = cs.max_violation;
      if (every > 0 && c % every == 0) {
        t1 = Clock::now();
        reference.solve_cold(in, &rs);
        const double t_ref = since(t1);
        ipopt.add(t_ref * 1e3);
        ratio.add(t_ref / std::max(1e-9, t_rhc));
        ipopt_iters.add(rs.iterations);
        rec.has_reference = true;
        rec.ipopt_ms = t_ref * 1e3;
        if (rs.status == RhcStatus::kOptimal) {
          ++compared;
          const double rel = (cs.cost - rs.cost) / std::max(1e-9, std::abs(rs.cost));
          const bool ok = rel <= 0.01 && cs.max_violation <= 1e-6 + rs.max_violation;
          within += ok;
          rec.compared = true;
          rec.within = ok;
          rec.ipopt_cost = rs.cost;
          rec.ipopt_violation = rs.max_violation;
          if (o.list_misses && !ok)
            std::fprintf(stderr,
                         "miss: run %zu cycle %zu (t = %.1f ms): cost %+.2f %% of IPOPT's, "
                         "violation %.2g (IPOPT %.2g), %s after %d iterations (%s)\n",
                         ri, c, in.time * 1e3, 100.0 * rel, cs.max_violation, rs.max_violation,
                         to_string(cs.status), cs.iterations, cs.solver_message.c_str());
          worst_violation = std::max(worst_violation, cs.max_violation);
        }
      }
      records.push_back(rec);
    }
    if (o.progress && (ri + 1) % 10 == 0)
      std::fprintf(stderr, "bench: %zu/%zu runs, %.0f s\n", ri + 1, runs.size(), since(t_all));
  }

  std::string out;
  char buf[400];
  std::snprintf(buf, sizeof(buf), "bench %s: %zu runs, %d cycles replayed, controller %s\n",
                label.c_str(), runs.size(), cycles, sqp ? "sqp" : "ipopt");
  out += buf;
  {
    const ControllerSettings& k = runs.front().controller;
    const EstimatorSettings& e = runs.front().estimator;
    std::snprintf(buf, sizeof(buf), "  controller: %s, phi2 %s; estimator: %s\n",
                  !sqp ? "ipopt"
                  : k.sqp_iterations == 1 && !k.sqp_cold_retry
                      ? "sqp, one QP per cycle (real-time iteration)"
                      : ("sqp, up to " + std::to_string(k.sqp_iterations) + " iterations, retry " +
                         (k.sqp_cold_retry ? "cold" : "none")).c_str(),
                  k.phi2_running ? "running" : "terminal",
                  e.kind == EstimatorKind::kEkf ? "ekf"
                  : ("rhe " + std::string(e.formulation == RheFormulation::kPaper ? "paper" : "arrival") +
                     ", solver " + (e.solver == RheSolver::kCeres ? "ceres" : "lm") + ", up to " +
                     std::to_string(e.max_iterations) + " iterations").c_str());
    out += buf;
  }
  out += "                                        median       p99       max\n";
  out += row("RHE (estimator update)", rhe, 1.0, "ms");
  out += row(sqp ? "RHC (sqp)" : "RHC (ipopt, warm)", rhc, 1.0, "ms");
  out += row("cycle (RHE + RHC)", cycle, 1.0, "ms");
  out += "  thread CPU time of the same calls (without the time other processes had the core):\n";
  out += row("RHE, CPU", rhe_cpu, 1.0, "ms");
  out += row("RHC, CPU", rhc_cpu, 1.0, "ms");
  out += row("cycle (RHE + RHC), CPU", cycle_cpu, 1.0, "ms");
  {
    // Issue 19's targets for the whole cycle on one core, wall time and CPU time.
    const Distribution w = cycle.d(), c = cycle_cpu.d();
    std::snprintf(buf, sizeof(buf),
                  "  real-time target (median <= 0.5 ms, p99 <= 1.5 ms): wall %s (%.3f / %.3f ms), "
                  "CPU %s (%.3f / %.3f ms)\n",
                  w.median <= 0.5 && w.p99 <= 1.5 ? "met" : "NOT met", w.median, w.p99,
                  c.median <= 0.5 && c.p99 <= 1.5 ? "met" : "NOT met", c.median, c.p99);
    out += buf;
  }
  out += row("RHE iterations per update", rhe_iters, 1.0, "");
  if (!rhe_ref_ms.v.empty()) {
    out += "  the RHE to convergence (Ceres, 50 iterations) on the same frames:\n";
    out += row("RHE (ceres, converged)", rhe_ref_ms, 1.0, "ms");
    out += row("ratio converged RHE / RHE", rhe_ref_ratio, 1.0, "x");
    out += row("tip estimate apart from it", rhe_ref_tip_mm, 1.0, "mm");
  }
  if (!sqp_ref_ms.v.empty()) {
    out += "  the converged SQP (20 iterations, cold retry) on the same states:\n";
    out += row("RHC (sqp, converged)", sqp_ref_ms, 1.0, "ms");
    out += row("ratio converged SQP / controller", sqp_ref_ratio, 1.0, "x");
  }
  if (every > 0) {
    std::snprintf(buf, sizeof(buf), "  IPOPT cold from the same states (every %d%s cycle):\n", every,
                  every == 1 ? "st" : "th");
    out += buf;
    out += row("RHC (ipopt, cold)", ipopt, 1.0, "ms");
    out += row("ratio ipopt cold / controller", ratio, 1.0, "x");
    out += row("ipopt iterations", ipopt_iters, 1.0, "");
  }
  out += row("controller iterations per solve", iters, 1.0, "");
  if (sqp) out += row("QP interior-point iterations", qp_iters, 1.0, "");
  if (alloc_counter::counting()) {
    out += row("allocations per RHE update", allocs_rhe, 1.0, "");
    out += row("allocations per RHC solve", allocs_rhc, 1.0, "");
  } else {
    out += "  allocations: not counted in a sanitizer build\n";
  }
  out += row("cycle in the closed loop (Defender::step)", loop_cycle_ms, 1.0, "ms");
  out += row("simulator per run (without cycles)", sim_ms, 1.0, "ms");
  out += row("undefended replay per run", undefended_ms, 1.0, "ms");
  std::snprintf(buf, sizeof(buf),
                "  controller status: %d optimal, %d suboptimal, %d slack, %d shifted, %d stopped; "
                "%d QP results refused\n",
                optimal, suboptimal, slack, shifted, stopped, qp_refused);
  out += buf;
  if (compared > 0) {
    std::snprintf(buf, sizeof(buf),
                  "  cost within 1 %% of IPOPT's converged optimum, constraints as tight: %d of %d "
                  "cycles (%.1f %%); largest violation %.2g\n",
                  within, compared, 100.0 * within / compared, worst_violation);
    out += buf;
  }
  const ComputeDelay delay = runs.front().sim.compute_delay;
  std::snprintf(buf, sizeof(buf), "  closed loop (sim.compute_delay = \"%s\"): %d of %zu blocked (%.1f %%), %d hit",
                to_string(delay), blocked, runs.size(), 100.0 * blocked / runs.size(), hits);
  out += buf;
  if (delay == ComputeDelay::kBudget) {
    std::snprintf(buf, sizeof(buf), "; %d of %d cycles overran the %.3g ms budget", overruns, loop_cycles,
                  1e3 * runs.front().sim.compute_budget);
    out += buf;
  }
  out += "\n";
  if (o.measured_delay) {
    // Issue 19: the block count must not depend on whether compute is free (within 1 %).
    const double n = static_cast<double>(runs.size());
    std::snprintf(buf, sizeof(buf),
                  "  with sim.compute_delay = \"measured\": %d of %zu blocked (%.1f %%); \"none\": %d of %zu "
                  "(%.1f %%); measured - none = %+.1f %% of the runs\n",
                  blocked_measured, runs.size(), 100.0 * blocked_measured / n, blocked_free, runs.size(),
                  100.0 * blocked_free / n, 100.0 * (blocked_measured - blocked_free) / n);
    out += buf;
  }
  std::snprintf(buf, sizeof(buf),
                "  replay check: largest estimate difference from the closed loop %.2g rad, first "
                "command %.2g rad/s\n",
                replay_mismatch, replay_command_mismatch);
  out += buf;
  std::snprintf(buf, sizeof(buf), "  total %.1f s\n", since(t_all));
  out += buf;
  std::cout << out;
  if (!o.out.empty()) {
    // The table as data, every cycle, and the figures.
    auto dist = [](const Sample& x) {
      const Distribution d = x.d();
      return nlohmann::json{{"median", d.median}, {"p99", d.p99}, {"max", d.max}, {"n", d.count}};
    };
    nlohmann::json j = {
        {"label", label},
        {"controller", sqp ? "sqp" : "ipopt"},
        {"runs", runs.size()},
        {"cycles", cycles},
        {"rhe_ms", dist(rhe)},
        {"rhc_ms", dist(rhc)},
        {"cycle_ms", dist(cycle)},
        {"iterations", dist(iters)},
        {"closed_loop_cycle_ms", dist(loop_cycle_ms)},
        {"rhe_cpu_ms", dist(rhe_cpu)},
        {"rhc_cpu_ms", dist(rhc_cpu)},
        {"cycle_cpu_ms", dist(cycle_cpu)},
        {"rhe_iterations", dist(rhe_iters)},
        {"compute_delay", to_string(delay)},
        {"compute_overruns", overruns},
        {"status", {{"optimal", optimal}, {"suboptimal", suboptimal}, {"slack", slack},
                    {"shifted", shifted}, {"stopped", stopped}}},
        {"qp_refused", qp_refused},
        {"blocked", blocked},
        {"hit", hits},
        {"replay_mismatch_rad", replay_mismatch},
        {"replay_command_mismatch_rad_s", replay_command_mismatch},
        {"seconds", since(t_all)}};
    if (sqp) j["qp_iterations"] = dist(qp_iters);
    if (o.measured_delay) {
      j["blocked_measured_delay"] = blocked_measured;
      j["blocked_no_delay"] = blocked_free;
    }
    if (!rhe_ref_ms.v.empty()) {
      j["rhe_converged_ms"] = dist(rhe_ref_ms);
      j["ratio_rhe_converged"] = dist(rhe_ref_ratio);
      j["rhe_converged_tip_apart_mm"] = dist(rhe_ref_tip_mm);
    }
    if (!sqp_ref_ms.v.empty()) {
      j["sqp_converged_ms"] = dist(sqp_ref_ms);
      j["ratio_sqp_converged"] = dist(sqp_ref_ratio);
    }
    if (alloc_counter::counting()) {
      j["allocations_rhe"] = dist(allocs_rhe);
      j["allocations_rhc"] = dist(allocs_rhc);
    }
    if (every > 0) {
      j["ipopt_every"] = every;
      j["ipopt_cold_ms"] = dist(ipopt);
      j["ratio_ipopt_cold"] = dist(ratio);
      j["ipopt_iterations"] = dist(ipopt_iters);
      j["compared"] = compared;
      j["within_1_percent"] = within;
      j["largest_violation_mm"] = worst_violation;
    }
    write_file_atomic(o.out + "/bench.json", j.dump(2) + "\n");
    write_file_atomic(o.out + "/cycles.csv", bench_cycles_csv(records));
    std::cout << "wrote " << o.out << "/bench.json, cycles.csv\n";
    try {
      const auto files = write_bench_figures(label, sqp ? "sqp" : "ipopt (warm)", records,
                                             1e3 * runs.front().defender.t_int, o.out + "/figures");
      std::cout << "wrote " << files.size() << " figure files in " << o.out << "/figures\n";
    } catch (const plot::FigureError& e) {
      std::cerr << "warning: figures not written: " << e.what() << "\n";
    }
  }
  return 0;
}

}  // namespace engarde::cli
