// The identity of a resolved study (engarde/simulation/study.hpp): a 64-bit FNV-1a hash. It guards
// against merging shards of different studies by mistake, not against forgery, so a fast hash
// without a dependency is enough.
#include "study_hash.hpp"

#include <cstdio>

namespace engarde {
namespace study_detail {

// Every field ends in a NUL, so "ab" + "c" and "a" + "bc" differ.
void StudyHasher::add(const std::string& s) {
  for (const char c : s) {
    h_ ^= static_cast<unsigned char>(c);
    h_ *= 0x100000001b3ULL;
  }
  h_ *= 0x100000001b3ULL;  // the NUL: h ^= 0 leaves h
}

void StudyHasher::add(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  add(std::string(buf));
}

StudyHasher::StudyHasher(const StudySpec& spec, size_t runs) {
  add("engarde study v1");
  add(spec.name);
  for (const Override& o : spec.set) add(o.key + "=" + o.value);
  add(spec.generated ? "generated" : "scenarios");
  if (spec.generated) {
    add(spec.generator.count);
    add(spec.generator.seed);
    add(spec.generator.hit_min);
    add(spec.generator.hit_max);
    add(spec.generator.speed_fraction);
    // Keys added later enter only when set, so older studies keep their hash.
    if (spec.generator.guard_spread > 0.0) add(spec.generator.guard_spread);
    if (spec.generator.line_clearance > 0.0) add(spec.generator.line_clearance);
  } else {
    add(static_cast<double>(spec.attack_scenarios.size()));  // their contents are in the runs
  }
  for (const StudyVariant& v : spec.variants) {
    add(v.name);
    for (const Override& o : v.set) add(o.key + "=" + o.value);
  }
  add(static_cast<double>(runs));
}

void StudyHasher::add(const StudyRun& r) {
  add(r.attack);
  add(r.variant);
  add(to_toml(r.scenario));
}

std::string StudyHasher::str() const {
  char out[32];
  std::snprintf(out, sizeof out, "fnv1a64:%016llx", static_cast<unsigned long long>(h_));
  return out;
}

}  // namespace study_detail

std::string study_hash(const StudySpec& spec, const std::vector<StudyRun>& runs) {
  study_detail::StudyHasher h(spec, runs.size());
  for (const StudyRun& r : runs) h.add(r);
  return h.str();
}

}  // namespace engarde
