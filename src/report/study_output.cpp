#include "engarde/report/study_output.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "engarde/report/paired.hpp"
#include "engarde/simulation/perturbed_replay.hpp"

namespace engarde {
namespace {

// A run hit less than this long after the blades first met was met too late to parry: the blade
// came as the point arrived (docs/controller.md, "What the knobs reach together").
constexpr double kLateMeetingMs = 30.0;

using nlohmann::json;


// Percentiles a reader of a study wants: median, spread and the worst case.
json spread(const std::vector<double>& v) {
  if (v.empty()) return json(nullptr);
  return {{"median", percentile(v, 50)}, {"p10", percentile(v, 10)}, {"p90", percentile(v, 90)},
          {"p99", percentile(v, 99)}, {"max", percentile(v, 100)}, {"count", v.size()}};
}

constexpr int kMeetingsCompared = 3;

template <class Pred>
int count_if_share(const std::vector<double>& v, Pred p) {
  return static_cast<int>(std::count_if(v.begin(), v.end(), p));
}

// summary.json's replays.faster for one group: per stretch reported, the runs, the mean and its
// t per joint.
json faster_json(const std::vector<OffsetEffectStat>& g) {
  json stretches = json::array();
  for (const OffsetEffectStat& f : g)
    stretches.push_back({{"from_ms", f.from_ms}, {"to_ms", f.to_ms}, {"runs", f.runs}, {"mean", f.mean}, {"t", f.t}});
  return stretches;
}

// The table's words for one group: the (at most three) stretch-and-joint entries furthest from
// zero, those at least 3 standard errors from it.
std::string faster_words(const std::vector<OffsetEffectStat>& g) {
  struct Entry {
    const OffsetEffectStat* f;
    int j;
  };
  std::vector<Entry> e;
  for (const OffsetEffectStat& f : g)
    for (int j = 0; j < kJoints; ++j)
      if (std::abs(f.t[j]) >= 3.0) e.push_back({&f, j});
  std::sort(e.begin(), e.end(), [](const Entry& a, const Entry& b) { return std::abs(a.f->t[a.j]) > std::abs(b.f->t[b.j]); });
  if (e.empty()) return "none 3 standard errors from zero";
  std::string out;
  char buf[160];
  for (size_t i = 0; i < e.size() && i < 3; ++i) {
    std::snprintf(buf, sizeof buf, "%sJ%d %.0f-%.0f ms %+.2f (t %.1f)", i ? ", " : "", e[i].j + 1, e[i].f->from_ms,
                  e[i].f->to_ms, e[i].f->mean[e[i].j], e[i].f->t[e[i].j]);
    out += buf;
  }
  return out;
}

struct VariantTotals {
  int runs = 0, failed_runs = 0, blocked = 0, hit = 0, timeout = 0, undefended_hits = 0;
  int blades_met = 0;  ///< runs in which the blades touched at least once
  std::vector<double> contact_force;
  std::vector<double> servo_scale;  // each physics run's median servo scale before the blades met
  std::array<int, kJoints> servo_joint{};  // runs in which each joint set the scale most often
  /// Runs hit after the blades met, and where the blades last met in them (mm from each
  /// blade's base): how the attacker's blade got past (docs/referee.md).
  int hit_after_meeting = 0;
  std::vector<double> passed_defender_mm, passed_attacker_mm;
  /// Of those, the runs hit within kLateMeetingMs of the first touch (the blade came too late),
  /// and the runs hit without the blades ever meeting (the blade never came).
  int met_late = 0, hit_unmet = 0;
  int limit_runs = 0, blockable = 0, blocked_blockable = 0;  // runs with a physical limit computed
  std::vector<double> contact_after_limit_ms;  // contact time - limit.earliest_block_ms
  // The one-command search (sim.reach_samples; ReachedMeet): runs searched, runs a command met,
  // its meeting after the limit, and this variant's contact after that meeting.
  int reached_runs = 0, reached_met = 0;
  std::vector<double> reached_after_limit_ms, contact_after_reached_ms;
  // The perturbed replays (sim.replay_samples; PerturbedReplays): runs replayed, those whose
  // replay without offsets did not reproduce them, and the share of each run's replays that
  // blocked, for the runs that blocked and for the others.
  int replay_runs = 0, replay_not_reproduced = 0, replay_samples = 0;
  std::vector<double> replay_kept, replay_turned;
  // Runs with at least kMeetingsCompared replays that met the blade and blocked and as many that
  // met it and did not, and in how many of them the blocking ones met it earlier, further up the
  // defender's blade, further up the attacker's (medians against medians).
  int meeting_runs = 0, met_earlier = 0, met_further_defender = 0, met_further_attacker = 0;
  std::map<std::string, std::array<int, 4>> by_kind;  // runs, blocked, blockable, blocked and blockable
  std::vector<double> contact_ms, visible, tip_visible, base_visible, joint_err[5], joints_err, tip_err, base_err, rhe, rhc, cycle;
  std::vector<double> since_both;  // aligned with tip_err and base_err, ms
  std::vector<double> slack_mm;    // every slack-rung plan's total L1 slack (RhcSummary::slack)
  int rendered_runs = 0;           // runs with the rendered camera
  std::vector<double> cam_error, cam_confidence;
  // The runs' counts (kSummedCounts, the camera's misses by reason) summed, as one run's
  // metrics: the solver statuses, the cycles over the compute budget, the camera against the
  // ideal projection (docs/camera.md), read by camera_hidden() and friends as for one run.
  RunMetrics sum;
};

// The counts of a run that add up over a variant's runs.
constexpr int RunMetrics::*kSummedCounts[] = {
    &RunMetrics::cycles, &RunMetrics::compute_overruns, &RunMetrics::limit_violations, &RunMetrics::frames,
    &RunMetrics::rhc_ok, &RunMetrics::rhc_suboptimal, &RunMetrics::rhc_slack, &RunMetrics::rhc_shifted,
    &RunMetrics::rhc_stopped, &RunMetrics::est_predicted, &RunMetrics::est_failed, &RunMetrics::est_diverged,
    &RunMetrics::est_with_data, &RunMetrics::est_solved_with_data, &RunMetrics::camera_rendered,
    &RunMetrics::camera_blurred, &RunMetrics::camera_points_in_view, &RunMetrics::camera_detected,
    &RunMetrics::camera_missed, &RunMetrics::camera_wrong};

void add_counts(RunMetrics* sum, const RunMetrics& m) {
  for (int RunMetrics::*count : kSummedCounts) sum->*count += m.*count;
  for (int k = 0; k < kMissReasons; ++k) sum->camera_missed_by[k] += m.camera_missed_by[k];
}

void append(std::vector<double>* to, const std::vector<double>& samples) {
  to->insert(to->end(), samples.begin(), samples.end());
}

// The camera block of a variant: what was seen against the ideal projection, and why not.
json camera_json(const VariantTotals& v) {
  const RunMetrics& c = v.sum;
  json missed_by = json::object();
  for (int k = 1; k < kMissReasons; ++k) missed_by[camera_miss_key(k)] = c.camera_missed_by[k];
  const char* model = v.rendered_runs == 0 ? "ideal" : v.rendered_runs == v.runs - v.failed_runs ? "rendered" : "mixed";
  return {{"model", model},
          {"frames", c.frames},
          {"frames_rendered", c.camera_rendered},
          {"frames_blurred", c.camera_blurred},
          {"points_in_view", c.camera_points_in_view},
          {"detected", c.camera_detected},
          {"detected_fraction", c.camera_points_in_view ? json(camera_detected_fraction(c)) : json(nullptr)},
          {"missed", c.camera_missed},
          {"missed_by", missed_by},
          {"hidden", camera_hidden(c)},
          {"partly_hidden", camera_partly_hidden(c)},
          {"wrong", c.camera_wrong},
          {"error_px", spread(v.cam_error)},
          {"confidence", spread(v.cam_confidence)}};
}

// Tip and base errors against the time since the last frame with both ends seen, in bins
// (docs/estimator.md): a row per bin with its cycles and median errors.
json error_by_time_since_both(const VariantTotals& v) {
  json rows = json::array();
  if (v.since_both.size() != v.tip_err.size()) return rows;  // lines written before the field
  const double edges[] = {0, 10, 25, 50, 100, 200, 1e9};
  for (int b = 0; b + 1 < 7; ++b) {
    std::vector<double> tip, base;
    for (size_t i = 0; i < v.since_both.size(); ++i)
      if (v.since_both[i] >= edges[b] && v.since_both[i] < edges[b + 1]) {
        tip.push_back(v.tip_err[i]);
        base.push_back(v.base_err[i]);
      }
    if (tip.empty()) continue;
    rows.push_back({{"from_ms", edges[b]}, {"to_ms", edges[b + 1] < 1e8 ? json(edges[b + 1]) : json(nullptr)},
                    {"cycles", tip.size()}, {"tip_mm_median", percentile(tip, 50)},
                    {"base_mm_median", percentile(base, 50)}});
  }
  return rows;
}

std::vector<VariantTotals> totals(const StudySpec& spec, const std::vector<RunRecord>& records) {
  std::vector<VariantTotals> t(spec.variants.size());
  for (const RunRecord& r : records) {
    VariantTotals& v = t.at(r.variant);
    ++v.runs;
    if (!r.error.empty()) {
      ++v.failed_runs;
      continue;
    }
    const RunMetrics& m = r.metrics;
    const bool blocked = m.outcome == Outcome::kBlocked;
    std::array<int, 4>& kind = v.by_kind[r.attack_kind];
    ++kind[0];
    kind[1] += blocked;
    if (m.limit_computed) {
      ++v.limit_runs;
      v.blockable += m.limit_blockable;
      v.blocked_blockable += m.limit_blockable && blocked;
      kind[2] += m.limit_blockable;
      kind[3] += m.limit_blockable && blocked;
      if (m.contact_time_ms && m.limit_earliest_block_ms)
        v.contact_after_limit_ms.push_back(*m.contact_time_ms - *m.limit_earliest_block_ms);
    }
    if (m.reached_computed) {
      ++v.reached_runs;
      v.reached_met += m.reached_meet_ms.has_value();
      if (m.reached_meet_ms && m.limit_earliest_block_ms)
        v.reached_after_limit_ms.push_back(*m.reached_meet_ms - *m.limit_earliest_block_ms);
      if (m.reached_meet_ms && m.contact_time_ms)
        v.contact_after_reached_ms.push_back(*m.contact_time_ms - *m.reached_meet_ms);
    }
    if (m.replays_computed && m.replays_samples > 0) {
      ++v.replay_runs;
      v.replay_samples = std::max(v.replay_samples, m.replays_samples);
      v.replay_not_reproduced += !m.replays_reproduced;
      const double share = double(m.replays_blocked) / m.replays_samples;
      (m.outcome == Outcome::kBlocked ? v.replay_kept : v.replay_turned).push_back(share);
      if (m.replays_blocked_met >= kMeetingsCompared && m.replays_other_met >= kMeetingsCompared &&
          m.replays_blocked_touch && m.replays_other_touch) {
        ++v.meeting_runs;
        v.met_earlier += m.replays_blocked_touch->time_ms < m.replays_other_touch->time_ms;
        v.met_further_defender += m.replays_blocked_touch->defender_mm > m.replays_other_touch->defender_mm;
        v.met_further_attacker += m.replays_blocked_touch->attacker_mm > m.replays_other_touch->attacker_mm;
      }
    }
    v.blocked += m.outcome == Outcome::kBlocked;
    v.hit += m.outcome == Outcome::kHit;
    v.timeout += m.outcome == Outcome::kTimeout;
    v.undefended_hits += m.undefended_hit_time_ms.has_value();
    v.blades_met += m.contact_time_ms.has_value();
    if (m.referee == Referee::kPhysics && m.contacts > 0) v.contact_force.push_back(m.max_contact_force_n);
    if (m.servo_scale_median) v.servo_scale.push_back(*m.servo_scale_median);
    if (m.servo_limiting_joint > 0) ++v.servo_joint[m.servo_limiting_joint - 1];
    if (m.contact_time_ms) v.contact_ms.push_back(*m.contact_time_ms);
    if (m.outcome == Outcome::kHit && !m.contact_time_ms) ++v.hit_unmet;
    if (m.outcome == Outcome::kHit && m.last_touch) {
      ++v.hit_after_meeting;
      v.met_late += m.contact_time_ms && m.hit_time_ms && *m.hit_time_ms - *m.contact_time_ms < kLateMeetingMs;
      v.passed_defender_mm.push_back(m.last_touch->defender_mm);
      v.passed_attacker_mm.push_back(m.last_touch->attacker_mm);
    }
    v.visible.push_back(m.visible_fraction);
    v.tip_visible.push_back(m.tip_visible_fraction);
    v.base_visible.push_back(m.base_visible_fraction);
    for (int j = 0; j < 5; ++j) {
      append(&v.joint_err[j], m.joint_error_samples_deg[j]);
      append(&v.joints_err, m.joint_error_samples_deg[j]);
    }
    append(&v.tip_err, m.tip_error_samples_mm);
    append(&v.base_err, m.base_error_samples_mm);
    append(&v.rhe, m.rhe_samples_ms);
    append(&v.rhc, m.rhc_samples_ms);
    append(&v.slack_mm, m.rhc_slack_samples_mm);
    append(&v.cycle, m.cycle_samples_ms);
    append(&v.since_both, m.since_both_samples_ms);
    append(&v.cam_error, m.camera_error_samples_px);
    append(&v.cam_confidence, m.camera_confidence_samples);
    v.rendered_runs += m.camera_rendered > 0;
    add_counts(&v.sum, m);
  }
  return t;
}

// SPEC 6.2: a defender that does not see (defender.mode "static", "blind" or "random", set by
// the study or the variant; the last setting wins) must block at most this share of a study's
// attacks, or the attacks or the referee are too easy.
constexpr double kBaselineBound = 0.10;

// The baseline mode a variant's overrides give it, "" for a defender that sees (or a mode left to
// the base scenario, which the report does not read).
std::string baseline_mode(const StudySpec& spec, const StudyVariant& variant) {
  std::string mode;
  for (const auto* set : {&spec.set, &variant.set})
    for (const Override& o : *set)
      if (o.key == "defender.mode") {
        mode = o.value;
        mode.erase(std::remove(mode.begin(), mode.end(), '"'), mode.end());
      }
  return mode == "static" || mode == "blind" || mode == "random" ? mode : "";
}

bool baseline_blocks_too_many(const VariantTotals& v) {
  const int valid = v.runs - v.failed_runs;
  return valid > 0 && v.blocked > kBaselineBound * valid;
}

// Every pair of variants on the attacks both ran (paired.hpp), by name.
json paired_json(const StudySpec& spec, const std::vector<RunRecord>& records) {
  json out = json::array();
  for (const PairedComparison& c : paired_comparisons(static_cast<int>(spec.variants.size()), records))
    out.push_back({{"a", spec.variants[c.a].name}, {"b", spec.variants[c.b].name}, {"attacks", c.attacks},
                   {"both", c.both}, {"a_only", c.a_only}, {"b_only", c.b_only}, {"neither", c.neither},
                   {"p_value", c.p_value}});
  return out;
}

// The table's paired lines: the variants in order of blocks (the study's order among equals),
// each against the next, so a reader sees which steps of the ranking the attacks resolve.
std::string paired_lines(const StudySpec& spec, const std::vector<RunRecord>& records,
                         const std::vector<VariantTotals>& t) {
  const int n = static_cast<int>(spec.variants.size());
  if (n < 2) return "";
  const std::vector<PairedComparison> pairs = paired_comparisons(n, records);
  auto pair_of = [&](int a, int b) {  // the comparison of a and b, a first (pairs holds a < b)
    PairedComparison c = *std::find_if(pairs.begin(), pairs.end(), [&](const PairedComparison& p) {
      return p.a == std::min(a, b) && p.b == std::max(a, b);
    });
    if (c.a != a) {
      std::swap(c.a, c.b);
      std::swap(c.a_only, c.b_only);
    }
    return c;
  };
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](int x, int y) { return t[x].blocked > t[y].blocked; });
  std::string out = "  paired on the same attacks (exact two-sided McNemar test), in order of blocks:\n";
  char line[512];
  for (int i = 0; i + 1 < n; ++i) {
    const PairedComparison c = pair_of(order[i], order[i + 1]);
    if (c.attacks == 0) continue;
    const char* a = spec.variants[c.a].name.c_str();
    const char* b = spec.variants[c.b].name.c_str();
    std::snprintf(line, sizeof line, "    %s %d vs %s %d: %d blocked by %s alone, %d by %s alone, p = %.2g\n", a,
                  c.both + c.a_only, b, c.both + c.b_only, c.a_only, a, c.b_only, b, c.p_value);
    out += line;
  }
  return out;
}

