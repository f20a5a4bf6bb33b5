// Driving an arm with engarde's library alone: the loop a real defender runs, with no simulator.
//
//   drive_an_arm SCENARIO [KEY=VALUE ...]
//
// The Defender needs only what a real arm has: the scene (both arms, the targets, the camera's
// intrinsics and mount), the camera's frame period, and the estimator's and controller's tuning.
// Here they come from a scenario file (engarde::defender_config, io/defender_config.hpp); on your robot, fill a
// DefenderConfig in code. The two pieces of hardware are stand-ins, marked below: an arm that
// follows the velocity command exactly, and a camera that films the scenario's scripted
// attacker through the library's pinhole model. Replace them with your drivers.
//
// The loop is synchronous: the servo ticks wait while a cycle solves. On an arm, run the cycle in
// a thread of its own and keep sending send() of the last plan, and pick a controller
// that fits T_int: `controller.solver = "sqp"` takes ~2 ms a cycle, IPOPT ~50 ms
// (docs/performance.md).
//
// Prints one line per cycle and a summary; exits 1 if a command was not finite or broke a joint
// limit, 2 on a bad scenario.
#include <engarde/control/defender.hpp>
#include <engarde/io/defender_config.hpp>
#include <engarde/io/scenario.hpp>
#include <engarde/model/scene.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: drive_an_arm SCENARIO [KEY=VALUE ...]\n");
    return 2;
  }
  engarde::Scenario sc;
  try {
    std::vector<engarde::Override> overrides;
    for (int i = 2; i < argc; ++i) overrides.push_back(engarde::parse_override(argv[i]));
    sc = engarde::load_scenario(argv[1], overrides);
  } catch (const engarde::ScenarioError& e) {
    std::fprintf(stderr, "drive_an_arm: %s\n", e.what());
    return 2;
  }
  const engarde::DefenderConfig config = engarde::defender_config(sc);
  engarde::Defender defender(config);
  const engarde::ArmModel& arm = config.scene.defender.model;

  // The servo loop runs every millisecond; the camera and the defender's cycle on multiples.
  const double servo_dt = 1e-3;
  const long frame_every = std::lround(config.camera.frame_period / servo_dt);
  const long cycle_every = std::lround(config.defender.t_int / servo_dt);
  const long ticks = std::lround(sc.sim.end / servo_dt);

  engarde::Vec6 q = sc.defender_q0;  // stand-in arm: its joint encoders
  std::vector<engarde::Frame> frames;  // frames that arrived since the last cycle
  int cycles = 0, optimal = 0, bad_commands = 0;
  double worst_cycle = 0.0;
  std::printf("  t ms  estimator   controller   cycle ms  command rad/s (joints 1-6)\n");
  for (long k = 0; k <= ticks; ++k) {
    const double t = k * servo_dt;
    if (k % frame_every == 0) {
      // Stand-in camera: the pixels of the attacker's sword tip and base at the arm's pose.
      engarde::Frame f;
      f.time = t;
      f.q_defender = q;
      f.pixels = engarde::observe_attacker(config.scene, q, sc.attacker_q(t));
      frames.push_back(f);
    }
    if (k % cycle_every == 0 && k < ticks) {
      // One estimate-and-plan cycle: this is the whole interface.
      const engarde::DefenderStep& r = defender.step(t, q, frames);
      frames.clear();
      ++cycles;
      optimal += r.controller.status == engarde::RhcStatus::kOptimal;
      const double ms = (r.estimator.wall_time + r.controller.wall_time) * 1e3;
      worst_cycle = std::max(worst_cycle, ms);
      std::printf("%6.1f  %-10s  %-11s  %8.2f ", t * 1e3, engarde::to_string(r.estimator.status),
                  engarde::to_string(r.controller.status), ms);
      for (int i = 0; i < 6; ++i) std::printf(" %+.3f", r.command[i]);
      std::printf("\n");
    }
    // Every servo tick: send the current plan's command, its rate limited as the scenario says
    // (defender.command_accel_max_deg_s2), to the arm (stand-in: integrate it).
    const engarde::Vec6 u = defender.send(t, servo_dt);
    for (int i = 0; i < 6; ++i) {
      if (!std::isfinite(u[i]) || std::abs(u[i]) > arm.qdot_max[i] * (1 + 1e-9)) ++bad_commands;
      q[i] += servo_dt * u[i];
      if (std::abs(q[i]) > arm.q_max[i] + 1e-9) ++bad_commands;
    }
  }
  std::printf("%d cycles, %d optimal plans, slowest cycle %.2f ms; %d commands out of bounds\n",
              cycles, optimal, worst_cycle, bad_commands);
  return bad_commands == 0 ? 0 : 1;
}
