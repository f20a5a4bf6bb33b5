// Studies in shards (issue 22): three shards of examples/paper_study.toml (3 attacks, the RTI)
// run through GNU parallel and merged equal the unsharded study, timings aside; a shard
// interrupted and resumed merges the same; the Slurm array variables pick the shard and --shard
// wins; and the merge refuses shards of another study, of other settings, overlapping and
// missing shards, with exit 2 and a message naming them. Runs the built binary as a child.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli_support.hpp"
#include "engarde/simulation/study.hpp"
#include "engarde/report/study_merge.hpp"

namespace engarde {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using test::read_text;
using test::ScratchDir;

const std::string kStudy = std::string(ENGARDE_SOURCE_DIR) + "/examples/paper_study.toml";
// paper_study.toml made small and fast: 3 attacks x 2 variants, the real-time SQP (one QP per
// cycle) instead of IPOPT.
const std::vector<std::string> kSmall = {
    "--set", "attacks.count=3", "--set",
    "set=[\"camera.noise_px=1\", \"controller.solver=\\\"sqp\\\"\", \"controller.sqp_iterations=1\", "
    "\"controller.sqp_retry=\\\"none\\\"\"]"};

std::vector<std::string> study_args(const std::vector<std::string>& extra) {
  std::vector<std::string> a = {"study", kStudy};
  a.insert(a.end(), kSmall.begin(), kSmall.end());
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

// Run `program args...` (found on PATH) with `env` added, output captured; returns its result.
test::CliResult run_program(const std::string& program, const std::vector<std::string>& args,
                            const fs::path& io_dir, const std::vector<std::string>& env = {}) {
  static int serial = 0;
  const std::string tag = "p" + std::to_string(serial++);
  std::vector<std::string> argv_s{program};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  const std::string out = (io_dir / (tag + ".stdout")).string(), err = (io_dir / (tag + ".stderr")).string();
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    for (const std::string& e : env) ::putenv(const_cast<char*>(e.c_str()));
    const int fo = ::open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int fe = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fo < 0 || fe < 0) ::_exit(126);
    ::dup2(fo, 1);
    ::dup2(fe, 2);
    ::execvp(argv[0], argv.data());
    ::_exit(127);
  }
  return test::wait_cli(pid, io_dir, tag);
}

test::CliResult engarde(const std::vector<std::string>& args, const fs::path& io_dir,
                        const std::vector<std::string>& env = {}) {
  return run_program(test::engarde_binary(), args, io_dir, env);
}

// The outputs without what depends on the machine's speed: summary.json without each variant's
// "timing", runs.csv without the cycle-time and overrun columns, runs.jsonl without the per-cycle
// times, the overruns and the physical limit's wall time.
json summary_sans_timing(const fs::path& dir) {
  json j = json::parse(read_text(dir / "summary.json"));
  for (json& v : j.at("variants")) v.erase("timing");
  return j;
}
std::vector<std::vector<std::string>> csv_sans_timing(const fs::path& dir) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(read_text(dir / "runs.csv"));
  std::vector<bool> keep;
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells, kept;
    std::stringstream ls(line);
    for (std::string c; std::getline(ls, c, ',');) cells.push_back(c);
    if (keep.empty())
      for (const std::string& c : cells)
        keep.push_back(c.rfind("cycle_ms", 0) != 0 && c != "compute_overruns");
    for (size_t i = 0; i < cells.size(); ++i)
      if (i >= keep.size() || keep[i]) kept.push_back(cells[i]);
    rows.push_back(kept);
  }
  return rows;
}
std::vector<json> jsonl_sans_timing(const fs::path& dir) {
  std::vector<json> out;
  std::istringstream in(read_text(dir / "runs.jsonl"));
  for (std::string line; std::getline(in, line);) {
    json j = json::parse(line);
    for (const char* k : {"rhe_ms", "rhc_ms", "cycle_ms", "compute_overruns"}) j.erase(k);
    if (j.contains("limit")) j["limit"].at(3) = nullptr;  // the physical limit's wall_ms
    out.push_back(j);
  }
  return out;
}

void expect_same_study(const fs::path& a, const fs::path& b) {
  EXPECT_EQ(summary_sans_timing(a), summary_sans_timing(b));
  EXPECT_EQ(csv_sans_timing(a), csv_sans_timing(b));
  EXPECT_EQ(jsonl_sans_timing(a), jsonl_sans_timing(b));
  EXPECT_EQ(json::parse(read_text(a / "study.json")), json::parse(read_text(b / "study.json")));
  // The figures that do not show solve times are the same drawings.
  for (const char* f : {"error_boxes.svg", "block_rate.svg", "contact_time.svg"}) {
    const fs::path fa = a / "figures" / f, fb = b / "figures" / f;
    if (fs::exists(fa) || fs::exists(fb)) {
      EXPECT_EQ(read_text(fa), read_text(fb)) << f;
    }
  }
}