json together_json(const StudySpec& spec, const std::vector<RunRecord>& records) {
  const Coverage c = defenders_together(spec, records);
  if (c.variants.empty()) return nullptr;
  json names = json::array();
  for (const int v : c.variants) names.push_back(spec.variants[v].name);
  return {{"variants", names}, {"attacks", c.attacks}, {"blocked_by_any", c.blocked_by_any},
          {"blocked_by_none", c.blocked_by_none}};
}

// The table's line for it; the attacks no variant blocks are listed up to kNoneListed.
std::string together_line(const StudySpec& spec, const std::vector<RunRecord>& records) {
  constexpr size_t kNoneListed = 20;
  const Coverage c = defenders_together(spec, records);
  if (c.variants.empty() || c.attacks == 0) return "";
  std::ostringstream os;
  os << "  together, the " << c.variants.size() << " variants that are not a baseline that must lose: "
     << c.blocked_by_any << " of " << c.attacks << " attacks blocked by at least one";
  if (!c.blocked_by_none.empty()) {
    os << "; by none: attack" << (c.blocked_by_none.size() == 1 ? " " : "s ");
    for (size_t i = 0; i < std::min(c.blocked_by_none.size(), kNoneListed); ++i)
      os << (i ? ", " : "") << c.blocked_by_none[i];
    if (c.blocked_by_none.size() > kNoneListed)
      os << ", ... (" << c.blocked_by_none.size() << " in all, summary.json \"together\")";
  }
  os << "\n";
  return os.str();
}

}  // namespace

