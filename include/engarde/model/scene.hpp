#pragma once
/// @file scene.hpp
/// @brief The fencing scene: defender and attacker arms placed in the world, the target points
/// S_target, and the camera mounted on the defender's link 3 (g_cam). Geometric functions that
/// involve both arms and the camera live here, with their Jacobians.
#include <vector>

#include "engarde/model/arm.hpp"
#include "engarde/model/camera.hpp"

namespace engarde {

struct Scene {
  Arm defender;
  Arm attacker;
  std::vector<Vec3> targets;               ///< S_target, world, m
  Pose camera_mount = Pose::Identity();    ///< g_cam: camera frame -> link-3 frame
  PinholeCamera camera;

  /// @brief G_cam(Theta_d) = base g_1 g_2 g_3 g_cam (world <- camera).
  Pose camera_pose(const ArmFrames& defender_frames) const {
    return defender_frames.frames[3] * camera_mount;
  }
};

/// @brief A world point expressed in the camera frame, q = G_cam^{-1}(Theta_d) p, and its
/// Jacobian with respect to the defender's joints (only joints 1-3 move the camera).
struct CameraPoint {
  Vec3 p_cam = Vec3::Zero();
  Mat36 d_qd = Mat36::Zero();  ///< d p_cam / d Theta_d
};
CameraPoint to_camera(const Scene& scene, const ArmFrames& defender_frames, const Vec3& p_world);

/// @brief The attacker's sword base and tip in the camera frame with Jacobians wrt both arms.
struct SwordInCamera {
  Vec3 base = Vec3::Zero(), tip = Vec3::Zero();
  Mat36 base_d_qa = Mat36::Zero(), tip_d_qa = Mat36::Zero();  ///< d / d Theta_a
  Mat36 base_d_qd = Mat36::Zero(), tip_d_qd = Mat36::Zero();  ///< d / d Theta_d
};
SwordInCamera attacker_sword_in_camera(const Scene& scene, const ArmFrames& defender_frames,
                                       const ArmFrames& attacker_frames);

/// @brief Pixel observation of the attacker's sword: centred pixels, whether each was seen,
/// and how far the camera trusts each point seen.
struct SwordPixels {
  Vec2 base = Vec2::Zero(), tip = Vec2::Zero();
  bool base_seen = false, tip_seen = false;
  /// Confidence of each point seen, in (0, 1]: 1 for the ideal camera, the segmenter's
  /// (MarkerDetection::confidence) for the rendered one. The estimators take a point's pixel
  /// noise as sigma / confidence (docs/estimator.md, "Confidence").
  double base_confidence = 1.0, tip_confidence = 1.0;
};
/// @brief Noise-free, ideal observation of the attacker's sword at the given configurations.
SwordPixels observe_attacker(const Scene& scene, const Vec6& q_defender, const Vec6& q_attacker);

}  // namespace engarde
