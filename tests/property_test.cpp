// Property test over seeded random scenarios (ruckig-style): pixel noise, dropped frames,
// latency, either estimator, the oracle, random priors, random solver limits and extreme
// attacks (every attacker joint velocity drawn up to its speed limit, in a quarter of the cases
// up to 1.5 times it, with a random switch). For every scenario and every simulation step: no
// crash, no NaN, every command within the speed bounds and every joint within its limits, no
// clipping by the simulator, every cycle counted once among the controller's and the
// estimator's statuses, every refused frame counted once by kind.
//
// Two kinds of case. Short ones (45-60 ms, 3-4 cycles, IPOPT held to 1-8 iterations, sometimes
// a time limit) mostly exercise the fallbacks. Long ones (one case in five; 250-400 ms, to
// blade contact, a hit or the end) run the real-time SQP with its normal limits, so the
// controller plans normally through the attack, the camera loses and finds the sword, and the
// estimator runs long enough to diverge. Three in four of them take an attack from the study
// generator (one that hits a target undefended); the test checks that some end in contact or a
// hit.
//
// The seed is printed; ENGARDE_TEST_SEED=N reproduces a run, ENGARDE_PROPERTY_CASES=N sets the
// number of scenarios. A failing case prints its overrides as --set arguments, so
//   build/engarde run examples/example1.toml --set ... --set ...
// replays it.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <sstream>

#include "engarde/simulation/attack_generator.hpp"
#include "engarde/simulation/metrics.hpp"
#include "engarde/simulation/simulator.hpp"
#include "sanitized_build.hpp"
#include "test_support.hpp"

namespace engarde {
namespace {

// Sanitizer builds run 3-50 times slower (the long SQP cases the most): 24 cases, 4 of them
// long, keep them within half a minute.
constexpr int kDefaultCases = test::kSanitized ? 24 : 160;
constexpr int kLongEvery = 5;  // one case in kLongEvery is a long one

int cases() {
  const char* n = std::getenv("ENGARDE_PROPERTY_CASES");
  return n ? std::atoi(n) : kDefaultCases;
}

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.6g", v);
  std::string s(b);
  if (s.find_first_of(".en") == std::string::npos) s += ".0";
  return s;
}

std::string array6(const Vec6& v) {
  std::string s = "[";
  for (int i = 0; i < 6; ++i) s += (i ? ", " : "") + num(v[i]);
  return s + "]";
}

// One random scenario as overrides of Example 1 (all in file units); `long_run` picks the kind.
// Long cases mostly take one of `hits` (attacks that reach a target undefended, from the
// study generator), so that they run to contact or a hit rather than past an empty scene.
std::vector<Override> random_case(std::mt19937& rng, const Scenario& base, bool long_run,
                                  const std::vector<std::vector<AttackSegment>>& hits) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), u01(0.0, 1.0);
  const ArmModel& m = base.scene.defender.model;
  std::vector<Override> o;
  auto set = [&](const std::string& k, const std::string& v) { o.push_back({k, v}); };
  if (long_run)
    set("sim.end_ms", std::to_string(250 + 50 * static_cast<int>(rng() % 4)));  // 250..400 ms
  else
    set("sim.end_ms", std::to_string(45 + 5 * static_cast<int>(rng() % 4)));  // 45..60 ms
  set("camera.noise_px", num(u01(rng) < 0.3 ? 0.0 : 5.0 * u01(rng)));
  set("camera.dropout", num(u01(rng) < 0.5 ? 0.0 : 0.9 * u01(rng)));
  set("camera.latency_ms", std::to_string(5 * static_cast<int>(rng() % 5)));  // 0..20 ms
  set("camera.seed", std::to_string(rng() % 100000));
  const double r = u01(rng);
  set("defender.mode", r < 0.1 ? "oracle" : "rhc");
  set("estimator.kind", u01(rng) < 0.5 ? "rhe" : "ekf");
  if (!long_run) set("estimator.max_iterations", std::to_string(1 + rng() % 20));
  // Random priors anywhere within the limits (often far from the truth).
  if (u01(rng) < 0.5) {
    Vec6 pq, pu;
    for (int i = 0; i < 6; ++i) pq[i] = 0.99 * u(rng) * m.q_max[i] * kRadToDeg;
    for (int i = 0; i < 6; ++i) pu[i] = u(rng) * m.qdot_max[i] * kRadToDeg;
    set("estimator.prior_q_deg", array6(pq));
    set("estimator.prior_qdot_deg_s", array6(pu));
  }
  if (long_run) {
    set("controller.solver", "sqp");  // the real-time solver, with its normal limits
  } else {
    set("controller.max_iterations", std::to_string(1 + rng() % 8));
    if (u01(rng) < 0.15) set("controller.max_cpu_time_ms", num(0.01 + 2.0 * u01(rng)));
  }
  // Extreme attack: each joint up to its speed limit (in a quarter of the cases up to 1.5 times
  // it, which the estimators' bounds do not allow), sometimes switching mid-run.
  const double speed = u01(rng) < 0.25 ? 1.5 : 1.0;
  auto attack = [&] {
    Vec6 a;
    for (int i = 0; i < 6; ++i) a[i] = speed * u(rng) * m.qdot_max[i] * kRadToDeg;
    return array6(a);
  };
  std::string script = "[{ from_ms = 0.0, qdot_deg_s = " + attack() + " }";
  if (long_run && !hits.empty() && u01(rng) < 0.75) {
    // A generated attack, at 1.5 times its speed in the same quarter of the cases (beyond the
    // limits the generator keeps to, 0.9 of them).
    const AttackSegment& a = hits[rng() % hits.size()].front();
    script = "[{ from_ms = 0.0, qdot_deg_s = " + array6(speed * a.qdot * kRadToDeg) + " }";
  }
  const int switch_by = long_run ? 200 : 30;
  if (u01(rng) < 0.3)
    script += ", { from_ms = " + std::to_string(10 + rng() % switch_by) + ".0, qdot_deg_s = " +
              attack() + " }";
  set("attack", script + "]");
  return o;
}

