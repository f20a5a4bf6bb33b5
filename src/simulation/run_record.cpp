#include "engarde/simulation/run_record.hpp"

#include <nlohmann/json.hpp>

namespace engarde {
namespace {

using nlohmann::json;

json opt(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }
std::optional<double> opt_from(const json& j) {
  if (j.is_null()) return std::nullopt;
  return j.get<double>();
}
Outcome outcome_from(const std::string& s) {
  return s == "blocked" ? Outcome::kBlocked : s == "hit" ? Outcome::kHit : Outcome::kTimeout;
}

}  // namespace

std::string record_to_json_line(const RunRecord& r) {
  const RunMetrics& m = r.metrics;
  json j = {{"index", r.index}, {"attack", r.attack}, {"variant", r.variant},
            {"attack_kind", r.attack_kind}, {"error", r.error},
            {"outcome", to_string(m.outcome)}, {"contact_time_ms", opt(m.contact_time_ms)},
            {"referee", m.referee == Referee::kTouch ? "touch" : "physics"},
            {"contacts", m.contacts}, {"max_contact_force_n", m.max_contact_force_n},
            {"servo_scale_median", opt(m.servo_scale_median)}, {"servo_scaled_share", m.servo_scaled_share},
            {"servo_limiting_joint", m.servo_limiting_joint}, {"servo_limiting_share", m.servo_limiting_share},
            {"hit_time_ms", opt(m.hit_time_ms)}, {"undefended_hit_time_ms", opt(m.undefended_hit_time_ms)},
            {"visible_fraction", m.visible_fraction}, {"tip_visible_fraction", m.tip_visible_fraction},
            {"base_visible_fraction", m.base_visible_fraction}, {"frames", m.frames},
            {"frames_both_seen", m.frames_both_seen}, {"frames_dropped", m.frames_dropped},
            {"joint_error_deg", {m.joint_error_samples_deg[0], m.joint_error_samples_deg[1],
                                 m.joint_error_samples_deg[2], m.joint_error_samples_deg[3],
                                 m.joint_error_samples_deg[4]}},
            {"tip_error_mm", m.tip_error_samples_mm}, {"base_error_mm", m.base_error_samples_mm},
            {"rhe_ms", m.rhe_samples_ms}, {"rhc_ms", m.rhc_samples_ms}, {"cycle_ms", m.cycle_samples_ms},
            {"rhc_slack_mm", m.rhc_slack_samples_mm},
            {"rhc_iterations", {m.rhc_iterations.median, m.rhc_iterations.p99, m.rhc_iterations.max}},
            {"cycles", m.cycles},
            {"rhc", {m.rhc_ok, m.rhc_slack, m.rhc_shifted, m.rhc_stopped, m.rhc_suboptimal}},
            {"longest_blind_ms", m.longest_blind_ms},
            {"estimator", {m.est_solved, m.est_predicted, m.est_failed, m.frames_rejected, m.est_diverged,
                           m.est_with_data, m.est_solved_with_data}},
            {"since_both_ms", m.since_both_samples_ms},
            {"limit_violations", m.limit_violations},
            {"compute_overruns", m.compute_overruns}};
  // The camera against the ideal projection (docs/camera.md): counts, misses by the segmenter's
  // reason, and the samples its distributions are made of.
  j["camera"] = {{"counts", {m.camera_points_in_view, m.camera_detected, m.camera_missed, m.camera_wrong,
                             m.camera_rendered, m.camera_blurred}},
                 {"missed_by", m.camera_missed_by},
                 {"error_px", m.camera_error_samples_px},
                 {"confidence", m.camera_confidence_samples}};
  // Where the blades met first and last: [time_ms, defender_mm, attacker_mm] (docs/referee.md).
  for (const auto& [key, p] : {std::pair{"first_touch", &m.first_touch}, std::pair{"last_touch", &m.last_touch}})
    if (*p) j[key] = {(*p)->time_ms, (*p)->defender_mm, (*p)->attacker_mm};
  if (m.limit_computed)
    j["limit"] = {m.limit_blockable, opt(m.limit_earliest_block_ms), m.limit_reaction_ms,
                  m.limit_wall_ms, m.limit_evaluations};
  if (m.reached_computed) j["reached"] = {opt(m.reached_meet_ms), m.reached_rollouts};
  if (m.replays_computed) {
    auto touch = [](const std::optional<TouchPoint>& p) {
      return p ? json{p->time_ms, p->defender_mm, p->attacker_mm} : json(nullptr);
    };
    j["replays"] = {m.replays_samples, m.replays_blocked, m.replays_reproduced,
                    m.replays_blocked_met, touch(m.replays_blocked_touch),
                    m.replays_other_met, touch(m.replays_other_touch)};
    if (!m.replays_faster.empty()) {
      json faster = json::array();
      for (const Vec6& d : m.replays_faster) faster.push_back(std::vector<double>(d.data(), d.data() + kJoints));
      j["replays"].push_back({{"segment_ms", m.replays_segment_ms}, {"faster", faster}});
    }
  }
  return j.dump() + "\n";
}

bool record_from_json_line(const std::string& line, RunRecord* r, std::string* error) {
  try {
    const json j = json::parse(line);
    RunMetrics& m = r->metrics;
    r->index = j.at("index");
    r->attack = j.at("attack");
    r->variant = j.at("variant");
    r->error = j.at("error");
    m.outcome = outcome_from(j.at("outcome"));
    m.contact_time_ms = opt_from(j.at("contact_time_ms"));
    // Added with the physics referee: older lines were judged by touch.
    m.referee = j.value("referee", std::string("touch")) == "touch" ? Referee::kTouch : Referee::kPhysics;
    m.contacts = j.value("contacts", m.contact_time_ms ? 1 : 0);
    m.max_contact_force_n = j.value("max_contact_force_n", 0.0);
    // Added in session 17: older lines have no servo record.
    if (j.contains("servo_scale_median")) m.servo_scale_median = opt_from(j.at("servo_scale_median"));
    m.servo_scaled_share = j.value("servo_scaled_share", 0.0);
    m.servo_limiting_joint = j.value("servo_limiting_joint", 0);
    m.servo_limiting_share = j.value("servo_limiting_share", 0.0);
    m.hit_time_ms = opt_from(j.at("hit_time_ms"));
    m.undefended_hit_time_ms = opt_from(j.at("undefended_hit_time_ms"));
    m.visible_fraction = j.at("visible_fraction");
    m.tip_visible_fraction = j.value("tip_visible_fraction", 0.0);
    m.base_visible_fraction = j.value("base_visible_fraction", 0.0);
    m.frames = j.at("frames");
    m.frames_both_seen = j.at("frames_both_seen");
    m.frames_dropped = j.at("frames_dropped");
    for (int k = 0; k < 5; ++k) m.joint_error_samples_deg[k] = j.at("joint_error_deg").at(k).get<std::vector<double>>();
    m.tip_error_samples_mm = j.at("tip_error_mm").get<std::vector<double>>();
    m.base_error_samples_mm = j.at("base_error_mm").get<std::vector<double>>();
    m.rhe_samples_ms = j.at("rhe_ms").get<std::vector<double>>();
    m.rhc_samples_ms = j.at("rhc_ms").get<std::vector<double>>();
    m.cycle_samples_ms = j.at("cycle_ms").get<std::vector<double>>();
    const auto it = j.at("rhc_iterations");
    m.rhc_iterations.median = it.at(0);
    m.rhc_iterations.p99 = it.at(1);
    m.rhc_iterations.max = it.at(2);
    m.cycles = j.at("cycles");
    const auto rc = j.at("rhc");
    m.rhc_ok = rc.at(0), m.rhc_slack = rc.at(1), m.rhc_shifted = rc.at(2), m.rhc_stopped = rc.at(3);
    // Added later: lines written before them read as zero.
    m.rhc_suboptimal = rc.size() > 4 ? rc.at(4).get<int>() : 0;
    m.longest_blind_ms = j.value("longest_blind_ms", 0.0);
    const auto es = j.at("estimator");
    m.est_solved = es.at(0), m.est_predicted = es.at(1), m.est_failed = es.at(2), m.frames_rejected = es.at(3);
    m.est_diverged = es.size() > 4 ? es.at(4).get<int>() : 0;  // added later: older lines read 0
    m.est_with_data = es.size() > 6 ? es.at(5).get<int>() : 0;  // added later: older lines read 0
    m.est_solved_with_data = es.size() > 6 ? es.at(6).get<int>() : 0;
    if (j.contains("rhc_slack_mm")) m.rhc_slack_samples_mm = j.at("rhc_slack_mm").get<std::vector<double>>();
    if (j.contains("since_both_ms")) m.since_both_samples_ms = j.at("since_both_ms").get<std::vector<double>>();
    m.limit_violations = j.at("limit_violations");
    m.compute_overruns = j.value("compute_overruns", 0);  // added later: older lines read 0
    // Added later: lines written before them have no kind and no limit.
    r->attack_kind = j.value("attack_kind", std::string("file"));
    if (j.contains("camera")) {  // added later: older lines have no camera block
      const auto& c = j.at("camera");
      const auto& n = c.at("counts");
      m.camera_points_in_view = n.at(0), m.camera_detected = n.at(1), m.camera_missed = n.at(2);
      m.camera_wrong = n.at(3), m.camera_rendered = n.at(4), m.camera_blurred = n.at(5);
      m.camera_missed_by = c.at("missed_by").get<std::array<int, kMissReasons>>();
      m.camera_error_samples_px = c.at("error_px").get<std::vector<double>>();
      m.camera_confidence_samples = c.at("confidence").get<std::vector<double>>();
    }
    // Added later: older lines have no touch points.
    for (const auto& [key, p] : {std::pair{"first_touch", &m.first_touch}, std::pair{"last_touch", &m.last_touch}})
      if (j.contains(key)) {
        const auto& a = j.at(key);
        *p = TouchPoint{a.at(0).get<double>(), a.at(1).get<double>(), a.at(2).get<double>()};
      }
    if (j.contains("limit")) {
      const auto& l = j.at("limit");
      m.limit_computed = true;
      m.limit_blockable = l.at(0);
      m.limit_earliest_block_ms = opt_from(l.at(1));
      m.limit_reaction_ms = l.at(2);
      m.limit_wall_ms = l.at(3);
      m.limit_evaluations = l.at(4);
    }
    if (j.contains("reached")) {
      const auto& r = j.at("reached");
      m.reached_computed = true;
      m.reached_meet_ms = opt_from(r.at(0));
      m.reached_rollouts = r.at(1);
    }
    if (j.contains("replays")) {
      const auto& r = j.at("replays");
      m.replays_computed = true;
      m.replays_samples = r.at(0);
      m.replays_blocked = r.at(1);
      m.replays_reproduced = r.at(2);
      auto touch = [](const json& p) -> std::optional<TouchPoint> {
        if (p.is_null()) return std::nullopt;
        return TouchPoint{p.at(0), p.at(1), p.at(2)};
      };
      if (r.size() >= 7) {
        m.replays_blocked_met = r.at(3);
        m.replays_blocked_touch = touch(r.at(4));
        m.replays_other_met = r.at(5);
        m.replays_other_touch = touch(r.at(6));
      }
      if (r.size() >= 8) {
        m.replays_segment_ms = r.at(7).at("segment_ms");
        for (const auto& d : r.at(7).at("faster")) {
          if (d.size() != kJoints) throw std::runtime_error("replays: a stretch of the offset effect needs 6 numbers");
          Vec6 v;
          for (int k = 0; k < kJoints; ++k) v[k] = d.at(k);
          m.replays_faster.push_back(v);
        }
      }
    }
    update_distributions(&m);
    return true;
  } catch (const std::exception& e) {
    if (error) *error = e.what();
    return false;
  }
}

}  // namespace engarde
