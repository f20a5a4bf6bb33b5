#pragma once
/// @file figures.hpp
/// @brief The figures `engarde run --out` and `engarde study --out` write (docs/figures.md):
/// every one as SVG and PNG, with axis labels, units, a legend and a title naming the scenario.
///
/// Run figures (DIR = run folder / figures):
///  - snapshots:    both arms at five instants from the start to contact, inclined view on top,
///                  lateral view below (paper Figs. 3-4);
///  - camera_view:  the 1600x1200 image with the tip and base tracks as the camera saw them,
///                  darker = later, and a strip marking the frames where they were out of view;
///  - estimate:     true and estimated attacker swords in the defender's sword frame with their
///                  projections on the blocking plane, at two instants (paper Fig. 5);
///  - joints, commands, margins: time series of the joint angles (true, estimated) and commands
///                  with their bounds, the blade distance, the constraint margins and the error.
/// Study figures: error_boxes (paper Fig. 6), block_rate, contact_time, solve_time.
#include <string>
#include <vector>

#include "engarde/io/study.hpp"
#include "engarde/simulation/simulator.hpp"
#include "engarde/simulation/study.hpp"

namespace engarde {

/// @brief One run to draw, and the label that names it in titles and legends.
struct LabelledRun {
  std::string label;
  const Scenario* scenario = nullptr;
  const RunResult* result = nullptr;
};

/// @brief The `count` snapshot instants: evenly from 0 to the end of the attack (contact, hit or
/// the end of the run), each snapped to a recorded trajectory step, s. Under physics, when the
/// blades met, the five are the start, half-way to the first touch, the first touch, the last
/// touch and the hit or the end.
std::vector<double> snapshot_times(const RunResult& r, int count = 5);

/// @brief The trajectory row nearest to time t (the run must have a trajectory).
const TrajectoryRow& row_at(const RunResult& r, double t);

/// @brief Margins of the constraints of eqs. (hbp_cons), (hbox_cons) for the true attacker at one
/// step, mm; >= 0 where the constraint holds.
struct ConstraintMargins {
  double plane_tip = 0.0, plane_base = 0.0;  ///< h_bp(attacker tip / base)
  std::vector<double> plane_target;          ///< -h_bp(target), one per target
  double box_y_tip = 0.0, box_z_tip = 0.0, box_y_base = 0.0, box_z_base = 0.0;  ///< distance to the nearer bound
};
ConstraintMargins constraint_margins(const Scenario& s, const Vec6& q_defender, const Vec6& q_attacker);

/// @brief Write every run figure into `dir` (created); returns the files written. A figure that
/// cannot be drawn throws plot::FigureError naming the reason (e.g. gnuplot missing).
std::vector<std::string> write_run_figures(const Scenario& s, const RunResult& r, const std::string& dir);

/// @brief The camera view and the estimate figure of several runs side by side (--compare):
/// DIR/camera_compare.{svg,png} and DIR/estimate_compare.{svg,png}.
std::vector<std::string> write_comparison_figures(const std::vector<LabelledRun>& runs,
                                                  const std::string& dir);

/// @brief The value of a scenario key as the resolved scenario file writes it ("0.0001"), or
/// "?" when the key is not in the file (for labels such as "controller.gamma3 = 0.0001").
std::string scenario_value(const Scenario& s, const std::string& key);

/// @brief Write the study figures into `dir`; returns the files written.
std::vector<std::string> write_study_figures(const StudySpec& spec, const std::vector<RunRecord>& records,
                                             const std::string& dir);

/// @brief Convert an SVG file to PNG with rsvg-convert; throws plot::FigureError when it fails.
void svg_to_png(const std::string& svg_path, const std::string& png_path);

}  // namespace engarde
