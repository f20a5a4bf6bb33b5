#pragma once
/// @file metrics.hpp
/// @brief The numbers a run is judged by (summary.json): outcome times, visibility, estimation
/// errors, solve times and counts of every kind of solve.
#include <array>
#include <vector>

#include "engarde/simulation/simulator.hpp"

namespace engarde {

/// The segmenter's reasons for a miss (MarkerMiss, vision/marker_segmenter.hpp), kNone included.
constexpr int kMissReasons = 7;
/// @brief The key of a MarkerMiss value in summary.json ("no_pixels", "asymmetric", ...).
const char* camera_miss_key(int reason);

/// @brief Median, 99th percentile and maximum of a sample (all zero when empty).
struct Distribution {
  int count = 0;
  double median = 0.0, p99 = 0.0, max = 0.0;
};
/// @brief Percentile by linear interpolation between order statistics, p in [0, 100].
double percentile(std::vector<double> v, double p);
Distribution distribution(const std::vector<double>& v);

/// @brief Where the blades touched: when, ms, and how far from each blade's base (the hand
/// end), mm (BladeTouch in the units of the summary).
struct TouchPoint {
  double time_ms = 0.0, defender_mm = 0.0, attacker_mm = 0.0;
};

struct RunMetrics {
  Outcome outcome = Outcome::kTimeout;
  Referee referee = Referee::kPhysics;
  /// contact_time_ms: when the blades first met (RunResult::contact_time)
  std::optional<double> contact_time_ms, hit_time_ms, undefended_hit_time_ms;
  int contacts = 0;                  ///< separate touches of the blades
  double max_contact_force_n = 0.0;  ///< physics referee, N
  /// Where the blades met first and last (RunResult::first_touch, last_touch).
  std::optional<TouchPoint> first_touch, last_touch;
  /// The physical limit (docs/limit.md): computed for this run, blockable at all, and the
  /// earliest any defender could meet the blade; its reaction time and the time it took.
  bool limit_computed = false, limit_blockable = false;
  std::optional<double> limit_earliest_block_ms;
  double limit_reaction_ms = 0.0, limit_wall_ms = 0.0;
  int limit_evaluations = 0;
  /// The earliest meeting one constant command reaches (sim.reach_samples; ReachedMeet): searched
  /// for this run, and its first touch when a command met the blade; the commands simulated.
  bool reached_computed = false;
  std::optional<double> reached_meet_ms;
  int reached_rollouts = 0;
  /// The run's commands replayed with random offsets (sim.replay_samples; PerturbedReplays):
  /// replayed, how many replays and how many of them blocked, and whether the replay without
  /// offsets reproduced the run.
  bool replays_computed = false, replays_reproduced = false;
  int replays_samples = 0, replays_blocked = 0;
  /// Where the replays that met the blade first met it (PerturbedReplays::blocked_met,
  /// other_met): how many, and the medians, for those that blocked and for the others.
  int replays_blocked_met = 0, replays_other_met = 0;
  std::optional<TouchPoint> replays_blocked_touch, replays_other_touch;
  /// Which way the blocking replays moved differently (PerturbedReplays::offsets, OffsetEffect):
  /// per stretch from the reaction, per joint, in fractions of the speed limit; empty when not
  /// compared. Each stretch is replays_segment_ms long (sim.replay_segment_ms).
  std::vector<Vec6> replays_faster;
  double replays_segment_ms = 0.0;
  /// Physics: the defender servo's scale from the reaction to the first contact
  /// (RunResult::servo_scales): its median, the share of those steps scaled below 1, and the joint
  /// (1-6) that set the scale in most of them with its share of them. Nothing / 0 under touch.
  std::optional<double> servo_scale_median;
  double servo_scaled_share = 0.0;
  int servo_limiting_joint = 0;
  double servo_limiting_share = 0.0;
  double visible_fraction = 0.0;            ///< frames with both tip and base seen
  double tip_visible_fraction = 0.0, base_visible_fraction = 0.0;
  int frames = 0, frames_both_seen = 0, frames_dropped = 0;
  // Estimation errors over the cycles in which the estimator ran.
  std::array<Distribution, 5> joint_error_deg;  ///< joints 1-5 separately
  Distribution joints_error_deg;                ///< joints 1-5 pooled
  Distribution tip_error_mm, base_error_mm;
  std::vector<double> joint_error_samples_deg[5], tip_error_samples_mm, base_error_samples_mm;
  // Wall time per cycle, ms.
  Distribution rhe_ms, rhc_ms, cycle_ms;
  std::vector<double> rhe_samples_ms, rhc_samples_ms, cycle_samples_ms;
  /// How far each plan of the slack rung misses the constraints: its total L1 slack, mm
  /// (RhcSummary::slack), one sample per solve that ended on that rung.
  std::vector<double> rhc_slack_samples_mm;
  Distribution rhc_slack_mm;
  Distribution rhc_iterations;
  // Counts.
  int cycles = 0;
  int rhc_ok = 0, rhc_suboptimal = 0, rhc_slack = 0, rhc_shifted = 0, rhc_stopped = 0;
  /// Solves cut short by the iteration limit, or by the time limit (RhcSummary::limit).
  int rhc_iteration_limit = 0, rhc_time_limit = 0;
  int est_solved = 0, est_predicted = 0, est_failed = 0;
  int est_diverged = 0;  ///< updates whose estimate failed the divergence test (docs/estimator.md)
  /// Updates with at least one point seen in the estimator's window (frames_used > 0), and how
  /// many of them solved (kSolved).
  int est_with_data = 0, est_solved_with_data = 0;
  /// Per estimated cycle, aligned with tip_error_samples_mm: the time since the last frame with
  /// both ends seen (CycleRecord::since_both), ms.
  std::vector<double> since_both_samples_ms;
  /// Frames the estimator refused (the sum of the three kinds after it).
  int frames_rejected = 0;
  int frames_non_finite = 0, frames_out_of_order = 0, frames_outside_image = 0;
  int limit_violations = 0;
  /// sim.compute_delay = "budget": cycles whose wall time exceeded the budget (RunResult)
  int compute_overruns = 0;
  /// The camera against the ideal projection (docs/camera.md), over every exposure, dropped
  /// ones included, both points: the error of each point both report, points the ideal camera
  /// sees that this one missed, and wrong reports (more than kWrongDetectionPx off, or a point
  /// the ideal camera does not see). An ideal camera's error is its noise_px.
  Distribution camera_error_px;
  std::vector<double> camera_error_samples_px;
  int camera_points_in_view = 0, camera_detected = 0, camera_missed = 0, camera_wrong = 0;
  /// Rendered camera (docs/camera.md): exposures rendered and segmented (0 with the ideal
  /// camera), and those blurred over more than one sub-exposure (a marker moved over 1.5 px).
  int camera_rendered = 0, camera_blurred = 0;
  /// Points the ideal camera sees that the rendered one missed, by the segmenter's reason
  /// (indexed by MarkerMiss; [0], kNone, counts misses with no reason: nothing was drawn).
  std::array<int, kMissReasons> camera_missed_by{};
  /// The segmenter's confidence of every point it reported (1 for the ideal camera's).
  Distribution camera_confidence;
  std::vector<double> camera_confidence_samples;
  double longest_blind_ms = 0.0;  ///< longest stretch without a usable frame (RunResult::longest_blind)
};

/// A reported point farther than this from the ideal projection is a wrong detection, px.
constexpr double kWrongDetectionPx = 3.0;

/// @brief The rendered camera's misses of a marker hidden whole (no pixels of its colour in its
/// region: behind the defender's arm or blade) and in part (asymmetric or ambiguous: cut or
/// split by an occluder), of the points the ideal camera sees (docs/camera.md).
int camera_hidden(const RunMetrics& m);
int camera_partly_hidden(const RunMetrics& m);
/// @brief ... and of a marker cut by the image's edge (not seen whole).
int camera_at_edge(const RunMetrics& m);
/// @brief Fraction of the points the ideal camera sees that this camera reported (1 when none).
double camera_detected_fraction(const RunMetrics& m);

RunMetrics compute_metrics(const RunResult& r);
/// @brief Recompute every Distribution of `m` from its samples (after reading them back).
void update_distributions(RunMetrics* m);

}  // namespace engarde
