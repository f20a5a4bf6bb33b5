// The camera view over time (docs/figures.md): where the tip and base were seen on the image,
// where an unseen point really was, and the strip of the frames seen, lost and dropped.
#include <algorithm>
#include <cmath>
#include <sstream>

#include "run_figures_detail.hpp"

namespace engarde::run_figures_detail {

namespace {

constexpr double kCameraColumnPx = 760, kCameraHeightPx = 860;

void add_camera_column(const LabelledRun& run, int c, int ncols, Figure* fig, std::ostringstream& b) {
  const Scenario& s = *run.scenario;
  const RunResult& r = *run.result;
  const std::string id = std::to_string(c);
  std::ostringstream tip, base, sword, lost, seen_tl, lost_tl, drop_tl;
  int frames = 0, both = 0;
  for (const auto& row : r.trajectory) {
    if (!row.frame) continue;
    ++frames;
    const double t = row.t * 1e3;
    const SwordPixels& px = row.pixels;
    if (px.tip_seen) tip << t << " " << px.tip.x() << " " << px.tip.y() << "\n";
    if (px.base_seen) base << t << " " << px.base.x() << " " << px.base.y() << "\n";
    if (px.tip_seen && px.base_seen) {
      ++both;
      sword << px.base.x() << " " << px.base.y() << " " << (px.tip - px.base).x() << " "
            << (px.tip - px.base).y() << " " << t << "\n";
    }
    // Where an unseen point really was (ideal projection), to show which way it left the image;
    // unseen although inside the image means the frame was dropped.
    ArmFrames df, af;
    forward_kinematics(s.scene.defender, row.qd, &df);
    forward_kinematics(s.scene.attacker, row.qa, &af);
    const SwordInCamera sc = attacker_sword_in_camera(s.scene, df, af);
    const SwordPixels ideal = observe_attacker(s.scene, row.qd, row.qa);
    const bool seen[2] = {px.tip_seen, px.base_seen};
    const bool could[2] = {ideal.tip_seen, ideal.base_seen};
    const Vec3* pc[2] = {&sc.tip, &sc.base};
    for (int j = 0; j < 2; ++j) {
      const double y = j == 0 ? 1 : 0;
      if (seen[j]) {
        seen_tl << t << " " << y << "\n";
      } else if (could[j]) {
        drop_tl << t << " " << y << "\n";
      } else {
        lost_tl << t << " " << y << "\n";
        if (pc[j]->z() > 1e-3) {
          const Vec2 uv = s.scene.camera.project(*pc[j]);
          const double w = 0.5 * s.scene.camera.width_px, h = 0.5 * s.scene.camera.height_px;
          lost << t << " " << std::clamp(uv.x(), -1.13 * w, 1.13 * w) << " "
               << std::clamp(uv.y(), -1.13 * h, 1.13 * h) << "\n";
        }
      }
    }
  }
  fig->data.push_back({"tip" + id, tip.str()});
  fig->data.push_back({"base" + id, base.str()});
  fig->data.push_back({"sword" + id, sword.str()});
  fig->data.push_back({"lost" + id, lost.str()});
  fig->data.push_back({"seentl" + id, seen_tl.str()});
  fig->data.push_back({"losttl" + id, lost_tl.str()});
  fig->data.push_back({"droptl" + id, drop_tl.str()});

  const double w = 0.5 * s.scene.camera.width_px, h = 0.5 * s.scene.camera.height_px;
  const double t_end = std::max(1.0, r.end_time * 1e3);
  // Layout in pixels of one column (kCameraColumnPx wide, kCameraHeightPx high): the image plot
  // as wide as fits beside its colour bar and as high as its range needs for square pixels
  // (`set size ratio -1` holds it to that), its key below it, then the strip of frames.
  const double px_w = kCameraColumnPx * ncols, px_h = kCameraHeightPx;
  const double x0 = c * kCameraColumnPx;
  const double plot_l = 85, plot_w = 565, plot_t = 90, plot_h = plot_w * h / w;
  const double key_t = plot_t + plot_h + 58, strip_t = key_t + 92, strip_h = 110;
  auto sx = [&](double px) { return (x0 + px) / px_w; };
  auto sy = [&](double px) { return 1.0 - px / px_h; };
  const int pct = frames ? static_cast<int>(std::round(100.0 * both / frames)) : 0;
  std::string title = run.label + ": both ends seen in " + std::to_string(pct) + " % of " +
                      std::to_string(frames) + " frames, " + outcome_text(r);
  b << "unset object; unset label; unset arrow\n"
    << margins(sx(plot_l), sx(plot_l + plot_w), sy(plot_t + plot_h), sy(plot_t))
    << "set size ratio -1\n"
    << "set title " << quote(title) << "\n"
    << "set xrange [" << -1.15 * w << ":" << 1.15 * w << "]; set yrange [" << 1.15 * h << ":" << -1.15 * h
    << "]\n"
    << "set xlabel 'u (px, right)'; set ylabel 'v (px, down)'\n"
    << "set xtics 400; set ytics 300; set grid back lc rgb '#eeeeee'\n"
    << "set object 1 rect from " << -w << "," << -h << " to " << w << "," << h
    << " fs empty border lc rgb 'black' lw 1.5 back\n"
    << "set label 1 'image frame " << 2 * w << " x " << 2 * h << " px' at " << -w + 20 << "," << -h - 25
    << " font ',10'\n"
    << "set cbrange [0:" << t_end << "]; set cblabel 'time (ms), light = early, dark = late'\n"
    << "set palette defined (0 '#c6dbef', 0.5 '#4292c6', 1 '#08306b')\n"
    << "set colorbox user origin screen " << sx(plot_l + plot_w + 12) << ", screen " << sy(plot_t + plot_h)
    << " size screen " << 15 / px_w << ", screen " << plot_h / px_h << "\n"
    // Below the image plot and its axis label, outside the data.
    << "set key at screen " << sx(plot_l + 0.5 * plot_w) << ", screen " << sy(key_t)
    << " center top vertical Left reverse noopaque box lc rgb '#bbbbbb' font ',10'\n"
    // The time-coloured curves go without titles: the key shows their symbols in one mid-time
    // colour (a palette sample in the key takes the colour of one end of the scale).
    << "plot $sword" << id << " using 1:2:3:4:5 with vectors nohead lw 0.6 lc palette notitle, \\\n"
    << "     $tip" << id << " using 2:3:1 with points pt 7 ps 0.7 lc palette notitle, \\\n"
    << "     $base" << id << " using 2:3:1 with points pt 5 ps 0.6 lc palette notitle, \\\n"
    << "     $lost" << id << " using 2:3 with points pt 2 ps 0.8 lc rgb '#d62728' notitle, \\\n"
    << "     NaN with lines lw 0.8 lc rgb '#4292c6' title 'sword image (both ends seen)', \\\n"
    << "     NaN with points pt 7 ps 0.7 lc rgb '#4292c6' title 'tip seen', \\\n"
    << "     NaN with points pt 5 ps 0.6 lc rgb '#4292c6' title 'base seen', \\\n"
    << "     NaN with points pt 2 ps 0.8 lc rgb '#d62728' title 'out of view: where it was (at the edge: further out)'\n"
    << "unset object; unset label; unset colorbox; unset grid; set size noratio\n"
    << margins(sx(plot_l), sx(plot_l + plot_w), sy(strip_t + strip_h), sy(strip_t)) << "set title\n"
    << "set xrange [0:" << t_end << "]; set yrange [-0.6:2.3]; set xtics auto; set ytics ('base' 0, 'tip' 1)\n"
    << "set xlabel 'time (ms)'; set ylabel 'camera frames'\n"
    // Above the two rows of marks (y = 0, 1): the range leaves that band free of data.
    << "set key inside top center horizontal font ',9' noopaque nobox\n"
    << "plot $seentl" << id << " using 1:2 with points pt 7 ps 0.4 lc rgb '#2ca02c' title 'seen', \\\n"
    << "     $losttl" << id << " using 1:2 with points pt 2 ps 0.7 lc rgb '#d62728' title 'out of view', \\\n"
    << "     $droptl" << id << " using 1:2 with points pt 6 ps 0.6 lc rgb '#ff7f0e' title 'dropped'\n";
}

}  // namespace

Figure camera_figure(const std::vector<LabelledRun>& runs, const std::string& name) {
  const int n = static_cast<int>(runs.size());
  Figure fig(name, static_cast<int>(kCameraColumnPx) * n, static_cast<int>(kCameraHeightPx));
  std::ostringstream b;
  std::string title = "Camera view over time: " + runs.front().scenario->name;
  b << "set multiplot title " << quote(title) << " font ',14'\n";
  for (int c = 0; c < n; ++c) add_camera_column(runs[c], c, n, &fig, b);
  b << "unset multiplot\n";
  fig.body = b.str();
  return fig;
}

}  // namespace engarde::run_figures_detail
