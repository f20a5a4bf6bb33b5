#pragma once
// Study files written by the tests: a study's text that names its scenario as the files in
// examples/ do (scenario = "example1.toml"), written with that name made absolute so the study
// reads from any folder; its [[variant]] tables from a list; an example study made small.
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <unistd.h>
#include <utility>
#include <vector>

#include "engarde/io/study.hpp"

namespace engarde::test {

/// `s` as a TOML basic string, quotes and backslashes escaped.
inline std::string toml_string(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

/// The [attacks] table of `count` generated attacks of every kind, hitting at 150-300 ms (seed
/// 2026, 80 mm from the still guard), as the physics tests of the limit use them.
inline std::string generated_attacks_table(int count) {
  return "[attacks]\nkind = \"generated\"\ncount = " + std::to_string(count) +
         "\nseed = 2026\nhit_min_ms = 150\nhit_max_ms = 300\n"
         "mix = { direct = 0.25, feint = 0.25, accelerating = 0.25, disengage = 0.25 }\n"
         "guard_clearance_mm = 80\n";
}

/// The [[variant]] tables of a study file: one per (name, its KEY=VALUE settings).
inline std::string variant_tables(const std::vector<std::pair<std::string, std::vector<std::string>>>& variants) {
  std::string out;
  for (const auto& [name, settings] : variants) {
    out += "[[variant]]\nname = " + toml_string(name) + "\nset = [";
    for (size_t i = 0; i < settings.size(); ++i) out += (i ? ", " : "") + toml_string(settings[i]);
    out += "]\n";
  }
  return out;
}

/// The text of examples/NAME (a study or a scenario).
inline std::string example_text(const std::string& name) {
  std::ifstream in(std::string(ENGARDE_SOURCE_DIR) + "/examples/" + name);
  if (!in) throw std::runtime_error("cannot read examples/" + name);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// Writes the study `text` to `path`, its `scenario = "X"` (X relative) naming examples/X by
/// its absolute path. Returns `path`.
inline std::string write_study(const std::filesystem::path& path, std::string text) {
  const std::string key = "scenario = \"";
  const size_t at = text.find(key);
  if (at != std::string::npos && text[at + key.size()] != '/')
    text.insert(at + key.size(), std::string(ENGARDE_SOURCE_DIR) + "/examples/");
  std::ofstream out(path);
  out << text;
  if (!out) throw std::runtime_error("cannot write " + path.string());
  return path.string();
}

/// The study `text` as load_study reads it, from a scratch file that is removed again.
inline StudySpec study_from_text(const std::string& text, const std::vector<Override>& overrides = {}) {
  static int serial = 0;
  const std::filesystem::path p = std::filesystem::temp_directory_path() /
                                  ("engarde_study_" + std::to_string(::getpid()) + "_" + std::to_string(serial++) + ".toml");
  write_study(p, text);
  struct Remove {
    std::filesystem::path p;
    ~Remove() { std::filesystem::remove(p); }
  } remove{p};
  return load_study(p.string(), overrides);
}

}  // namespace engarde::test
