#pragma once
/// @file replay_html.hpp
/// @brief The 3-D replay of one run (`engarde run --out DIR --html`): one self-contained HTML
/// file with three.js inlined, which replays both arms, swords, targets, the camera's view cone
/// and the estimated attacker sword as a ghost, with play/pause, a time slider and the outcome.
/// The page needs no network: the template (web/replay.html) and three.js
/// (web/node_modules/three/build/three.{core,module}.js, installed by scripts/setup-web.sh) are
/// copied into the file when it is written. docs/figures.md describes it.
#include <string>

#include "engarde/simulation/simulator.hpp"

namespace engarde {

/// @brief The folder holding replay.html and node_modules/three: $ENGARDE_WEB_DIR, else the
/// source tree's web/ folder.
std::string web_dir();

/// @brief The replay's data as JSON: scene, outcome and one record per drawn step (mm, ms).
/// Steps are subsampled to at most `max_frames`.
std::string replay_json(const Scenario& s, const RunResult& r, int max_frames = 600);

/// @brief The whole HTML page. Throws plot::FigureError naming what is missing and how to get it
/// (scripts/setup-web.sh) when the template or three.js cannot be read.
std::string replay_html(const Scenario& s, const RunResult& r);

/// @brief replay_html written to `path` (atomically).
void write_replay_html(const Scenario& s, const RunResult& r, const std::string& path);

}  // namespace engarde
