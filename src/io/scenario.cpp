#include "engarde/io/scenario.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>
#include <toml++/toml.h>

#include "robot_file.hpp"
#include "toml_reader.hpp"

namespace engarde {
namespace fs = std::filesystem;

using namespace io_detail;  // the TOML reading helpers (toml_reader.hpp)


const char* to_string(DefenderMode m) {
  switch (m) {
    case DefenderMode::kRhc: return "rhc";
    case DefenderMode::kStatic: return "static";
    case DefenderMode::kOracle: return "oracle";
    case DefenderMode::kBlind: return "blind";
    case DefenderMode::kRandom: return "random";
  }
  return "?";
}

std::string Scenario::where(const std::string& key) const {
  auto it = key_locations.find(key);
  return (it == key_locations.end() ? (source.empty() ? std::string("scenario") : source)
                                    : it->second) + ": " + key;
}

Vec6 Scenario::attack_qdot(double t) const {
  Vec6 u = Vec6::Zero();
  for (const auto& seg : attack)
    if (t >= seg.from) u = seg.qdot;
  return u;
}

double Scenario::reaction_time() const {
  return sim.reaction ? *sim.reaction : camera.frame_period + defender.t_int;
}

Vec6 Scenario::attacker_q(double t) const {
  Vec6 q = attacker_q0;
  for (size_t i = 0; i < attack.size(); ++i) {
    const double a = attack[i].from;
    const double b = i + 1 < attack.size() ? attack[i + 1].from : INFINITY;
    if (t <= a) break;
    q += attack[i].qdot * (std::min(t, b) - a);
  }
  return q;
}

Override parse_override(const std::string& arg) {
  const auto eq = arg.find('=');
  if (eq == std::string::npos || eq == 0)
    throw ScenarioError("--set " + arg + ": expected KEY=VALUE, e.g. controller.gamma3=0");
  return {arg.substr(0, eq), arg.substr(eq + 1)};
}

Scenario load_scenario(const std::string& path, const std::vector<Override>& overrides) {
  return load_scenario_text(read_file(path, "scenario"), path, overrides);
}

Scenario load_scenario_text(const std::string& text, const std::string& name,
                            const std::vector<Override>& overrides) {
  Scenario s;
  s.source = name;
  s.name = fs::path(name).stem().string();
  toml::table root = parse_toml(text, name);
  Ctx c{name, {}, {}, &s};

  // The robot: a path (relative to the scenario file) or an inline [robot] table.
  std::vector<Override> robot_overrides;
  for (const auto& o : overrides) {
    if (o.key.rfind("robot.", 0) == 0 && root.get("robot") && root.get("robot")->is_string())
      robot_overrides.push_back({o.key.substr(6), o.value});
    else
      apply_override(root, o, c);
  }
  if (auto n = take(c, root, "", "name")) {
    if (auto str = n->as_string()) s.name = str->get();
    else c.fail("name", n, "expected a string, got " + show(*n));
  }
  ArmModel robot;
  const toml::node* rn = take(c, root, "", "robot");
  if (!rn) c.fail("robot", nullptr, "missing: give a robot file (robot = \"robots/x.toml\") or a [robot] table");
  if (auto str = rn->as_string()) {
    fs::path rp = fs::path(str->get());
    if (rp.is_relative()) rp = fs::path(name).parent_path() / rp;
    const std::string rpath = rp.lexically_normal().string();
    if (const std::string why = not_a_file(rpath); !why.empty())
      c.fail("robot", rn, "robot file " + why + ": " + rpath);
    toml::table rt = parse_toml(read_file(rpath, "robot"), rpath);
    Ctx rc{rpath, {}, {}, &s};
    for (const auto& o : robot_overrides) {
      apply_override(rt, o, rc);
      rc.overridden.insert("robot." + o.key);  // errors name it as the user wrote it
    }
    robot = read_robot(rc, rt, "robot");  // keys named as --set names them
    report_unknown(rc, rt, "robot");
  } else if (auto tb = rn->as_table()) {
    robot = read_robot(c, *tb, "robot");
  } else {
    c.fail("robot", rn, "expected a file path or a table, got " + show(*rn));
  }

  // Scene.
  static const Pose kIdentity = Pose::Identity();
  const toml::table empty;
  const toml::table* sc = subtable(c, root, "", "scene");
  const toml::table& st = sc ? *sc : empty;
  s.scene.defender = {robot, pose(c, st, "scene", "defender_base", kIdentity)};
  s.scene.attacker = {robot, pose(c, st, "scene", "attacker_base", kIdentity)};
  s.scene.camera_mount = pose(c, st, "scene", "camera_mount", kIdentity);
  s.defender_q0 = vec<6>(c, st, "scene", "defender_q0_deg", robot.q0, kDegToRad);
  s.attacker_q0 = vec<6>(c, st, "scene", "attacker_q0_deg", robot.q0, kDegToRad);
  if (auto n = take(c, st, "scene", "targets_m")) {
    auto arr = n->as_array();
    if (!arr || arr->empty())
      c.fail("scene.targets_m", n, "expected a non-empty array of [x, y, z] points in m");
    for (size_t i = 0; i < arr->size(); ++i)
      s.scene.targets.push_back(
          numbers(c, "scene.targets_m[" + std::to_string(i) + "]", *arr->get(i), 3, 1.0, kAny));
  } else {
    c.fail("scene.targets_m", sc, "missing: the scene needs at least one target point");
  }

  // Camera optics and timing.
  const toml::table* ct = subtable(c, root, "", "camera");
  const toml::table& cm = ct ? *ct : empty;
  PinholeCamera& cam = s.scene.camera;
  cam.focal_length = number(c, cm, "camera", "focal_length_mm", cam.focal_length, 1e-3, kPositive);
  cam.pixel_size = number(c, cm, "camera", "pixel_size_um", cam.pixel_size, 1e-6, kPositive);
  cam.width_px = integer(c, cm, "camera", "width_px", cam.width_px, 1, 100000);
  cam.height_px = integer(c, cm, "camera", "height_px", cam.height_px, 1, 100000);
  cam.eps_min = number(c, cm, "camera", "eps_min_mm", cam.eps_min, 1e-3, kPositive);
  s.camera.frame_period = number(c, cm, "camera", "frame_period_ms", s.camera.frame_period, 1e-3, kPositive);
  s.camera.noise_px = number(c, cm, "camera", "noise_px", s.camera.noise_px, 1.0, kNonNegative);
  s.camera.dropout = number(c, cm, "camera", "dropout", s.camera.dropout, 1.0, kProbability);
  s.camera.latency = number(c, cm, "camera", "latency_ms", s.camera.latency, 1e-3, kNonNegative);
  s.camera.seed = static_cast<unsigned>(integer(c, cm, "camera", "seed", 1, 0, 2147483647));
  s.camera.model = choice(c, cm, "camera", "model", "ideal", {"ideal", "rendered"}) == "rendered"
                       ? CameraModel::kRendered
                       : CameraModel::kIdeal;
  s.camera.exposure = number(c, cm, "camera", "exposure_ms", s.camera.exposure, 1e-3, kNonNegative);
  s.camera.marker_radius =
      number(c, cm, "camera", "marker_radius_mm", s.camera.marker_radius, 1e-3, kPositive);
  const Range rgb{0.0, 255.0, false, false};
  s.camera.tip_marker_rgb = vec<3>(c, cm, "camera", "tip_marker_rgb", s.camera.tip_marker_rgb, 1.0, rgb);
  s.camera.base_marker_rgb = vec<3>(c, cm, "camera", "base_marker_rgb", s.camera.base_marker_rgb, 1.0, rgb);
  s.camera.sensor_noise = number(c, cm, "camera", "sensor_noise_dn", s.camera.sensor_noise, 1.0, kNonNegative);
  s.camera.render_full =
      choice(c, cm, "camera", "render_region", "markers", {"markers", "full"}) == "full";

  // Estimator.
  const toml::table* et = subtable(c, root, "", "estimator");
  const toml::table& es = et ? *et : empty;
  EstimatorSettings& e = s.estimator;
  e.kind = choice(c, es, "estimator", "kind", "rhe", {"rhe", "ekf"}) == "ekf" ? EstimatorKind::kEkf
                                                                           : EstimatorKind::kRhe;
  e.t_obs = number(c, es, "estimator", "t_obs_ms", e.t_obs, 1e-3, kPositive);
  e.alpha1 = number(c, es, "estimator", "alpha1", e.alpha1, 1.0, kNonNegative);
  e.alpha2 = number(c, es, "estimator", "alpha2", e.alpha2, 1.0, kNonNegative);
  e.prior_q = vec<6>(c, es, "estimator", "prior_q_deg", s.attacker_q0, kDegToRad);
  e.prior_qdot = vec<6>(c, es, "estimator", "prior_qdot_deg_s", Vec6(Vec6::Zero()), kDegToRad);
  e.max_iterations = integer(c, es, "estimator", "max_iterations", e.max_iterations, 1, 10000);
  e.min_frames = integer(c, es, "estimator", "min_frames", e.min_frames, 1, 10000);
  e.ekf_q_noise = number(c, es, "estimator", "ekf_accel_noise_rad_s2", e.ekf_q_noise, 1.0, kPositive);
  e.ekf_pixel_noise = number(c, es, "estimator", "ekf_pixel_noise_px", e.ekf_pixel_noise, 1.0, kNonNegative);
  e.ekf_iterations = integer(c, es, "estimator", "ekf_iterations", e.ekf_iterations, 1, 100);
  e.formulation = choice(c, es, "estimator", "formulation", "arrival", {"arrival", "paper"}) == "paper"
                      ? RheFormulation::kPaper
                      : RheFormulation::kArrival;
  e.solver = choice(c, es, "estimator", "solver", e.solver == RheSolver::kCeres ? "ceres" : "lm",
                    {"lm", "ceres"}) == "ceres"
                 ? RheSolver::kCeres
                 : RheSolver::kLm;
  {
    const std::string loss = choice(c, es, "estimator", "loss", "huber", {"huber", "cauchy", "none"});
    e.loss = loss == "none" ? RheLoss::kNone : loss == "cauchy" ? RheLoss::kCauchy : RheLoss::kHuber;
  }
  e.loss_scale_px = number(c, es, "estimator", "loss_scale_px", e.loss_scale_px, 1.0, kPositive);
  e.arrival_accel_noise = number(c, es, "estimator", "arrival_accel_noise_rad_s2",
                                 e.arrival_accel_noise, 1.0, kPositive);
  e.weigh_confidence =
      choice(c, es, "estimator", "pixel_weights", "confidence", {"confidence", "equal"}) == "confidence";

  // Controller.
  const toml::table* kt = subtable(c, root, "", "controller");
  const toml::table& ks = kt ? *kt : empty;
  ControllerSettings& k = s.controller;
  k.formulation = choice(c, ks, "controller", "formulation", to_string(k.formulation),
                         {"paper", "parry"}) == "parry"
                      ? RhcFormulation::kParry
                      : RhcFormulation::kPaper;
  k.t_con = number(c, ks, "controller", "t_con_ms", k.t_con, 1e-3, kPositive);
  k.t_disc = number(c, ks, "controller", "t_disc_ms", k.t_disc, 1e-3, kPositive);
  k.gamma1 = number(c, ks, "controller", "gamma1", k.gamma1, 1.0, kNonNegative);
  k.gamma2 = number(c, ks, "controller", "gamma2", k.gamma2, 1.0, kNonNegative);
  k.gamma3 = number(c, ks, "controller", "gamma3", k.gamma3, 1.0, kNonNegative);
  k.gamma4 = number(c, ks, "controller", "gamma4", k.gamma4, 1.0, kNonNegative);
  k.b_min = vec<2>(c, ks, "controller", "b_min_mm", k.b_min, 1e-3);
  k.b_max = vec<2>(c, ks, "controller", "b_max_mm", k.b_max, 1e-3);
  k.target_margin = number(c, ks, "controller", "target_margin_mm", k.target_margin, 1e-3, kNonNegative);
  k.attacker_decay = number(c, ks, "controller", "attacker_decay_ms", k.attacker_decay, 1e-3, kNonNegative);
  k.max_iterations = integer(c, ks, "controller", "max_iterations", k.max_iterations, 1, 100000);
  k.max_cpu_time = number(c, ks, "controller", "max_cpu_time_ms", k.max_cpu_time, 1e-3, kPositive);
  k.slack_weight = number(c, ks, "controller", "slack_weight", k.slack_weight, 1.0, kPositive);
  k.box_slack_weight = number(c, ks, "controller", "box_slack_weight", k.box_slack_weight, 1.0, kPositive);
  k.phi2_running = choice(c, ks, "controller", "phi2", k.phi2_running ? "running" : "terminal",
                          {"terminal", "running"}) == "running";
  k.gamma_meet = number(c, ks, "controller", "gamma_meet", k.gamma_meet, 1.0, kNonNegative);
  k.parry_foible = number(c, ks, "controller", "parry_foible", k.parry_foible, 1.0, kFraction);
  k.parry_forte = number(c, ks, "controller", "parry_forte_mm", k.parry_forte, 1e-3, kNonNegative);
  k.parry_push = number(c, ks, "controller", "parry_push_mm", k.parry_push, 1e-3, kNonNegative);
  k.gamma_orient = number(c, ks, "controller", "gamma_orient", k.gamma_orient, 1.0, kNonNegative);
  k.gamma_rate = number(c, ks, "controller", "gamma_rate", k.gamma_rate, 1.0, kNonNegative);
  k.torque_rows = boolean(c, ks, "controller", "torque_rows", k.torque_rows);
  k.servo_lead = number(c, ks, "controller", "servo_lead_ms", k.servo_lead, 1e-3, kNonNegative);
  k.sqp_iterations = integer(c, ks, "controller", "sqp_iterations", k.sqp_iterations, 1, 10000);
  {
    const std::string phi3 = choice(c, ks, "controller", "phi3", to_string(k.phi3), {"base", "ends", "midpoint"});
    k.phi3 = phi3 == "ends" ? Phi3Kind::kEnds : phi3 == "midpoint" ? Phi3Kind::kMidpoint : Phi3Kind::kBase;
  }
  k.sqp_cold_retry = choice(c, ks, "controller", "sqp_retry", k.sqp_cold_retry ? "cold" : "none",
                            {"cold", "none"}) == "cold";
  k.solver = choice(c, ks, "controller", "solver", k.solver == RhcSolver::kSqp ? "sqp" : "ipopt",
                    {"sqp", "ipopt"}) == "sqp"
                 ? RhcSolver::kSqp
                 : RhcSolver::kIpopt;

  // Defender loop.
  const toml::table* dt = subtable(c, root, "", "defender");
  const toml::table& ds = dt ? *dt : empty;
  const std::string mode =
      choice(c, ds, "defender", "mode", "rhc", {"rhc", "static", "oracle", "blind", "random"});
  for (DefenderMode m : {DefenderMode::kRhc, DefenderMode::kStatic, DefenderMode::kOracle,
                         DefenderMode::kBlind, DefenderMode::kRandom})
    if (mode == to_string(m)) s.defender.mode = m;
  s.defender.t_int = number(c, ds, "defender", "t_int_ms", s.defender.t_int, 1e-3, kPositive);
  s.defender.seed = static_cast<unsigned>(integer(c, ds, "defender", "seed", 1, 0, 2147483647));
  s.defender.command_accel_max = vec<6>(c, ds, "defender", "command_accel_max_deg_s2",
                                        s.defender.command_accel_max, kDegToRad, kNonNegative);

  // Attack script.
  if (auto n = take(c, root, "", "attack")) {
    auto arr = n->as_array();
    if (!arr || arr->empty())
      c.fail("attack", n, "expected [[attack]] segments with from_ms and qdot_deg_s");
    for (size_t i = 0; i < arr->size(); ++i) {
      const std::string p = "attack." + std::to_string(i);
      auto seg = arr->get(i)->as_table();
      if (!seg) c.fail(p, arr->get(i), "expected a table {from_ms, qdot_deg_s}");
      AttackSegment a;
      a.from = number(c, *seg, p, "from_ms", 0.0, 1e-3, kNonNegative);
      const toml::node* qn = take(c, *seg, p, "qdot_deg_s");
      if (!qn) c.fail(p + ".qdot_deg_s", seg, "missing: 6 attacker joint velocities in deg/s");
      a.qdot = numbers(c, p + ".qdot_deg_s", *qn, 6, kDegToRad, kAny);
      if (!s.attack.empty() && !(a.from > s.attack.back().from))
        c.fail(p + ".from_ms", seg->get("from_ms"), "expected segments in increasing from_ms order");
      s.attack.push_back(a);
    }
  }

  // Simulation.
  const toml::table* mt = subtable(c, root, "", "sim");
  const toml::table& ms = mt ? *mt : empty;
  s.sim.end = number(c, ms, "sim", "end_ms", s.sim.end, 1e-3, kPositive);
  s.sim.dt = number(c, ms, "sim", "dt_ms", s.sim.dt, 1e-3, kPositive);
  s.sim.blade_radius = number(c, ms, "sim", "blade_radius_mm", s.sim.blade_radius, 1e-3, kNonNegative);
  s.sim.hit_radius = number(c, ms, "sim", "hit_radius_mm", s.sim.hit_radius, 1e-3, kPositive);
  {
    const std::string delay = choice(c, ms, "sim", "compute_delay", to_string(s.sim.compute_delay),
                                     {"budget", "measured", "none"});
    for (ComputeDelay d : {ComputeDelay::kNone, ComputeDelay::kMeasured, ComputeDelay::kBudget})
      if (delay == to_string(d)) s.sim.compute_delay = d;
  }
  s.sim.compute_budget = number(c, ms, "sim", "compute_budget_ms", s.sim.compute_budget, 1e-3, kPositive);
  s.sim.referee = choice(c, ms, "sim", "referee", "physics", {"physics", "touch"}) == "touch"
                      ? Referee::kTouch
                      : Referee::kPhysics;
  s.sim.physics_dt = number(c, ms, "sim", "physics_dt_ms", s.sim.physics_dt, 1e-3, kPositive);
  s.sim.servo_hz = number(c, ms, "sim", "servo_hz", s.sim.servo_hz, 1.0, kPositive);
  s.sim.reach_samples = integer(c, ms, "sim", "reach_samples", s.sim.reach_samples, 0, 100000);
  s.sim.replay_samples = integer(c, ms, "sim", "replay_samples", s.sim.replay_samples, 0, 100000);
  s.sim.replay_sd = number(c, ms, "sim", "replay_sd", s.sim.replay_sd, 1.0, Range{0.0, 2.0, true, false});
  s.sim.replay_segment = number(c, ms, "sim", "replay_segment_ms", s.sim.replay_segment, 1e-3, kPositive);
  {
    const std::string w = choice(c, ms, "sim", "replay_window", to_string(s.sim.replay_window),
                                 {"whole", "before_contact", "after_contact"});
    for (ReplayWindow v : {ReplayWindow::kWhole, ReplayWindow::kBeforeContact, ReplayWindow::kAfterContact})
      if (w == to_string(v)) s.sim.replay_window = v;
  }
  s.sim.replay_seed = static_cast<unsigned>(
      integer(c, ms, "sim", "replay_seed", static_cast<int>(s.sim.replay_seed), 0, 2147483647));
  s.sim.blade_friction = number(c, ms, "sim", "blade_friction", s.sim.blade_friction, 1.0, kNonNegative);
  s.sim.contact_time = number(c, ms, "sim", "contact_time_ms", s.sim.contact_time, 1e-3, kPositive);
  if (const toml::node* n = take(c, ms, "sim", "reaction_ms"))
    s.sim.reaction = 1e-3 * as_number(c, "sim.reaction_ms", *n, kNonNegative);

  report_unknown(c, root, "");
  validate(s);
  return s;
}

}  // namespace engarde
