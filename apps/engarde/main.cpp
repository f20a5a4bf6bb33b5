// engarde: command-line front end. Each subcommand reads a scenario (with --set overrides),
// does one job, and exits 0 on success, 2 on bad input, 1 on any other failure.
#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>

#include "commands.hpp"
#include "engarde/report/run_output.hpp"
#include "engarde/io/scenario.hpp"
#include "engarde/viz/camera_frames.hpp"
#include "engarde/viz/scene_svg.hpp"

namespace {

engarde::Scenario load(const std::string& path, const std::vector<std::string>& sets) {
  std::vector<engarde::Override> overrides;
  for (const auto& s : sets) overrides.push_back(engarde::parse_override(s));
  return engarde::load_scenario(path, overrides);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"engarde: simultaneous receding-horizon estimation and control of a fencing arm"};
  app.require_subcommand(1);

  std::string scenario_path, out_dir = "out";
  std::vector<std::string> sets;
  auto add_common = [&](CLI::App* sub) {
    sub->add_option("scenario", scenario_path, "scenario file (TOML)")->required();
    sub->add_option("--set", sets, "override a scenario key, KEY=VALUE (repeatable)");
  };

  CLI::App* check = app.add_subcommand("check", "validate a scenario and print its resolved values");
  add_common(check);
  CLI::App* draw = app.add_subcommand("draw", "draw both arms, targets and camera cone at Theta_0");
  add_common(draw);
  draw->add_option("--out", out_dir, "output folder");

  CLI::App* run = app.add_subcommand("run", "simulate one attack in closed loop and report the outcome");
  add_common(run);
  std::string run_out;
  run->add_option("--out", run_out, "write summary.json, trajectory.csv and scenario.toml here");
  bool run_html = false;
  std::vector<std::string> compare_sets;
  run->add_flag("--html", run_html, "also write OUT/replay.html, a self-contained 3-D replay");
  bool run_frames = false;
  run->add_flag("--frames", run_frames,
                "also write OUT/frames/frame_NNNN.png, the camera frames with the detections drawn");
  run->add_option("--compare", compare_sets,
                  "run again with this override too (KEY=VALUE, repeatable); figures show both runs");

  CLI::App* study = app.add_subcommand("study", "run many attacks times variants in parallel");
  std::string study_path, study_out = "out/study";
  int jobs = 2;
  bool resume = false;
  // Not required(): `engarde study merge ...` has none (checked after parsing).
  study->add_option("study", study_path, "study file (TOML)");
  study->add_option("--set", sets, "override a study key, KEY=VALUE (repeatable)");
  study->add_option("--out", study_out, "output folder");
  study->add_option("--jobs", jobs, "worker processes")->check(CLI::Range(1, 256));
  study->add_flag("--resume", resume, "keep the runs already in OUT/runs.jsonl and run the rest");
  int export_index = -1;
  study->add_option("--export", export_index,
                    "write run INDEX's resolved scenario to OUT/run-INDEX.toml and stop (replay it "
                    "with engarde run)")->check(CLI::NonNegativeNumber);
  std::string shard;
  study->add_option("--shard", shard,
                    "I/N: run only the runs whose index is I mod N (default: the Slurm array task's, "
                    "from SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT; docs/studies.md)");
  CLI::App* merge = study->add_subcommand("merge", "merge the output folders of a study's shards into one");
  std::vector<std::string> merge_dirs;
  std::string merge_out;
  merge->add_option("dirs", merge_dirs, "shard output folders (engarde study --shard I/N --out DIR)")->required();
  merge->add_option("--out", merge_out, "output folder of the whole study")->required();

  CLI::App* bench = app.add_subcommand("bench", "replay and time every estimate-and-plan cycle (docs/performance.md)");
  std::string bench_path;
  engarde::cli::BenchOptions bench_opt;
  bench->add_option("path", bench_path, "scenario or study file (TOML)")->required();
  bench->add_option("--set", sets, "override a key, KEY=VALUE (repeatable)");
  bench->add_option("--variant", bench_opt.variant, "study variant to replay (default rhe)");
  bench->add_option("--attacks", bench_opt.attacks, "first N attacks of a study only (default all)");
  bench->add_option("--solver", bench_opt.solver, "controller.solver for the replay")->check(CLI::IsMember({"sqp", "ipopt"}));
  bench->add_option("--ipopt-every", bench_opt.ipopt_every, "IPOPT cold reference every K-th cycle (0: none)");
  bench->add_flag("!--no-measured-delay", bench_opt.measured_delay, "skip the runs with sim.compute_delay = measured and none");
  bench->add_flag("--list-misses", bench_opt.list_misses, "name each cycle that misses IPOPT's optimum or falls back (stderr)");
  bench->add_option("--out", bench_opt.out, "also write bench.json, cycles.csv and figures/ here");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // A command line the parser refuses is bad input (2); --help and --version are not (0).
    return app.exit(e) == 0 ? 0 : 2;
  }
  // Bad input exits 2, any other failure 1 (the same for every subcommand).
  try {
    if (*bench || *study) {
      std::vector<engarde::Override> overrides;
      for (const auto& s : sets) overrides.push_back(engarde::parse_override(s));
      if (*bench) return engarde::cli::bench_command(bench_path, overrides, bench_opt);
      if (*merge) return engarde::cli::study_merge_command(merge_dirs, merge_out);
      if (study_path.empty()) {
        std::cerr << "error: study: a study file is required (or: engarde study merge DIR... --out DIR)\n";
        return 2;
      }
      if (export_index >= 0) return engarde::cli::study_export(study_path, overrides, study_out, export_index);
      return engarde::cli::study_command(study_path, overrides, study_out, jobs, resume, shard);
    }
    const engarde::Scenario s = load(scenario_path, sets);
    if (*check) {
      std::cout << engarde::describe(s) << "ok: " << scenario_path << " is valid\n";
    } else if (*run) {
      const engarde::RunResult r = engarde::simulate(s);
      const engarde::RunMetrics m = engarde::compute_metrics(r);
      std::cout << engarde::run_report(s, m);
      if (!run_out.empty()) {
        std::filesystem::create_directories(run_out);
        engarde::write_file_atomic(run_out + "/summary.json", engarde::summary_json(s, m));
        engarde::write_file_atomic(run_out + "/trajectory.csv", engarde::trajectory_csv(r));
        engarde::write_file_atomic(run_out + "/scenario.toml", engarde::to_toml(s));
        std::cout << "wrote " << run_out << "/summary.json, trajectory.csv, scenario.toml\n";
        if (run_frames) {
          const engarde::CameraFramesWritten w = engarde::write_camera_frames(s, r, run_out);
          std::cout << "wrote " << w.frames << " camera frames in " << w.dir << "\n";
          if (w.differing) {
            std::cerr << "warning: " << w.differing
                      << " frames segmented whole differ from the loop's region segmentation:";
            for (long n : w.differing_frames) std::cerr << " " << n;
            std::cerr << "\n";
          }
        }
        if (const int rc = engarde::cli::run_figures(s, r, run_out, run_html, scenario_path, sets, compare_sets))
          return rc;
      } else if (run_html || run_frames || !compare_sets.empty()) {
        std::cerr << "error: --html, --frames and --compare write into the --out folder: give --out\n";
        return 2;
      }
    } else if (*draw) {
      std::filesystem::create_directories(out_dir);
      const std::string file = out_dir + "/scene.svg";
      engarde::write_scene_svg(s, file);  // and scene.png beside it
      std::cout << "wrote " << file << " and " << out_dir << "/scene.png\n";
    }
  } catch (const engarde::ScenarioError& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
