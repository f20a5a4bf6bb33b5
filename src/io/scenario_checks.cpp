// The checks that need the whole scenario (validate): Theta_0 within the limits, the blocking
// plane's start, sizes a run may ask for, and settings that contradict each other.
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

namespace {
// Milliseconds as a short number for messages: 150, 0.5.
std::string num_ms(double t) {
  std::ostringstream os;
  os << t * 1e3;
  return os.str();
}
// A quotient for messages, 6 significant digits: 1000000 as "1e+06", 1000.2 as "1000.2".
std::string count(double n) {
  std::ostringstream os;
  os << n;
  return os.str();
}

// Sizes a scenario may ask for (docs/errors.md): beyond them a run would allocate gigabytes or
// take hours, and a typo (t_obs_ms = 1e9) must not get that far. The checks allow 1e-9 of
// rounding, so a scenario at a limit still loads after the to_toml round trip.
constexpr int kMaxWindowFrames = 1000;  // camera frames in one T_obs window
constexpr double kMaxSimSteps = 1e6;    // sim.end / sim.dt
constexpr double kMaxCycles = 1e4;      // sim.end / T_int: one NLP solve each
}  // namespace

void validate(const Scenario& s) {
  auto fail = [&](const std::string& key, const std::string& what) {
    throw ScenarioError(s.where(key) + ": " + what);
  };
  // Of two keys that contradict each other, name the one the file (or --set) gave, so the
  // message points at a line: T_obs too short may be a frame period set too long.
  auto given = [&](const std::string& a, const std::string& b) {
    return s.key_locations.count(a) || !s.key_locations.count(b) ? a : b;
  };
  const ArmModel& m = s.scene.defender.model;
  for (int i = 0; i < kJoints; ++i) {
    if (std::abs(s.defender_q0[i]) > m.q_max[i] + 1e-12)
      fail("scene.defender_q0_deg", "Theta_0 joint " + std::to_string(i + 1) + " = " +
                                        std::to_string(s.defender_q0[i] * kRadToDeg) +
                                        " deg is outside the joint limit +-" +
                                        std::to_string(m.q_max[i] * kRadToDeg) + " deg");
    if (std::abs(s.attacker_q0[i]) > m.q_max[i] + 1e-12)
      fail("scene.attacker_q0_deg", "attacker joint " + std::to_string(i + 1) + " = " +
                                        std::to_string(s.attacker_q0[i] * kRadToDeg) +
                                        " deg is outside the joint limit +-" +
                                        std::to_string(m.q_max[i] * kRadToDeg) + " deg");
  }
  if (s.estimator.t_obs < 2.0 * s.camera.frame_period - 1e-12)
    fail(given("estimator.t_obs_ms", "camera.frame_period_ms"),
         "T_obs must span at least two camera frames (frame period " +
             std::to_string(s.camera.frame_period * 1e3) + " ms)");
  // The estimators size their frame buffers (and the RHE one cost function per frame) by the
  // frames one window can hold; the RHE evaluates every one of them at every iteration.
  const double window_frames = s.estimator.t_obs / s.camera.frame_period;
  if (window_frames > kMaxWindowFrames * (1 + 1e-9))
    fail(given("estimator.t_obs_ms", "camera.frame_period_ms"),
         "T_obs / frame period = " + num_ms(s.estimator.t_obs) + " ms / " +
             num_ms(s.camera.frame_period) + " ms = " + count(window_frames) +
             " camera frames in a window, expected at most " + std::to_string(kMaxWindowFrames));
  const double steps = s.controller.t_con / s.controller.t_disc;
  if (steps < 1.0 - 1e-9 || std::abs(steps - std::round(steps)) > 1e-6)
    fail(given("controller.t_con_ms", "controller.t_disc_ms"),
         "T_con must be a whole multiple of T_disc (" + std::to_string(s.controller.t_disc * 1e3) +
             " ms)");
  // The plan must last until the next solve replaces it (the first part of it is applied for
  // T_int), and the NLP must stay a size IPOPT solves within a cycle.
  if (s.defender.t_int > s.controller.t_con + 1e-12)
    fail(given("defender.t_int_ms", "controller.t_con_ms"),
         "T_int (" + num_ms(s.defender.t_int) + " ms) must not exceed T_con (" +
             num_ms(s.controller.t_con) + " ms)");
  // A budgeted plan must take effect before the next cycle's replaces it (SPEC 6.5).
  if (s.sim.compute_delay == ComputeDelay::kBudget) {
    const double effect = std::ceil(s.sim.compute_budget / s.sim.dt - 1e-9) * s.sim.dt;
    if (effect >= s.defender.t_int - 1e-12)
      fail(given("sim.compute_budget_ms", "defender.t_int_ms"),
           "the compute budget, rounded up to sim.dt (" + num_ms(effect) +
               " ms), must be shorter than T_int (" + num_ms(s.defender.t_int) + " ms)");
  }
  if (steps > 1000.0)
    fail(given("controller.t_disc_ms", "controller.t_con_ms"),
         "T_con / T_disc = " + std::to_string(std::lround(steps)) + " steps, expected at most 1000");
  // The simulator records every step (trajectory.csv, ~1 kB each in memory) and solves one NLP
  // every cycle: both counts bound what a run may cost.
  // The physics referee's servos are explicit in the MuJoCo step h = dt / ceil(dt / physics_dt):
  // w h must stay small for the discrete loop to behave as the continuous one (w h <= 0.2).
  if (s.sim.referee == Referee::kPhysics) {
    const double h = s.sim.dt / std::max(1.0, std::ceil(s.sim.dt / s.sim.physics_dt - 1e-9));
    if (2.0 * kPi * s.sim.servo_hz * h > 0.2)
      fail(given("sim.servo_hz", "sim.physics_dt_ms"),
           "2 pi servo_hz x MuJoCo step = " + count(2.0 * kPi * s.sim.servo_hz * h) +
               ", expected at most 0.2 (lower sim.servo_hz or sim.physics_dt_ms)");
    if (s.sim.contact_time < 2.0 * h * (1 - 1e-9))
      fail(given("sim.contact_time_ms", "sim.physics_dt_ms"),
           "the contact time constant must span at least two MuJoCo steps (" + num_ms(2.0 * h) +
               " ms)");
    if (s.sim.dt / s.sim.physics_dt > 1000.0 * (1 + 1e-9))
      fail("sim.physics_dt_ms", "sim.dt / sim.physics_dt = " + count(s.sim.dt / s.sim.physics_dt) +
                                    " MuJoCo steps per simulation step, expected at most 1000");
  }
  const double sim_steps = s.sim.end / s.sim.dt;
  if (sim_steps > kMaxSimSteps * (1 + 1e-9))
    fail(given("sim.dt_ms", "sim.end_ms"),
         "sim.end / sim.dt = " + num_ms(s.sim.end) + " ms / " + num_ms(s.sim.dt) + " ms = " +
             count(sim_steps) + " simulation steps, expected at most " + count(kMaxSimSteps));
  const double cycles = s.sim.end / s.defender.t_int;
  if (cycles > kMaxCycles * (1 + 1e-9))
    fail(given("sim.end_ms", "defender.t_int_ms"),
         "sim.end / T_int = " + num_ms(s.sim.end) + " ms / " + num_ms(s.defender.t_int) + " ms = " +
             count(cycles) + " defender cycles, expected at most " + count(kMaxCycles));
  for (int i = 0; i < 2; ++i)
    if (!(s.controller.b_min[i] < s.controller.b_max[i]))
      fail(given("controller.b_min_mm", "controller.b_max_mm"),
           "b_min must be below b_max in both components");
  // The simulator snaps frames, cycles and plan steps to its grid, so they must be multiples of it.
  // The message names the key the file (or --set) gave: sim.dt_ms when it was set, else the
  // first period that is not a multiple of the default step.
  auto multiple = [&](double period) {
    const double n = period / s.sim.dt;
    return n >= 1.0 - 1e-9 && std::abs(n - std::round(n)) < 1e-6;
  };
  const std::pair<const char*, double> periods[] = {
      {"camera.frame_period_ms", s.camera.frame_period},
      {"defender.t_int_ms", s.defender.t_int},
      {"controller.t_disc_ms", s.controller.t_disc},
      {"camera.latency_ms", s.camera.latency}};
  std::vector<std::pair<std::string, double>> off_grid;
  for (const auto& [key, period] : periods)
    if (!(key == std::string("camera.latency_ms") && period == 0.0) && !multiple(period))
      off_grid.emplace_back(key, period);
  if (!off_grid.empty()) {
    const auto set_period = std::find_if(off_grid.begin(), off_grid.end(), [&](const auto& p) {
      return s.key_locations.count(p.first) > 0;
    });
    if (!s.key_locations.count("sim.dt_ms") && set_period != off_grid.end())
      fail(set_period->first, "must be a whole multiple of the simulation step sim.dt_ms = " +
                                  num_ms(s.sim.dt) + " ms (got " + num_ms(set_period->second) +
                                  " ms)");
    std::string list;
    for (size_t i = 0; i < off_grid.size(); ++i)
      list += (i == 0 ? "" : i + 1 == off_grid.size() ? " and " : ", ") + off_grid[i].first + " (" +
              num_ms(off_grid[i].second) + " ms)";
    fail("sim.dt_ms", "the simulation step must divide " + list + " (got dt = " +
                          num_ms(s.sim.dt) + " ms)");
  }
  // The rendered camera's segmenter tells the markers from the grey scene and from each other by
  // hue (docs/camera.md): each must be a bright, saturated colour, their hues apart.
  auto hue_deg = [](const Vec3& rgb) {
    const double mx = rgb.maxCoeff(), mn = rgb.minCoeff(), d = mx - mn;
    if (d <= 0) return 0.0;
    double h = mx == rgb[0] ? (rgb[1] - rgb[2]) / d : mx == rgb[1] ? 2 + (rgb[2] - rgb[0]) / d : 4 + (rgb[0] - rgb[1]) / d;
    h *= 60;
    return h < 0 ? h + 360 : h;
  };
  for (const char* key : {"camera.tip_marker_rgb", "camera.base_marker_rgb"}) {
    const Vec3& c = key[7] == 't' ? s.camera.tip_marker_rgb : s.camera.base_marker_rgb;
    if (c.maxCoeff() < 128 || c.maxCoeff() - c.minCoeff() < 0.6 * c.maxCoeff())
      fail(key, "a marker must be bright and saturated (max channel >= 128, max - min >= 0.6 max), got [" +
                    count(c[0]) + ", " + count(c[1]) + ", " + count(c[2]) + "]");
  }
  const double dh = std::abs(hue_deg(s.camera.tip_marker_rgb) - hue_deg(s.camera.base_marker_rgb));
  if (std::min(dh, 360 - dh) < 60)
    fail(given("camera.base_marker_rgb", "camera.tip_marker_rgb"),
         "the tip and base markers' hues must be at least 60 deg apart, got " + count(std::min(dh, 360 - dh)) +
             " deg");
  // At the start the blocking plane must separate the attacker's sword (h_bp >= 0) from every
  // target (h_bp <= 0), or the controller has no feasible start (SPEC 3.4c).
  const Pose Gd = sword_frame(s.scene.defender, s.defender_q0);
  const Vec3 xd = Gd.linear().col(0);
  auto h_bp = [&](const Vec3& p) { return xd.dot(p - Gd.translation()); };
  for (size_t i = 0; i < s.scene.targets.size(); ++i)
    if (h_bp(s.scene.targets[i]) > 0.0)
      fail("scene.targets_m", "target " + std::to_string(i) +
                                  " is on the attacker's side of the blocking plane at the start "
                                  "(h_bp = " + std::to_string(h_bp(s.scene.targets[i])) + " m > 0)");
  const SwordPoints a = sword_points(s.scene.attacker, s.attacker_q0);
  if (h_bp(a.tip) < 0.0 || h_bp(a.base) < 0.0)
    fail("scene.attacker_base", "the attacker's sword is on the targets' side of the blocking plane "
                                "at the start (h_bp < 0)");
}

}  // namespace engarde
