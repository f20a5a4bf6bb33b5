// Reading the robot description: the DH table with the paper's segment lengths, joint and speed
// limits, the blade, and the masses and torque limits the physics referee needs.
#include "robot_file.hpp"

#include <cmath>

namespace engarde::io_detail {

ArmModel read_robot(Ctx& c, const toml::table& t, const std::string& prefix) {
  ArmModel m;
  if (auto n = take(c, t, prefix, "name")) {
    if (auto s = n->as_string()) m.name = s->get();
    else c.fail(join(prefix, "name"), n, "expected a string, got " + show(*n));
  }
  const toml::node* dh = take(c, t, prefix, "dh");
  const std::string dhk = join(prefix, "dh");
  if (!dh) c.fail(dhk, nullptr, "missing: the robot needs its DH table (6 [[dh]] rows)");
  auto arr = dh->as_array();
  if (!arr || arr->size() != kJoints)
    c.fail(dhk, dh, "expected 6 [[dh]] rows, got " + (arr ? std::to_string(arr->size()) : show(*dh)));
  for (int i = 0; i < kJoints; ++i) {
    auto row = arr->get(i)->as_table();
    const std::string p = dhk + "." + std::to_string(i);
    if (!row) c.fail(p, arr->get(i), "expected a table {alpha_deg, a_mm, d_mm, theta_offset_deg}");
    m.dh[i].alpha = number(c, *row, p, "alpha_deg", 0.0, kDegToRad);
    m.dh[i].a = number(c, *row, p, "a_mm", 0.0, 1e-3, kNonNegative);
    m.dh[i].d = number(c, *row, p, "d_mm", 0.0, 1e-3);
    m.dh[i].theta_offset = number(c, *row, p, "theta_offset_deg", 0.0, kDegToRad);
  }
  // Defaults: the paper's Table I (the DH table has none: it is the robot).
  const Vec6 table1_q_max = (Vec6() << 180, 150, 190, 190, 220, 360).finished() * kDegToRad;
  const Vec6 table1_qdot_max = (Vec6() << 350, 350, 400, 450, 450, 720).finished() * kDegToRad;
  const Vec6 table1_q0 = (Vec6() << 0, 135, 95, 0, 115, -15).finished() * kDegToRad;
  m.sword_length = number(c, t, prefix, "sword_length_mm", 0.88, 1e-3, kPositive);
  m.q_max = vec<6>(c, t, prefix, "q_max_deg", table1_q_max, kDegToRad, kPositive);
  m.qdot_max = vec<6>(c, t, prefix, "qdot_max_deg_s", table1_qdot_max, kDegToRad, kPositive);
  m.q0 = vec<6>(c, t, prefix, "q0_deg", table1_q0, kDegToRad);
  // Not in Table I: absent means no acceleration limit (the paper's kinematic arm).
  m.qddot_max = vec<6>(c, t, prefix, "qddot_max_deg_s2", m.qddot_max, kDegToRad, kPositive);
  // Rigid-body data for the physics referee; defaults: the LR Mate 200iC (docs/referee.md).
  ArmDynamics& dyn = m.dynamics;
  dyn.link_mass = vec<6>(c, t, prefix, "link_mass_kg", dyn.link_mass, 1.0, kPositive);
  dyn.link_radius = number(c, t, prefix, "link_radius_mm", dyn.link_radius, 1e-3, kPositive);
  dyn.torque_max = vec<6>(c, t, prefix, "torque_max_nm", dyn.torque_max, 1.0, kPositive);
  dyn.sword_mass = number(c, t, prefix, "sword_mass_kg", dyn.sword_mass, 1.0, kPositive);
  return m;
}

}  // namespace engarde::io_detail
