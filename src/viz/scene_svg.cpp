#include "engarde/viz/scene_svg.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "engarde/viz/figures.hpp"

namespace engarde {
namespace {

// An orthographic view: screen x = p . right, screen y = -p . up.
struct View {
  Vec3 right, up;
  std::string name;
  static View from_direction(const Vec3& look, const std::string& name) {
    const Vec3 d = look.normalized();
    const Vec3 r = d.cross(Vec3::UnitZ()).normalized();
    return {r, r.cross(d).normalized(), name};
  }
  Vec2 project(const Vec3& p) const { return {p.dot(right), -p.dot(up)}; }
};

// Text inside an SVG element: the XML specials escaped.
std::string xml_text(const std::string& t) {
  std::string out;
  for (char c : t) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      default: out += c;
    }
  }
  return out;
}

struct Segment {
  Vec3 a, b;
  std::string color;
  double width;
  bool dashed = false;
  const char* cls = nullptr;  ///< SVG class, for tests ("cone")
};

std::vector<Segment> scene_segments(const Scenario& s, const SceneSnapshot& snap) {
  std::vector<Segment> segs;
  ArmFrames df, af;
  forward_kinematics(s.scene.defender, snap.q_defender, &df);
  forward_kinematics(s.scene.attacker, snap.q_attacker, &af);
  for (const ArmFrames* f : {&df, &af})
    for (int i = 0; i < kJoints; ++i)
      segs.push_back({f->origin(i), f->origin(i + 1), "#555555", 3.0});
  const SwordPoints ds = sword_points(s.scene.defender, df);
  const SwordPoints as = sword_points(s.scene.attacker, af);
  segs.push_back({ds.base, ds.tip, "#d62728", 2.5});
  segs.push_back({as.base, as.tip, "#1f4fd6", 2.5});
  if (snap.has_estimate)
    segs.push_back({snap.estimate_base, snap.estimate_tip, "#7fa8ff", 2.0, true});
  // The camera's view cone: the four corner rays from the apex and the far rectangle, as deep
  // as the attacker's sword reaches, so a point of it in view is drawn inside the cone.
  const Pose Gc = s.scene.camera_pose(df);
  const PinholeCamera& c = s.scene.camera;
  const double hx = 0.5 * c.width_px / c.focal_px(), hy = 0.5 * c.height_px / c.focal_px();
  const double depth = view_cone_depth(s, snap);
  Vec3 corners[4];
  const double sx[4] = {-1, 1, 1, -1}, sy[4] = {-1, -1, 1, 1};
  for (int i = 0; i < 4; ++i) corners[i] = Gc * Vec3(sx[i] * hx * depth, sy[i] * hy * depth, depth);
  for (int i = 0; i < 4; ++i) {
    segs.push_back({Gc.translation(), corners[i], "#aaaaaa", 0.8, false, "cone"});
    segs.push_back({corners[i], corners[(i + 1) % 4], "#aaaaaa", 0.8, false, "cone"});
  }
  return segs;
}

// Greedy word wrap at ", " boundaries: lines of at most `width` characters.
std::vector<std::string> wrap(const std::string& text, size_t width) {
  std::vector<std::string> lines;
  std::string line;
  size_t p = 0;
  while (p < text.size()) {
    size_t q = text.find(", ", p);
    std::string piece = text.substr(p, q == std::string::npos ? std::string::npos : q + 1 - p);
    p = q == std::string::npos ? text.size() : q + 2;
    if (!line.empty() && line.size() + 1 + piece.size() > width) {
      lines.push_back(line);
      line.clear();
    }
    line += (line.empty() ? "" : " ") + piece;
  }
  if (!line.empty()) lines.push_back(line);
  return lines;
}

}  // namespace

