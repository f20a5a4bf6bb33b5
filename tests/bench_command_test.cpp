// `engarde bench` (issue 6): the replay prints the timing table and the comparison with IPOPT,
// and --list-misses names exactly the compared cycles that the summary counts as misses.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "cli_support.hpp"
#include "study_support.hpp"
#include "engarde/viz/gnuplot.hpp"

namespace engarde {
namespace {

int count_lines_starting(const std::string& text, const std::string& prefix) {
  std::istringstream in(text);
  int n = 0;
  for (std::string line; std::getline(in, line);) n += line.rfind(prefix, 0) == 0;
  return n;
}

// examples/baselines.toml with `attacks` generated attacks instead of its 200, written into
// `dir`. (`--attacks N` replays the first N, but the study still generates all 200: that was
// most of each test's time under the sanitizers.)
std::string small_baselines(const test::ScratchDir& dir, int attacks) {
  std::string text = test::example_text("baselines.toml");
  const std::string count = "\ncount = 200\n";
  const size_t at = text.find(count);
  if (at == std::string::npos) throw std::runtime_error("examples/baselines.toml: no count = 200");
  text.replace(at, count.size(), "\ncount = " + std::to_string(attacks) + "\n");
  return test::write_study(dir / "baselines.toml", text);
}

// The converged SQP on three attacks, IPOPT on every 4th cycle: the table's rows, and as many
// miss lines as the summary counts misses (when written, none: 8 of 8 within; the next test has
// misses).
TEST(BenchCommand, PrintsTheTableAndListsEachMiss) {
  test::ScratchDir dir("bench");
  const test::CliResult r = test::run_cli(
      {"bench", small_baselines(dir, 3), "--solver", "sqp", "--ipopt-every", "4",
       "--no-measured-delay", "--list-misses", "--set", "controller.sqp_iterations=20", "--set",
       "controller.sqp_retry=\"cold\""},
      dir.path());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* row : {"RHE (estimator update)", "RHC (sqp)", "cycle (RHE + RHC)",
                          "RHC (ipopt, cold)", "ratio ipopt cold / controller",
                          "controller status:"})
    EXPECT_NE(r.out.find(row), std::string::npos) << row << " missing from\n" << r.out;
  std::smatch m;
  const std::regex within("constraints as tight: ([0-9]+) of ([0-9]+) cycles");
  ASSERT_TRUE(std::regex_search(r.out, m, within)) << r.out;
  const int ok = std::stoi(m[1]), compared = std::stoi(m[2]);
  EXPECT_GE(compared, 5);
  EXPECT_EQ(count_lines_starting(r.err, "miss: "), compared - ok) << r.err;
  // The SQP allocates nothing per solve: the allocations row's median, p99 and max are 0. (A
  // sanitizer build owns malloc, so the bench says it cannot count instead.)
  const std::regex allocs("allocations per RHC solve +([0-9.]+) +([0-9.]+) +([0-9.]+)");
  if (r.out.find("allocations: not counted in a sanitizer build") == std::string::npos) {
    ASSERT_TRUE(std::regex_search(r.out, m, allocs)) << r.out;
    EXPECT_EQ(std::stod(m[3]), 0.0);
  }
  // The fallbacks named on stderr are the ones the status line counts.
  const std::regex shifted("([0-9]+) shifted");
  ASSERT_TRUE(std::regex_search(r.out, m, shifted)) << r.out;
  EXPECT_EQ(count_lines_starting(r.err, "fallback: "), std::stoi(m[1])) << r.err;
}

// One QP per cycle is never within 1 % of IPOPT (docs/performance.md), so every compared cycle
// is a miss, and each must be named, with its run, cycle and cost against IPOPT's (one attack,
// IPOPT on every 4th cycle from the first: 3 compared when written).
TEST(BenchCommand, ListsEveryMissOfTheOneQpController) {
  test::ScratchDir dir("bench");
  const test::CliResult r = test::run_cli(
      {"bench", small_baselines(dir, 1), "--solver", "sqp", "--ipopt-every", "4",
       "--no-measured-delay", "--list-misses", "--set", "controller.sqp_iterations=1",
       "--set", "controller.sqp_retry=\"none\""},
      dir.path());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::smatch m;
  const std::regex within("constraints as tight: ([0-9]+) of ([0-9]+) cycles");
  ASSERT_TRUE(std::regex_search(r.out, m, within)) << r.out;
  const int ok = std::stoi(m[1]), compared = std::stoi(m[2]);
  ASSERT_GT(compared - ok, 0) << r.out;
  EXPECT_EQ(count_lines_starting(r.err, "miss: "), compared - ok) << r.err;
  const std::regex line("miss: run 0 cycle 0 \\(t = 0\\.0 ms\\): cost [-+][0-9.]+ % of IPOPT's");
  EXPECT_TRUE(std::regex_search(r.err, line)) << r.err;
}

// --out DIR: bench.json holds the table's counts, cycles.csv one row per replayed cycle whose
// `within` column agrees with them and with the row's own cost and violation columns, and the
// two figures are drawn, and the replay is the closed loop's. The one-QP controller on one attack, which is cheap (every
// compared cycle a miss, so the within-1 % count itself is 0: the per-row check carries it).
TEST(BenchCommand, OutWritesTheTableTheCyclesAndTheFigures) {
  test::ScratchDir dir("bench");
  const std::filesystem::path out = dir / "out";
  const test::CliResult r = test::run_cli(
      {"bench", small_baselines(dir, 1), "--solver", "sqp", "--ipopt-every", "3",
       "--no-measured-delay", "--set", "controller.sqp_iterations=1", "--set",
       "controller.sqp_retry=\"none\"", "--out", out.string()},
      dir.path());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(r.out, m, std::regex("([0-9]+) cycles replayed"))) << r.out;
  const int cycles = std::stoi(m[1]);
  ASSERT_TRUE(std::regex_search(r.out, m, std::regex("tight: ([0-9]+) of ([0-9]+) cycles")));
  const int ok = std::stoi(m[1]), compared = std::stoi(m[2]);

