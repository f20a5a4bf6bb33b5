// Property test over seeded random scenarios (ruckig-style): pixel noise, dropped frames,
// latency, either estimator, the oracle, random priors, random solver limits and extreme
// attacks (every attacker joint velocity drawn up to its speed limit, with a random switch).
// For every scenario and every simulation step: no crash, no NaN, every command within the
// speed bounds and every joint within its limits, no clipping by the simulator, every cycle
// counted. Runs are short (45-60 ms, 3-4 cycles) so hundreds fit in well under a minute.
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

#include "engarde/simulation/metrics.hpp"
#include "engarde/simulation/simulator.hpp"
#include "test_support.hpp"

namespace engarde {
namespace {

// Sanitizer builds run about three times slower: fewer cases keep them within a minute.
#if defined(__SANITIZE_ADDRESS__)
constexpr int kDefaultCases = 60;
#else
constexpr int kDefaultCases = 200;
#endif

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

// One random scenario as overrides of Example 1 (all in file units).
std::vector<Override> random_case(std::mt19937& rng, const Scenario& base) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), u01(0.0, 1.0);
  const ArmModel& m = base.scene.defender.model;
  std::vector<Override> o;
  auto set = [&](const std::string& k, const std::string& v) { o.push_back({k, v}); };
  set("sim.end_ms", std::to_string(45 + 5 * static_cast<int>(rng() % 4)));  // 45..60 ms
  set("camera.noise_px", num(u01(rng) < 0.3 ? 0.0 : 5.0 * u01(rng)));
  set("camera.dropout", num(u01(rng) < 0.5 ? 0.0 : 0.9 * u01(rng)));
  set("camera.latency_ms", std::to_string(5 * static_cast<int>(rng() % 5)));  // 0..20 ms
  set("camera.seed", std::to_string(rng() % 100000));
  const double r = u01(rng);
  set("defender.mode", r < 0.1 ? "oracle" : "rhc");
  set("estimator.kind", u01(rng) < 0.5 ? "rhe" : "ekf");
  set("estimator.max_iterations", std::to_string(1 + rng() % 20));
  // Random priors anywhere within the limits (often far from the truth).
  if (u01(rng) < 0.5) {
    Vec6 pq, pu;
    for (int i = 0; i < 6; ++i) pq[i] = 0.99 * u(rng) * m.q_max[i] * kRadToDeg;
    for (int i = 0; i < 6; ++i) pu[i] = u(rng) * m.qdot_max[i] * kRadToDeg;
    set("estimator.prior_q_deg", array6(pq));
    set("estimator.prior_qdot_deg_s", array6(pu));
  }
  set("controller.max_iterations", std::to_string(1 + rng() % 8));
  if (u01(rng) < 0.15) set("controller.max_cpu_time_ms", num(0.01 + 2.0 * u01(rng)));
  // Extreme attack: each joint up to its speed limit, sometimes reversing mid-run.
  auto attack = [&] {
    Vec6 a;
    for (int i = 0; i < 6; ++i) a[i] = u(rng) * m.qdot_max[i] * kRadToDeg;
    return array6(a);
  };
  std::string script = "[{ from_ms = 0.0, qdot_deg_s = " + attack() + " }";
  if (u01(rng) < 0.3)
    script += ", { from_ms = " + std::to_string(10 + rng() % 30) + ".0, qdot_deg_s = " + attack() + " }";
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
  int steps = 0, cycles = 0, fallbacks = 0, predicted = 0;
  for (int c = 0; c < n; ++c) {
    const std::vector<Override> o = random_case(rng, base);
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
      ASSERT_EQ(mt.est_solved + mt.est_predicted + mt.est_failed, mt.cycles);
    }
    steps += static_cast<int>(r.trajectory.size());
    cycles += mt.cycles;
    fallbacks += mt.rhc_slack + mt.rhc_shifted + mt.rhc_stopped;
    predicted += mt.est_predicted;
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("property test: %d scenarios, %d steps, %d cycles (%d RHC fallbacks, %d predicted), %.1f s\n",
              n, steps, cycles, fallbacks, predicted, secs);
}

}  // namespace
}  // namespace engarde
