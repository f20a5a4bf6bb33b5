// The rendered camera's cost per frame (docs/camera.md, "Speed"): the frames of Example 1's
// closed loop (camera.model = "rendered", SQP controller), cycled: render and segment as the loop
// does it (the markers' regions), render alone, segment alone; and the whole 1600 x 1200 image,
// rendered and segmented, for comparison. Counters: per-frame thread CPU percentiles, us.
#include <benchmark/benchmark.h>

#include <vector>

#include "cpu_samples.hpp"
#include "engarde/simulation/frame_renderer.hpp"
#include "engarde/simulation/simulator.hpp"

namespace {

using namespace engarde;

struct Setup {
  Scenario s;
  std::vector<CameraShot> shots;
  FrameRenderer renderer() const { return FrameRenderer(s.scene, s.camera, s.sim.blade_radius); }
  MarkerSegmenter segmenter() const { return MarkerSegmenter(s.scene.camera, segmenter_options(s.camera)); }
};

const Setup& setup() {
  static const Setup st = [] {
    Setup x;
    x.s = load_scenario(ENGARDE_SOURCE_DIR "/examples/example1.toml",
                        {{"camera.model", "\"rendered\""}, {"controller.solver", "\"sqp\""}});
    SimOptions o;
    o.replay_undefended = false;
    const RunResult r = simulate(x.s, o);
    for (const CameraRecord& f : r.camera_frames)
      x.shots.push_back({f.q_defender, f.qdot_defender, x.s.attacker_q(f.time), x.s.attack_qdot(f.time), f.frame});
    return x;
  }();
  return st;
}

// Times `call(items[i])` with the items in turn, cycled: the thread CPU of each call.
template <class T, class F>
void time_each(benchmark::State& state, const std::vector<T>& items, F call) {
  bench::Samples cpu;
  size_t i = 0;
  for (auto _ : state) {
    const T& x = items[i++ % items.size()];
    const double c0 = bench::thread_cpu_s();
    call(x);
    cpu.add(bench::thread_cpu_s() - c0);
  }
  cpu.report(state, "cpu");
}

void BM_RenderAndSegment(benchmark::State& state) {
  const Setup& st = setup();
  RenderedCamera cam(st.s.scene, st.s.camera, st.s.sim.blade_radius);
  time_each(state, st.shots, [&](const CameraShot& shot) {
    MarkerDetections d = cam.capture(shot);
    benchmark::DoNotOptimize(d);
  });
  state.counters["frames"] = static_cast<double>(st.shots.size());
}
BENCHMARK(BM_RenderAndSegment)->Unit(benchmark::kMicrosecond);

// The regions of every frame, rendered once for the segment-only benchmark.
struct Tiles {
  std::vector<cv::Mat> tile;
  std::vector<cv::Point> origin;
  std::vector<Marker> marker;
};

std::vector<Tiles> region_tiles(const Setup& st) {
  FrameRenderer r = st.renderer();
  std::vector<Tiles> frames(st.shots.size());
  for (size_t f = 0; f < st.shots.size(); ++f)
    for (Marker m : {Marker::kTip, Marker::kBase}) {
      const cv::Rect roi = r.marker_region(st.shots[f], m);
      if (roi.empty()) continue;
      cv::Mat tile;
      r.render_region(st.shots[f], roi, &tile);
      frames[f].tile.push_back(tile);
      frames[f].origin.push_back(roi.tl());
      frames[f].marker.push_back(m);
    }
  return frames;
}

// Every fourth frame's whole image, rendered once for the segment-only benchmark.
std::vector<cv::Mat> whole_images(const Setup& st) {
  FrameRenderer r = st.renderer();
  std::vector<cv::Mat> images;
  for (size_t f = 0; f < st.shots.size(); f += 4) {
    cv::Mat img;
    r.render(st.shots[f], &img);
    images.push_back(img);
  }
  return images;
}

void BM_RenderRegions(benchmark::State& state) {
  const Setup& st = setup();
  FrameRenderer r = st.renderer();
  cv::Mat tile;
  time_each(state, st.shots, [&](const CameraShot& shot) {
    for (Marker m : {Marker::kTip, Marker::kBase}) {
      const cv::Rect roi = r.marker_region(shot, m);
      if (!roi.empty()) r.render_region(shot, roi, &tile);
    }
    benchmark::DoNotOptimize(tile.data);
  });
}
BENCHMARK(BM_RenderRegions)->Unit(benchmark::kMicrosecond);

void BM_SegmentRegions(benchmark::State& state) {
  const Setup& st = setup();
  MarkerSegmenter seg = st.segmenter();
  time_each(state, region_tiles(st), [&](const Tiles& x) {
    for (size_t k = 0; k < x.tile.size(); ++k) {
      MarkerDetection d = seg.segment(x.tile[k], x.origin[k], x.marker[k]);
      benchmark::DoNotOptimize(d);
    }
  });
}
BENCHMARK(BM_SegmentRegions)->Unit(benchmark::kMicrosecond);

void BM_RenderWholeImage(benchmark::State& state) {
  const Setup& st = setup();
  FrameRenderer r = st.renderer();
  cv::Mat img;
  time_each(state, st.shots, [&](const CameraShot& shot) {
    r.render(shot, &img);
    benchmark::DoNotOptimize(img.data);
  });
}
BENCHMARK(BM_RenderWholeImage)->Unit(benchmark::kMillisecond);

void BM_SegmentWholeImage(benchmark::State& state) {
  const Setup& st = setup();
  MarkerSegmenter seg = st.segmenter();
  time_each(state, whole_images(st), [&](const cv::Mat& img) {
    MarkerDetections d = seg.segment(img);
    benchmark::DoNotOptimize(d);
  });
}
BENCHMARK(BM_SegmentWholeImage)->Unit(benchmark::kMillisecond);

}  // namespace
