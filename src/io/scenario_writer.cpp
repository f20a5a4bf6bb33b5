// A scenario written back: describe() for people (engarde check) and to_toml() for files (every
// key explicit, in the file's units; loading it gives the same scenario).
#include "engarde/io/scenario.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>
#include <toml++/toml.h>

#include "toml_reader.hpp"

namespace engarde {

using namespace io_detail;

std::string describe(const Scenario& s) {
  std::ostringstream os;
  os.setf(std::ios::fixed);
  os.precision(4);
  const ArmModel& m = s.scene.defender.model;
  os << "scenario " << s.name << " (" << (s.source.empty() ? "built in" : s.source) << ")\n";
  os << "robot " << m.name << ": modified DH, g_i = Rx(alpha) Tx(a) Rz(theta + offset) Tz(d)\n";
  os << "  joint  alpha_deg      a_mm      d_mm  offset_deg   q_max_deg  qdot_max_deg_s  q0_deg\n";
  for (int i = 0; i < kJoints; ++i) {
    char line[200];
    std::snprintf(line, sizeof line, "  %5d %10.1f %9.1f %9.1f %11.1f %11.1f %15.1f %7.1f\n", i + 1,
                  m.dh[i].alpha * kRadToDeg, m.dh[i].a * 1e3, m.dh[i].d * 1e3,
                  m.dh[i].theta_offset * kRadToDeg, m.q_max[i] * kRadToDeg,
                  m.qdot_max[i] * kRadToDeg, m.q0[i] * kRadToDeg);
    os << line;
  }
  const auto seg = m.segment_lengths();
  os << "  segment lengths [a1 a2 d4 a3 d6] = [" << seg[0] * 1e3 << " " << seg[1] * 1e3 << " "
     << seg[2] * 1e3 << " " << seg[3] * 1e3 << " " << seg[4] * 1e3 << "] mm, sword "
     << m.sword_length * 1e3 << " mm\n";
  auto pose_str = [](const Pose& g) {
    std::ostringstream p;
    p.setf(std::ios::fixed);
    p.precision(4);
    p << "xyz_m [" << g.translation().transpose() << "]  rpy_deg ["
      << (rpy(g) * kRadToDeg).transpose() << "]";
    return p.str();
  };
  os << "scene\n  defender base  " << pose_str(s.scene.defender.base) << "\n";
  os << "  attacker base  " << pose_str(s.scene.attacker.base) << "\n";
  os << "  camera mount   " << pose_str(s.scene.camera_mount) << " (camera -> link 3)\n";
  for (size_t i = 0; i < s.scene.targets.size(); ++i)
    os << "  target " << i << "       [" << s.scene.targets[i].transpose() << "] m\n";
  const SwordPoints d = sword_points(s.scene.defender, s.defender_q0);
  const SwordPoints a = sword_points(s.scene.attacker, s.attacker_q0);
  os << "  at Theta_0: defender sword base [" << d.base.transpose() << "] tip [" << d.tip.transpose()
     << "] m\n";
  os << "              attacker sword base [" << a.base.transpose() << "] tip [" << a.tip.transpose()
     << "] m\n";
  const SwordPixels px = observe_attacker(s.scene, s.defender_q0, s.attacker_q0);
  os << "  camera sees attacker base " << (px.base_seen ? "yes" : "no") << " [" << px.base.transpose()
     << "] px, tip " << (px.tip_seen ? "yes" : "no") << " [" << px.tip.transpose() << "] px\n";
  const PinholeCamera& c = s.scene.camera;
  os << "camera  f/sigma " << c.focal_px() << " px, " << c.width_px << "x" << c.height_px
     << " px, eps_min " << c.eps_min * 1e3 << " mm, frame period " << s.camera.frame_period * 1e3
     << " ms, noise " << s.camera.noise_px << " px, dropout " << s.camera.dropout << ", latency "
     << s.camera.latency * 1e3 << " ms, seed " << s.camera.seed << "\n";
  if (s.camera.model == CameraModel::kRendered)
    os << "  rendered: exposure " << s.camera.exposure * 1e3 << " ms, markers " << s.camera.marker_radius * 1e3
       << " mm radius, tip RGB [" << s.camera.tip_marker_rgb.transpose() << "], base RGB ["
       << s.camera.base_marker_rgb.transpose() << "], sensor noise " << s.camera.sensor_noise
       << " levels, region " << (s.camera.render_full ? "full" : "markers") << "\n";
  else
    os << "  ideal projection (camera.model = \"rendered\" draws and segments frames)\n";
  const EstimatorSettings& e = s.estimator;
  os << "estimator  " << (e.kind == EstimatorKind::kRhe ? "rhe" : "ekf") << ", T_obs "
     << e.t_obs * 1e3 << " ms, alpha1 " << std::defaultfloat << e.alpha1 << ", alpha2 "
     << e.alpha2 << std::fixed << ", pixel weights "
     << (e.weigh_confidence ? "by confidence" : "equal");
  if (e.kind == EstimatorKind::kRhe)
    os << ", " << (e.formulation == RheFormulation::kPaper ? "eq. (rhe)" : "arrival") << " formulation, solver "
       << (e.solver == RheSolver::kCeres ? "ceres" : "lm") << ", at most " << e.max_iterations
       << " iterations";
  os << "\n";
  const ControllerSettings& k = s.controller;
  os << "controller formulation " << to_string(k.formulation) << ", T_con " << k.t_con * 1e3 << " ms, T_disc " << k.t_disc * 1e3 << " ms ("
     << k.steps() << " steps), gamma [" << std::defaultfloat << k.gamma1 << " " << k.gamma2 << " "
     << k.gamma3 << " " << k.gamma4 << std::fixed << "], b_min [" << k.b_min.transpose() * 1e3 << "] mm, b_max ["
     << k.b_max.transpose() * 1e3 << "] mm, target margin " << k.target_margin * 1e3 << " mm, attacker's speed ";
  if (k.attacker_decay > 0)
    os << "decaying over " << std::defaultfloat << k.attacker_decay * 1e3 << std::fixed << " ms";
  else
    os << "held";
  os << ", command rate "
     << std::defaultfloat << k.gamma_rate << ", slack weights " << k.slack_weight << " / box "
     << k.box_slack_weight << ", torque rows ";
  if (k.torque_rows)
    os << "on, servo lead " << k.servo_lead * 1e3 << " ms";
  else
    os << "off";
  os << std::fixed << "\n";
  os << "defender   mode " << to_string(s.defender.mode) << ", T_int "
     << s.defender.t_int * 1e3 << " ms, seed " << s.defender.seed << ", command accel max ["
     << std::defaultfloat << (s.defender.command_accel_max * kRadToDeg).transpose() << std::fixed
     << "] deg/s^2 (0: not limited)\n";
  os << "attack     " << s.attack.size() << " segment(s)\n";
  for (const auto& a : s.attack)
    os << "  from " << a.from * 1e3 << " ms  qdot_deg_s [" << (a.qdot * kRadToDeg).transpose()
       << "]\n";
  os << "sim        end " << s.sim.end * 1e3 << " ms, dt " << s.sim.dt * 1e3 << " ms, blade radius "
     << s.sim.blade_radius * 1e3 << " mm, hit radius " << s.sim.hit_radius * 1e3 << " mm, reaction "
     << s.reaction_time() * 1e3 << " ms" << (s.sim.reaction ? "" : " (one frame period + T_int)")
     << " (no defender moves before it), compute delay " << to_string(s.sim.compute_delay);
  if (s.sim.compute_delay == ComputeDelay::kBudget)
    os << " (every plan takes effect " << s.sim.compute_budget * 1e3 << " ms after its cycle)";
  os << "\n";
  const ArmDynamics& dyn = m.dynamics;
  os << "referee    " << (s.sim.referee == Referee::kTouch ? "touch (first touch ends the run)"
                                                          : "physics (MuJoCo)")
     << ", physics step " << s.sim.physics_dt * 1e3 << " ms, servo " << s.sim.servo_hz
     << " Hz, blade friction " << s.sim.blade_friction << ", contact time "
     << s.sim.contact_time * 1e3 << " ms; link masses [" << dyn.link_mass.transpose() << "] kg, torque limits ["
     << dyn.torque_max.transpose() << "] N m, sword " << dyn.sword_mass << " kg";
  if (s.sim.reach_samples > 0)
    os << "; the limit also searches " << s.sim.reach_samples << " constant commands (sim.reach_samples)";
  if (s.sim.replay_samples > 0)
    os << "; each run is replayed " << s.sim.replay_samples << " times with its commands offset by "
       << s.sim.replay_sd << " of the speed limits per " << s.sim.replay_segment * 1e3 << " ms ("
       << to_string(s.sim.replay_window) << ", seed " << s.sim.replay_seed << ")";
  os << "\n";
  // Every key with its resolved value, defaults included, in the file's own units: to_toml
  // writes them all (it is what `run --out` saves), so nothing can be left out here.
  os << "\nresolved scenario (every key, defaults included):\n" << to_toml(s);
  return os.str();
}

}  // namespace engarde

