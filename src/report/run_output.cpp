#include "engarde/report/run_output.hpp"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

namespace engarde {
namespace {

using nlohmann::json;

json opt(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }
json dist(const Distribution& d) {
  return {{"median", d.median}, {"p99", d.p99}, {"max", d.max}, {"count", d.count}};
}
json touch_point(const std::optional<TouchPoint>& p) {
  if (!p) return nullptr;
  return {{"time_ms", p->time_ms}, {"defender_mm", p->defender_mm}, {"attacker_mm", p->attacker_mm}};
}

json median_max(const Distribution& d) { return {{"median", d.median}, {"max", d.max}}; }

// The points the ideal camera sees that this one missed, by the segmenter's reason.
json missed_by(const RunMetrics& m) {
  json j = json::object();
  for (int k = 1; k < kMissReasons; ++k) j[camera_miss_key(k)] = m.camera_missed_by[k];
  return j;
}

}  // namespace

std::string summary_json(const Scenario& s, const RunMetrics& m) {
  json per_joint = json::array();
  for (const auto& d : m.joint_error_deg) per_joint.push_back(median_max(d));
  json j = {
      {"scenario", s.name},
      {"outcome", to_string(m.outcome)},
      {"referee", m.referee == Referee::kTouch ? "touch" : "physics"},
      {"contact_time_ms", opt(m.contact_time_ms)},
      {"blades",
       {{"first_contact_ms", opt(m.contact_time_ms)},
        {"contacts", m.contacts},
        {"max_contact_force_n", m.referee == Referee::kTouch ? json(nullptr) : json(m.max_contact_force_n)},
        {"first_touch", touch_point(m.first_touch)},
        {"last_touch", touch_point(m.last_touch)}}},
      {"hit_time_ms", opt(m.hit_time_ms)},
      {"undefended_hit_time_ms", opt(m.undefended_hit_time_ms)},
      {"servo", m.servo_scale_median ? json{{"scale_median", *m.servo_scale_median},
                                            {"scaled_share", m.servo_scaled_share},
                                            {"limiting_joint", m.servo_limiting_joint},
                                            {"limiting_share", m.servo_limiting_share}}
                                     : json(nullptr)},
      {"limit", m.limit_computed ? json{{"blockable", m.limit_blockable},
                                        {"earliest_block_ms", opt(m.limit_earliest_block_ms)},
                                        {"reaction_ms", m.limit_reaction_ms},
                                        {"evaluations", m.limit_evaluations},
                                        {"wall_ms", m.limit_wall_ms}}
                                 : json(nullptr)},
      {"reached", m.reached_computed ? json{{"meet_ms", opt(m.reached_meet_ms)}, {"rollouts", m.reached_rollouts}}
                                     : json(nullptr)},
      {"replays", m.replays_computed ? json{{"samples", m.replays_samples},
                                            {"blocked", m.replays_blocked},
                                            {"reproduced", m.replays_reproduced},
                                            {"blocked_met", {{"replays", m.replays_blocked_met},
                                                             {"first_touch", touch_point(m.replays_blocked_touch)}}},
                                            {"other_met", {{"replays", m.replays_other_met},
                                                           {"first_touch", touch_point(m.replays_other_touch)}}},
                                            {"faster", [&] {
                                               json f = json::array();  // per stretch, per joint
                                               for (const Vec6& d : m.replays_faster)
                                                 f.push_back(std::vector<double>(d.data(), d.data() + kJoints));
                                               return f;
                                             }()},
                                            {"sd", s.sim.replay_sd},
                                            {"segment_ms", s.sim.replay_segment * 1e3},
                                            {"window", to_string(s.sim.replay_window)}}
                                     : json(nullptr)},
      {"visible_fraction", m.visible_fraction},
      {"tip_visible_fraction", m.tip_visible_fraction},
      {"base_visible_fraction", m.base_visible_fraction},
      {"frames", {{"total", m.frames}, {"both_seen", m.frames_both_seen}, {"dropped", m.frames_dropped}}},
      {"estimation_error",
       {{"joints_deg", median_max(m.joints_error_deg)},
        {"per_joint_deg", per_joint},
        {"tip_mm", median_max(m.tip_error_mm)},
        {"base_mm", median_max(m.base_error_mm)},
        {"cycles", m.tip_error_mm.count}}},
      {"timing", {{"rhe_ms", dist(m.rhe_ms)}, {"rhc_ms", dist(m.rhc_ms)}, {"cycle_ms", dist(m.cycle_ms)}}},
      {"rhc_iterations", dist(m.rhc_iterations)},
      {"solves",
       {{"ok", m.rhc_ok}, {"suboptimal", m.rhc_suboptimal}, {"slack", m.rhc_slack},
        {"slack_mm", dist(m.rhc_slack_mm)},
        {"fallback", m.rhc_shifted + m.rhc_stopped},
        {"shifted", m.rhc_shifted}, {"stopped", m.rhc_stopped},
        {"iteration_limit", m.rhc_iteration_limit}, {"time_limit", m.rhc_time_limit}}},
      {"estimator",
       {{"kind", s.estimator.kind == EstimatorKind::kEkf ? "ekf" : "rhe"},
        {"solved", m.est_solved}, {"predicted", m.est_predicted}, {"failed", m.est_failed},
        {"diverged", m.est_diverged}, {"frames_rejected", m.frames_rejected},
        {"with_data", m.est_with_data}, {"solved_with_data", m.est_solved_with_data},
        {"frames_non_finite", m.frames_non_finite}, {"frames_out_of_order", m.frames_out_of_order},
        {"frames_outside_image", m.frames_outside_image},
        {"longest_blind_ms", m.longest_blind_ms}}},
      {"camera",
       {{"model", s.camera.model == CameraModel::kRendered ? "rendered" : "ideal"},
        {"error_px", dist(m.camera_error_px)},
        {"points_in_view", m.camera_points_in_view},
        {"detected", m.camera_detected},
        {"missed", m.camera_missed},
        {"detected_fraction", m.camera_points_in_view
                                  ? json(double(m.camera_points_in_view - m.camera_missed) / m.camera_points_in_view)
                                  : json(nullptr)},
        {"missed_by", missed_by(m)},
        {"hidden", camera_hidden(m)},
        {"partly_hidden", camera_partly_hidden(m)},
        {"wrong", m.camera_wrong},
        {"wrong_px", kWrongDetectionPx},
        {"frames_rendered", m.camera_rendered},
        {"frames_blurred", m.camera_blurred},
        {"confidence", dist(m.camera_confidence)}}},
      {"cycles", m.cycles},
      {"limit_violations", m.limit_violations},
      {"compute",
       {{"delay", to_string(s.sim.compute_delay)},
        {"budget_ms", s.sim.compute_delay == ComputeDelay::kBudget ? json(s.sim.compute_budget * 1e3)
                                                                   : json(nullptr)},
        {"overruns", m.compute_overruns}}},
  };
  return j.dump(2) + "\n";
}

std::string trajectory_csv(const RunResult& r) {
  std::ostringstream os;
  os.precision(9);
  os << "t_ms";
  const char* groups[] = {"qd", "ud", "qa", "ua", "qa_est", "ua_est"};
  for (const char* g : groups)
    for (int i = 1; i <= 6; ++i) os << "," << g << i << (g[1] == 'd' && g[0] == 'u' ? "_rad_s" : "");
  for (const char* p : {"tip", "base", "tip_est", "base_est"})
    for (const char* c : {"x", "y", "z"}) os << "," << p << "_" << c << "_m";
  os << ",tip_u_px,tip_v_px,base_u_px,base_v_px,blade_distance_m\n";
  auto vec = [&](const auto& v, bool present) {
    for (int i = 0; i < v.size(); ++i) {
      os << ",";
      if (present) os << v[i];
    }
  };
  for (const TrajectoryRow& row : r.trajectory) {
    os << row.t * 1e3;
    vec(row.qd, true);
    vec(row.ud, true);
    vec(row.qa, true);
    vec(row.ua, true);
    vec(row.qa_est, row.has_estimate);
    vec(row.ua_est, row.has_estimate);
    vec(row.tip, true);
    vec(row.base, true);
    vec(row.tip_est, row.has_estimate);
    vec(row.base_est, row.has_estimate);
    vec(row.pixels.tip, row.frame && row.pixels.tip_seen);  // empty when unseen
    vec(row.pixels.base, row.frame && row.pixels.base_seen);
    os << "," << row.blade_distance << "\n";
  }
  return os.str();
}

std::string run_report(const Scenario& s, const RunMetrics& m) {
  std::ostringstream os;
  char line[384];
  auto t = [](const std::optional<double>& v) {
    char b[32];
    if (!v) return std::string("-");
    std::snprintf(b, sizeof b, "%.1f ms", *v);
    return std::string(b);
  };
  const bool touch = m.referee == Referee::kTouch;
  os << s.name << ": " << to_string(m.outcome);
  if (touch && m.contact_time_ms) os << " at " << t(m.contact_time_ms);
  if (m.hit_time_ms) os << " at " << t(m.hit_time_ms);
  os << " (undefended hit " << t(m.undefended_hit_time_ms) << ")\n";
  std::snprintf(line, sizeof line, "  %-28s %s\n", "referee",
                touch ? "touch (the first touch of the blades ends the attack)"
                      : "physics (MuJoCo; blocked = no hit up to sim.end after the blades met)");
  os << line;
  std::snprintf(line, sizeof line, "  %-28s %s\n", touch ? "contact time" : "blades first met",
                t(m.contact_time_ms).c_str());
  os << line;
  // Where along each blade (mm from its base, the hand end): a touch near the defender's hand
  // or past the attacker's tip is a blade that slid off (docs/referee.md).
  auto where = [](const TouchPoint& p) {
    char b[128];
    std::snprintf(b, sizeof b, "%.1f ms, %.0f mm up the defender's blade, %.0f mm up the attacker's",
                  p.time_ms, p.defender_mm, p.attacker_mm);
    return std::string(b);
  };
  if (m.first_touch) {
    std::snprintf(line, sizeof line, "  %-28s %s\n", "where they first met", where(*m.first_touch).c_str());
    os << line;
  }
  if (!touch) {
    std::snprintf(line, sizeof line, "  %-28s %d separate contact(s), largest force %.1f N\n",
                  "blade contacts", m.contacts, m.max_contact_force_n);
    os << line;
    if (m.last_touch) {
      std::snprintf(line, sizeof line, "  %-28s %s\n", "where they last met", where(*m.last_touch).c_str());
      os << line;
    }
  }
  if (m.servo_scale_median) {
    // The referee's servo scales the whole arm to its weakest joint (docs/referee.md).
    std::snprintf(line, sizeof line,
                  "  %-28s scaled down in %.0f%% of the steps before the blades met, to a median %.2f of "
                  "the acceleration asked; joint %d set it in %.0f%% of those\n",
                  "defender servo", 100 * m.servo_scaled_share, *m.servo_scale_median,
                  m.servo_limiting_joint, 100 * m.servo_limiting_share);
    os << line;
  }
  std::snprintf(line, sizeof line, "  %-28s %s\n", "hit time", t(m.hit_time_ms).c_str());
  os << line;
  std::snprintf(line, sizeof line, "  %-28s %s\n", "undefended hit time", t(m.undefended_hit_time_ms).c_str());
  os << line;
  if (m.limit_computed) {
    // What any defender within the arm's limits could do at best (docs/limit.md).
    if (m.limit_blockable)
      std::snprintf(line, sizeof line, "  %-28s earliest block %.1f ms (reaction %.0f ms)\n",
                    "physical limit", *m.limit_earliest_block_ms, m.limit_reaction_ms);
    else
      std::snprintf(line, sizeof line, "  %-28s not blockable (reaction %.0f ms)\n", "physical limit",
                    m.limit_reaction_ms);
    os << line;
  }
  if (m.reached_computed) {
    // What one constant command reaches in this world (sim.reach_samples, docs/limit.md).
    if (m.reached_meet_ms)
      std::snprintf(line, sizeof line, "  %-28s meets the blade at %.1f ms (best of %d commands)\n",
                    "one command", *m.reached_meet_ms, m.reached_rollouts);
    else
      std::snprintf(line, sizeof line, "  %-28s none of %d commands met the blade before the hit\n",
                    "one command", m.reached_rollouts);
    os << line;
  }
  if (m.replays_computed) {
    // How near the other outcome the run came (sim.replay_samples, docs/referee.md).
    const char* window = s.sim.replay_window == ReplayWindow::kBeforeContact  ? "before the first touch"
                         : s.sim.replay_window == ReplayWindow::kAfterContact ? "from the first touch on"
                                                                              : "over the whole run";
    std::snprintf(line, sizeof line, "  %-28s %d of %d blocked (commands offset by %.2f of the speed limits per %.0f ms, %s)%s\n",
                  "perturbed replays", m.replays_blocked, m.replays_samples, s.sim.replay_sd,
                  s.sim.replay_segment * 1e3, window,
                  m.replays_reproduced ? "" : "; WARNING: the replay without offsets did not reproduce the run");
    os << line;
    // Where they met the blade: what set the blocking replays apart (medians of the first touch).
    auto met = [&](const char* what, int n, const std::optional<TouchPoint>& p) {
      if (!p) return std::to_string(n) + " " + what;
      char b[160];
      std::snprintf(b, sizeof b, "%d %s at %.1f ms, %.0f mm up the defender's blade, %.0f mm up the attacker's", n,
                    what, p->time_ms, p->defender_mm, p->attacker_mm);
      return std::string(b);
    };
    os << "  " << std::string(28, ' ') << " first met: " << met("that blocked", m.replays_blocked_met, m.replays_blocked_touch)
       << "; " << met("that did not", m.replays_other_met, m.replays_other_touch) << " (medians)\n";
  }
  std::snprintf(line, sizeof line, "  %-28s %.1f %% of %d frames (%d dropped)\n",
                "tip and base both seen", 100 * m.visible_fraction, m.frames, m.frames_dropped);
  os << line;
  std::snprintf(line, sizeof line, "  %-28s %.1f %% / %.1f %%\n", "tip / base seen",
                100 * m.tip_visible_fraction, 100 * m.base_visible_fraction);
  os << line;
  // The camera against the ideal projection: a rendered camera's segmentation error.
  std::snprintf(line, sizeof line,
                "  %-28s %s: error median %.3f, p99 %.3f px; %d missed, %d wrong of %d in view\n",
                "camera vs ideal projection", s.camera.model == CameraModel::kRendered ? "rendered" : "ideal",
                m.camera_error_px.median, m.camera_error_px.p99, m.camera_missed, m.camera_wrong,
                m.camera_points_in_view);
  os << line;
  if (m.camera_rendered) {
    // What the rendered camera could not see, by the segmenter's reason (docs/camera.md).
    const int other = m.camera_missed - camera_hidden(m) - camera_partly_hidden(m) -
                      camera_at_edge(m);
    std::snprintf(line, sizeof line,
                  "  %-28s %d rendered, %d blurred; missed %d hidden, %d partly hidden, %d at the "
                  "edge, %d other; confidence median %.2f\n",
                  "camera frames", m.camera_rendered, m.camera_blurred, camera_hidden(m),
                  camera_partly_hidden(m), camera_at_edge(m), other, m.camera_confidence.median);
    os << line;
  }
  if (m.tip_error_mm.count) {
    std::snprintf(line, sizeof line, "  %-28s median %.3f, max %.3f\n", "joint 1-5 error [deg]",
                  m.joints_error_deg.median, m.joints_error_deg.max);
    os << line;
    std::snprintf(line, sizeof line, "  %-28s median %.1f / %.1f, max %.1f / %.1f\n",
                  "tip / base error [mm]", m.tip_error_mm.median, m.base_error_mm.median,
                  m.tip_error_mm.max, m.base_error_mm.max);
    os << line;
    // The estimator's wall time per update, named after the kind that ran.
    std::snprintf(line, sizeof line, "  %-28s median %.3f, p99 %.3f, max %.3f\n",
                  s.estimator.kind == EstimatorKind::kEkf ? "EKF update [ms]" : "RHE solve [ms]",
                  m.rhe_ms.median, m.rhe_ms.p99, m.rhe_ms.max);
    os << line;
  }
  if (m.rhc_ms.count) {
    std::snprintf(line, sizeof line, "  %-28s median %.3f, p99 %.3f, max %.3f\n", "RHC solve [ms]",
                  m.rhc_ms.median, m.rhc_ms.p99, m.rhc_ms.max);
    os << line;
    std::snprintf(line, sizeof line, "  %-28s median %.3f, p99 %.3f, max %.3f\n", "cycle [ms]",
                  m.cycle_ms.median, m.cycle_ms.p99, m.cycle_ms.max);
    os << line;
  }
  std::snprintf(line, sizeof line,
                "  %-28s %d ok, %d suboptimal, %d slack, %d shifted, %d stopped of %d\n",
                "RHC solves", m.rhc_ok, m.rhc_suboptimal, m.rhc_slack, m.rhc_shifted,
                m.rhc_stopped, m.cycles);
  os << line;
  if (m.rhc_slack > 0) {  // how far the slack rung's plans miss the constraints (RhcSummary::slack)
    std::snprintf(line, sizeof line, "  %-28s median %.1f mm, max %.1f mm (total L1 slack per plan)\n",
                  "slack rung misses by", m.rhc_slack_mm.median, m.rhc_slack_mm.max);
    os << line;
  }
  std::snprintf(line, sizeof line, "  %-28s %d at the iteration limit, %d at the time limit\n",
                "RHC solves cut short", m.rhc_iteration_limit, m.rhc_time_limit);
  os << line;
  if (m.tip_error_mm.count) {
    std::snprintf(line, sizeof line, "  %-28s %d solved, %d predicted, %d failed, %d diverged\n",
                  "estimator updates", m.est_solved, m.est_predicted, m.est_failed, m.est_diverged);
    os << line;
    // Sensor faults, so a user sees why the estimator only predicted.
    std::snprintf(line, sizeof line, "  %-28s longest %.0f ms without a usable frame, %d frames rejected",
                  "camera blind", m.longest_blind_ms, m.frames_rejected);
    os << line;
    if (m.frames_rejected) {
      std::snprintf(line, sizeof line, " (%d non-finite, %d out of order, %d outside the image)",
                    m.frames_non_finite, m.frames_out_of_order, m.frames_outside_image);
      os << line;
    }
    os << "\n";
  }
  // When each plan took effect (sim.compute_delay), and the cycles the budget did not cover.
  if (s.sim.compute_delay == ComputeDelay::kBudget)
    std::snprintf(line, sizeof line, "  %-28s budget %.3g ms after each cycle; %d of %d cycles overran it\n",
                  "plans take effect", s.sim.compute_budget * 1e3, m.compute_overruns, m.cycles);
  else if (s.sim.compute_delay == ComputeDelay::kMeasured)
    std::snprintf(line, sizeof line, "  %-28s after each cycle's measured wall time\n", "plans take effect");
  else
    std::snprintf(line, sizeof line, "  %-28s at each cycle's time (compute taken as free)\n",
                  "plans take effect");
  os << line;
  if (m.limit_violations) {
    std::snprintf(line, sizeof line, "  %-28s %d (commands clipped to the bounds)\n",
                  "limit violations", m.limit_violations);
    os << line;
  }
  return os.str();
}

void write_file_atomic(const std::string& path, const std::string& text) {
  // A reader sees the old file or the new one, never half of one. The temporary name carries
  // the pid so two processes writing the same file do not write into each other's.
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  std::error_code ec;
  {
    std::ofstream out(tmp, std::ios::binary);
    out << text;
    out.flush();
    if (!out) {
      out.close();
      std::filesystem::remove(tmp, ec);
      throw std::runtime_error("cannot write " + tmp);
    }
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    throw std::runtime_error("cannot rename " + tmp + " to " + path + ": " + ec.message());
  }
}

}  // namespace engarde
