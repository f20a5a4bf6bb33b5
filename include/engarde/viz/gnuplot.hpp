#pragma once
/// @file gnuplot.hpp
/// @brief Plots through gnuplot (docs/figures.md says why gnuplot). A Figure is one
/// self-contained gnuplot script: its data as inline datablocks and a body of gnuplot commands.
/// `render` writes it to DIR/src/NAME.gp and runs gnuplot there, which writes DIR/NAME.svg and
/// DIR/NAME.png; the script stays beside the figures so a reader can restyle and re-run it
/// (`cd DIR/src && gnuplot NAME.gp`).
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace engarde::plot {

/// @brief A figure could not be drawn (gnuplot missing or failing); the message says why.
class FigureError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// @brief Inline data: `name` without the `$`, `text` whitespace-separated columns, one row a
/// line; a blank line separates curves, two blank lines separate gnuplot "index" blocks.
struct Datablock {
  std::string name;
  std::string text;
};

struct Figure {
  Figure() = default;
  /// @brief A figure named `name_` (its file stem), `width` x `height` px, without data or body.
  Figure(std::string name_, int width, int height)
      : name(std::move(name_)), width_px(width), height_px(height) {}

  std::string name;                 ///< file stem, e.g. "camera_view"
  int width_px = 1000, height_px = 700;
  std::vector<Datablock> data;
  std::string body;                 ///< gnuplot commands run once per output format
};

/// @brief The gnuplot program: $ENGARDE_GNUPLOT, else "gnuplot" on the PATH.
std::string gnuplot_program();
/// @brief Whether gnuplot can be run (checked once per process).
bool gnuplot_available();

/// @brief The whole script of `f`: datablocks, then the body once for SVG and once for PNG.
std::string script(const Figure& f);
/// @brief Write DIR/src/NAME.gp and run it; throws FigureError with gnuplot's messages on failure.
void render(const Figure& f, const std::string& dir);

/// @brief A gnuplot double-quoted string literal of `text` (quotes and backslashes escaped).
std::string quote(const std::string& text);

/// @brief `v` for a script or a datablock: printf's %g with `precision` significant digits, or
/// NaN (gnuplot's missing value) when it is not finite.
std::string number(double v, int precision = 6);

/// @brief Tukey box-plot statistics: quartiles by linear interpolation, whiskers to the furthest
/// sample within 1.5 IQR of the box, the rest as outliers. All zero (n = 0) for an empty sample.
struct BoxStats {
  int n = 0;
  double q1 = 0.0, median = 0.0, q3 = 0.0;
  double whisker_low = 0.0, whisker_high = 0.0;
  std::vector<double> outliers;
};
BoxStats box_stats(std::vector<double> v);

}  // namespace engarde::plot