std::string replay(const std::vector<Override>& o) {
  std::ostringstream os;
  os << "engarde run examples/example1.toml";
  for (const auto& x : o) os << " --set '" << x.key << "=" << x.value << "'";
  return os.str();
}

TEST(Property, RandomScenariosStayFiniteAndWithinBounds) {
  const unsigned seed = test::test_seed();
  const int n = cases();
  std::printf("property test: seed %u (ENGARDE_TEST_SEED), %d scenarios (ENGARDE_PROPERTY_CASES)\n", seed, n);
  std::mt19937 rng(seed);
  const Scenario& base = test::example1();
  const ArmModel& m = base.scene.defender.model;
  const auto start = std::chrono::steady_clock::now();
  AttackGeneratorOptions g;
  g.count = 12;
  g.seed = seed;
  const std::vector<std::vector<AttackSegment>> hits = generate_attacks(base, g);
  int steps = 0, cycles = 0, fallbacks = 0, predicted = 0, diverged = 0;
  int long_cases = 0, long_cycles = 0, long_ok = 0, long_ended = 0, beyond = 0;
  double long_secs = 0.0;
  for (int c = 0; c < n; ++c) {
    const bool long_run = c % kLongEvery == kLongEvery - 1;
    const auto case_start = std::chrono::steady_clock::now();
    const std::vector<Override> o = random_case(rng, base, long_run, hits);
    SCOPED_TRACE("case " + std::to_string(c) + " of seed " + std::to_string(seed) + ": " + replay(o));
    Scenario s;
    ASSERT_NO_THROW(s = load_scenario("examples/example1.toml", o));
    SimOptions opt;
    opt.replay_undefended = false;
    RunResult r;
    ASSERT_NO_THROW(r = simulate(s, opt));
    ASSERT_EQ(r.limit_violations, 0);
    for (const TrajectoryRow& row : r.trajectory) {
      for (int i = 0; i < kJoints; ++i) {
        ASSERT_TRUE(std::isfinite(row.ud[i]) && std::isfinite(row.qd[i])) << "t = " << row.t;
        ASSERT_LE(std::abs(row.ud[i]), m.qdot_max[i] * (1 + 1e-9)) << "joint " << i + 1 << ", t = " << row.t;
        ASSERT_LE(std::abs(row.qd[i]), m.q_max[i] + 1e-9) << "joint " << i + 1 << ", t = " << row.t;
      }
      if (row.has_estimate) {
        ASSERT_TRUE(row.qa_est.allFinite() && row.ua_est.allFinite() && row.tip_est.allFinite() &&
                    row.base_est.allFinite())
            << "t = " << row.t;
      }
    }
    for (const CycleRecord& cy : r.cycles) {
      ASSERT_TRUE(cy.step.command.allFinite());
      ASSERT_TRUE(cy.step.estimate.q.allFinite() && cy.step.estimate.qdot.allFinite());
    }
    const RunMetrics mt = compute_metrics(r);
    ASSERT_EQ(mt.rhc_ok + mt.rhc_suboptimal + mt.rhc_slack + mt.rhc_shifted + mt.rhc_stopped, mt.cycles);
    if (s.defender.mode == DefenderMode::kRhc) {
      ASSERT_EQ(mt.est_solved + mt.est_predicted + mt.est_failed + mt.est_diverged, mt.cycles);
    }
    ASSERT_EQ(mt.frames_non_finite + mt.frames_out_of_order + mt.frames_outside_image, mt.frames_rejected);
    steps += static_cast<int>(r.trajectory.size());
    cycles += mt.cycles;
    fallbacks += mt.rhc_slack + mt.rhc_shifted + mt.rhc_stopped;
    predicted += mt.est_predicted;
    diverged += mt.est_diverged;
    for (const AttackSegment& a : s.attack)
      beyond += (a.qdot.cwiseAbs().array() > m.qdot_max.array()).any();
    if (long_run) {
      ++long_cases;
      long_cycles += mt.cycles;
      long_ok += mt.rhc_ok;
      long_ended += mt.outcome != Outcome::kTimeout;
      long_secs += std::chrono::duration<double>(std::chrono::steady_clock::now() - case_start).count();
    }
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("property test: %d scenarios, %d steps, %d cycles (%d RHC fallbacks, %d predicted, "
              "%d diverged), %d attack segments beyond the speed limits, %.1f s\n",
              n, steps, cycles, fallbacks, predicted, diverged, beyond, secs);
  std::printf("property test: %d long cases (SQP): %d cycles, %d solved ok, %d ended in contact or "
              "a hit, %.1f s\n",
              long_cases, long_cycles, long_ok, long_ended, long_secs);
  // The long cases must reach what the short ones cannot: the blades meeting or a hit.
  if (long_cases >= 8) {
    EXPECT_GT(long_ended, 0);
  }
}

}  // namespace
}  // namespace engarde
