// libFuzzer target: the scenario loader on arbitrary bytes (scripts/fuzz.sh runs it).
// Input: TOML text, optionally followed by a 0x01 byte and "KEY=VALUE" lines (--set overrides).
// Properties: load_scenario_text either returns a scenario or throws ScenarioError (nothing
// else escapes, nothing crashes, no sanitizer report); a scenario it returns passes validate(),
// can be described, and to_toml() of it loads back to the same TOML (the round trip studies
// rely on).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "engarde/io/scenario.hpp"

namespace {

// Named as if it sat in examples/, so `robot = "robots/lrmate200ic.toml"` resolves.
const std::string kName = std::string(ENGARDE_SOURCE_DIR) + "/examples/fuzz.toml";

[[noreturn]] void fail(const char* what, const std::string& detail) {
  std::fprintf(stderr, "scenario_fuzzer: %s\n%s\n", what, detail.c_str());
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  const size_t split = input.find('\x01');
  const std::string text = input.substr(0, split);
  std::vector<engarde::Override> overrides;
  if (split != std::string::npos) {
    std::istringstream sets(input.substr(split + 1));
    for (std::string line; std::getline(sets, line);) {
      try {
        overrides.push_back(engarde::parse_override(line));
      } catch (const engarde::ScenarioError&) {
        return 0;  // the CLI refuses it the same way
      }
    }
  }
  engarde::Scenario s;
  try {
    s = engarde::load_scenario_text(text, kName, overrides);
  } catch (const engarde::ScenarioError& e) {
    if (std::string(e.what()).empty()) fail("empty error message", text);
    return 0;
  }
  try {
    engarde::validate(s);
  } catch (const engarde::ScenarioError& e) {
    fail("a loaded scenario fails validate()", e.what());
  }
  (void)engarde::describe(s);
  const std::string resolved = engarde::to_toml(s);
  try {
    const engarde::Scenario back = engarde::load_scenario_text(resolved, "resolved.toml");
    if (engarde::to_toml(back) != resolved) fail("to_toml round trip changed the scenario", resolved);
  } catch (const engarde::ScenarioError& e) {
    fail("to_toml output does not load", std::string(e.what()) + "\n" + resolved);
  }
  return 0;
}
