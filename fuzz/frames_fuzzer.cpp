// libFuzzer target: the estimators' observation input (scripts/fuzz.sh runs it).
// Input: one header byte, then records of 97 bytes, each a Frame made of raw doubles
//   time (8) | q_defender (6 x 8) | tip px (2 x 8) | base px (2 x 8) | flags (1) | t_update (8)
// flags: bit 0 tip seen, bit 1 base seen, bit 2 call update(t_update) after adding the frame,
// bit 3 call predict(t_update), bits 4-5 the tip's and bits 6-7 the base's confidence (1, 0.3,
// 0 or NaN: confidence() below). Header bit 0 picks the EKF (else the RHE), bit 1 a prior of
// the attacker's joint limits instead of Theta_0.
// Properties: no crash or sanitizer report; add_frame refuses exactly the non-finite frames (a
// NaN confidence of a point seen included),
// the frames older than the newest, and the frames with a point marked seen off the sensor
// (beyond 1 px: Example 1 is noiseless), and the next summary counts each kind; every estimate
// update() returns and every predict() of a finite time is finite, whatever the status.
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>

#include "engarde/estimation/estimator.hpp"
#include "engarde/io/defender_config.hpp"
#include "engarde/io/scenario.hpp"

namespace {

using engarde::AttackerEstimate;
using engarde::Frame;

constexpr size_t kRecord = 8 + 48 + 32 + 1 + 8;

const engarde::Scenario& base() {
  static const engarde::Scenario s =
      engarde::load_scenario(std::string(ENGARDE_SOURCE_DIR) + "/examples/example1.toml");
  return s;
}

// The four scenarios the header byte picks from (bit 0: EKF, bit 1: a wildly wrong prior),
// built once rather than copied for every input.
const engarde::Scenario& variant(uint8_t header) {
  static const auto all = [] {
    std::array<engarde::Scenario, 4> v;
    for (int i = 0; i < 4; ++i) {
      v[i] = base();
      if (i & 1) v[i].estimator.kind = engarde::EstimatorKind::kEkf;
      if (i & 2) {  // every joint at its limit, at full speed
        v[i].estimator.prior_q = v[i].scene.attacker.model.q_max;
        v[i].estimator.prior_qdot = -v[i].scene.attacker.model.qdot_max;
      }
    }
    return v;
  }();
  return all[header & 3];
}

double read_double(const uint8_t* p) {
  double v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

[[noreturn]] void fail(const char* what, double t) {
  std::fprintf(stderr, "frames_fuzzer: %s (t = %.17g)\n", what, t);
  std::abort();
}

void check_finite(const AttackerEstimate& e, const char* what, double t) {
  if (!e.q.allFinite() || !e.qdot.allFinite() || !e.tip.allFinite() || !e.base.allFinite() ||
      !std::isfinite(e.time))
    fail(what, t);
}

bool finite(const Frame& f) {
  if (!std::isfinite(f.time) || !f.q_defender.allFinite()) return false;
  if (f.pixels.tip_seen && !(f.pixels.tip.allFinite() && std::isfinite(f.pixels.tip_confidence))) return false;
  if (f.pixels.base_seen && !(f.pixels.base.allFinite() && std::isfinite(f.pixels.base_confidence))) return false;
  return true;
}

// A point's confidence from two bits of the flags: 1 (the ideal camera), 0.3 (the segmenter's
// least), 0 (below the estimators' floor) or NaN (a frame to refuse when the point is seen).
double confidence(unsigned bits) {
  const double c[4] = {1.0, 0.3, 0.0, NAN};
  return c[bits & 3];
}

// On Example 1's 1600 x 1200 px sensor (centred), with the 1 px margin of a noiseless camera.
bool on_sensor(const engarde::Vec2& px) {
  return std::abs(px.x()) <= 801.0 && std::abs(px.y()) <= 601.0;
}
bool on_sensor(const Frame& f) {
  return (!f.pixels.tip_seen || on_sensor(f.pixels.tip)) &&
         (!f.pixels.base_seen || on_sensor(f.pixels.base));
}

// Seeds: the frames the camera of Example 1 sees (5 ms apart, update every 15 ms), for the
// RHE and for the EKF, a run with a few frames spoiled (NaN, out of order), and one for each
// estimator with points pushed off the sensor and pixels jumping halfway to the centre (frames
// no sword explains: the divergence test).
void write_seeds(const char* dir) {
  const engarde::Scenario& s = base();
  for (int variant = 0; variant < 5; ++variant) {
    std::string bytes(1, static_cast<char>(variant == 1 || variant == 4 ? 1 : 0));
    for (int k = 0; k < 30; ++k) {
      const double t = 5e-3 * k;
      const engarde::SwordPixels px =
          engarde::observe_attacker(s.scene, s.defender_q0, s.attacker_q(t));
      double rec[11] = {t};
      for (int i = 0; i < 6; ++i) rec[1 + i] = s.defender_q0[i];
      rec[7] = px.tip.x(), rec[8] = px.tip.y(), rec[9] = px.base.x(), rec[10] = px.base.y();
      if (variant == 2 && k % 7 == 3) rec[7] = NAN;
      if (variant == 2 && k % 11 == 5) rec[0] = t - 0.02;
      if (variant >= 3 && k % 9 == 4) rec[9] = 5000.0;  // the base off the sensor
      if (variant >= 3 && k % 2 == 1)
        for (int i = 7; i < 11; ++i) rec[i] *= 0.5;
      uint8_t flags = (px.tip_seen ? 1 : 0) | (px.base_seen ? 2 : 0) | (k % 3 == 2 ? 4 : 0) |
                      (k % 5 == 4 ? 8 : 0);
      const double t_update = t;
      bytes.append(reinterpret_cast<const char*>(rec), sizeof rec);
      bytes.push_back(static_cast<char>(flags));
      bytes.append(reinterpret_cast<const char*>(&t_update), sizeof t_update);
    }
    std::ofstream(std::string(dir) + "/example1_" + std::to_string(variant), std::ios::binary) << bytes;
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  // ENGARDE_FUZZ_WRITE_SEEDS=DIR: write the seed corpus and stop (scripts/fuzz.sh --seeds).
  if (const char* dir = std::getenv("ENGARDE_FUZZ_WRITE_SEEDS")) {
    write_seeds(dir);
    std::exit(0);
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const auto est = engarde::make_estimator(variant(data[0]));
  double newest = -INFINITY;
  int non_finite = 0, out_of_order = 0, outside = 0;  // refused since the last update
  for (size_t off = 1; off + kRecord <= size; off += kRecord) {
    const uint8_t* p = data + off;
    Frame f;
    f.time = read_double(p);
    for (int i = 0; i < 6; ++i) f.q_defender[i] = read_double(p + 8 + 8 * i);
    f.pixels.tip = {read_double(p + 56), read_double(p + 64)};
    f.pixels.base = {read_double(p + 72), read_double(p + 80)};
    const uint8_t flags = p[88];
    f.pixels.tip_seen = flags & 1;
    f.pixels.base_seen = flags & 2;
    f.pixels.tip_confidence = confidence(flags >> 4);
    f.pixels.base_confidence = confidence(flags >> 6);
    const double t_update = read_double(p + 89);
    const bool is_finite = finite(f), in_order = is_finite && f.time >= newest;
    const bool expect = in_order && on_sensor(f);
    if (est->add_frame(f) != expect) fail(expect ? "a good frame was refused" : "a bad frame was taken", f.time);
    if (expect) newest = f.time;
    non_finite += !is_finite;
    out_of_order += is_finite && !in_order;
    outside += in_order && !expect;
    if (flags & 4) {
      engarde::EstimatorSummary summary;
      const AttackerEstimate& e = est->update(t_update, &summary);
      check_finite(e, "update() returned a non-finite estimate", t_update);
      if (summary.frames_non_finite != non_finite || summary.frames_out_of_order != out_of_order ||
          summary.frames_outside_image != outside ||
          summary.frames_rejected != non_finite + out_of_order + outside)
        fail("the summary miscounts the refused frames", t_update);
      if (summary.status == engarde::EstimatorStatus::kDiverged && !(summary.consistency > 1.0))
        fail("diverged with a consistency within its bound", t_update);
      non_finite = out_of_order = outside = 0;
    }
    if ((flags & 8) && std::isfinite(t_update))
      check_finite(est->predict(t_update), "predict() returned a non-finite estimate", t_update);
  }
  return 0;
}
