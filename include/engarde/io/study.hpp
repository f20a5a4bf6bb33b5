#pragma once
/// @file study.hpp
/// @brief A study file (TOML): many attacks times variants of one base scenario
/// (docs/studies.md). Each run is the base scenario with the study's `set`, the variant's `set`
/// and the attack applied, and `camera.seed` advanced by the attack's index, so every variant
/// sees the same noise on the same attack.
#include <array>
#include <string>
#include <vector>

#include "engarde/io/scenario.hpp"

namespace engarde {

/// @brief What a generated attack does on its way to the target (docs/studies.md).
enum class AttackKind {
  kDirect,        ///< one constant joint velocity (the paper's)
  kFeint,         ///< aimed elsewhere first, then a turn towards the target part-way
  kAccelerating,  ///< one joint-space direction, faster in each of several segments
  kDisengage,     ///< around the still guard: never nearer its blade than guard_clearance
};
inline constexpr int kAttackKinds = 4;
const char* to_string(AttackKind k);
/// @brief The kind named `name` ("direct", "feint", "accelerating", "disengage"); false if none.
bool attack_kind_from(const std::string& name, AttackKind* out);

/// @brief How `[attacks] kind = "generated"` makes its attacks (simulation/attack_generator.hpp
/// does it; the study reader fills these).
struct AttackGeneratorOptions {
  int count = 20;
  unsigned seed = 1;
  double hit_min = 0.15;  ///< s: the undefended hit must come no earlier than this...
  double hit_max = 0.30;  ///< s: ...and no later than this
  double speed_fraction = 0.9;  ///< |u_a,i| <= this * qdot_max_i
  /// Share of each kind (indexed by AttackKind), summing to 1; default: direct only.
  std::array<double, kAttackKinds> mix = {1.0, 0.0, 0.0, 0.0};
  /// m: a disengage never brings its blade nearer the still guard blade than this (axes).
  double guard_clearance = 0.08;
  /// m: no attack of any kind brings its blade nearer the still guard blade than this (axes;
  /// 0: only the touch is ruled out). An attack that grazes the still guard goes into a closed
  /// line: any motion of the guard parries it, so a defender that does not see would earn it.
  double line_clearance = 0.0;
  /// rad: each attack starts from its own guard, the scene's attacker Theta_0 with joints 1-5
  /// each moved by a uniform draw in +-guard_spread (0: every attack from the scene's guard).
  /// The defender's prior stays the scene's guard (estimator.prior_q_deg): a fencer knows
  /// roughly, not exactly, where the opponent's blade waits.
  double guard_spread = 0.0;
};

struct StudyVariant {
  std::string name;
  std::vector<Override> set;
};

struct StudySpec {
  std::string source;           ///< the study file
  std::string name;
  std::string scenario;         ///< base scenario, resolved path
  std::vector<Override> set;    ///< applied to every run
  /// Attacks: generated (the paper's Fig. 6 set-up) or the attacks of listed scenario files.
  bool generated = true;
  AttackGeneratorOptions generator;
  std::vector<std::string> attack_scenarios;  ///< resolved paths, when not generated
  std::vector<StudyVariant> variants;         ///< at least one
};

/// @brief Read a study file; throws ScenarioError naming file, line and key. Every variant's
/// scenario is loaded once here, so a bad key fails before any run starts. An override of a
/// study key (name, scenario, set, attacks.*, variant) changes the study; any other is a
/// scenario key and is appended to every variant's `set`, so it applies to every run last.
StudySpec load_study(const std::string& path, const std::vector<Override>& overrides = {});

/// @brief Whether `path` is a study file (it has an [attacks] table) rather than a scenario;
/// throws ScenarioError when it cannot be read or is not TOML. Lets a command that takes
/// either report a bad study as a study.
bool is_study_file(const std::string& path);

}  // namespace engarde
