#include "engarde/viz/gnuplot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "engarde/simulation/metrics.hpp"

namespace engarde::plot {
namespace {

// A path for /bin/sh, in single quotes.
std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

std::string read_all(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

std::string gnuplot_program() {
  const char* env = std::getenv("ENGARDE_GNUPLOT");
  return env && *env ? env : "gnuplot";
}

bool gnuplot_available() {
  static const bool ok =
      std::system((shell_quote(gnuplot_program()) + " --version >/dev/null 2>&1").c_str()) == 0;
  return ok;
}

std::string number(double v, int precision) {
  if (!std::isfinite(v)) return "NaN";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", precision, v);
  return buf;
}

std::string quote(const std::string& text) {
  std::string out = "\"";
  for (char c : text) {
    if (c == '"' || c == '\\') out += '\\';
    if (c == '\n') {
      out += "\\n";
      continue;
    }
    out += c;
  }
  return out + "\"";
}

std::string script(const Figure& f) {
  std::ostringstream os;
  os << "# " << f.name << ": written by engarde (docs/figures.md). Re-render with\n"
     << "#   cd <this folder> && gnuplot " << f.name << ".gp\n"
     << "set encoding utf8\n";
  for (const auto& d : f.data) {
    os << "$" << d.name << " << EOD\n" << d.text;
    if (!d.text.empty() && d.text.back() != '\n') os << "\n";
    os << "EOD\n";
  }
  // The body runs once per format; `reset` leaves the terminal and output alone.
  os << "do for [fmt in \"svg png\"] {\n"
     << "  if (fmt eq \"svg\") {\n"
     << "    set terminal svg size " << f.width_px << "," << f.height_px
     << " dynamic noenhanced font 'DejaVu Sans,12' background rgb 'white'\n"
     << "    set output '../" << f.name << ".svg'\n"
     << "  } else {\n"
     << "    set terminal pngcairo size " << f.width_px << "," << f.height_px
     << " noenhanced font 'DejaVu Sans,11' background rgb 'white'\n"
     << "    set output '../" << f.name << ".png'\n"
     << "  }\n"
     << "  reset\n"
     << f.body << "\n"
     << "  set output\n"
     << "}\n";
  return os.str();
}

void render(const Figure& f, const std::string& dir) {
  if (!gnuplot_available())
    throw FigureError("cannot draw " + f.name + ": gnuplot not found (install it with `apt-get install gnuplot-nox`, "
                      "or set ENGARDE_GNUPLOT to its path)");
  const std::string src = dir + "/src";
  std::filesystem::create_directories(src);
  const std::string gp = src + "/" + f.name + ".gp";
  {
    std::ofstream out(gp);
    out << script(f);
    if (!out) throw FigureError("cannot write " + gp);
  }
  const std::string log = src + "/" + f.name + ".log";
  const std::string cmd = "cd " + shell_quote(src) + " && " + shell_quote(gnuplot_program()) + " " +
                          shell_quote(f.name + ".gp") + " >" + shell_quote(f.name + ".log") + " 2>&1";
  const int rc = std::system(cmd.c_str());
  const std::string messages = read_all(log);
  if (rc != 0) throw FigureError("gnuplot failed on " + gp + ":\n" + messages);
  std::filesystem::remove(log);
  for (const char* ext : {".svg", ".png"}) {
    const std::string out = dir + "/" + f.name + ext;
    if (!std::filesystem::exists(out) || std::filesystem::file_size(out) == 0)
      throw FigureError("gnuplot wrote no " + out + ":\n" + messages);
  }
}

BoxStats box_stats(std::vector<double> v) {
  BoxStats b;
  b.n = static_cast<int>(v.size());
  if (v.empty()) return b;
  std::sort(v.begin(), v.end());
  b.q1 = percentile(v, 25);
  b.median = percentile(v, 50);
  b.q3 = percentile(v, 75);
  const double iqr = b.q3 - b.q1, lo = b.q1 - 1.5 * iqr, hi = b.q3 + 1.5 * iqr;
  b.whisker_low = b.q1;
  b.whisker_high = b.q3;
  for (double x : v) {
    if (x < lo || x > hi) {
      b.outliers.push_back(x);
      continue;
    }
    b.whisker_low = std::min(b.whisker_low, x);
    b.whisker_high = std::max(b.whisker_high, x);
  }
  return b;
}

}  // namespace engarde::plot
