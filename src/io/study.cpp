#include "engarde/io/study.hpp"

#include "toml_reader.hpp"

namespace engarde {

using namespace io_detail;

const char* to_string(AttackKind k) {
  switch (k) {
    case AttackKind::kDirect: return "direct";
    case AttackKind::kFeint: return "feint";
    case AttackKind::kAccelerating: return "accelerating";
    case AttackKind::kDisengage: return "disengage";
  }
  return "?";
}

bool attack_kind_from(const std::string& name, AttackKind* out) {
  for (int k = 0; k < kAttackKinds; ++k)
    if (name == to_string(static_cast<AttackKind>(k))) return *out = static_cast<AttackKind>(k), true;
  return false;
}

namespace {

std::vector<Override> overrides(Ctx& c, const toml::table& t, const std::string& prefix) {
  std::vector<Override> out;
  const toml::node* n = take(c, t, prefix, "set");
  if (!n) return out;
  const std::string key = join(prefix, "set");
  auto arr = n->as_array();
  if (!arr) c.fail(key, n, "expected an array of \"KEY=VALUE\" strings, got " + show(*n));
  for (size_t i = 0; i < arr->size(); ++i) {
    auto s = arr->get(i)->as_string();
    if (!s) c.fail(key, arr->get(i), "expected a \"KEY=VALUE\" string, got " + show(*arr->get(i)));
    try {
      out.push_back(parse_override(s->get()));
    } catch (const ScenarioError& e) {
      c.fail(key, arr->get(i), e.what());
    }
  }
  return out;
}

std::string relative_to(const std::string& file, const std::string& path) {
  std::filesystem::path p(path);
  if (p.is_relative()) p = std::filesystem::path(file).parent_path() / p;
  return p.lexically_normal().string();
}

std::string path_key(Ctx& c, const toml::table& t, const std::string& prefix, const std::string& key) {
  const toml::node* n = take(c, t, prefix, key);
  if (!n) c.fail(join(prefix, key), nullptr, "missing: a scenario file path");
  auto s = n->as_string();
  if (!s) c.fail(join(prefix, key), n, "expected a file path, got " + show(*n));
  const std::string p = relative_to(c.file, s->get());
  if (const std::string why = not_a_file(p); !why.empty())
    c.fail(join(prefix, key), n, "scenario file " + why + ": " + p);
  return p;
}

}  // namespace

bool is_study_file(const std::string& path) {
  return parse_toml(read_file(path, "scenario or study"), path).contains("attacks");
}

StudySpec load_study(const std::string& path, const std::vector<Override>& cli) {
  StudySpec spec;
  spec.source = path;
  spec.name = std::filesystem::path(path).stem().string();
  toml::table root = parse_toml(read_file(path, "study"), path);
  Ctx c{path, {}, {}, nullptr};
  // A command-line key of the study file (name, scenario, set, attacks.*, variant) overrides it
  // there; any other is a scenario key, applied to every run after the study's and the
  // variant's settings (engarde study --set sim.reach_samples=256).
  std::vector<Override> every_run;
  for (const auto& o : cli) {
    const std::string top = o.key.substr(0, o.key.find('.'));
    if (top == "name" || top == "scenario" || top == "set" || top == "attacks" || top == "variant")
      apply_override(root, o, c);
    else
      every_run.push_back(o);
  }
  if (auto n = take(c, root, "", "name")) {
    if (auto s = n->as_string()) spec.name = s->get();
    else c.fail("name", n, "expected a string, got " + show(*n));
  }
  spec.scenario = path_key(c, root, "", "scenario");
  spec.set = overrides(c, root, "");

  const toml::table* at = subtable(c, root, "", "attacks");
  if (!at) c.fail("attacks", nullptr, "missing: an [attacks] table (kind = \"generated\" or \"scenarios\")");
  const std::string kind = choice(c, *at, "attacks", "kind", "generated", {"generated", "scenarios"});
  spec.generated = kind == "generated";
  if (spec.generated) {
    AttackGeneratorOptions& g = spec.generator;
    g.count = integer(c, *at, "attacks", "count", g.count, 1, 100000);
    g.seed = static_cast<unsigned>(integer(c, *at, "attacks", "seed", 1, 0, 2147483647));
    g.hit_min = number(c, *at, "attacks", "hit_min_ms", g.hit_min, 1e-3, kPositive);
    g.hit_max = number(c, *at, "attacks", "hit_max_ms", g.hit_max, 1e-3, kPositive);
    g.speed_fraction = number(c, *at, "attacks", "speed_fraction", g.speed_fraction, 1.0,
                              Range{0.0, 1.0, true, false});
    if (!(g.hit_min < g.hit_max))
      c.fail("attacks.hit_max_ms", at->get("hit_max_ms"), "expected hit_max_ms > hit_min_ms");
    if (const toml::table* mix = subtable(c, *at, "attacks", "mix")) {
      // Shares of each kind: every kind named at most once, shares >= 0 summing to 1.
      g.mix.fill(0.0);
      double total = 0.0;
      for (int k = 0; k < kAttackKinds; ++k) {
        const std::string name = to_string(static_cast<AttackKind>(k));
        g.mix[k] = number(c, *mix, "attacks.mix", name, 0.0, 1.0, Range{0.0, 1.0});
        total += g.mix[k];
      }
      report_unknown(c, *mix, "attacks.mix");  // a misspelt kind, before the sum
      if (std::abs(total - 1.0) > 1e-6)
        c.fail("attacks.mix", mix,
               "expected shares of direct, feint, accelerating and disengage summing to 1, got a sum of " +
                   std::to_string(total));
    }
    g.guard_clearance = number(c, *at, "attacks", "guard_clearance_mm", g.guard_clearance, 1e-3,
                               Range{0.0, 1000.0});
    g.line_clearance = number(c, *at, "attacks", "line_clearance_mm", g.line_clearance, 1e-3,
                              Range{0.0, 1000.0});
    g.guard_spread = number(c, *at, "attacks", "guard_spread_deg", g.guard_spread, kDegToRad,
                            Range{0.0, 45.0});
  } else {
    const toml::node* n = take(c, *at, "attacks", "files");
    auto arr = n ? n->as_array() : nullptr;
    if (!arr || arr->empty())
      c.fail("attacks.files", n ? n : at, "expected a non-empty array of scenario files");
    for (size_t i = 0; i < arr->size(); ++i) {
      auto s = arr->get(i)->as_string();
      if (!s) c.fail("attacks.files", arr->get(i), "expected a file path, got " + show(*arr->get(i)));
      const std::string p = relative_to(path, s->get());
      if (const std::string why = not_a_file(p); !why.empty())
        c.fail("attacks.files", arr->get(i), "scenario file " + why + ": " + p);
      spec.attack_scenarios.push_back(p);
    }
  }

  if (const toml::node* vn = take(c, root, "", "variant")) {
    auto arr = vn->as_array();
    if (!arr || arr->empty()) c.fail("variant", vn, "expected [[variant]] tables with name and set");
    for (size_t i = 0; i < arr->size(); ++i) {
      const std::string p = "variant." + std::to_string(i);
      auto t = arr->get(i)->as_table();
      if (!t) c.fail(p, arr->get(i), "expected a table {name, set}");
      StudyVariant v;
      v.name = "variant " + std::to_string(i);
      if (auto n = take(c, *t, p, "name")) {
        if (auto s = n->as_string()) v.name = s->get();
        else c.fail(p + ".name", n, "expected a string, got " + show(*n));
      }
      v.set = overrides(c, *t, p);
      spec.variants.push_back(v);
    }
  } else {
    spec.variants.push_back({"base", {}});
  }
  report_unknown(c, root, "");
  for (auto& v : spec.variants) v.set.insert(v.set.end(), every_run.begin(), every_run.end());

  // Fail now, not in run 137: every variant must give a valid scenario.
  for (const auto& v : spec.variants) {
    std::vector<Override> o = spec.set;
    o.insert(o.end(), v.set.begin(), v.set.end());
    for (const std::string& f : spec.generated ? std::vector<std::string>{spec.scenario} : spec.attack_scenarios) {
      try {
        load_scenario(f, o);
      } catch (const ScenarioError& e) {
        throw ScenarioError(path + ": variant \"" + v.name + "\": " + e.what());
      }
    }
  }
  return spec;
}

}  // namespace engarde
