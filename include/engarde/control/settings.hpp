#pragma once
/// @file settings.hpp
/// @brief What the controller and the Defender need to be told (`[controller]` and `[defender]` in
/// a scenario file, docs/scenario.md): the settings live beside the solver, the scenario reader
/// (io/) fills them.
#include "engarde/model/types.hpp"

namespace engarde {

/// @brief Which solver the controller uses (docs/performance.md): the real-time SQP with the
/// structured interior-point QP, or IPOPT (the reference).
enum class RhcSolver { kIpopt, kSqp };

/// @brief `controller.phi3` (docs/controller.md): what the active-perception term keeps centred
/// in the image. kBase: the attacker's sword base, the paper's eq. (phi3) exactly; kEnds: the
/// mean of both ends' squared pixel distances from the centre; kMidpoint: the blade's midpoint.
enum class Phi3Kind { kBase, kEnds, kMidpoint };
/// @brief "base", "ends", "midpoint": the key's values.
inline const char* to_string(Phi3Kind k) {
  return k == Phi3Kind::kEnds ? "ends" : k == Phi3Kind::kMidpoint ? "midpoint" : "base";
}

/// @brief `controller.formulation` (docs/controller.md): the paper's eq. (rhc) exactly
/// ("paper"), or the formulation made for the receding horizon and a torque-limited arm
/// ("parry", beyond the paper): the plan's speeds stay within what the arm can reach from its
/// measured velocity (ArmModel::qddot_max), phi2 runs over the horizon and the attacker's tip
/// is met on the defender's blade (controller.parry_*).
enum class RhcFormulation { kPaper, kParry };
/// @brief "paper", "parry": the key's values.
inline const char* to_string(RhcFormulation f) { return f == RhcFormulation::kParry ? "parry" : "paper"; }

struct ControllerSettings {
  RhcFormulation formulation = RhcFormulation::kPaper;  ///< `controller.formulation`
  /// T_con and T_disc, s. The defaults (13 steps of 8 ms) are beyond the paper, whose Table I
  /// has 100 ms in 20 steps of 5 ms (Examples 1 and 2 pin those): on the baselines as many
  /// attacks are blocked and the one-QP cycle costs about 0.6x (docs/controller.md, "The
  /// horizon's grid").
  double t_con = 104e-3;
  double t_disc = 8e-3;
  double gamma1 = 1e-2, gamma2 = 1.0, gamma3 = 1e-4, gamma4 = 1e-4;  ///< docs/controller.md
  Vec2 b_min = Vec2(-0.5, 0.01);  ///< box constraint lower bound (y_d, z_d), m
  /// box constraint upper bound (y_d, z_d), m. The paper has (0.5, 0.6) (Examples 1 and 2 pin
  /// it); 0.8 lets the attacker's blade be met on the outer part of the defender's 0.88 m blade
  /// too, which the physics referee needs: a blade met near the hand slides along it to the
  /// targets beside the hand (docs/controller.md, "The box constraint").
  Vec2 b_max = Vec2(0.5, 0.8);
  /// Every target at least this far on the far side of the blocking plane: h_bp(s) <= -margin
  /// (the paper's eq. hbp_cons has 0; docs/controller.md), m.
  double target_margin = 0.0;
  /// The time constant with which the plans' prediction of the attacker's joint velocities
  /// decays over the horizon, s: Theta_a(t + tau) = Theta_a + T_a (1 - exp(-tau / T_a)) u_a.
  /// 0 holds u_a constant over the whole horizon, as the paper (section V; Examples 1 and 2 pin
  /// it). An attack ends at its target and a feint turns, so the far end of a constant-velocity
  /// line is where the attack is least likely to be (docs/controller.md, "The attacker's
  /// prediction").
  double attacker_decay = 0.06;
  /// phi2 (the swords' distance to the blocking plane) at t_f only, as the paper (false), or
  /// averaged over every node of the horizon (true, the default; docs/controller.md).
  bool phi2_running = true;
  Phi3Kind phi3 = Phi3Kind::kBase;  ///< `controller.phi3`
  /// The parry formulation's meeting term (docs/controller.md): gamma_meet times the mean over
  /// the horizon's nodes of the squared distance (mm^2) between the attacker's blade point
  /// `parry_foible` of the way from its base to its tip and the defender's blade point
  /// `parry_forte` from its guard: the defender's strong part of the blade meets the
  /// attacker's weak part. Unused by the paper's formulation.
  double gamma_meet = 1e-2;
  double parry_foible = 0.8;  ///< `controller.parry_foible`, fraction of the attacker's blade from its base
  double parry_forte = 0.2;   ///< `controller.parry_forte_mm`, m along the defender's blade from its guard
  /// `controller.parry_push_mm`: the point met lies this far beyond the foible, away from the
  /// nearest target across the attacker's blade, so the defender's blade presses it off the line, m
  double parry_push = 0.1;
  /// `controller.gamma_orient`: weight of the node mean of (z_d . v)^2, v the unit direction of
  /// the attacker's predicted tip motion: the defender's blade turns across the tip's path, so
  /// that the tip runs into it instead of sliding along it (parry formulation only)
  double gamma_orient = 10.0;
  /// `controller.gamma_rate` (beyond the paper; docs/controller.md, "The command rate"): weight
  /// of T_disc ||u_0 - u_applied||^2, the change of the plan's first command from the command
  /// the arm is executing (RhcInput::u_applied), in the effort's units. Without it the real-time
  /// iteration's plans flip between opposite speed limits from cycle to cycle, and a
  /// torque-limited arm, which needs about 100 ms to reach speed, follows none of them. 0 is the
  /// paper's eq. (rhc) (Examples 1 and 2 pin it).
  double gamma_rate = 300.0;
  /// `controller.torque_rows` (beyond the paper; docs/controller.md, "The torque rows"): bound
  /// each step's mean acceleration from the measured velocity by what the joint torques can give
  /// through the arm's inertia (RhcInput::inertia), M (u_k - qdot) within
  /// (torque_max - bias) ((k + 1/2) T_disc + servo_lead): the plan then knows that a shoulder
  /// turned fast takes the wrist's torque. Needs the arm's inertia each cycle; without it the
  /// rows are open.
  bool torque_rows = false;
  /// `controller.servo_lead_ms`: how far the command sent leads the speed the arm reaches, s
  /// (about 1 / (2 pi servo bandwidth) for a velocity servo: 8 ms at 20 Hz)
  double servo_lead = 8e-3;
  int max_iterations = 100;
  double max_cpu_time = 5.0;      ///< s of CPU per solve: a safety net (a sanitizer build runs 3-10x slower than Release; the longest Release solve of the examples takes 0.55 s)
  double slack_weight = 1e3;      ///< L1 penalty on constraint slacks in the recovery solve, per mm
  /// `controller.box_slack_weight` (beyond the paper): L1 penalty per mm on the box rows' slacks
  /// in the recovery solve, instead of slack_weight. The blocking plane (the targets behind the
  /// defender's blade, the attacker's sword in front) is what defends; the box only says where
  /// along the blade a block can hold. When a plan cannot keep both, a small box weight lets it
  /// give up the box first (docs/controller.md, "Infeasibility and failure"). slack_weight
  /// prices both alike, as before (Examples 1 and 2 pin that).
  double box_slack_weight = 100.0;
  /// `controller.solver`: "sqp" (the default) or "ipopt" (the paper's, a reference).
  /// The defaults are the real-time iteration (issue 19, docs/performance.md): the SQP, one
  /// QP per cycle, no cold retry, phi2 running. The converged SQP is sqp_iterations = 20 with
  /// sqp_retry = "cold"; the paper's controller is IPOPT with the terminal phi2.
  RhcSolver solver = RhcSolver::kSqp;
  /// SQP iterations per SQP run (`controller.sqp_iterations`); 1 is one QP per run
  /// (docs/performance.md measures the trade-off).
  int sqp_iterations = 1;
  /// `controller.sqp_retry`: when the SQP's warm run ends infeasible, run it again from standing
  /// still and keep the better plan ("cold", true), or keep the warm run's plan ("none", false,
  /// the default). With sqp_iterations = 1 and "none" every cycle solves exactly one QP: a
  /// real-time iteration.
  bool sqp_cold_retry = false;
  int steps() const { return static_cast<int>(t_con / t_disc + 0.5); }
};

/// @brief `defender.mode`: the RHE+RHC defender ("rhc"), one that never moves ("static"), the
/// RHC fed the true attacker state ("oracle"), the RHE+RHC defender whose camera delivers no
/// frame ("blind"), and seeded random joint velocities within the limits, a new draw every
/// T_int ("random"). Blind and random are baselines that must lose (SPEC 6.2).
enum class DefenderMode { kRhc, kStatic, kOracle, kBlind, kRandom };
/// @brief The mode's name in scenario files ("rhc", "static", ...).
const char* to_string(DefenderMode m);

struct DefenderSettings {
  DefenderMode mode = DefenderMode::kRhc;
  double t_int = 15e-3;  ///< T_int, s between estimate-and-plan cycles
  /// `defender.seed`: seeds the random mode's draws together with camera.seed (which a study
  /// advances per attack), so every attack gets its own sequence and a scenario its own result.
  unsigned seed = 1;
  /// `defender.command_accel_max_deg_s2` (beyond the paper; docs/controller.md, "The command
  /// sent to the arm"): the most each joint's sent velocity command may change per second,
  /// rad/s^2; 0 leaves that joint's command as the plan has it. The default limits the shoulder
  /// and elbow (joints 1-3) to 4500 deg/s^2: under the physics referee their fast changes of
  /// speed take the wrist's torque (the coupling of the mass matrix), and the servo, which
  /// scales the whole arm to its weakest joint, then moves every joint slowly.
  Vec6 command_accel_max =
      (Vec6() << 4500.0, 4500.0, 4500.0, 0.0, 0.0, 0.0).finished() * kDegToRad;
};

}  // namespace engarde
