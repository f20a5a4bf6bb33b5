// `engarde bench` (issue 6): the replay prints the timing table and the comparison with IPOPT,
// and --list-misses names exactly the compared cycles that the summary counts as misses.
#include <gtest/gtest.h>

#include <regex>
#include <sstream>
#include <string>

#include "cli_support.hpp"

namespace engarde {
namespace {

int count_lines_starting(const std::string& text, const std::string& prefix) {
  std::istringstream in(text);
  int n = 0;
  for (std::string line; std::getline(in, line);) n += line.rfind(prefix, 0) == 0;
  return n;
}

// The converged SQP on two attacks: the table's rows, and as many miss lines as the summary
// counts misses (when written, none: 8 of 8 within; the next test has misses).
TEST(BenchCommand, PrintsTheTableAndListsEachMiss) {
  test::ScratchDir dir("bench");
  const test::CliResult r = test::run_cli(
      {"bench", "examples/baselines.toml", "--attacks", "2", "--solver", "sqp", "--ipopt-every",
       "4", "--no-measured-delay", "--list-misses"},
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
// is a miss, and each must be named, with its run, cycle and cost against IPOPT's.
TEST(BenchCommand, ListsEveryMissOfTheOneQpController) {
  test::ScratchDir dir("bench");
  const test::CliResult r = test::run_cli(
      {"bench", "examples/baselines.toml", "--attacks", "3", "--solver", "sqp", "--ipopt-every",
       "1", "--no-measured-delay", "--list-misses", "--set", "controller.sqp_iterations=1",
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

TEST(BenchCommand, RejectsAnUnknownSolver) {
  test::ScratchDir dir("bench");
  const test::CliResult r =
      test::run_cli({"bench", "examples/example1.toml", "--solver", "osqp"}, dir.path());
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("--solver"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace engarde