namespace engarde {
namespace {

// Roll, pitch and yaw come back from the rotation matrix with ~1e-13 deg of rounding, which 15
// digits would print (the scenario fuzzer found -82.42 written as -82.4200000000001, then
// ...03). 12 digits (1e-10 relative) keep what any mount needs and make to_toml a fixed point.
constexpr int kRpyDigits = 12;

std::string num(double v, int digits = 15) {
  if (v == 0.0) v = 0.0;  // no "-0.0" in files
  char b[64];
  std::snprintf(b, sizeof b, "%.*g", digits, v);  // 15 digits survive text -> double -> text
  std::string s(b);
  // Keep TOML floats floats (1 -> 1.0) so types survive a round trip.
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}
template <class V>
std::string arr(const V& v, double scale, int digits = 15) {
  std::string s = "[";
  for (int i = 0; i < v.size(); ++i) s += (i ? ", " : "") + num(v[i] * scale, digits);
  return s + "]";
}
// A TOML basic string: quotes, backslashes and control characters escaped, so any name
// (a study names runs after its variants) survives the round trip.
std::string quoted(const std::string& v) {
  std::string s = "\"";
  for (const char ch : v) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (ch == '"' || ch == '\\') {
      s += '\\';
      s += ch;
    } else if (c < 0x20 || c == 0x7f) {
      char b[8];
      std::snprintf(b, sizeof b, "\\u%04x", c);
      s += b;
    } else {
      s += ch;
    }
  }
  return s + "\"";
}
std::string pose_toml(const Pose& g) {
  // The same rounding near zero: a roll of exactly 0 came back as 4.97e-17 deg (found by the
  // scenario fuzzer), which 12 significant digits keep. Angles are rounded to 1e-9 deg first.
  Vec3 deg = rpy(g) * kRadToDeg;
  for (int i = 0; i < 3; ++i) deg[i] = std::round(deg[i] * 1e9) / 1e9;
  return "{ xyz_m = " + arr(g.translation(), 1.0) + ", rpy_deg = " + arr(deg, 1.0, kRpyDigits) + " }";
}

}  // namespace