// The ceiling of a per-attack choice among the defenders the study compares; empty with fewer
// than two of them, where it would only repeat a variant's own row.
Coverage defenders_together(const StudySpec& spec, const std::vector<RunRecord>& records) {
  std::vector<int> defenders;
  for (size_t i = 0; i < spec.variants.size(); ++i)
    if (baseline_mode(spec, spec.variants[i]).empty()) defenders.push_back(static_cast<int>(i));
  return defenders.size() < 2 ? Coverage{} : coverage(defenders, records);
}

std::array<std::vector<OffsetEffectStat>, 2> replay_offset_effect(const std::vector<RunRecord>& records, int variant) {
  // Each compared run's value, per group, stretch and joint; the stretch length of the runs'.
  std::array<std::array<std::array<std::vector<double>, kJoints>, kOffsetStretches>, 2> value;
  double segment_ms = 0.0;
  for (const RunRecord& r : records) {
    const RunMetrics& m = r.metrics;
    if (r.variant != variant || !r.error.empty() || !m.replays_computed || m.replays_faster.empty()) continue;
    auto& g = value[m.outcome == Outcome::kBlocked ? 0 : 1];
    for (size_t k = 0; k < m.replays_faster.size() && k < g.size(); ++k)
      for (int j = 0; j < kJoints; ++j) g[k][j].push_back(m.replays_faster[k][j]);
    segment_ms = m.replays_segment_ms;
  }
  std::array<std::vector<OffsetEffectStat>, 2> out;
  for (int g = 0; g < 2; ++g)
    for (int k = 0; k < kOffsetStretches && static_cast<int>(value[g][k][0].size()) >= kOffsetEffectMinRuns; ++k) {
      OffsetEffectStat f;
      f.from_ms = k * segment_ms;
      f.to_ms = (k + 1) * segment_ms;
      f.runs = static_cast<int>(value[g][k][0].size());
      for (int j = 0; j < kJoints; ++j) {
        const std::vector<double>& x = value[g][k][j];
        double sum = 0.0, ss = 0.0;
        for (double v : x) sum += v;
        f.mean[j] = sum / f.runs;
        for (double v : x) ss += (v - f.mean[j]) * (v - f.mean[j]);
        const double se = f.runs > 1 ? std::sqrt(ss / (f.runs - 1) / f.runs) : 0.0;
        f.t[j] = se > 0.0 ? f.mean[j] / se : 0.0;
      }
      out[g].push_back(f);
    }
  return out;
}