  const nlohmann::json j = nlohmann::json::parse(test::read_text(out / "bench.json"));
  EXPECT_EQ(j.at("cycles").get<int>(), cycles);
  EXPECT_EQ(j.at("compared").get<int>(), compared);
  EXPECT_EQ(j.at("within_1_percent").get<int>(), ok);
  EXPECT_EQ(j.at("controller").get<std::string>(), "sqp");
  EXPECT_GT(j.at("cycle_ms").at("p99").get<double>(), 0.0);
  EXPECT_GE(j.at("ratio_ipopt_cold").at("median").get<double>(), 1.0);
  // The replay solves the closed loop's own problems: the same estimates, and the same first
  // command from the same command being executed (DefenderStep::applied).
  EXPECT_EQ(j.at("replay_mismatch_rad").get<double>(), 0.0);
  EXPECT_EQ(j.at("replay_command_mismatch_rad_s").get<double>(), 0.0);

  std::istringstream csv(test::read_text(out / "cycles.csv"));
  std::string line;
  ASSERT_TRUE(std::getline(csv, line));
  EXPECT_EQ(line.rfind("run,cycle,time_ms,rhe_ms,rhc_ms,", 0), 0u) << line;
  int rows = 0, with_reference = 0, marked = 0, marked_within = 0;
  while (std::getline(csv, line)) {
    ++rows;
    std::vector<std::string> cell;
    std::istringstream f(line);
    for (std::string c; std::getline(f, c, ',');) cell.push_back(c);
    if (line.back() == ',') cell.push_back("");
    ASSERT_EQ(cell.size(), 18u) << line;
    const std::string& ipopt_ms = cell[8];
    const std::string& within = cell[13];
    with_reference += !ipopt_ms.empty();
    marked += !within.empty();
    marked_within += within == "1";
    if (within.empty()) continue;
    // The within column follows from the row's own cost and violation columns, as the table's
    // count does: cost at most 1 % above IPOPT's and no constraint looser by over 1e-6.
    const double cost = std::stod(cell[9]), ref = std::stod(cell[10]);
    const double viol = std::stod(cell[11]), ref_viol = std::stod(cell[12]);
    const bool ok = (cost - ref) / std::max(1e-9, std::abs(ref)) <= 0.01 && viol <= 1e-6 + ref_viol;
    EXPECT_EQ(within, ok ? "1" : "0") << line;
  }
  EXPECT_EQ(rows, cycles);
  // IPOPT ran on every third cycle of each run, and converged on the compared ones.
  EXPECT_GE(with_reference, compared);
  EXPECT_LT(with_reference, cycles);
  EXPECT_EQ(marked, compared);
  EXPECT_EQ(marked_within, ok);

  if (!plot::gnuplot_available()) GTEST_SKIP() << "gnuplot not installed";
  for (const char* f : {"cycle_time.svg", "cycle_time.png", "cost_gap.svg", "cost_gap.png"})
    EXPECT_TRUE(std::filesystem::exists(out / "figures" / f)) << f;
  const std::string gap = test::read_text(out / "figures" / "cost_gap.svg");
  EXPECT_NE(gap.find(std::to_string(ok) + " of " + std::to_string(compared) + " compared cycles"),
            std::string::npos);
}

// A bad --out is refused before the runs (which can take minutes), naming the folder.
TEST(BenchCommand, RefusesAnOutFolderItCannotCreate) {
  test::ScratchDir dir("bench");
  const std::filesystem::path file = dir / "a_file";
  { std::ofstream(file) << "x"; }
  const test::CliResult r = test::run_cli(
      {"bench", "examples/example1.toml", "--out", (file / "out").string()}, dir.path());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("--out " + (file / "out").string()), std::string::npos) << r.err;
  EXPECT_EQ(r.out.find("cycles replayed"), std::string::npos) << r.out;
}

// A study with a bad key is reported as a study (file, line, key), not as a scenario missing
// its robot.
TEST(BenchCommand, NamesTheBadKeyOfAStudy) {
  test::ScratchDir dir("bench");
  const std::filesystem::path study = dir / "bad_study.toml";
  test::write_text(study, std::string("scenario = \"") + ENGARDE_SOURCE_DIR +
                              "/examples/example1.toml\"\n[attacks]\nkind = \"generated\"\n"
                              "count = 0\n[[variant]]\nname = \"rhe\"\n");
  const test::CliResult r = test::run_cli({"bench", study.string()}, dir.path());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("bad_study.toml:4: attacks.count: expected an integer"), std::string::npos)
      << r.err;
  EXPECT_EQ(r.err.find("robot"), std::string::npos) << r.err;
}

TEST(BenchCommand, RejectsAnUnknownSolver) {
  test::ScratchDir dir("bench");
  const test::CliResult r =
      test::run_cli({"bench", "examples/example1.toml", "--solver", "osqp"}, dir.path());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("--solver"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace engarde
