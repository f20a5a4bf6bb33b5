#pragma once
// Internal to src/io: reading TOML documents with errors that name the file, the line and the
// key, tracking which keys were read so unknown keys are reported, and --set overrides. Shared
// by the scenario and study readers.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <toml++/toml.h>

#include "engarde/io/scenario.hpp"

namespace engarde::io_detail {

namespace fs = std::filesystem;

// Reading context of one TOML document: remembers which keys were read (so unknown keys can be
// reported) and which came from --set (so messages point at the command line, not the file).
struct Ctx {
  std::string file;
  std::set<std::string> used;
  std::set<std::string> overridden;
  Scenario* out = nullptr;

  std::string location(const std::string& key, const toml::node* n) const {
    if (overridden.count(key)) return "command line (--set)";
    if (n && n->source().begin.line > 0)
      return file + ":" + std::to_string(n->source().begin.line);
    return file;
  }
  [[noreturn]] void fail(const std::string& key, const toml::node* n, const std::string& what) const {
    throw ScenarioError(location(key, n) + ": " + key + ": " + what);
  }
};

inline std::string join(const std::string& prefix, const std::string& key) {
  return prefix.empty() ? key : prefix + "." + key;
}

inline std::string show(const toml::node& n) {
  std::ostringstream os;
  if (n.is_table()) return "a table";
  if (n.is_array()) return "an array";
  n.visit([&](auto&& v) { os << v; });
  return os.str();
}

inline const toml::node* take(Ctx& c, const toml::table& t, const std::string& prefix,
                       const std::string& key) {
  const std::string full = join(prefix, key);
  const toml::node* n = t.get(key);
  if (n) {
    c.used.insert(full);
    if (c.out) c.out->key_locations[full] = c.location(full, n);
  }
  return n;
}

struct Range {
  double lo = -INFINITY, hi = INFINITY;
  bool lo_open = false, hi_open = false;
  std::string text() const {
    std::ostringstream os;
    if (std::isfinite(lo) && std::isfinite(hi))
      os << "in " << (lo_open ? "(" : "[") << lo << ", " << hi << (hi_open ? ")" : "]");
    else if (std::isfinite(lo))
      os << (lo_open ? "> " : ">= ") << lo;
    else if (std::isfinite(hi))
      os << (hi_open ? "< " : "<= ") << hi;
    else
      os << "finite";
    return os.str();
  }
  bool ok(double v) const {
    if (!std::isfinite(v)) return false;
    if (lo_open ? !(v > lo) : !(v >= lo)) return false;
    if (hi_open ? !(v < hi) : !(v <= hi)) return false;
    return true;
  }
};
inline const Range kAny{};
inline const Range kPositive{0.0, INFINITY, true, false};
inline const Range kNonNegative{0.0, INFINITY, false, false};
inline const Range kProbability{0.0, 1.0, false, true};
inline const Range kFraction{0.0, 1.0, false, false};

inline double as_number(const Ctx& c, const std::string& key, const toml::node& n, const Range& r) {
  double v;
  if (auto i = n.as_integer())
    v = static_cast<double>(i->get());
  else if (auto f = n.as_floating_point())
    v = f->get();
  else
    c.fail(key, &n, "expected a number, got " + show(n));
  if (!r.ok(v)) {
    const bool bounded = std::isfinite(r.lo) || std::isfinite(r.hi);
    c.fail(key, &n, (bounded ? "expected a number " + r.text() : std::string("expected a finite number")) +
                        ", got " + show(n));
  }
  return v;
}

// Read a number (in file units) and return it times `scale` (to SI).
inline double number(Ctx& c, const toml::table& t, const std::string& prefix, const std::string& key,
              double def_si, double scale, const Range& r = kAny) {
  const toml::node* n = take(c, t, prefix, key);
  if (!n) return def_si;
  return scale * as_number(c, join(prefix, key), *n, r);
}

inline int integer(Ctx& c, const toml::table& t, const std::string& prefix, const std::string& key,
            int def, int lo, int hi) {
  const toml::node* n = take(c, t, prefix, key);
  if (!n) return def;
  const std::string full = join(prefix, key);
  auto i = n->as_integer();
  if (!i) c.fail(full, n, "expected an integer, got " + show(*n));
  if (i->get() < lo || i->get() > hi)
    c.fail(full, n,
           "expected an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " +
               show(*n));
  return static_cast<int>(i->get());
}

inline bool boolean(Ctx& c, const toml::table& t, const std::string& prefix, const std::string& key,
                    bool def) {
  const toml::node* n = take(c, t, prefix, key);
  if (!n) return def;
  auto b = n->as_boolean();
  if (!b) c.fail(join(prefix, key), n, "expected true or false, got " + show(*n));
  return b->get();
}

inline Eigen::VectorXd numbers(Ctx& c, const std::string& full, const toml::node& n, int len,
                        double scale, const Range& r) {
  auto a = n.as_array();
  if (!a) c.fail(full, &n, "expected an array of " + std::to_string(len) + " numbers, got " + show(n));
  if (static_cast<int>(a->size()) != len)
    c.fail(full, &n,
           "expected an array of " + std::to_string(len) + " numbers, got " +
               std::to_string(a->size()));
  Eigen::VectorXd v(len);
  for (int i = 0; i < len; ++i)
    v[i] = scale * as_number(c, full + "[" + std::to_string(i) + "]", *a->get(i), r);
  return v;
}

template <int N>
Eigen::Matrix<double, N, 1> vec(Ctx& c, const toml::table& t, const std::string& prefix,
                                const std::string& key, const Eigen::Matrix<double, N, 1>& def_si,
                                double scale, const Range& r = kAny) {
  const toml::node* n = take(c, t, prefix, key);
  if (!n) return def_si;
  return numbers(c, join(prefix, key), *n, N, scale, r);
}

inline std::string choice(Ctx& c, const toml::table& t, const std::string& prefix, const std::string& key,
                   const std::string& def, const std::vector<std::string>& allowed) {
  const toml::node* n = take(c, t, prefix, key);
  if (!n) return def;
  const std::string full = join(prefix, key);
  std::string list;
  for (auto& a : allowed) list += (list.empty() ? "" : ", ") + ("\"" + a + "\"");
  auto s = n->as_string();
  if (!s) c.fail(full, n, "expected one of " + list + ", got " + show(*n));
  for (auto& a : allowed)
    if (s->get() == a) return a;
  c.fail(full, n, "expected one of " + list + ", got \"" + s->get() + "\"");
}

inline const toml::table* subtable(Ctx& c, const toml::table& t, const std::string& prefix,
                            const std::string& key) {
  const toml::node* n = take(c, t, prefix, key);
  if (!n) return nullptr;
  auto tb = n->as_table();
  if (!tb) c.fail(join(prefix, key), n, "expected a table, got " + show(*n));
  return tb;
}

inline Pose pose(Ctx& c, const toml::table& t, const std::string& prefix, const std::string& key,
          const Pose& def) {
  const toml::table* tb = subtable(c, t, prefix, key);
  if (!tb) return def;
  const std::string p = join(prefix, key);
  const Vec3 xyz = vec<3>(c, *tb, p, "xyz_m", def.translation(), 1.0);
  const Vec3 rpy = vec<3>(c, *tb, p, "rpy_deg", Vec3::Zero(), kDegToRad);
  Pose g = Pose::Identity();
  g.translation() = xyz;
  // Roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll).
  g.linear() = (Eigen::AngleAxisd(rpy.z(), Vec3::UnitZ()) * Eigen::AngleAxisd(rpy.y(), Vec3::UnitY()) *
                Eigen::AngleAxisd(rpy.x(), Vec3::UnitX()))
                   .toRotationMatrix();
  return g;
}

// Roll, pitch, yaw of R = Rz(yaw) Ry(pitch) Rx(roll), pitch in [-90, 90] deg.
inline Vec3 rpy(const Pose& g) {
  const Mat3& R = g.linear();
  return {std::atan2(R(2, 1), R(2, 2)), std::asin(std::clamp(-R(2, 0), -1.0, 1.0)),
          std::atan2(R(1, 0), R(0, 0))};
}

inline void report_unknown(const Ctx& c, const toml::table& t, const std::string& prefix) {
  for (auto&& [k, v] : t) {
    const std::string full = join(prefix, std::string(k.str()));
    if (!c.used.count(full)) c.fail(full, &v, "unknown key (see docs/scenario.md for the keys)");
    if (auto sub = v.as_table()) report_unknown(c, *sub, full);
    if (auto arr = v.as_array()) {
      for (size_t i = 0; i < arr->size(); ++i)
        if (auto st = arr->get(i)->as_table())
          report_unknown(c, *st, full + "." + std::to_string(i));
    }
  }
}

// --set: parse VALUE as TOML, or as a bare string when it is not valid TOML.
inline void apply_override(toml::table& root, const Override& o, Ctx& c) {
  toml::table parsed;
  try {
    parsed = toml::parse("v = " + o.value);
  } catch (const toml::parse_error&) {
    parsed = toml::table{{"v", o.value}};
  }
  std::vector<std::string> parts;
  std::stringstream ss(o.key);
  for (std::string p; std::getline(ss, p, '.');) parts.push_back(p);
  if (parts.empty() || o.key.empty()) throw ScenarioError("--set: empty key");
  toml::node* cur = &root;
  std::string path;
  for (size_t i = 0; i + 1 < parts.size(); ++i) {
    path = join(path, parts[i]);
    if (auto tb = cur->as_table()) {
      if (!tb->get(parts[i])) tb->insert_or_assign(parts[i], toml::table{});
      cur = tb->get(parts[i]);
    } else if (auto arr = cur->as_array()) {
      char* end = nullptr;
      const long idx = std::strtol(parts[i].c_str(), &end, 10);
      if (*end || idx < 0 || idx >= static_cast<long>(arr->size()))
        throw ScenarioError("--set " + o.key + ": " + path + ": no such array element");
      cur = arr->get(static_cast<size_t>(idx));
    } else {
      throw ScenarioError("--set " + o.key + ": " + path + " is not a table");
    }
  }
  toml::node* v = parsed.get("v");
  if (auto tb = cur->as_table()) {
    v->visit([&](auto&& n) { tb->insert_or_assign(parts.back(), n); });
  } else if (auto arr = cur->as_array()) {
    char* end = nullptr;
    const long idx = std::strtol(parts.back().c_str(), &end, 10);
    if (*end || idx < 0 || idx >= static_cast<long>(arr->size()))
      throw ScenarioError("--set " + o.key + ": no such array element");
    v->visit([&](auto&& n) { arr->replace(arr->cbegin() + idx, n); });
  } else {
    throw ScenarioError("--set " + o.key + ": " + path + " is not a table");
  }
  c.overridden.insert(o.key);
}

inline toml::table parse_toml(const std::string& text, const std::string& name) {
  try {
    return toml::parse(text, name);
  } catch (const toml::parse_error& e) {
    throw ScenarioError(name + ":" + std::to_string(e.source().begin.line) + ":" +
                        std::to_string(e.source().begin.column) +
                        ": malformed TOML: " + std::string(e.description()));
  }
}

// Why `path` cannot be read as a TOML file ("does not exist", "is a directory, expected a TOML
// file", ...), or empty when it is a regular file.
inline std::string not_a_file(const std::string& path) {
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (fs::is_regular_file(st)) return "";
  if (fs::is_directory(st)) return "is a directory, expected a TOML file";
  if (fs::exists(st)) return "is not a regular file, expected a TOML file";
  return "does not exist";
}

inline std::string read_file(const std::string& path, const std::string& what) {
  const std::string why = not_a_file(path);
  if (why == "does not exist") throw ScenarioError(what + ": no such file: " + path);
  if (!why.empty()) throw ScenarioError(what + ": " + why + ": " + path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ScenarioError(what + ": cannot read: " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace engarde::io_detail