std::pair<double, double> wilson95(int k, int n) {
  if (n <= 0) return {0.0, 1.0};
  const double z = 1.959963984540054, p = double(k) / n, z2 = z * z;
  const double centre = (p + z2 / (2 * n)) / (1 + z2 / n);
  const double half = z * std::sqrt(p * (1 - p) / n + z2 / (4.0 * n * n)) / (1 + z2 / n);
  return {std::max(0.0, centre - half), std::min(1.0, centre + half)};
}

std::string runs_csv(const StudySpec& spec, const std::vector<RunRecord>& records) {
  std::ostringstream os;
  os << "variant,attack,attack_kind,outcome,referee,contact_time_ms,contacts,max_contact_force_n,"
        "first_touch_defender_mm,first_touch_attacker_mm,last_touch_ms,last_touch_defender_mm,"
        "last_touch_attacker_mm,hit_time_ms,undefended_hit_time_ms,"
        "limit_blockable,limit_earliest_block_ms,visible_fraction,"
        "joint_error_median_deg,joint_error_max_deg,tip_error_median_mm,base_error_median_mm,"
        "cycle_ms_median,cycle_ms_p99,rhc_ok,rhc_suboptimal,rhc_slack,rhc_shifted,rhc_stopped,estimator_predicted,"
        "estimator_failed,estimator_diverged,camera_frames_rendered,camera_frames_blurred,"
        "camera_points_in_view,camera_detected_fraction,camera_error_median_px,camera_error_p99_px,"
        "camera_missed,camera_hidden,camera_partly_hidden,camera_wrong,compute_overruns,"
        "servo_scale_median,servo_limiting_joint,reached_meet_ms,replays_blocked_fraction,error\n";
  auto o = [](const std::optional<double>& v) { return v ? std::to_string(*v) : std::string(); };
  auto field = [](const std::optional<TouchPoint>& p, double TouchPoint::*f) -> std::optional<double> {
    if (!p) return std::nullopt;
    return (*p).*f;
  };
  for (const RunRecord& r : records) {
    const RunMetrics& m = r.metrics;
    std::string err = r.error;
    for (char& c : err)
      if (c == ',' || c == '\n' || c == '"') c = ' ';
    os << "\"" << spec.variants.at(r.variant).name << "\"," << r.attack << "," << r.attack_kind << ","
       << (r.error.empty() ? to_string(m.outcome) : "error") << ","
       << (m.referee == Referee::kTouch ? "touch" : "physics") << "," << o(m.contact_time_ms) << ","
       << m.contacts << "," << m.max_contact_force_n << ","
       << o(field(m.first_touch, &TouchPoint::defender_mm)) << ","
       << o(field(m.first_touch, &TouchPoint::attacker_mm)) << ","
       << o(field(m.last_touch, &TouchPoint::time_ms)) << ","
       << o(field(m.last_touch, &TouchPoint::defender_mm)) << ","
       << o(field(m.last_touch, &TouchPoint::attacker_mm)) << ","
       << o(m.hit_time_ms) << "," << o(m.undefended_hit_time_ms) << ","
       << (m.limit_computed ? (m.limit_blockable ? "true" : "false") : "") << ","
       << o(m.limit_earliest_block_ms) << "," << m.visible_fraction << ","
       << m.joints_error_deg.median << "," << m.joints_error_deg.max << "," << m.tip_error_mm.median
       << "," << m.base_error_mm.median << "," << m.cycle_ms.median << "," << m.cycle_ms.p99 << ","
       << m.rhc_ok << "," << m.rhc_suboptimal << "," << m.rhc_slack << "," << m.rhc_shifted << "," << m.rhc_stopped << ","
       << m.est_predicted << "," << m.est_failed << "," << m.est_diverged << "," << m.camera_rendered << ","
       << m.camera_blurred << "," << m.camera_points_in_view << "," << camera_detected_fraction(m) << ","
       << m.camera_error_px.median << "," << m.camera_error_px.p99 << "," << m.camera_missed << ","
       << camera_hidden(m) << "," << camera_partly_hidden(m) << "," << m.camera_wrong << "," << m.compute_overruns << ","
       << o(m.servo_scale_median) << "," << (m.servo_limiting_joint > 0 ? std::to_string(m.servo_limiting_joint) : "")
       << "," << o(m.reached_meet_ms) << ","
       << (m.replays_computed && m.replays_samples > 0 ? std::to_string(double(m.replays_blocked) / m.replays_samples)
                                                       : std::string())
       << "," << err << "\n";
  }
  return os.str();
}

