#pragma once
/// @file referee.hpp
/// @brief The judge of a run (`sim.referee`, docs/referee.md) and the world it judges: it holds
/// both arms' true state, moves them by one simulation step under the defender's command, and
/// says whether the blades touched or the attacker's blade reached a target in that step.
///  - "touch" (the paper's rule): kinematic arms, the defender exactly at its commanded
///    velocity, the attacker exactly on its script; the first touch ends the run as blocked.
///  - "physics": both arms in MuJoCo (PhysicsWorld) with masses and torque-limited servos;
///    the run goes on after the blades meet and is blocked only if no hit ever comes.
#include <memory>
#include <optional>

#include "engarde/io/scenario.hpp"
#include "engarde/simulation/contact.hpp"

namespace engarde {

/// @brief How the servo of one arm would scale its torques now (docs/referee.md, the servos):
/// `scale` in [0, 1] is the share of the acceleration asked that the torque limits let through,
/// the same for every joint; `joint` (0-5) is the one whose limit set it, -1 when nothing is
/// scaled down.
struct ServoScale {
  double scale = 1.0;
  int joint = -1;
};

/// @brief What happened during one step of the judged world.
struct RefereeStep {
  std::optional<double> contact;   ///< the blades touched at this time, s
  std::optional<double> hit;       ///< the attacker's blade reached a target at this time, s
  double max_contact_force = 0.0;  ///< physics only, N
};

class RefereeWorld {
 public:
  virtual ~RefereeWorld() = default;
  /// @brief Whether a touch of the blades ends the run (touch) or not (physics).
  virtual bool touch_ends_run() const = 0;
  /// @brief Measured defender joint angles now, rad (what the defender's encoders read).
  virtual Vec6 defender_q() const = 0;
  /// @brief Measured defender joint velocities now, rad/s (touch: the last step's command,
  /// which the kinematic arm follows exactly; physics: MuJoCo's qvel).
  virtual Vec6 defender_qdot() const = 0;
  /// @brief The attacker's true joint angles and velocities now, at time t (s) of the
  /// simulation grid (camera, oracle, estimation errors).
  virtual Vec6 attacker_q(double t) const = 0;
  virtual Vec6 attacker_qdot(double t) const = 0;
  /// @brief Move the world from t to t + dt with the defender commanded at `ud` (rad/s).
  virtual RefereeStep advance(const Vec6& ud, double t, double dt) = 0;
  // Totals since the start (the touch referee's first touch ends the run: 0 or 1 contact).
  virtual int contacts() const = 0;
  virtual double max_contact_force() const = 0;  ///< N (0 under touch: no forces)
  /// Where the blades touched first and last (touch: the one touch, both), nothing if never.
  virtual std::optional<BladeTouch> first_touch() const = 0;
  virtual std::optional<BladeTouch> last_touch() const = 0;
  /// MuJoCo steps taken (coarse and fine) since the start; 0 under touch (no MuJoCo).
  virtual long physics_steps() const { return 0; }
  /// @brief How the defender's servo scales the acceleration its command asks for now (physics
  /// only; the touch referee's arm follows its command at once).
  virtual std::optional<ServoScale> defender_servo_scale() const { return std::nullopt; }
  /// @brief The defender arm's joint-space inertia and bias torques now (physics: MuJoCo's;
  /// touch: not known, the kinematic arm has none).
  virtual ArmInertia defender_inertia() { return {}; }
};

/// @brief The referee `s.sim.referee` names, with both arms at Theta_0 at time 0.
std::unique_ptr<RefereeWorld> make_referee(const Scenario& s);

}  // namespace engarde