std::string to_toml(const Scenario& s) {
  std::ostringstream os;
  const ArmModel& m = s.scene.defender.model;
  os << "# Resolved scenario written by engarde (every key explicit).\n";
  os << "name = " << quoted(s.name) << "\n\n[robot]\nname = " << quoted(m.name) << "\n";
  os << "sword_length_mm = " << num(m.sword_length * 1e3) << "\n";
  os << "q_max_deg = " << arr(m.q_max, kRadToDeg) << "\n";
  os << "qdot_max_deg_s = " << arr(m.qdot_max, kRadToDeg) << "\n";
  os << "q0_deg = " << arr(m.q0, kRadToDeg) << "\n";
  if (m.qddot_max.allFinite()) os << "qddot_max_deg_s2 = " << arr(m.qddot_max, kRadToDeg) << "\n";
  os << "link_mass_kg = " << arr(m.dynamics.link_mass, 1.0) << "\n";
  os << "link_radius_mm = " << num(m.dynamics.link_radius * 1e3) << "\n";
  os << "torque_max_nm = " << arr(m.dynamics.torque_max, 1.0) << "\n";
  os << "sword_mass_kg = " << num(m.dynamics.sword_mass) << "\n";
  for (const DhRow& r : m.dh)
    os << "[[robot.dh]]\nalpha_deg = " << num(r.alpha * kRadToDeg) << "\na_mm = " << num(r.a * 1e3)
       << "\nd_mm = " << num(r.d * 1e3) << "\ntheta_offset_deg = " << num(r.theta_offset * kRadToDeg)
       << "\n";
  os << "\n[scene]\ndefender_base = " << pose_toml(s.scene.defender.base) << "\n";
  os << "attacker_base = " << pose_toml(s.scene.attacker.base) << "\n";
  os << "camera_mount = " << pose_toml(s.scene.camera_mount) << "\n";
  os << "defender_q0_deg = " << arr(s.defender_q0, kRadToDeg) << "\n";
  os << "attacker_q0_deg = " << arr(s.attacker_q0, kRadToDeg) << "\n";
  os << "targets_m = [";
  for (size_t i = 0; i < s.scene.targets.size(); ++i) os << (i ? ", " : "") << arr(s.scene.targets[i], 1.0);
  os << "]\n";
  const PinholeCamera& c = s.scene.camera;
  os << "\n[camera]\nfocal_length_mm = " << num(c.focal_length * 1e3)
     << "\npixel_size_um = " << num(c.pixel_size * 1e6) << "\nwidth_px = " << c.width_px
     << "\nheight_px = " << c.height_px << "\neps_min_mm = " << num(c.eps_min * 1e3)
     << "\nframe_period_ms = " << num(s.camera.frame_period * 1e3)
     << "\nnoise_px = " << num(s.camera.noise_px) << "\ndropout = " << num(s.camera.dropout)
     << "\nlatency_ms = " << num(s.camera.latency * 1e3) << "\nseed = " << s.camera.seed
     << "\nmodel = \"" << (s.camera.model == CameraModel::kRendered ? "rendered" : "ideal") << "\""
     << "\nexposure_ms = " << num(s.camera.exposure * 1e3)
     << "\nmarker_radius_mm = " << num(s.camera.marker_radius * 1e3)
     << "\ntip_marker_rgb = " << arr(s.camera.tip_marker_rgb, 1.0)
     << "\nbase_marker_rgb = " << arr(s.camera.base_marker_rgb, 1.0)
     << "\nsensor_noise_dn = " << num(s.camera.sensor_noise)
     << "\nrender_region = \"" << (s.camera.render_full ? "full" : "markers") << "\"\n";
  const EstimatorSettings& e = s.estimator;
  os << "\n[estimator]\nkind = \"" << (e.kind == EstimatorKind::kEkf ? "ekf" : "rhe")
     << "\"\nt_obs_ms = " << num(e.t_obs * 1e3) << "\nalpha1 = " << num(e.alpha1)
     << "\nalpha2 = " << num(e.alpha2) << "\nprior_q_deg = " << arr(e.prior_q, kRadToDeg)
     << "\nprior_qdot_deg_s = " << arr(e.prior_qdot, kRadToDeg)
     << "\nmax_iterations = " << e.max_iterations << "\nmin_frames = " << e.min_frames
     << "\nekf_accel_noise_rad_s2 = " << num(e.ekf_q_noise)
     << "\nekf_pixel_noise_px = " << num(e.ekf_pixel_noise) << "\nekf_iterations = " << e.ekf_iterations
     << "\nformulation = \"" << (e.formulation == RheFormulation::kPaper ? "paper" : "arrival")
     << "\"\nsolver = \"" << (e.solver == RheSolver::kCeres ? "ceres" : "lm")
     << "\"\nloss = \""
     << (e.loss == RheLoss::kNone ? "none" : e.loss == RheLoss::kCauchy ? "cauchy" : "huber")
     << "\"\nloss_scale_px = " << num(e.loss_scale_px)
     << "\narrival_accel_noise_rad_s2 = " << num(e.arrival_accel_noise)
     << "\npixel_weights = \"" << (e.weigh_confidence ? "confidence" : "equal") << "\"\n";
  const ControllerSettings& k = s.controller;
  os << "\n[controller]\nformulation = \"" << to_string(k.formulation) << "\"\nt_con_ms = " << num(k.t_con * 1e3) << "\nt_disc_ms = " << num(k.t_disc * 1e3)
     << "\ngamma1 = " << num(k.gamma1) << "\ngamma2 = " << num(k.gamma2)
     << "\ngamma3 = " << num(k.gamma3) << "\ngamma4 = " << num(k.gamma4)
     << "\nb_min_mm = " << arr(k.b_min, 1e3) << "\nb_max_mm = " << arr(k.b_max, 1e3)
     << "\ntarget_margin_mm = " << num(k.target_margin * 1e3)
     << "\nattacker_decay_ms = " << num(k.attacker_decay * 1e3)
     << "\nphi2 = \"" << (k.phi2_running ? "running" : "terminal") << "\""
     << "\nphi3 = \"" << to_string(k.phi3) << "\""
     << "\ngamma_meet = " << num(k.gamma_meet) << "\nparry_foible = " << num(k.parry_foible)
     << "\nparry_forte_mm = " << num(k.parry_forte * 1e3) << "\nparry_push_mm = " << num(k.parry_push * 1e3) << "\ngamma_orient = " << num(k.gamma_orient) << "\ngamma_rate = " << num(k.gamma_rate)
     << "\ntorque_rows = " << (k.torque_rows ? "true" : "false") << "\nservo_lead_ms = " << num(k.servo_lead * 1e3)
     << "\nmax_iterations = " << k.max_iterations << "\nmax_cpu_time_ms = " << num(k.max_cpu_time * 1e3)
     << "\nslack_weight = " << num(k.slack_weight) << "\nbox_slack_weight = " << num(k.box_slack_weight)
     << "\nsolver = \"" << (k.solver == RhcSolver::kSqp ? "sqp" : "ipopt") << "\""
     << "\nsqp_iterations = " << k.sqp_iterations
     << "\nsqp_retry = \"" << (k.sqp_cold_retry ? "cold" : "none") << "\"\n";
  os << "\n[defender]\nmode = \"" << to_string(s.defender.mode)
     << "\"\nt_int_ms = " << num(s.defender.t_int * 1e3) << "\nseed = " << s.defender.seed
     << "\ncommand_accel_max_deg_s2 = " << arr(s.defender.command_accel_max, kRadToDeg) << "\n";
  os << "\n[sim]\nend_ms = " << num(s.sim.end * 1e3) << "\ndt_ms = " << num(s.sim.dt * 1e3)
     << "\nblade_radius_mm = " << num(s.sim.blade_radius * 1e3)
     << "\nhit_radius_mm = " << num(s.sim.hit_radius * 1e3) << "\ncompute_delay = \""
     << to_string(s.sim.compute_delay) << "\""
     << "\ncompute_budget_ms = " << num(s.sim.compute_budget * 1e3)
     << "\nreferee = \"" << (s.sim.referee == Referee::kTouch ? "touch" : "physics") << "\""
     << "\nphysics_dt_ms = " << num(s.sim.physics_dt * 1e3) << "\nservo_hz = " << num(s.sim.servo_hz) << "\nreach_samples = " << s.sim.reach_samples
     << "\nreplay_samples = " << s.sim.replay_samples << "\nreplay_sd = " << num(s.sim.replay_sd)
     << "\nreplay_segment_ms = " << num(s.sim.replay_segment * 1e3) << "\nreplay_window = \""
     << to_string(s.sim.replay_window) << "\"\nreplay_seed = " << s.sim.replay_seed
     << "\nblade_friction = " << num(s.sim.blade_friction)
     << "\ncontact_time_ms = " << num(s.sim.contact_time * 1e3) << "\n";
  // Unset, the reaction follows the frame period and T_int: written as a comment, so a resolved
  // scenario read back with another frame period still gets its own default.
  if (s.sim.reaction)
    os << "reaction_ms = " << num(*s.sim.reaction * 1e3) << "\n";
  else
    os << "# reaction_ms = " << num(s.reaction_time() * 1e3)
       << " (unset: one camera frame period plus one T_int)\n";
  for (const AttackSegment& a : s.attack)
    os << "\n[[attack]]\nfrom_ms = " << num(a.from * 1e3) << "\nqdot_deg_s = " << arr(a.qdot, kRadToDeg)
       << "\n";
  return os.str();
}

}  // namespace engarde