std::string study_summary_json(const StudySpec& spec, const std::vector<RunRecord>& records,
                               int total_runs, bool interrupted) {
  const auto t = totals(spec, records);
  json variants = json::array();
  for (size_t i = 0; i < t.size(); ++i) {
    const VariantTotals& v = t[i];
    const auto faster = replay_offset_effect(records, static_cast<int>(i));
    const int valid = v.runs - v.failed_runs;
    const auto ci = wilson95(v.blocked, valid);
    json joints = json::array();
    for (int j = 0; j < 5; ++j) joints.push_back(spread(v.joint_err[j]));
    variants.push_back({
        {"name", spec.variants[i].name},
        {"set", [&] {
           json s = json::array();
           for (const auto& o : spec.variants[i].set) s.push_back(o.key + "=" + o.value);
           return s;
         }()},
        {"runs", v.runs},
        {"failed_runs", v.failed_runs},
        {"blocked", v.blocked},
        {"hit", v.hit},
        {"timeout", v.timeout},
        {"undefended_hits", v.undefended_hits},
        {"block_rate", valid ? double(v.blocked) / valid : 0.0},
        {"block_rate_ci95", {ci.first, ci.second}},
        {"blades_met", v.blades_met},
        {"blockable", v.blockable},
        {"blocked_blockable", v.blocked_blockable},
        {"block_rate_blockable", v.blockable ? json(double(v.blocked_blockable) / v.blockable) : json(nullptr)},
        {"contact_after_limit_ms", spread(v.contact_after_limit_ms)},
        {"reached", v.reached_runs ? json{{"runs", v.reached_runs}, {"met", v.reached_met},
                                          {"after_limit_ms", spread(v.reached_after_limit_ms)},
                                          {"contact_after_ms", spread(v.contact_after_reached_ms)}}
                                   : json(nullptr)},
        {"replays", v.replay_runs ? json{{"runs", v.replay_runs},
                                         {"not_reproduced", v.replay_not_reproduced},
                                         {"blocked_runs_share_blocked", spread(v.replay_kept)},
                                         {"other_runs_share_blocked", spread(v.replay_turned)},
                                         {"blocked_runs_under_half", count_if_share(v.replay_kept, [](double x) { return x < 0.5; })},
                                         {"other_runs_with_a_block", count_if_share(v.replay_turned, [](double x) { return x > 0.0; })},
                                         {"meetings", {{"runs", v.meeting_runs},
                                                       {"blocked_earlier", v.met_earlier},
                                                       {"blocked_further_up_defender", v.met_further_defender},
                                                       {"blocked_further_up_attacker", v.met_further_attacker}}},
                                         {"faster", {{"blocked_runs", faster_json(faster[0])}, {"other_runs", faster_json(faster[1])}}}}
                                  : json(nullptr)},
        {"by_kind", [&] {
           json k = json::object();
           for (const auto& [name, n] : v.by_kind)
             k[name] = {{"runs", n[0]}, {"blocked", n[1]}, {"block_rate", n[0] ? double(n[1]) / n[0] : 0.0},
                        {"blockable", n[2]}, {"blocked_blockable", n[3]},
                        {"block_rate_blockable", n[2] ? json(double(n[3]) / n[2]) : json(nullptr)}};
           return k;
         }()},
        {"contact_time_ms", spread(v.contact_ms)},
        {"max_contact_force_n", spread(v.contact_force)},
        {"servo_scale_median", spread(v.servo_scale)},
        {"hit_without_meeting", v.hit_unmet},
        {"hit_after_meeting", {{"runs", v.hit_after_meeting},
                               {"within_ms_of_first_touch", kLateMeetingMs},
                               {"hit_within", v.met_late},
                               {"last_touch_defender_mm", spread(v.passed_defender_mm)},
                               {"last_touch_attacker_mm", spread(v.passed_attacker_mm)}}},
        {"visible_fraction", spread(v.visible)},
        {"tip_visible_fraction", spread(v.tip_visible)},
        {"base_visible_fraction", spread(v.base_visible)},
        {"estimation_error", {{"per_joint_deg", joints}, {"joints_deg", spread(v.joints_err)},
                              {"tip_mm", spread(v.tip_err)}, {"base_mm", spread(v.base_err)}}},
        // Overruns depend on the machine as the times do (sim.compute_delay = "budget").
        {"timing", {{"rhe_ms", spread(v.rhe)}, {"rhc_ms", spread(v.rhc)}, {"cycle_ms", spread(v.cycle)},
                    {"cycles", v.sum.cycles}, {"compute_overruns", v.sum.compute_overruns}}},
        {"solves", {{"ok", v.sum.rhc_ok}, {"suboptimal", v.sum.rhc_suboptimal}, {"slack", v.sum.rhc_slack},
                    {"slack_mm", spread(v.slack_mm)},
                    {"shifted", v.sum.rhc_shifted},
                    {"stopped", v.sum.rhc_stopped}, {"fallback", v.sum.rhc_shifted + v.sum.rhc_stopped},
                    {"estimator_predicted", v.sum.est_predicted}, {"estimator_failed", v.sum.est_failed},
                    {"estimator_diverged", v.sum.est_diverged},
                    {"estimator_with_data", v.sum.est_with_data},
                    {"estimator_solved_with_data", v.sum.est_solved_with_data}}},
        {"error_by_time_since_both_ms", error_by_time_since_both(v)},
        {"camera", camera_json(v)},
        {"limit_violations", v.sum.limit_violations},
    });
    // A baseline (SPEC 6.2) says what it is and whether it stayed within its bound.
    if (const std::string mode = baseline_mode(spec, spec.variants[i]); !mode.empty())
      variants.back()["baseline"] = {{"mode", mode}, {"bound", kBaselineBound},
                                     {"blocks_too_many", baseline_blocks_too_many(v)}};
  }
  json j = {{"study", spec.name}, {"scenario", spec.scenario}, {"runs_total", total_runs},
            {"runs_finished", records.size()}, {"interrupted", interrupted},
            {"attacks", spec.generated ? json{{"kind", "generated"}, {"count", spec.generator.count},
                                              {"seed", spec.generator.seed},
                                              {"mix", [&] {
                                                 json m = json::object();
                                                 for (int k = 0; k < kAttackKinds; ++k)
                                                   m[to_string(static_cast<AttackKind>(k))] = spec.generator.mix[k];
                                                 return m;
                                               }()},
                                              {"guard_clearance_mm", 1e3 * spec.generator.guard_clearance},
                                              {"line_clearance_mm", 1e3 * spec.generator.line_clearance},
                                              {"guard_spread_deg", kRadToDeg * spec.generator.guard_spread}}
                                       : json{{"kind", "scenarios"}, {"files", spec.attack_scenarios}}},
            {"variants", variants},
            {"paired", paired_json(spec, records)},
            {"together", together_json(spec, records)}};
  return j.dump(2) + "\n";
}

