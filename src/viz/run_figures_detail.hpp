#pragma once
// Internal to src/viz: what the figures of one run share. run_figures.cpp holds the public entry
// points; camera_view_figure.cpp, estimate_figure.cpp and series_figures.cpp one family each.
#include <cmath>
#include <string>
#include <vector>

#include "engarde/viz/figures.hpp"
#include "engarde/viz/gnuplot.hpp"

namespace engarde::run_figures_detail {

using plot::Figure;
using plot::number;
using plot::quote;

inline std::string ms_text(double t_s) { return number(std::round(t_s * 1e4) / 10.0, 6) + " ms"; }

/// When the attack ended: the hit, else (touch) the blades' first contact, else the last step, s.
double attack_end(const RunResult& r);
/// The outcome in words: "blocked at 191.4 ms", "hit at ...", "no contact by ...".
std::string outcome_text(const RunResult& r);

/// The attacker's sword in the defender's sword frame G_d^{-1} p, mm.
inline Vec3 in_sword_frame(const Pose& Gd, const Vec3& p) { return 1e3 * (Gd.inverse() * p); }

/// gnuplot's four margins of a plot box, at screen coordinates.
std::string margins(double l, double r, double b, double t);

/// The camera view over time (camera_view_figure.cpp), one column per run.
Figure camera_figure(const std::vector<LabelledRun>& runs, const std::string& name);
/// The estimate against truth in the defender's sword frame (estimate_figure.cpp), one row per run.
Figure estimate_figure(const std::vector<LabelledRun>& runs, const std::string& name);

/// The time series of one run (series_figures.cpp): the table every panel plots, with the range
/// of each joint's angle [0] and velocity [1] in it, deg and deg/s; and the figures from it.
std::string series_table(const Scenario& s, const RunResult& r, double y_range[2][6][2]);
Figure joints_figure(const Scenario& s, const RunResult& r, const std::string& table,
                     const double y_range[2][6][2], bool commands);
Figure margins_figure(const Scenario& s, const RunResult& r, const std::string& table);

/// The defender servo's scale over time (servo_figure.cpp; physics runs only): the share of
/// the acceleration asked that the torque limits let through, and the joint that set it.
Figure servo_figure(const Scenario& s, const RunResult& r);

}  // namespace engarde::run_figures_detail
