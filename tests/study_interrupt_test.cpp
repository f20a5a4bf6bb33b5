// Output integrity of `engarde study` (issue 8): a study stopped by SIGTERM or SIGINT keeps
// every finished run as an intact line of runs.jsonl and exits 130; `--resume` runs only what is
// missing, and the final runs.csv has every run exactly once. Runs the built binary as a child.
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <thread>

#include "cli_support.hpp"

namespace engarde {
namespace {

namespace fs = std::filesystem;
using test::read_text;
using test::ScratchDir;

constexpr int kAttacks = 8;

// 8 generated attacks that hit by 200 ms, one variant with cheap solves (EKF, 3 IPOPT
// iterations): about a second per run on a loaded machine.
fs::path write_study(const ScratchDir& dir) {
  const fs::path example = fs::path(ENGARDE_SOURCE_DIR) / "examples/example1.toml";
  const fs::path p = dir / "study.toml";
  test::write_text(p, "name = \"interrupt\"\nscenario = \"" + example.string() +
                          "\"\nset = [\"camera.noise_px=1\", \"controller.max_iterations=3\", \"estimator.kind=ekf\"]\n"
                          "[attacks]\nkind = \"generated\"\ncount = " + std::to_string(kAttacks) +
                          "\nseed = 5\nhit_min_ms = 120\nhit_max_ms = 200\n");
  return p;
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

// Every line is a whole JSON record ending in a newline, no index twice; returns the indices.
std::set<int> check_jsonl(const fs::path& p) {
  const std::string text = read_text(p);
  EXPECT_TRUE(text.empty() || text.back() == '\n') << "last line cut short";
  std::set<int> seen;
  for (const std::string& l : lines_of(text)) {
    nlohmann::json j;
    EXPECT_NO_THROW(j = nlohmann::json::parse(l)) << l;
    const int index = j.value("index", -1);
    EXPECT_TRUE(seen.insert(index).second) << "run " << index << " twice";
    EXPECT_EQ(j.value("error", std::string("?")), "") << l;
  }
  return seen;
}

int count_lines(const fs::path& p) {
  std::error_code ec;
  if (!fs::exists(p, ec)) return 0;
  return static_cast<int>(lines_of(read_text(p)).size());
}

void interrupt_and_resume(int signal_number, const std::string& jobs) {
  ScratchDir dir("study_interrupt");
  const fs::path study = write_study(dir), out = dir / "out", jsonl = out / "runs.jsonl";
  const pid_t pid = test::spawn_cli({"study", study.string(), "--out", out.string(), "--jobs", jobs},
                                    dir.path(), "first");
  // Wait until a few runs are on disk, then stop it.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(90);
  int status = 0;
  while (count_lines(jsonl) < 2 && std::chrono::steady_clock::now() < deadline) {
    ASSERT_EQ(::waitpid(pid, &status, WNOHANG), 0) << "the study ended early: " << read_text(dir / "first.stderr");
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_GE(count_lines(jsonl), 2) << "the study did not start";
  ASSERT_EQ(::kill(pid, signal_number), 0);
  const test::CliResult first = test::wait_cli(pid, dir.path(), "first");
  EXPECT_EQ(first.exit_code, 130) << first.err;
  EXPECT_NE(first.out.find("continue with --resume"), std::string::npos) << first.out;

  const std::set<int> kept = check_jsonl(jsonl);
  ASSERT_LT(static_cast<int>(kept.size()), kAttacks) << "every run finished before the signal";
  const nlohmann::json summary = nlohmann::json::parse(read_text(out / "summary.json"));
  EXPECT_TRUE(summary.at("interrupted").get<bool>());
  EXPECT_EQ(summary.at("runs_finished").get<int>(), static_cast<int>(kept.size()));
  for (const auto& e : fs::directory_iterator(out))  // no temporary file left behind
    EXPECT_EQ(e.path().string().find(".tmp"), std::string::npos) << e.path();

  // A line cut short (as a kill -9 in mid-write would leave) is dropped and its run redone.
  { std::ofstream(jsonl, std::ios::app) << "{\"index\": 7, \"attack\""; }

  const test::CliResult second =
      test::run_cli({"study", study.string(), "--out", out.string(), "--jobs", jobs, "--resume"}, dir.path());
  ASSERT_EQ(second.exit_code, 0) << second.err;
  EXPECT_NE(second.err.find("resume: " + std::to_string(kept.size()) + " of " + std::to_string(kAttacks)),
            std::string::npos)
      << second.err;
  const std::set<int> all = check_jsonl(jsonl);
  EXPECT_EQ(static_cast<int>(all.size()), kAttacks);
  for (int i : kept) EXPECT_TRUE(all.count(i));

  // runs.csv: a header and every (variant, attack) exactly once.
  const std::vector<std::string> rows = lines_of(read_text(out / "runs.csv"));
  ASSERT_EQ(static_cast<int>(rows.size()), kAttacks + 1);
  std::set<int> attacks;
  for (size_t r = 1; r < rows.size(); ++r) {
    const auto a = rows[r].find(','), b = rows[r].find(',', a + 1);
    EXPECT_TRUE(attacks.insert(std::stoi(rows[r].substr(a + 1, b - a - 1))).second) << rows[r];
  }
  EXPECT_EQ(static_cast<int>(attacks.size()), kAttacks);
  EXPECT_FALSE(nlohmann::json::parse(read_text(out / "summary.json")).at("interrupted").get<bool>());
}

TEST(StudyInterrupt, SigtermKeepsFinishedRunsAndResumeCompletes) { interrupt_and_resume(SIGTERM, "2"); }

TEST(StudyInterrupt, SigintKeepsFinishedRunsAndResumeCompletes) { interrupt_and_resume(SIGINT, "1"); }

}  // namespace
}  // namespace engarde
