#include "engarde/simulation/physics_world.hpp"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <type_traits>
#include <vector>

#include "physics_model.hpp"

namespace engarde {
namespace {

BladeSegment segment_of(const SwordPoints& p) { return {p.base, p.tip}; }

constexpr double kSeparation = 1e-3;  // s apart before a touch counts as a new contact
// w h of a coarse MuJoCo step. Stability asks w h <= 0.2; accuracy asks less: semi-implicit
// Euler's error in the servo's velocity lag (time constant 1 / w) grows with w h, and at 0.2
// the arms' paths drifted 3.5 mm from the fine steps' within 140 ms. 0.05 (3 steps of 1 / 3 ms
// at 20 Hz) keeps them within about a millimetre.
constexpr double kCoarseWh = 0.05;

}  // namespace

PhysicsWorld::PhysicsWorld(const Scenario& s, Stepping stepping, const Shortcuts& shortcuts)
    : s_(s), stepping_(stepping), shortcuts_(shortcuts) {
  m_ = physics_detail::make_model(s, shortcuts.lean_model);
  if (!m_) throw std::runtime_error("MuJoCo: cannot copy the model");
  fine_h_ = m_->opt.timestep;
  d_ = mj_makeData(m_);
  if (!d_) {
    mj_deleteModel(m_);
    throw std::runtime_error("MuJoCo: cannot allocate mjData");
  }
  for (int side = 0; side < 2; ++side) {
    const std::string p = physics_detail::kPrefix[side];
    blade_geom_[side] = mj_name2id(m_, mjOBJ_GEOM, (p + "_blade").c_str());
    tip_site_[side] = mj_name2id(m_, mjOBJ_SITE, (p + "_blade_tip").c_str());
    base_site_[side] = mj_name2id(m_, mjOBJ_SITE, (p + "_blade_base").c_str());
  }
  // Contacts can be skipped while the blades are apart only when the blades are the model's
  // only colliding geoms (stage1).
  int colliding = 0;
  for (int g = 0; g < m_->ngeom; ++g) colliding += (m_->geom_contype[g] | m_->geom_conaffinity[g]) != 0;
  contact_skip_ok_ = colliding == 2 && blade_geom_[0] >= 0 && blade_geom_[1] >= 0;
  // MuJoCo's passive forces (joint springs and dampers, tendons, fluid) are all zero in this
  // model: mj_passive zeroes qfrc_passive and then subtracts 0 * q and 0 * qdot, which leaves
  // +0 for every finite state (mj_checkPos/Vel reset a state that is not), exactly what the
  // disabled stage leaves. So it is disabled when the model has none.
  bool passive = m_->ntendon > 0 || m_->opt.viscosity != 0 || m_->opt.density != 0;
  for (int j = 0; j < m_->njnt; ++j) passive = passive || m_->jnt_stiffness[j] != 0;
  for (int i = 0; i < m_->nv; ++i) passive = passive || m_->dof_damping[i] != 0;
  passive_off_ok_ = !passive && !mjcb_passive;
  contact_skip_ = contact_skip_ok_;
  if (contact_skip_) blade_radii_ = m_->geom_size[3 * blade_geom_[0]] + m_->geom_size[3 * blade_geom_[1]];
  // How far a blade point can be from joint i's axis: the chain of DH offsets after joint i
  // (each frame's origin is |a| + |d| from the one before) plus the blade (joint 6 too, although
  // it only turns the blade about its own axis).
  for (int side = 0; side < 2; ++side) {
    const ArmModel& am = (side == 0 ? s.scene.defender : s.scene.attacker).model;
    for (int i = 0; i < kJoints; ++i) {
      double r = am.sword_length;
      for (int k = i + 1; k < kJoints; ++k) r += std::abs(am.dh[k].a) + std::abs(am.dh[k].d);
      reach_[side * kJoints + i] = r;
    }
  }
  set_shortcuts(shortcuts_);
  set_pose(s.defender_q0, s.attacker_q0);
}

PhysicsWorld::~PhysicsWorld() {
  mj_deleteData(d_);
  mj_deleteModel(m_);
}

void PhysicsWorld::set_pose(const Vec6& qd, const Vec6& qa) {
  qd_ref_ = qd;
  for (int i = 0; i < kJoints; ++i) {
    d_->qpos[i] = qd[i];
    d_->qpos[kJoints + i] = qa[i];
  }
  for (int i = 0; i < m_->nv; ++i) d_->qvel[i] = 0.0;
  mj_kinematics(m_, d_);
  stage1_done_ = false;
  remember_gap();
}

void PhysicsWorld::set_contact_skip(bool on) {
  Shortcuts c = shortcuts_;
  c.contact_skip = on;
  set_shortcuts(c);
}

void PhysicsWorld::set_shortcuts(const Shortcuts& c) {
  const bool lean = shortcuts_.lean_model;  // the model is made at construction
  shortcuts_ = c;
  shortcuts_.lean_model = lean;
  contact_skip_ = c.contact_skip && contact_skip_ok_;
  if (!contact_skip_) m_->opt.disableflags &= ~mjDSBL_CONTACT;
  if (c.passive_off && passive_off_ok_) m_->opt.disableflags |= mjDSBL_PASSIVE;
  else m_->opt.disableflags &= ~mjDSBL_PASSIVE;
}

void PhysicsWorld::dynamics(Side side, const Vec6& q, const Vec6& qdot, Eigen::Matrix<double, 6, 6>* M,
                            Vec6* bias) {
  const int o = static_cast<int>(side) * kJoints;
  for (int i = 0; i < kJoints; ++i) d_->qpos[o + i] = q[i], d_->qvel[o + i] = qdot[i];
  mj_kinematics(m_, d_);
  mj_comPos(m_, d_);
  mj_crb(m_, d_);     // the joint-space inertia qM
  mj_comVel(m_, d_);
  std::vector<mjtNum> b(static_cast<size_t>(m_->nv));
  mj_rne(m_, d_, 0, b.data());  // M qddot + bias with qddot = 0: the bias forces
  for (int i = 0; i < kJoints; ++i) (*bias)[i] = b[static_cast<size_t>(o + i)];
  *M = mass_block(side);
  stage1_done_ = false;
  remember_gap();
}

double PhysicsWorld::longest_step(double dt) const {
  const double w = 2.0 * kPi * s_.sim.servo_hz;
  const int n = std::max(1, static_cast<int>(std::ceil(w * dt / kCoarseWh - 1e-9)));
  return stepping_ == Stepping::kAdaptive ? std::max(fine_h_, dt / n) : fine_h_;
}

double PhysicsWorld::time() const { return d_->time; }

Vec6 PhysicsWorld::q(Side side) const {
  const int o = static_cast<int>(side) * kJoints;
  Vec6 v;
  for (int i = 0; i < kJoints; ++i) v[i] = d_->qpos[o + i];
  return v;
}

Vec6 PhysicsWorld::qdot(Side side) const {
  const int o = static_cast<int>(side) * kJoints;
  Vec6 v;
  for (int i = 0; i < kJoints; ++i) v[i] = d_->qvel[o + i];
  return v;
}

ArmInertia PhysicsWorld::inertia(Side side) {
  if (!stage1_done_) {
    stage1();  // qM and qfrc_bias of this state (a fine step leaves the previous one's)
    stage1_done_ = true;
  }
  const int o = static_cast<int>(side) * kJoints;
  ArmInertia out;
  out.mass = mass_block(side);
  for (int i = 0; i < kJoints; ++i) out.bias[i] = d_->qfrc_bias[o + i];
  out.known = true;
  return out;
}

Mat6 PhysicsWorld::mass_block(Side side) const {
  // The arms are separate trees: M is block diagonal, each arm's block its own 6 dofs.
  const int nv = m_->nv, o = static_cast<int>(side) * kJoints;
  if (nv != 2 * kJoints) throw std::logic_error("PhysicsWorld: the model has other dofs than the arms'");
  mjtNum full[4 * kJoints * kJoints];
  mj_fullM(m_, full, d_->qM);
  Mat6 M;
  for (int i = 0; i < kJoints; ++i)
    for (int j = 0; j < kJoints; ++j) M(i, j) = full[(o + i) * nv + o + j];
  return M;
}

Vec6 PhysicsWorld::torque(Side side) const {
  const int o = static_cast<int>(side) * kJoints;
  Vec6 v;
  for (int i = 0; i < kJoints; ++i) v[i] = d_->ctrl[o + i];
  return v;
}

BladeSegment PhysicsWorld::blade(Side side) const {
  const int k = static_cast<int>(side);
  const mjtNum* b = d_->site_xpos + 3 * base_site_[k];
  const mjtNum* t = d_->site_xpos + 3 * tip_site_[k];
  return {Vec3(b[0], b[1], b[2]), Vec3(t[0], t[1], t[2])};
}

int PhysicsWorld::substeps(double dt) const {
  return std::max(1, static_cast<int>(std::lround(dt / fine_h_)));
}

// The servos (docs/referee.md), the same for both arms: a position loop feeding a velocity
// loop for every joint, in computed-torque form, torque-limited as a whole arm.
//  - Reference: the defender's is its commanded velocity u_d and the angles it integrates to
//    (what an arm's controller does with a velocity command); the attacker's is its script,
//    u_a(t) and q_a(t). The velocity target v = u_ref + (w / 4) (q_ref - q), clipped to the
//    speed limits, pulls the arm back onto its reference after a push (w / 4 makes the cascade
//    critically damped): a fencer who does not abandon the attack.
//  - Velocity loop: desired acceleration a = w (v - qdot), w = 2 pi servo_hz.
//  - Torque: tau = M(q) s a + gravity and Coriolis, with the largest s in [0, 1] that keeps
//    every joint of the arm within its torque limit (the arm slows down along its path, as a
//    controller that scales its trajectory in time does, rather than one joint saturating and
//    the coupling throwing the others), then clipped to the limits.
// The servo does not know the contact forces: a pushed blade gives way while the torques are
// saturated, and comes back when they are not.
static_assert(std::is_same_v<mjtNum, double>, "servo_demand's arrays are MuJoCo's");

void PhysicsWorld::servo_demand(double* acc, double* tau) const {
  const double w = 2.0 * kPi * s_.sim.servo_hz, t = d_->time;
  const Vec6 qa_ref = s_.attacker_q(t), ua_ref = s_.attack_qdot(t);
  for (int side = 0; side < 2; ++side) {
    const Vec6& vmax = (side == 0 ? s_.scene.defender : s_.scene.attacker).model.qdot_max;
    for (int i = 0; i < kJoints; ++i) {
      const int j = side * kJoints + i;
      const double q_ref = side == 0 ? qd_ref_[i] : qa_ref[i];
      const double u_ref = side == 0 ? ud_[i] : ua_ref[i];
      const double v = std::clamp(u_ref + 0.25 * w * (q_ref - d_->qpos[j]), -vmax[i], vmax[i]);
      acc[j] = w * (v - d_->qvel[j]);
    }
  }
  mj_mulM(m_, d_, tau, acc);  // the arms are separate trees: M is block diagonal
}

ServoScale PhysicsWorld::torque_scale(int side, const double* tau) const {
  const Vec6& tmax = (side == 0 ? s_.scene.defender : s_.scene.attacker).model.dynamics.torque_max;
  ServoScale out;
  for (int i = 0; i < kJoints; ++i) {
    const int j = side * kJoints + i;
    const double b = d_->qfrc_bias[j], ma = tau[j];
    // b + scale * ma within [-tmax, tmax]
    double s = 1.0;
    if (ma > 0) s = std::max(0.0, (tmax[i] - b) / ma);
    if (ma < 0) s = std::max(0.0, (-tmax[i] - b) / ma);
    if (s < out.scale) out.scale = s, out.joint = i;
  }
  return out;
}

ServoScale PhysicsWorld::servo_scale(Side side) const {
  mjtNum acc[2 * kJoints], tau[2 * kJoints];
  servo_demand(acc, tau);
  return torque_scale(static_cast<int>(side), tau);
}

void PhysicsWorld::servo_torques() {
  const double h = m_->opt.timestep;
  mjtNum acc[2 * kJoints], tau[2 * kJoints];
  servo_demand(acc, tau);
  for (int side = 0; side < 2; ++side) {
    const Vec6& tmax = (side == 0 ? s_.scene.defender : s_.scene.attacker).model.dynamics.torque_max;
    const double scale = torque_scale(side, tau).scale;
    for (int i = 0; i < kJoints; ++i) {
      const int j = side * kJoints + i;
      d_->ctrl[j] = std::clamp(d_->qfrc_bias[j] + scale * tau[j], -tmax[i], tmax[i]);
    }
  }
  for (int i = 0; i < kJoints; ++i) qd_ref_[i] += ud_[i] * h;
}

bool PhysicsWorld::blades_touch() const {
  for (int c = 0; c < d_->ncon; ++c) {
    const mjContact& k = d_->contact[c];
    const bool pair = (k.geom1 == blade_geom_[0] && k.geom2 == blade_geom_[1]) ||
                      (k.geom1 == blade_geom_[1] && k.geom2 == blade_geom_[0]);
    if (pair && k.dist < 0) return true;
  }
  return false;
}

double PhysicsWorld::blade_force() const {
  double f = 0.0;
  for (int c = 0; c < d_->ncon; ++c) {
    mjtNum r[6];
    mj_contactForce(m_, d_, c, r);
    f += r[0];  // normal force in the contact frame
  }
  return f;
}

// Fastest point of a blade now: points of a segment move with velocities interpolated between
// its ends (the blade is rigid), so its two ends bound it (MuJoCo's site velocities, after
// mj_step1 or mj_fwdVelocity of the current state).
double PhysicsWorld::blade_speed(Side side) const {
  const int k = static_cast<int>(side);
  double v = 0.0;
  for (int site : {base_site_[k], tip_site_[k]}) {
    mjtNum res[6];
    mj_objectVelocity(m_, d_, mjOBJ_SITE, site, res, 0);
    v = std::max(v, std::sqrt(res[3] * res[3] + res[4] * res[4] + res[5] * res[5]));
  }
  return v;
}

// How far the state is from anything the judge must see: the blades' gap (segment distance
// minus twice the radius) and the attacker's blade's gap to the nearest target (minus the hit
// radius), m, with the blades' speeds, m/s (state after mj_step1).
PhysicsWorld::Clearance PhysicsWorld::clearance() const {
  Clearance c;
  const BladeSegment a = blade(Side::kAttacker), d = blade(Side::kDefender);
  c.blades = segment_distance(a, d) - 2.0 * s_.sim.blade_radius;
  c.target = INFINITY;
  for (const Vec3& target : s_.scene.targets)
    c.target = std::min(c.target, point_segment_distance(target, a) - s_.sim.hit_radius);
  c.v_attacker = blade_speed(Side::kAttacker);
  c.v_defender = blade_speed(Side::kDefender);
  return c;
}

// MuJoCo's position and velocity stages (mj_step1) for the state at d->time. Only the blades
// can collide and MuJoCo makes a contact only when two geoms overlap (margin 0), so when the
// blade capsules are apart at this state collision detection cannot find anything: it is
// switched off for the stage (mjDSBL_CONTACT), which gives the same state as running it (no
// contact either way) without its broad and narrow phases, a third of a step's cost. "Apart" is
// proven first from the joints' motion since the last kinematics (apart_by_motion, no forward
// kinematics), else from the DH model's blades (apart_by_dh), each with 1 um to spare. Off when
// the model has other colliding geoms (contact_skip_).
void PhysicsWorld::stage1() {
  if (contact_skip_) {
    const bool by_motion = apart_by_motion();
    motion_skips_ += by_motion;
    const bool apart = by_motion || apart_by_dh();
    if (apart) m_->opt.disableflags |= mjDSBL_CONTACT;
    else m_->opt.disableflags &= ~mjDSBL_CONTACT;
  }
  mj_step1(m_, d_);
  remember_gap();
}

// The blades' gap at the last state MuJoCo computed the kinematics of (its site positions) and
// that state's joint angles: the reference apart_by_motion() bounds the present gap from.
void PhysicsWorld::remember_gap() {
  if (!contact_skip_) return;
  gap_ref_ = segment_distance(blade(Side::kAttacker), blade(Side::kDefender));
  std::memcpy(q_ref_, d_->qpos, sizeof q_ref_);
  gap_ref_valid_ = std::isfinite(gap_ref_);
}

// The blades are apart at d->qpos, proven from the reference: along the straight path in joint
// space from q_ref to q, a blade point moves at most sum_i |q_i - q_ref,i| reach_i (joint i turns
// it about an axis at most reach_i away), so the segments' distance fell by at most the sum of
// both arms' bounds. No forward kinematics: most steps are decided here.
bool PhysicsWorld::apart_by_motion() const {
  if (!shortcuts_.motion_bound || !gap_ref_valid_) return false;
  double moved = 0.0;
  for (int j = 0; j < 2 * kJoints; ++j) moved += reach_[j] * std::abs(d_->qpos[j] - q_ref_[j]);
  return gap_ref_ - moved > blade_radii_ + 1e-6;
}

// The blades are apart at d->qpos by the DH model's blades (the frames agree with MuJoCo's to
// 1e-9 m), with 1 um to spare.
bool PhysicsWorld::apart_by_dh() const {
  const BladeSegment d = segment_of(sword_points(s_.scene.defender, q(Side::kDefender)));
  const BladeSegment a = segment_of(sword_points(s_.scene.attacker, q(Side::kAttacker)));
  return segment_distance(a, d) > blade_radii_ + 1e-6;
}

// One MuJoCo step of h from the state mj_step1 has just computed: servos, then integration.
void PhysicsWorld::integrate(double h) {
  m_->opt.timestep = h;
  servo_torques();
  mj_step2(m_, d_);
}

// Far from contact and from the targets, one step of sim.dt (or the fewest steps that keep the
// explicit servo at w h <= 0.2) replaces the fine sub-steps. It is kept only if it provably
// cannot have missed a touch or a hit: with speeds bounded over the step by 1.5 times the
// larger of its start and end speeds (the touch referee's margin for the change of the
// Jacobians within a step), a gap g(t) with |g'| <= L stays positive over [t, t + dt] when
// g(t) + g(t + dt) > L dt. Otherwise the state goes back and the step is taken at
// sim.physics_dt as before. Both decisions depend on the state only: runs stay deterministic.
bool PhysicsWorld::try_coarse(double dt) {
  const Clearance c0 = clearance();
  const double margin = 1e-3;  // m: stay fine within a millimetre whatever the speeds
  if (c0.blades < margin + 2.0 * (c0.v_attacker + c0.v_defender) * dt) return false;
  if (c0.target < margin + 2.0 * c0.v_attacker * dt) return false;
  const double w = 2.0 * kPi * s_.sim.servo_hz;
  const int n = std::max(1, static_cast<int>(std::ceil(w * dt / kCoarseWh - 1e-9)));
  if (n >= substeps(dt)) return false;  // no fewer steps than the fine ones
  // Save what a step changes (no actuator state, mocap or sensors in this model).
  const int nq = m_->nq, nv = m_->nv, nu = m_->nu;
  saved_.assign(static_cast<size_t>(nq + 3 * nv + nu + 1), 0.0);
  double* p = saved_.data();
  std::memcpy(p, d_->qpos, sizeof(mjtNum) * nq);
  std::memcpy(p + nq, d_->qvel, sizeof(mjtNum) * nv);
  std::memcpy(p + nq + nv, d_->qacc_warmstart, sizeof(mjtNum) * nv);
  std::memcpy(p + nq + 2 * nv, d_->qacc, sizeof(mjtNum) * nv);
  std::memcpy(p + nq + 3 * nv, d_->ctrl, sizeof(mjtNum) * nu);
  p[nq + 3 * nv + nu] = d_->time;
  const Vec6 ref = qd_ref_;
  for (int k = 0; k < n; ++k) {
    if (k > 0) stage1();
    integrate(dt / n);
  }
  stage1();  // the end state's positions and velocities (the next step's first stage)
  const Clearance c1 = clearance();
  const double va = 1.5 * std::max(c0.v_attacker, c1.v_attacker) + 1e-3;
  const double vd = 1.5 * std::max(c0.v_defender, c1.v_defender) + 1e-3;
  bool ok = c1.blades > 0 && c1.target > 0 && c0.blades + c1.blades > (va + vd) * dt &&
            c0.target + c1.target > va * dt && !blades_touch();
  if (ok) {
    ++coarse_steps_;
    stage1_done_ = true;
    return true;
  }
  ++coarse_rejects_;
  std::memcpy(d_->qpos, p, sizeof(mjtNum) * nq);
  std::memcpy(d_->qvel, p + nq, sizeof(mjtNum) * nv);
  std::memcpy(d_->qacc_warmstart, p + nq + nv, sizeof(mjtNum) * nv);
  std::memcpy(d_->qacc, p + nq + 2 * nv, sizeof(mjtNum) * nv);
  std::memcpy(d_->ctrl, p + nq + 3 * nv, sizeof(mjtNum) * nu);
  d_->time = p[nq + 3 * nv + nu];
  qd_ref_ = ref;
  stage1();
  return false;
}

PhysicsStep PhysicsWorld::advance(const Vec6& ud, double dt) {
  PhysicsStep e;
  ud_ = ud;
  // Position and velocity stages (kinematics, collisions, mass matrix, bias forces) for the
  // state at d->time, unless a coarse step has just computed them for this state.
  if (!stage1_done_) stage1();
  stage1_done_ = false;
  if (stepping_ == Stepping::kAdaptive && try_coarse(dt)) return e;  // state after mj_step1
  const int n = substeps(dt);
  for (int k = 0; k < n; ++k) {
    // The judge's checks on the state at d->time, then the servos, then the integration.
    if (k > 0) stage1();
    const double t = d_->time;
    const bool touch = blades_touch();
    // Separate contacts: a touch after the blades were apart for at least 1 ms (shorter gaps are
    // the contact chattering within one exchange).
    if (touch && (!touch_last_ || t - touch_last_->time > kSeparation)) ++contacts_;
    if (touch) {
      if (!e.contact) e.contact = t;
      touch_last_ = blade_touch(t, blade(Side::kDefender), blade(Side::kAttacker));
      if (!touch_first_) touch_first_ = touch_last_;
    }
    if (!e.hit) {
      const BladeSegment a = blade(Side::kAttacker);
      for (const Vec3& target : s_.scene.targets)
        if (point_segment_distance(target, a) < s_.sim.hit_radius) e.hit = t;
    }
    integrate(fine_h_);
    if (touch) {
      const double f = blade_force();
      e.max_contact_force = std::max(e.max_contact_force, f);
      max_force_ = std::max(max_force_, f);
    }
    ++fine_steps_;
    if (e.hit) break;  // the judge has decided; the caller ends the run
  }
  // MuJoCo's position and velocity stages for the state reached: its sites, so blade() matches
  // q(), and the next step's first stage (nothing they compute depends on the next command).
  if (shortcuts_.early_stage1) {
    stage1();
    stage1_done_ = true;
  } else {
    mj_kinematics(m_, d_);
    remember_gap();
  }
  return e;
}

}  // namespace engarde