// The whole study (one/) and its three shards (s0/, s1/, s2/) are computed once and read by
// every test of the suite. ctest runs each test in its own process, so CMakeLists.txt computes
// them in a fixture test, StudyShards.ComputeTheStudyAndItsShards (this suite's first test with
// ENGARDE_SHARD_STUDY_FRESH set), into ENGARDE_SHARD_STUDY_DIR, where the other tests find them;
// each test writes its own folders in a scratch folder of its own. Run by hand without the
// variable, a process computes them at most once, in its scratch folder, for the tests that
// need them.
class StudyShards : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<ScratchDir>("study_shard");
    const char* shared = std::getenv("ENGARDE_SHARD_STUDY_DIR");
    computed_ = shared && *shared ? fs::path(shared) : dir_->path();
    if (shared && std::getenv("ENGARDE_SHARD_STUDY_FRESH")) fs::remove_all(computed_);
    fs::create_directories(computed_);
  }
  static void TearDownTestSuite() { dir_.reset(); }
  // "" once the study ran whole (--jobs 2) into one/, else why not.
  static std::string whole() {
    static const std::string why = once("one", [] {
      const test::CliResult r = engarde(study_args({"--out", at("one").string(), "--jobs", "2"}), dir_->path());
      return r.exit_code == 0 ? "" : "the whole study failed: " + r.err;
    });
    return why;
  }
  // "" once GNU parallel ran shards 0/3, 1/3 and 2/3 into s0/, s1/ and s2/, as a user would
  // (-q: pass the arguments through its shell unchanged).
  static std::string shards() {
    static const std::string why = once("shards", [] {
      std::vector<std::string> p = {"-q", "--halt", "now,fail=1", test::engarde_binary()};
      const auto a = study_args({"--shard", "{}/3", "--out", (computed_ / "s{}").string()});
      p.insert(p.end(), a.begin(), a.end());
      for (const char* s : {":::", "0", "1", "2"}) p.push_back(s);
      const test::CliResult r = run_program("parallel", p, dir_->path());
      return r.exit_code == 0 ? "" : "GNU parallel (scripts/setup.sh installs it): " + r.err + r.out;
    });
    return why;
  }
  // `run` unless a process already did it in the computed folder (it left NAME.done there).
  template <class Run>
  static std::string once(const std::string& name, Run run) {
    const fs::path done = computed_ / (name + ".done");
    if (fs::exists(done)) return "";
    const std::string why = run();
    if (why.empty()) test::write_text(done, "");
    return why;
  }
  // The computed folders (one, s0, s1, s2) where they were computed; any other in this test's own.
  static fs::path at(const std::string& name) {
    const bool computed = name == "one" || name == "s0" || name == "s1" || name == "s2";
    return (computed ? computed_ : dir_->path()) / name;
  }
  test::CliResult merge(const std::vector<std::string>& shards, const std::string& out) {
    std::vector<std::string> a = {"study", "merge"};
    for (const std::string& s : shards) a.push_back(at(s).string());
    a.push_back("--out");
    a.push_back(at(out).string());
    return engarde(a, dir_->path());
  }
  static void copy(const std::string& from, const std::string& to) {
    fs::copy(at(from), at(to), fs::copy_options::recursive);
  }

  static std::unique_ptr<ScratchDir> dir_;
  static fs::path computed_;
};
std::unique_ptr<ScratchDir> StudyShards::dir_;
fs::path StudyShards::computed_;

TEST_F(StudyShards, ThreeShardsMergedEqualTheWholeStudy) {
  ASSERT_EQ(whole(), "");
  ASSERT_EQ(shards(), "");
  for (int i = 0; i < 3; ++i) {
    const json meta = json::parse(read_text(at("s" + std::to_string(i)) / "study.json"));
    EXPECT_EQ(meta.at("shard").at("index"), i);
    EXPECT_EQ(meta.at("shard").at("count"), 3);
    // Shard i holds runs i and i + 3 of the 6, with the whole study's hash.
    const auto runs = jsonl_sans_timing(at("s" + std::to_string(i)));
    ASSERT_EQ(runs.size(), 2u);
    EXPECT_EQ(runs[0].at("index"), i);
    EXPECT_EQ(runs[1].at("index"), i + 3);
    EXPECT_EQ(json::parse(read_text(at("s" + std::to_string(i)) / "summary.json")).at("study_hash"),
              json::parse(read_text(at("one") / "summary.json")).at("study_hash"));
  }
  const test::CliResult m = merge({"s2", "s0", "s1"}, "all");  // any order
  ASSERT_EQ(m.exit_code, 0) << m.err;
  expect_same_study(at("one"), at("all"));
  EXPECT_EQ(summary_sans_timing(at("all")).at("runs_finished"), 6);
}

