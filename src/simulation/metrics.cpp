#include "engarde/simulation/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "engarde/vision/marker_segmenter.hpp"

namespace engarde {

static_assert(static_cast<int>(MarkerMiss::kLowConfidence) + 1 == kMissReasons);

const char* camera_miss_key(int reason) {
  static const char* const keys[kMissReasons] = {"none",     "no_pixels",  "too_small",     "ambiguous",
                                                 "at_edge",  "asymmetric", "low_confidence"};
  return reason >= 0 && reason < kMissReasons ? keys[reason] : "unknown";
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = std::clamp(p, 0.0, 100.0) / 100.0 * (v.size() - 1);
  const size_t i = static_cast<size_t>(std::floor(pos));
  const double f = pos - i;
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

int camera_hidden(const RunMetrics& m) { return m.camera_missed_by[static_cast<int>(MarkerMiss::kNoPixels)]; }
int camera_partly_hidden(const RunMetrics& m) {
  return m.camera_missed_by[static_cast<int>(MarkerMiss::kAsymmetric)] +
         m.camera_missed_by[static_cast<int>(MarkerMiss::kAmbiguous)];
}
int camera_at_edge(const RunMetrics& m) { return m.camera_missed_by[static_cast<int>(MarkerMiss::kAtImageEdge)]; }
double camera_detected_fraction(const RunMetrics& m) {
  return m.camera_points_in_view ? double(m.camera_points_in_view - m.camera_missed) / m.camera_points_in_view : 1.0;
}

Distribution distribution(const std::vector<double>& v) {
  Distribution d;
  d.count = static_cast<int>(v.size());
  if (v.empty()) return d;
  d.median = percentile(v, 50);
  d.p99 = percentile(v, 99);
  d.max = *std::max_element(v.begin(), v.end());
  return d;
}

RunMetrics compute_metrics(const RunResult& r) {
  RunMetrics m;
  m.outcome = r.outcome;
  m.referee = r.referee;
  m.contacts = r.contacts;
  m.max_contact_force_n = r.max_contact_force;
  if (!r.servo_scales.empty()) {
    std::vector<double> scale;
    int counts[kJoints] = {0};
    for (const ServoScale& sc : r.servo_scales) {
      scale.push_back(sc.scale);
      if (sc.joint >= 0) ++counts[sc.joint];
    }
    m.servo_scale_median = percentile(scale, 50);
    const int scaled = std::accumulate(counts, counts + kJoints, 0);
    m.servo_scaled_share = static_cast<double>(scaled) / static_cast<double>(scale.size());
    const int* most = std::max_element(counts, counts + kJoints);
    if (*most > 0) {
      m.servo_limiting_joint = static_cast<int>(most - counts) + 1;
      m.servo_limiting_share = static_cast<double>(*most) / scaled;
    }
  }
  auto ms = [](const std::optional<double>& t) -> std::optional<double> {
    if (!t) return std::nullopt;
    return *t * 1e3;
  };
  m.contact_time_ms = ms(r.contact_time);
  auto point = [](const std::optional<BladeTouch>& b) -> std::optional<TouchPoint> {
    if (!b) return std::nullopt;
    return TouchPoint{b->time * 1e3, b->defender * 1e3, b->attacker * 1e3};
  };
  m.first_touch = point(r.first_touch);
  m.last_touch = point(r.last_touch);
  m.hit_time_ms = ms(r.hit_time);
  m.undefended_hit_time_ms = ms(r.undefended_hit_time);
  if (r.limit) {
    m.limit_computed = true;
    m.limit_blockable = r.limit->blockable;
    m.limit_earliest_block_ms = ms(r.limit->earliest_block);
    m.limit_reaction_ms = r.limit_reaction * 1e3;
    m.limit_wall_ms = r.limit->wall_time * 1e3;
    m.limit_evaluations = r.limit->evaluations;
    if (r.limit->reached) {
      m.reached_computed = true;
      m.reached_meet_ms = ms(r.limit->reached->meet);
      m.reached_rollouts = r.limit->reached->rollouts;
    }
  }
  if (r.replays) {
    m.replays_computed = true;
    m.replays_reproduced = r.replays->reproduced;
    m.replays_samples = r.replays->samples;
    m.replays_blocked = r.replays->blocked;
    auto touch = [](const ReplayMeetings& g) -> std::optional<TouchPoint> {
      if (g.replays == 0) return std::nullopt;
      return TouchPoint{g.time * 1e3, g.defender * 1e3, g.attacker * 1e3};
    };
    m.replays_blocked_met = r.replays->blocked_met.replays;
    m.replays_other_met = r.replays->other_met.replays;
    m.replays_blocked_touch = touch(r.replays->blocked_met);
    m.replays_other_touch = touch(r.replays->other_met);
    m.replays_faster = r.replays->offsets.faster;
    m.replays_segment_ms = r.replays->segment * 1e3;
  }
  m.visible_fraction = r.visible_fraction();
  m.tip_visible_fraction = r.frames ? double(r.frames_tip_seen) / r.frames : 0.0;
  m.base_visible_fraction = r.frames ? double(r.frames_base_seen) / r.frames : 0.0;
  m.frames = r.frames;
  m.frames_both_seen = r.frames_both_seen;
  m.frames_dropped = r.frames_dropped;
  m.limit_violations = r.limit_violations;
  m.compute_overruns = r.compute_overruns;
  m.longest_blind_ms = r.longest_blind * 1e3;
  std::vector<double> iterations;
  for (const CycleRecord& c : r.cycles) {
    ++m.cycles;
    const DefenderStep& s = c.step;
    if (!s.planned) continue;
    switch (s.controller.status) {
      case RhcStatus::kOptimal: ++m.rhc_ok; break;
      case RhcStatus::kSuboptimal: ++m.rhc_suboptimal; break;
      case RhcStatus::kSlack:
        ++m.rhc_slack;
        m.rhc_slack_samples_mm.push_back(s.controller.slack);
        break;
      case RhcStatus::kShifted: ++m.rhc_shifted; break;
      case RhcStatus::kStopped: ++m.rhc_stopped; break;
    }
    if (s.controller.limit == RhcLimit::kIterations) ++m.rhc_iteration_limit;
    if (s.controller.limit == RhcLimit::kTime) ++m.rhc_time_limit;
    m.rhc_samples_ms.push_back(s.controller.wall_time * 1e3);
    m.cycle_samples_ms.push_back(c.cycle_time * 1e3);
    iterations.push_back(s.controller.iterations);
    if (!c.estimated) continue;
    switch (s.estimator.status) {
      case EstimatorStatus::kSolved: ++m.est_solved; break;
      case EstimatorStatus::kPredicted: ++m.est_predicted; break;
      case EstimatorStatus::kFailed: ++m.est_failed; break;
      case EstimatorStatus::kDiverged: ++m.est_diverged; break;
    }
    m.frames_rejected += s.estimator.frames_rejected;
    m.frames_non_finite += s.estimator.frames_non_finite;
    m.frames_out_of_order += s.estimator.frames_out_of_order;
    m.frames_outside_image += s.estimator.frames_outside_image;
    m.rhe_samples_ms.push_back(s.estimator.wall_time * 1e3);
    if (s.estimator.frames_used > 0) {
      ++m.est_with_data;
      m.est_solved_with_data += s.estimator.status == EstimatorStatus::kSolved;
    }
    m.since_both_samples_ms.push_back(c.since_both * 1e3);
    for (int j = 0; j < 5; ++j) {
      m.joint_error_samples_deg[j].push_back(c.q_error[j] * kRadToDeg);
    }
    m.tip_error_samples_mm.push_back(c.tip_error * 1e3);
    m.base_error_samples_mm.push_back(c.base_error * 1e3);
  }
  for (const CameraRecord& f : r.camera_frames) {
    const bool ideal_seen[2] = {f.ideal.tip_seen, f.ideal.base_seen};
    const bool seen[2] = {f.seen.tip_seen, f.seen.base_seen};
    const Vec2 ideal[2] = {f.ideal.tip, f.ideal.base}, px[2] = {f.seen.tip, f.seen.base};
    const double confidence[2] = {f.tip_confidence, f.base_confidence};
    const MarkerMiss miss[2] = {f.tip_miss, f.base_miss};
    m.camera_rendered += f.exposure_samples > 0;
    m.camera_blurred += f.exposure_samples > 1;
    for (int k = 0; k < 2; ++k) {
      m.camera_points_in_view += ideal_seen[k];
      m.camera_detected += seen[k];
      if (seen[k]) m.camera_confidence_samples.push_back(confidence[k]);
      if (ideal_seen[k] && !seen[k]) {
        ++m.camera_missed;
        const int why = static_cast<int>(miss[k]);
        if (why >= 0 && why < kMissReasons) ++m.camera_missed_by[why];
      }
      if (seen[k] && !ideal_seen[k]) ++m.camera_wrong;
      if (seen[k] && ideal_seen[k]) {
        const double e = (px[k] - ideal[k]).norm();
        m.camera_error_samples_px.push_back(e);
        if (!(e <= kWrongDetectionPx)) ++m.camera_wrong;
      }
    }
  }
  m.rhc_iterations = distribution(iterations);
  update_distributions(&m);
  return m;
}

void update_distributions(RunMetrics* mp) {
  RunMetrics& m = *mp;
  std::vector<double> pooled;
  for (int j = 0; j < 5; ++j) {
    m.joint_error_deg[j] = distribution(m.joint_error_samples_deg[j]);
    pooled.insert(pooled.end(), m.joint_error_samples_deg[j].begin(), m.joint_error_samples_deg[j].end());
  }
  m.joints_error_deg = distribution(pooled);
  m.tip_error_mm = distribution(m.tip_error_samples_mm);
  m.base_error_mm = distribution(m.base_error_samples_mm);
  m.rhe_ms = distribution(m.rhe_samples_ms);
  m.rhc_ms = distribution(m.rhc_samples_ms);
  m.rhc_slack_mm = distribution(m.rhc_slack_samples_mm);
  m.cycle_ms = distribution(m.cycle_samples_ms);
  m.camera_error_px = distribution(m.camera_error_samples_px);
  m.camera_confidence = distribution(m.camera_confidence_samples);
}

}  // namespace engarde
