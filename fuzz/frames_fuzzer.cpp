// libFuzzer target: the estimators' observation input (scripts/fuzz.sh runs it).
// Input: one header byte, then records of 97 bytes, each a Frame made of raw doubles
//   time (8) | q_defender (6 x 8) | tip px (2 x 8) | base px (2 x 8) | flags (1) | t_update (8)
// flags: bit 0 tip seen, bit 1 base seen, bit 2 call update(t_update) after adding the frame,
// bit 3 call predict(t_update). Header bit 0 picks the EKF (else the RHE), bit 1 a prior of
// the attacker's joint limits instead of Theta_0.
// Properties: no crash or sanitizer report; add_frame refuses non-finite frames and frames
// older than the newest; every estimate update() returns and every predict() of a finite time
// is finite.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>

#include "engarde/estimation/estimator.hpp"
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
  if (f.pixels.tip_seen && !f.pixels.tip.allFinite()) return false;
  if (f.pixels.base_seen && !f.pixels.base.allFinite()) return false;
  return true;
}

// Seeds: the frames the camera of Example 1 sees (5 ms apart, update every 15 ms), for the
// RHE and for the EKF, and a run with a few frames spoiled (NaN, out of order).
void write_seeds(const char* dir) {
  const engarde::Scenario& s = base();
  for (int variant = 0; variant < 3; ++variant) {
    std::string bytes(1, static_cast<char>(variant == 1 ? 1 : 0));
    for (int k = 0; k < 30; ++k) {
      const double t = 5e-3 * k;
      const engarde::SwordPixels px =
          engarde::observe_attacker(s.scene, s.defender_q0, s.attacker_q(t));
      double rec[11] = {t};
      for (int i = 0; i < 6; ++i) rec[1 + i] = s.defender_q0[i];
      rec[7] = px.tip.x(), rec[8] = px.tip.y(), rec[9] = px.base.x(), rec[10] = px.base.y();
      if (variant == 2 && k % 7 == 3) rec[7] = NAN;
      if (variant == 2 && k % 11 == 5) rec[0] = t - 0.02;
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
  engarde::Scenario s = base();
  if (data[0] & 1) s.estimator.kind = engarde::EstimatorKind::kEkf;
  if (data[0] & 2) {  // a wildly wrong prior: every joint at its limit, at full speed
    s.estimator.prior_q = s.scene.attacker.model.q_max;
    s.estimator.prior_qdot = -s.scene.attacker.model.qdot_max;
  }
  const auto est = engarde::make_estimator(s);
  double newest = -INFINITY;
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
    const double t_update = read_double(p + 89);
    const bool expect = finite(f) && f.time >= newest;
    if (est->add_frame(f) != expect) fail(expect ? "a good frame was refused" : "a bad frame was taken", f.time);
    if (expect) newest = f.time;
    if (flags & 4) {
      engarde::EstimatorSummary summary;
      const AttackerEstimate& e = est->update(t_update, &summary);
      check_finite(e, "update() returned a non-finite estimate", t_update);
    }
    if ((flags & 8) && std::isfinite(t_update))
      check_finite(est->predict(t_update), "predict() returned a non-finite estimate", t_update);
  }
  return 0;
}
