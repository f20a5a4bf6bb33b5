#include "engarde/model/scene.hpp"

namespace engarde {

CameraPoint to_camera(const Scene& scene, const ArmFrames& df, const Vec3& p_world) {
  const Pose Gc = scene.camera_pose(df);
  const Mat3 Rt = Gc.linear().transpose();
  CameraPoint out;
  out.p_cam = Rt * (p_world - Gc.translation());
  // The camera rides on link 3: d p_cam / d theta_i = -R^T (z_i x (p - o_i)) for i <= 3.
  for (int i = 1; i <= 3; ++i) {
    out.d_qd.col(i - 1) = -Rt * df.axis(i).cross(p_world - df.origin(i));
  }
  return out;
}

SwordInCamera attacker_sword_in_camera(const Scene& scene, const ArmFrames& df,
                                       const ArmFrames& af) {
  const SwordPoints sw = sword_points(scene.attacker, af);
  const CameraPoint b = to_camera(scene, df, sw.base);
  const CameraPoint t = to_camera(scene, df, sw.tip);
  const Mat3 Rt = scene.camera_pose(df).linear().transpose();
  SwordInCamera s;
  s.base = b.p_cam;
  s.tip = t.p_cam;
  s.base_d_qd = b.d_qd;
  s.tip_d_qd = t.d_qd;
  s.base_d_qa = Rt * sw.d_base;
  s.tip_d_qa = Rt * sw.d_tip;
  return s;
}

SwordPixels observe_attacker(const Scene& scene, const Vec6& qd, const Vec6& qa) {
  ArmFrames df, af;
  forward_kinematics(scene.defender, qd, &df);
  forward_kinematics(scene.attacker, qa, &af);
  const SwordInCamera s = attacker_sword_in_camera(scene, df, af);
  SwordPixels px;
  px.base_seen = scene.camera.visible(s.base);
  px.tip_seen = scene.camera.visible(s.tip);
  if (px.base_seen) px.base = scene.camera.project(s.base);
  if (px.tip_seen) px.tip = scene.camera.project(s.tip);
  return px;
}

}  // namespace engarde
