// The camera's numbers in the outputs (docs/outputs.md, docs/studies.md): what the rendered
// camera saw against the ideal projection, why it missed what it missed, how many frames it
// rendered and blurred, and the segmenter's confidence; per run (summary.json, runs.csv,
// runs.jsonl) and per study variant (summary.json, the printed table).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "engarde/io/study.hpp"
#include "engarde/report/run_output.hpp"
#include "engarde/report/study_output.hpp"
#include "engarde/simulation/run_record.hpp"
#include "engarde/simulation/simulator.hpp"
#include "engarde/vision/marker_segmenter.hpp"
#include "test_support.hpp"

namespace engarde {
namespace {

using nlohmann::json;

// Four exposures of a rendered camera: both seen (one 0.2 px off), the base hidden whole, the
// tip cut by the edge and the base partly hidden (asymmetric), the tip reported 5 px off.
RunResult four_frames() {
  RunResult r;
  auto rec = [&](bool it, bool ib, bool st, bool sb, int samples) -> CameraRecord& {
    CameraRecord& c = r.camera_frames.emplace_back();
    c.ideal.tip_seen = it, c.ideal.base_seen = ib;
    c.ideal.tip = Vec2(10, 20), c.ideal.base = Vec2(-30, 40);
    c.seen.tip_seen = st, c.seen.base_seen = sb;
    c.seen.tip = c.ideal.tip, c.seen.base = c.ideal.base;
    c.tip_confidence = st ? 0.9 : 0.0;
    c.base_confidence = sb ? 0.5 : 0.0;
    c.exposure_samples = samples;
    return c;
  };
  rec(true, true, true, true, 1).seen.base += Vec2(0.2, 0.0);
  rec(true, true, true, false, 3).base_miss = MarkerMiss::kNoPixels;
  CameraRecord& c = rec(true, true, false, false, 2);
  c.tip_miss = MarkerMiss::kAtImageEdge;
  c.base_miss = MarkerMiss::kAsymmetric;
  rec(true, false, true, false, 1).seen.tip += Vec2(3.0, 4.0);
  r.frames = 4;
  return r;
}

TEST(CameraMetrics, CountsMissesByReasonBlurAndConfidence) {
  const RunMetrics m = compute_metrics(four_frames());
  EXPECT_EQ(m.camera_points_in_view, 7);
  EXPECT_EQ(m.camera_detected, 4);
  EXPECT_EQ(m.camera_missed, 3);
  EXPECT_EQ(m.camera_wrong, 1);  // the tip 5 px off
  EXPECT_EQ(m.camera_rendered, 4);
  EXPECT_EQ(m.camera_blurred, 2);
  EXPECT_EQ(camera_hidden(m), 1);
  EXPECT_EQ(camera_partly_hidden(m), 1);
  EXPECT_EQ(camera_at_edge(m), 1);
  EXPECT_DOUBLE_EQ(camera_detected_fraction(m), 4.0 / 7.0);
  EXPECT_EQ(m.camera_confidence.count, 4);
  EXPECT_DOUBLE_EQ(m.camera_confidence.median, 0.9);
  EXPECT_EQ(m.camera_error_px.count, 4);
  EXPECT_DOUBLE_EQ(m.camera_error_px.max, 5.0);

  const json j = json::parse(summary_json(test::example1(), m)).at("camera");
  EXPECT_EQ(j.at("frames_rendered"), 4);
  EXPECT_EQ(j.at("frames_blurred"), 2);
  EXPECT_EQ(j.at("hidden"), 1);
  EXPECT_EQ(j.at("partly_hidden"), 1);
  EXPECT_EQ(j.at("missed_by").at("at_edge"), 1);
  EXPECT_EQ(j.at("missed_by").at("no_pixels"), 1);
  EXPECT_EQ(j.at("missed_by").at("asymmetric"), 1);
  EXPECT_DOUBLE_EQ(j.at("detected_fraction").get<double>(), 4.0 / 7.0);
  EXPECT_DOUBLE_EQ(j.at("confidence").at("median").get<double>(), 0.9);
}

TEST(CameraMetrics, RecordsRoundTripAndStudiesSumTheirRuns) {
  RunRecord a;
  a.index = 0;
  a.variant = 0;
  a.metrics = compute_metrics(four_frames());
  RunRecord b;
  std::string err;
  ASSERT_TRUE(record_from_json_line(record_to_json_line(a), &b, &err)) << err;
  EXPECT_EQ(b.metrics.camera_missed_by, a.metrics.camera_missed_by);
  EXPECT_EQ(b.metrics.camera_rendered, 4);
  EXPECT_EQ(b.metrics.camera_blurred, 2);
  EXPECT_EQ(b.metrics.camera_wrong, 1);
  EXPECT_DOUBLE_EQ(b.metrics.camera_error_px.p99, a.metrics.camera_error_px.p99);
  EXPECT_DOUBLE_EQ(b.metrics.camera_confidence.median, 0.9);
  b.index = 1;
  b.attack = 1;

  StudySpec spec;
  spec.name = "camera";
  spec.variants.push_back({});
  spec.variants[0].name = "rendered";
  const json v = json::parse(study_summary_json(spec, {a, b}, 2, false)).at("variants").at(0).at("camera");
  EXPECT_EQ(v.at("model"), "rendered");
  EXPECT_EQ(v.at("frames"), 8);
  EXPECT_EQ(v.at("frames_rendered"), 8);
  EXPECT_EQ(v.at("frames_blurred"), 4);
  EXPECT_EQ(v.at("points_in_view"), 14);
  EXPECT_EQ(v.at("missed"), 6);
  EXPECT_EQ(v.at("hidden"), 2);
  EXPECT_EQ(v.at("partly_hidden"), 2);
  EXPECT_EQ(v.at("missed_by").at("at_edge"), 2);
  EXPECT_EQ(v.at("wrong"), 2);
  EXPECT_EQ(v.at("error_px").at("count"), 8);
  EXPECT_DOUBLE_EQ(v.at("detected_fraction").get<double>(), 8.0 / 14.0);

  const std::string table = study_report(spec, {a, b}, 2);
  EXPECT_NE(table.find("camera: rendered, 8 frames; 57.1% of 14 points in view found"), std::string::npos) << table;
  EXPECT_NE(table.find("missed 2 hidden, 2 partly hidden, 2 at the edge, 0 other; 4 blurred"), std::string::npos)
      << table;

  const std::string csv = runs_csv(spec, {a});
  const std::string header = csv.substr(0, csv.find('\n'));
  EXPECT_NE(header.find("camera_frames_rendered,camera_frames_blurred,camera_points_in_view,"
                        "camera_detected_fraction,camera_error_median_px,camera_error_p99_px,"
                        "camera_missed,camera_hidden,camera_partly_hidden,camera_wrong,"),
            std::string::npos)
      << header;
  EXPECT_NE(csv.find(",4,2,7,0.571429,"), std::string::npos) << csv;
}

TEST(CameraMetrics, OlderRecordsWithoutACameraBlockReadAsZero) {
  RunRecord a;
  a.metrics = compute_metrics(four_frames());
  json line = json::parse(record_to_json_line(a));
  line.erase("camera");
  RunRecord b;
  std::string err;
  ASSERT_TRUE(record_from_json_line(line.dump(), &b, &err)) << err;
  EXPECT_EQ(b.metrics.camera_rendered, 0);
  EXPECT_EQ(b.metrics.camera_points_in_view, 0);
  EXPECT_EQ(b.metrics.camera_error_px.count, 0);
}

TEST(CameraMetrics, TheRenderedCameraInTheLoopReportsWhatItRenderedAndMissed) {
  // Example 1's first 60 ms with the rendered camera: every exposure rendered, the base behind
  // the defender's arm for part of it (docs/camera.md), every miss given a reason.
  Scenario s = test::example1();
  s.camera.model = CameraModel::kRendered;
  s.controller.solver = RhcSolver::kSqp;
  s.sim.end = 0.06;
  const RunMetrics m = compute_metrics(simulate(s));
  EXPECT_EQ(m.camera_rendered, m.frames);
  EXPECT_GT(m.camera_blurred, 0);  // the lunge moves the markers over 1.5 px in 1 ms
  int by_reason = 0;
  for (int k = 1; k < kMissReasons; ++k) by_reason += m.camera_missed_by[k];
  EXPECT_EQ(by_reason, m.camera_missed);
  EXPECT_EQ(m.camera_missed_by[0], 0);
  EXPECT_EQ(m.camera_confidence.count, m.camera_detected);
  EXPECT_GT(m.camera_confidence.median, 0.3);
  EXPECT_LE(m.camera_confidence.max, 1.0);
  // The ideal camera renders nothing and misses nothing.
  s.camera.model = CameraModel::kIdeal;
  const RunMetrics i = compute_metrics(simulate(s));
  EXPECT_EQ(i.camera_rendered, 0);
  EXPECT_EQ(i.camera_missed, 0);
  EXPECT_DOUBLE_EQ(i.camera_confidence.median, 1.0);
}

}  // namespace
}  // namespace engarde