std::string scene_svg(const Scenario& s, const std::vector<SceneSnapshot>& snaps,
                      const std::string& title) {
  // Inclined view from behind and above the defender; lateral view across the fencing line.
  const Vec3 line = s.scene.attacker.base.translation() - s.scene.defender.base.translation();
  const Vec3 lateral = Vec3(-line.y(), line.x(), 0.0).normalized();
  const View views[2] = {View::from_direction(Vec3(line.x(), line.y(), 0).normalized() +
                                                  0.6 * lateral - Vec3(0, 0, 1.2),
                                              "inclined view"),
                         View::from_direction(lateral, "lateral view")};
  const int cols = static_cast<int>(snaps.size());
  // A lone snapshot (`engarde draw`) gets larger panels; the canvas is as wide as its columns.
  const double panel = cols == 1 ? 480 : 360, margin = 30;
  const std::vector<std::string> legend =
      wrap("attacker sword blue (estimate dashed light blue), defender sword red, targets purple, "
           "arms grey, camera view cone light grey",
           static_cast<size_t>(cols * panel / 6.4));
  const double top = 34 + 14.0 * legend.size();
  std::ostringstream os;
  const double W = cols * panel, H = top + 2 * panel + 30;
  os << "<svg xmlns='http://www.w3.org/2000/svg' width='" << W << "' height='" << H
     << "' viewBox='0 0 " << W << " " << H << "' font-family='sans-serif'>\n";
  os << "<rect width='100%' height='100%' fill='white'/>\n";
  os << "<text x='" << W / 2 << "' y='22' font-size='16' text-anchor='middle'>" << xml_text(title)
     << "</text>\n";
  for (size_t i = 0; i < legend.size(); ++i)
    os << "<text x='" << W / 2 << "' y='" << 40 + 14 * i
       << "' font-size='11' text-anchor='middle' fill='#444'>" << xml_text(legend[i]) << "</text>\n";
  for (int v = 0; v < 2; ++v) {
    // One scale per row so the columns compare.
    Eigen::AlignedBox2d box;
    std::vector<std::vector<Segment>> all;
    for (const auto& snap : snaps) {
      all.push_back(scene_segments(s, snap));
      for (const auto& g : all.back()) {
        box.extend(views[v].project(g.a));
        box.extend(views[v].project(g.b));
      }
    }
    for (const auto& t : s.scene.targets) box.extend(views[v].project(t));
    const Vec2 size = box.sizes();
    const double scale = (panel - 2 * margin) / std::max(size.x(), size.y());
    // Centred in the panel along the shorter side.
    const Vec2 centring = 0.5 * (Vec2::Constant(panel - 2 * margin) - scale * size);
    for (int cidx = 0; cidx < cols; ++cidx) {
      const double ox = cidx * panel + margin + centring.x(), oy = top + v * panel + margin + centring.y();
      auto X = [&](const Vec3& p) {
        const Vec2 q = (views[v].project(p) - box.min()) * scale;
        return Vec2(ox + q.x(), oy + q.y());
      };
      std::string clip = "p";
      clip += std::to_string(v) + "_" + std::to_string(cidx);
      os << "<clipPath id='" << clip << "'><rect x='" << cidx * panel + 4 << "' y='"
         << top + v * panel + 4 << "' width='" << panel - 8 << "' height='" << panel - 8
         << "'/></clipPath>\n";
      os << "<rect x='" << cidx * panel + 4 << "' y='" << top + v * panel + 4 << "' width='"
         << panel - 8 << "' height='" << panel - 8 << "' fill='none' stroke='#ccc'/>\n";
      os << "<g class='panel' data-row='" << v << "' data-col='" << cidx << "' clip-path='url(#" << clip
         << ")'>\n";
      for (const auto& g : all[cidx]) {
        const Vec2 a = X(g.a), b = X(g.b);
        os << "<line x1='" << a.x() << "' y1='" << a.y() << "' x2='" << b.x() << "' y2='" << b.y()
           << "' stroke='" << g.color << "' stroke-width='" << g.width << "' stroke-linecap='round'"
           << (g.dashed ? " stroke-dasharray='6,4'" : "");
        if (g.cls) os << " class='" << g.cls << "'";
        os << "/>\n";
      }
      for (const auto& t : s.scene.targets) {
        const Vec2 p = X(t);
        os << "<circle cx='" << p.x() << "' cy='" << p.y() << "' r='4' fill='#9b30d9'/>\n";
      }
      os << "</g>\n";
      if (cidx == 0) {
        os << "<text x='" << cidx * panel + 10 << "' y='" << top + v * panel + 20
           << "' font-size='12' fill='#333'>" << views[v].name << "</text>\n";
        // Scale bar: 200 mm at this row's scale.
        const double bx = cidx * panel + 12, by = top + (v + 1) * panel - 14, len = 0.2 * scale;
        os << "<line x1='" << bx << "' y1='" << by << "' x2='" << bx + len << "' y2='" << by
           << "' stroke='black' stroke-width='2'/>\n<text x='" << bx + len + 6 << "' y='" << by + 4
           << "' font-size='11'>200 mm</text>\n";
      }
    }
  }
  for (int cidx = 0; cidx < cols; ++cidx)
    os << "<text x='" << (cidx + 0.5) * panel << "' y='" << H - 10
       << "' font-size='14' text-anchor='middle'>" << xml_text(snaps[cidx].caption) << "</text>\n";
  os << "</svg>\n";
  return os.str();
}

double view_cone_depth(const Scenario& s, const SceneSnapshot& snap) {
  ArmFrames df, af;
  forward_kinematics(s.scene.defender, snap.q_defender, &df);
  forward_kinematics(s.scene.attacker, snap.q_attacker, &af);
  const Pose Gc_inv = s.scene.camera_pose(df).inverse();
  const SwordPoints as = sword_points(s.scene.attacker, af);
  double deepest = 0.0;
  for (const Vec3& p : {as.tip, as.base}) deepest = std::max(deepest, (Gc_inv * p).z());
  if (snap.has_estimate)
    for (const Vec3& p : {snap.estimate_tip, snap.estimate_base}) deepest = std::max(deepest, (Gc_inv * p).z());
  return std::max(deepest + kViewConeMargin_m, kViewConeMinDepth_m);
}

std::vector<std::string> write_scene_svg(const Scenario& s, const std::string& path) {
  const std::string svg = scene_svg(s, {{s.defender_q0, s.attacker_q0, "t = 0 ms (Theta_0)"}},
                                    "Scene " + s.name + " at Theta_0");
  std::ofstream out(path + ".tmp");
  out << svg;
  out.close();
  if (!out) throw std::runtime_error("cannot write " + path);
  std::filesystem::rename(path + ".tmp", path);
  const std::string png = std::filesystem::path(path).replace_extension(".png").string();
  svg_to_png(path, png);
  return {path, png};
}

}  // namespace engarde
