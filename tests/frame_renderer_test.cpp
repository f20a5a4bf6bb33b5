// The rendered camera: frames drawn from Example 1's scene and segmented back. Without blur and
// noise the segmenter recovers the ideal projection; a marker hidden in part by the defender's
// arm, or cut by the image edge, is missing rather than misplaced; blur and noise stay within
// docs/camera.md's bound; a seed gives one frame; a region is the whole image's pixels.
#include "engarde/simulation/frame_renderer.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "engarde/simulation/simulator.hpp"
#include "test_support.hpp"

namespace engarde {
namespace {

Scenario rendered(double exposure_ms, double noise_dn) {
  Scenario s = test::example1();
  s.camera.model = CameraModel::kRendered;
  s.camera.exposure = exposure_ms * 1e-3;
  s.camera.sensor_noise = noise_dn;
  return s;
}

CameraShot shot_at(const Scenario& s, double t, const Vec6& qd, long frame = 0) {
  return {qd, Vec6::Zero(), s.attacker_q(t), s.attack_qdot(t), frame};
}

const Vec2& ideal_px(const SwordPixels& p, int k) { return k == 0 ? p.tip : p.base; }
bool ideal_seen(const SwordPixels& p, int k) { return k == 0 ? p.tip_seen : p.base_seen; }

TEST(FrameRenderer, SegmentationRecoversTheIdealPixelsWithoutBlurOrNoise) {
  // Seeded poses about the guard (both markers in view, in front of the defender's arm).
  const Scenario s = rendered(0.0, 0.0);
  FrameRenderer renderer(s.scene, s.camera, s.sim.blade_radius);
  MarkerSegmenter seg(s.scene.camera, segmenter_options(s.camera));
  std::mt19937 rng(test::test_seed());
  std::normal_distribution<double> n(0.0, 2.0 * kDegToRad);
  cv::Mat img;
  int seen = 0;
  double worst = 0;
  for (int trial = 0; trial < 12; ++trial) {
    Vec6 qa = s.attacker_q0, qd = s.defender_q0;
    for (int i = 0; i < 6; ++i) qa[i] += n(rng), qd[i] += 0.5 * n(rng);
    const SwordPixels ideal = observe_attacker(s.scene, qd, qa);
    renderer.render({qd, Vec6::Zero(), qa, Vec6::Zero(), trial}, &img);
    const MarkerDetections d = seg.segment(img);
    for (int k = 0; k < 2; ++k) {
      ASSERT_TRUE(ideal_seen(ideal, k));
      ASSERT_TRUE(d.marker[k].seen) << "trial " << trial << " marker " << k << ": " << to_string(d.marker[k].miss);
      worst = std::max(worst, (d.marker[k].pixel - ideal_px(ideal, k)).norm());
      ++seen;
    }
  }
  EXPECT_EQ(seen, 24);
  EXPECT_LT(worst, 0.3);
}

// Example 1's attack with the defender standing in guard, a frame every 0.5 ms: the base marker
// passes behind the defender's upper arm, the tip leaves the image.
struct Sweep {
  int partly_hidden = 0, at_edge = 0, seen = 0, hidden_seen = 0;
  double worst_seen = 0;  // px from the ideal projection, over the markers reported
  std::vector<std::pair<double, double>> confidence_error;  // (confidence, px) of each reported
};
Sweep sweep(const Scenario& s, bool full_image, int every = 1) {
  RenderedCamera camera(s.scene, s.camera, s.sim.blade_radius);
  FrameRenderer& r = camera.renderer();
  Sweep out;
  cv::Mat img;
  for (int i = 0; i <= 240; i += every) {
    const double t = 0.5e-3 * i;
    const CameraShot shot = shot_at(s, t, s.defender_q0, i);
    const SwordPixels ideal = observe_attacker(s.scene, s.defender_q0, shot.q_attacker);
    MarkerDetections d;
    if (full_image) {
      r.render(shot, &img);
      d = camera.segmenter().segment(img);
    } else {
      d = camera.capture(shot);
    }
    for (int k = 0; k < 2; ++k) {
      const MarkerDetection& m = d.marker[k];
      // How much of the disk shows: its marker-coloured area against pi r^2.
      const double rad = r.marker_radius_px(shot, static_cast<Marker>(k));
      const double shown = m.area_px / (kPi * rad * rad);
      const bool hidden_in_part = rad > 0 && shown > 0.05 && shown < 0.9 && m.miss != MarkerMiss::kAtImageEdge;
      out.partly_hidden += hidden_in_part;
      out.at_edge += m.miss == MarkerMiss::kAtImageEdge;
      if (m.seen) {
        ++out.seen;
        out.hidden_seen += hidden_in_part;
        EXPECT_TRUE(ideal_seen(ideal, k)) << "t " << t << ": marker " << k << " reported off the image";
        if (ideal_seen(ideal, k)) {
          out.worst_seen = std::max(out.worst_seen, (m.pixel - ideal_px(ideal, k)).norm());
          out.confidence_error.emplace_back(m.confidence, (m.pixel - ideal_px(ideal, k)).norm());
        }
      }
    }
  }
  return out;
}

TEST(FrameRenderer, MarkerHiddenInPartOrAtTheEdgeIsMissingNotMisplaced) {
  const Scenario s = rendered(0.0, 0.0);
  const Sweep w = sweep(s, false);
  std::printf("sweep, no blur or noise: %d markers reported (worst %.3f px), %d partly hidden, %d at the edge\n",
              w.seen, w.worst_seen, w.partly_hidden, w.at_edge);
  EXPECT_GT(w.partly_hidden, 3);  // the sweep does pass the arm's edge
  EXPECT_GT(w.at_edge, 0);        // and the image's
  EXPECT_GT(w.seen, 100);
  EXPECT_EQ(w.hidden_seen, 0);
  EXPECT_LT(w.worst_seen, 0.3);
}

TEST(FrameRenderer, BlurAndNoiseStayWithinTheDocumentedBound) {
  // docs/camera.md: 1 ms exposure, 2 levels of noise: every marker reported within 0.5 px.
  const Scenario s = rendered(1.0, 2.0);
  const Sweep w = sweep(s, false);
  std::printf("sweep, 1 ms exposure, 2 levels of noise: %d markers reported (worst %.3f px), %d partly hidden\n",
              w.seen, w.worst_seen, w.partly_hidden);
  EXPECT_GT(w.seen, 100);
  EXPECT_EQ(w.hidden_seen, 0);
  EXPECT_LT(w.worst_seen, 0.5);
  // The estimators take a point's noise as sigma / confidence (docs/estimator.md): what the
  // sweep says of the error against the confidence.
  std::vector<double> lo, hi;
  for (const auto& [c, e] : w.confidence_error) (c < 0.8 ? lo : hi).push_back(e);
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? NAN : v[v.size() / 2];
  };
  std::printf("confidence < 0.8: %zu markers, median error %.3f px; >= 0.8: %zu, %.3f px\n", lo.size(),
              median(lo), hi.size(), median(hi));
}

TEST(FrameRenderer, RegionsAreTheWholeImagesPixels) {
  // The region is drawn by the same OpenCV calls, shifted, with the same noise per pixel.
  // OpenCV's anti-aliased fill is not exactly shift-invariant where a shape is clipped by the
  // tile, so a few pixels on an occluder's edge may differ by a few levels; the markers' pixels
  // and what the segmenter makes of them do not.
  const Scenario s = rendered(1.0, 2.0);
  FrameRenderer r(s.scene, s.camera, s.sim.blade_radius);
  cv::Mat whole, part;
  for (double t : {0.0, 0.02, 0.05}) {
    const CameraShot shot = shot_at(s, t, s.defender_q0, 7);
    r.render(shot, &whole);
    for (Marker m : {Marker::kTip, Marker::kBase}) {
      const cv::Rect roi = r.marker_region(shot, m);
      if (roi.empty()) continue;
      r.render_region(shot, roi, &part);
      cv::Mat diff;
      cv::absdiff(whole(roi), part, diff);
      EXPECT_LE(cv::norm(diff, cv::NORM_INF), 8.0) << "t " << t;
      EXPECT_LT(cv::countNonZero(diff.reshape(1)), 0.01 * diff.total() * 3) << "t " << t;
    }
  }
  // What the segmenter reports from the regions is what it reports from the whole image.
  const Sweep a = sweep(s, false, 8), b = sweep(s, true, 8);
  EXPECT_EQ(a.seen, b.seen);
  EXPECT_NEAR(a.worst_seen, b.worst_seen, 1e-3);
}

TEST(FrameRenderer, SameSeedSameFrame) {
  const Scenario s = rendered(1.0, 2.0);
  FrameRenderer a(s.scene, s.camera, s.sim.blade_radius), b(s.scene, s.camera, s.sim.blade_radius);
  cv::Mat x, y;
  const CameraShot shot = shot_at(s, 0.01, s.defender_q0, 3);
  a.render(shot, &x);
  b.render(shot, &y);
  EXPECT_EQ(cv::norm(x, y, cv::NORM_INF), 0.0);
  Scenario other = s;
  other.camera.seed = 2;
  FrameRenderer c(other.scene, other.camera, other.sim.blade_radius);
  c.render(shot, &y);
  EXPECT_GT(cv::norm(x, y, cv::NORM_L1), 0.0);
  CameraShot next = shot;
  next.frame = 4;  // the next frame's noise is new
  a.render(next, &y);
  EXPECT_GT(cv::norm(x, y, cv::NORM_L1), 0.0);
}

TEST(FrameRenderer, ClosedLoopReportsTheSegmentationAgainstTheIdealCamera) {
  Scenario s = rendered(1.0, 2.0);
  s.controller.solver = RhcSolver::kSqp;
  s.sim.end = 0.1;
  const RunResult r = simulate(s);
  ASSERT_FALSE(r.camera_frames.empty());
  int compared = 0;
  for (const CameraRecord& f : r.camera_frames) {
    if (f.seen.tip_seen) {
      EXPECT_TRUE(f.ideal.tip_seen);
    }
    if (f.seen.base_seen && f.ideal.base_seen) {
      EXPECT_LT((f.seen.base - f.ideal.base).norm(), 0.5);
      ++compared;
    }
  }
  EXPECT_GT(compared, 0);
}

}  // namespace
}  // namespace engarde