TEST_F(StudyShards, AnInterruptedShardIsRefusedThenResumedAndMerged) {
  ASSERT_EQ(whole(), "");
  ASSERT_EQ(shards(), "");
  copy("s1", "s1cut");
  // The shard's last run never finished.
  std::string text = read_text(at("s1cut") / "runs.jsonl");
  text.erase(text.find('\n') + 1);
  test::write_text(at("s1cut") / "runs.jsonl", text);
  const test::CliResult bad = merge({"s0", "s1cut", "s2"}, "cut");
  EXPECT_EQ(bad.exit_code, 2) << bad.err;
  EXPECT_NE(bad.err.find("s1cut (shard 1/3) lacks run 4"), std::string::npos) << bad.err;
  EXPECT_NE(bad.err.find("--resume"), std::string::npos) << bad.err;

  // Resuming it as another shard would mix two shards' runs in one folder.
  const test::CliResult wrong = engarde(study_args({"--shard", "2/3", "--out", at("s1cut").string(), "--resume"}),
                                        dir_->path());
  EXPECT_EQ(wrong.exit_code, 2);
  EXPECT_NE(wrong.err.find("holds shard 1/3 of study \"paper_study\""), std::string::npos) << wrong.err;

  const test::CliResult resumed = engarde(study_args({"--shard", "1/3", "--out", at("s1cut").string(), "--resume"}),
                                          dir_->path());
  ASSERT_EQ(resumed.exit_code, 0) << resumed.err;
  EXPECT_NE(resumed.err.find("resume: 1 of 2 runs already done"), std::string::npos) << resumed.err;
  const test::CliResult m = merge({"s0", "s1cut", "s2"}, "resumed");
  ASSERT_EQ(m.exit_code, 0) << m.err;
  expect_same_study(at("one"), at("resumed"));
}

TEST_F(StudyShards, SlurmArrayVariablesPickTheShardAndShardWins) {
  ASSERT_EQ(shards(), "");
  const std::vector<std::string> env = {"SLURM_ARRAY_TASK_ID=5", "SLURM_ARRAY_TASK_COUNT=6"};
  const test::CliResult r = engarde(study_args({"--out", at("slurm").string()}), dir_->path(), env);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(json::parse(read_text(at("slurm") / "study.json")).at("shard"), json({{"index", 5}, {"count", 6}}));
  const auto runs = jsonl_sans_timing(at("slurm"));
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0], jsonl_sans_timing(at("s2"))[1]);  // run 5, as in the shard 2/3

  // --shard wins over the variables; bad variables without --shard are bad input.
  const std::vector<std::string> bad_env = {"SLURM_ARRAY_TASK_ID=7", "SLURM_ARRAY_TASK_COUNT=3"};
  const test::CliResult bad = engarde(study_args({"--out", at("slurm_bad").string()}), dir_->path(), bad_env);
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("SLURM_ARRAY_TASK_ID=7"), std::string::npos) << bad.err;
  EXPECT_NE(bad.err.find("--array=0-2"), std::string::npos) << bad.err;
}

TEST_F(StudyShards, BadShardArgumentsAreRefused) {
  for (const char* s : {"3/3", "-1/3", "1/0", "1", "a/b", "1/3x", "/3"}) {
    const test::CliResult r = engarde(study_args({"--shard", s, "--out", at("bad").string()}), dir_->path());
    EXPECT_EQ(r.exit_code, 2) << s;
    EXPECT_NE(r.err.find(std::string("--shard ") + s + ": expected I/N"), std::string::npos) << r.err;
  }
}

TEST_F(StudyShards, MergeRefusesADifferentStudy) {
  ASSERT_EQ(shards(), "");
  const test::CliResult other =
      engarde(study_args({"--set", "name=\"other\"", "--shard", "5/6", "--out", at("other").string()}), dir_->path());
  ASSERT_EQ(other.exit_code, 0) << other.err;
  const test::CliResult m = merge({"s0", "s1", "other"}, "x");
  EXPECT_EQ(m.exit_code, 2);
  EXPECT_NE(m.err.find("different studies"), std::string::npos) << m.err;
  EXPECT_NE(m.err.find("other (study \"other\""), std::string::npos) << m.err;
  EXPECT_FALSE(fs::exists(at("x") / "summary.json"));
}