std::string study_report(const StudySpec& spec, const std::vector<RunRecord>& records, int total_runs) {
  const auto t = totals(spec, records);
  std::ostringstream os;
  char line[512];
  os << spec.name << ": " << records.size() << " of " << total_runs << " runs\n";
  std::snprintf(line, sizeof line, "  %-22s %5s %14s %12s %10s %10s %10s %9s %9s %10s %8s %9s\n", "variant",
                "runs", "blocked (95%)", "of blockable", "contact", "joint err", "tip err", "visible", "cycle",
                "cycle p99", "fallback", "overruns");
  os << line;
  // overruns: cycles whose wall time exceeded sim.compute_budget_ms (compute_delay = "budget").
  std::snprintf(line, sizeof line, "  %-22s %5s %14s %12s %10s %10s %10s %9s %9s %10s %8s %9s\n", "", "", "", "",
                "med ms", "med deg", "med mm", "med", "med ms", "ms", "solves", "cycles");
  os << line;
  for (size_t i = 0; i < t.size(); ++i) {
    const VariantTotals& v = t[i];
    const int valid = v.runs - v.failed_runs;
    const auto ci = wilson95(v.blocked, valid);
    char rate[64];
    std::snprintf(rate, sizeof rate, "%d (%2.0f-%2.0f%%)", v.blocked, 100 * ci.first, 100 * ci.second);
    auto med = [](const std::vector<double>& x) { return x.empty() ? NAN : percentile(x, 50); };
    // block_rate_blockable: blocked over the runs some defender within the limits could block.
    char of_blockable[64] = "-";
    if (v.blockable)
      std::snprintf(of_blockable, sizeof of_blockable, "%d/%d %3.0f%%", v.blocked_blockable, v.blockable,
                    100.0 * v.blocked_blockable / v.blockable);
    std::snprintf(line, sizeof line, "  %-22s %5d %14s %12s %10.1f %10.3f %10.1f %9.2f %9.2f %10.2f %8d %9d\n",
                  spec.variants[i].name.c_str(), v.runs, rate, of_blockable, med(v.contact_ms), med(v.joints_err),
                  med(v.tip_err), med(v.visible), med(v.cycle), v.cycle.empty() ? NAN : percentile(v.cycle, 99),
                  v.sum.rhc_shifted + v.sum.rhc_stopped, v.sum.compute_overruns);
    os << line;
    if (const std::string mode = baseline_mode(spec, spec.variants[i]); !mode.empty() && baseline_blocks_too_many(v)) {
      std::snprintf(line, sizeof line,
                    "    warning: a %s defender blocks %.0f%% of these attacks, more than the %.0f%% a "
                    "defender that does not see may (SPEC 6.2): the attacks or the referee are too easy "
                    "for this defence (docs/referee.md, \"Limits of the model\")\n",
                    mode.c_str(), 100.0 * v.blocked / valid,
                    100 * kBaselineBound);
      os << line;
    }
    if (v.failed_runs) os << "    " << v.failed_runs << " runs failed (see runs.csv)\n";
    if (v.sum.est_with_data > 0) {
      std::snprintf(line, sizeof line,
                    "    estimator: solved %d of the %d updates with a point in its window (%.1f%%); "
                    "base err med %.1f mm\n",
                    v.sum.est_solved_with_data, v.sum.est_with_data,
                    100.0 * v.sum.est_solved_with_data / v.sum.est_with_data,
                    v.base_err.empty() ? NAN : percentile(v.base_err, 50));
      os << line;
    }
    const RunMetrics& c = v.sum;
    if (c.camera_points_in_view > 0 || c.camera_rendered > 0) {  // the camera against the ideal projection
      const bool rendered = v.rendered_runs > 0;
      std::snprintf(line, sizeof line,
                    "    camera: %s, %d frames; %.1f%% of %d points in view found, error med %.3f p99 %.3f px, "
                    "%d wrong",
                    rendered ? "rendered" : "ideal", c.frames,
                    100.0 * camera_detected_fraction(c), c.camera_points_in_view,
                    v.cam_error.empty() ? NAN : percentile(v.cam_error, 50),
                    v.cam_error.empty() ? NAN : percentile(v.cam_error, 99), c.camera_wrong);
      os << line;
      if (rendered) {
        std::snprintf(line, sizeof line, "; missed %d hidden, %d partly hidden, %d at the edge, %d other; %d blurred",
                      camera_hidden(c), camera_partly_hidden(c), camera_at_edge(c),
                      c.camera_missed - camera_hidden(c) - camera_partly_hidden(c) - camera_at_edge(c),
                      c.camera_blurred);
        os << line;
      }
      os << "\n";
    }
    if (v.by_kind.size() > 1) {  // several kinds of attack: the block rate of each
      os << "    by kind:";
      for (const auto& [name, n] : v.by_kind) os << " " << name << " " << n[1] << "/" << n[0];
      os << "\n";
    }
    if (v.hit_after_meeting > 0) {  // physics: how the attacker's blade got past (docs/referee.md)
      std::snprintf(line, sizeof line,
                    "    hit after the blades met: %d (%d of them within %.0f ms of the first touch, %d later; "
                    "%d hit without a meeting); they last met %.0f mm up the defender's blade, "
                    "%.0f mm up the attacker's (medians)\n",
                    v.hit_after_meeting, v.met_late, kLateMeetingMs, v.hit_after_meeting - v.met_late, v.hit_unmet,
                    percentile(v.passed_defender_mm, 50), percentile(v.passed_attacker_mm, 50));
      os << line;
    }
    if (v.reached_runs > 0) {  // sim.reach_samples: what one constant command reaches (docs/limit.md)
      std::snprintf(line, sizeof line, "    one command: met the blade in %d of %d attacks", v.reached_met,
                    v.reached_runs);
      os << line;
      if (!v.reached_after_limit_ms.empty()) {
        std::snprintf(line, sizeof line, ", a median %.1f ms after the limit",
                      percentile(v.reached_after_limit_ms, 50));
        os << line;
      }
      if (!v.contact_after_reached_ms.empty()) {
        std::snprintf(line, sizeof line, "; this defender met it a median %.1f ms later",
                      percentile(v.contact_after_reached_ms, 50));
        os << line;
      }
      os << "\n";
    }
    if (v.replay_runs > 0) {  // sim.replay_samples: how near the other outcome (docs/referee.md)
      std::snprintf(line, sizeof line, "    perturbed replays (%d per run):", v.replay_samples);
      os << line;
      if (!v.replay_kept.empty()) {
        const bool one = v.replay_kept.size() == 1;
        std::snprintf(line, sizeof line, " the %zu block%s keep%s a median %.0f %% of %s replays blocked (%d under half)",
                      v.replay_kept.size(), one ? "" : "s", one ? "s" : "", 100 * percentile(v.replay_kept, 50),
                      one ? "its" : "their", count_if_share(v.replay_kept, [](double x) { return x < 0.5; }));
        os << line << (v.replay_turned.empty() ? "" : ";");
      }
      if (v.replay_turned.size() == 1) {
        std::snprintf(line, sizeof line, " the 1 other run has %s replay that blocks (%.0f %% of its replays)",
                      v.replay_turned[0] > 0.0 ? "a" : "no", 100 * v.replay_turned[0]);
        os << line;
      } else if (!v.replay_turned.empty()) {
        std::snprintf(line, sizeof line, " %d of the %zu other runs have a replay that blocks (a median %.0f %% of their replays)",
                      count_if_share(v.replay_turned, [](double x) { return x > 0.0; }), v.replay_turned.size(),
                      100 * percentile(v.replay_turned, 50));
        os << line;
      }
      if (v.meeting_runs > 0) {
        std::snprintf(line, sizeof line,
                      "; in the %d run%s in which %d or more replays met the blade and blocked and as many met it and did "
                      "not, the blocking ones met it earlier in %d, further up the defender's blade in %d, further up the "
                      "attacker's in %d (medians)",
                      v.meeting_runs, v.meeting_runs == 1 ? "" : "s", kMeetingsCompared, v.met_earlier, v.met_further_defender, v.met_further_attacker);
        os << line;
      }
      const auto faster = replay_offset_effect(records, static_cast<int>(i));
      for (int g = 0; g < 2; ++g)
        if (!faster[g].empty())
          os << (g ? "; in the other runs" : "; in the blocked runs") << " the blocking replays drove faster "
             << faster_words(faster[g]);
      if (v.replay_not_reproduced > 0) {
        std::snprintf(line, sizeof line, "; WARNING: %d run%s not reproduced by %s plain replay", v.replay_not_reproduced,
                      v.replay_not_reproduced == 1 ? "" : "s", v.replay_not_reproduced == 1 ? "its" : "their");
        os << line;
      }
      os << "\n";
    }
    if (!v.servo_scale.empty()) {  // physics: how far the servo scaled the commands (docs/referee.md)
      const auto most = std::max_element(v.servo_joint.begin(), v.servo_joint.end());
      std::snprintf(line, sizeof line, "    defender servo: a median %.3f of the acceleration asked before the blades met",
                    percentile(v.servo_scale, 50));
      os << line;
      if (*most > 0)
        std::snprintf(line, sizeof line, "; joint %d set it in %d of %zu runs\n",
                      static_cast<int>(most - v.servo_joint.begin()) + 1, *most, v.servo_scale.size());
      else
        std::snprintf(line, sizeof line, "; never scaled down\n");
      os << line;
    }
  }
  os << paired_lines(spec, records, t);
  os << together_line(spec, records);
  return os.str();
}

}  // namespace engarde