TEST_F(StudyShards, MergeRefusesDifferentSettings) {
  ASSERT_EQ(shards(), "");
  // The same study with another attack seed, and with another camera noise: other runs.
  const test::CliResult seed =
      engarde(study_args({"--set", "attacks.seed=7", "--shard", "5/6", "--out", at("seed7").string()}), dir_->path());
  ASSERT_EQ(seed.exit_code, 0) << seed.err;
  const test::CliResult m = merge({"s0", "s1", "seed7"}, "x");
  EXPECT_EQ(m.exit_code, 2);
  EXPECT_NE(m.err.find("different settings: attacks"), std::string::npos) << m.err;
  EXPECT_NE(m.err.find("seed7 (study \"paper_study\""), std::string::npos) << m.err;
}

TEST_F(StudyShards, MergeRefusesOverlappingShards) {
  ASSERT_EQ(shards(), "");
  copy("s0", "s0copy");
  const test::CliResult m = merge({"s0", "s1", "s2", "s0copy"}, "x");
  EXPECT_EQ(m.exit_code, 2);
  EXPECT_NE(m.err.find("overlapping shards: " + at("s0").string() + " (shard 0/3) and " + at("s0copy").string() +
                       " (shard 0/3) both hold runs 0, 3"),
            std::string::npos)
      << m.err;
  const test::CliResult twice = merge({"s0", "s1", "s2", "s1"}, "x");
  EXPECT_EQ(twice.exit_code, 2);
  EXPECT_NE(twice.err.find(at("s1").string() + " is given twice"), std::string::npos) << twice.err;
}

TEST_F(StudyShards, MergeRefusesMissingShards) {
  ASSERT_EQ(shards(), "");
  const test::CliResult m = merge({"s0", "s2"}, "x");
  EXPECT_EQ(m.exit_code, 2);
  EXPECT_NE(m.err.find("missing shard: runs 1, 4 are in no folder given (shard 1/3"), std::string::npos) << m.err;
  const test::CliResult none = merge({"s0", "nowhere"}, "x");
  EXPECT_EQ(none.exit_code, 2);
  EXPECT_NE(none.err.find("nowhere/study.json: missing"), std::string::npos) << none.err;
}

TEST(StudyHash, SameStudySameHashAnySettingChangesIt) {
  const StudySpec a = load_study(kStudy, {{"attacks.count", "2"}});
  const std::string h = study_hash(a, expand_study(a));
  EXPECT_EQ(h.rfind("fnv1a64:", 0), 0u);
  EXPECT_EQ(h.size(), 8u + 16u);
  EXPECT_EQ(study_hash(a, expand_study(a)), h);
  const StudySpec b = load_study(kStudy, {{"attacks.count", "2"}, {"set", "[\"camera.noise_px=1.5\"]"}});
  EXPECT_NE(study_hash(b, expand_study(b)), h);
  // A setting that reaches the runs only through a scenario: the resolved runs differ.
  std::vector<StudyRun> runs = expand_study(a);
  runs[1].scenario.controller.gamma3 *= 2;
  EXPECT_NE(study_hash(a, runs), h);
}

TEST(StudyHash, AShardsExpansionKeepsItsRunsAndHashesThemAll) {
  const StudySpec a = load_study(kStudy, {{"attacks.count", "3"}});
  const std::vector<StudyRun> all = expand_study(a);
  std::string hash;
  const std::vector<StudyRun> shard = expand_study(a, [](int i) { return i % 3 == 1; }, &hash);
  EXPECT_EQ(hash, study_hash(a, all));
  ASSERT_EQ(shard.size(), all.size());
  const std::string empty = to_toml(Scenario{});
  for (size_t i = 0; i < all.size(); ++i) {
    EXPECT_EQ(shard[i].attack, all[i].attack);
    EXPECT_EQ(shard[i].variant, all[i].variant);
    EXPECT_EQ(to_toml(shard[i].scenario), i % 3 == 1 ? to_toml(all[i].scenario) : empty) << i;
  }
}

TEST(StudyShard, ParsesIOfNAndContainsIModN) {
  const StudyShard s = parse_shard("2/5", "--shard 2/5");
  EXPECT_EQ(s.index, 2);
  EXPECT_EQ(s.count, 5);
  EXPECT_TRUE(s.contains(7));
  EXPECT_FALSE(s.contains(8));
  EXPECT_THROW(parse_shard("5/5", "--shard 5/5"), ScenarioError);
}

}  // namespace
}  // namespace engarde
