// Line plots as PNG or SVG, drawn by gnuplot (Debian's gnuplot-nox): the
// figures of `mimu experiment`, `mimu allan`, `mimu demo` and `mimu plot`.
#pragma once

#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace mimu::plot {

/// Raised when a figure cannot be drawn: gnuplot missing or failing, a bad
/// output path, or series of unequal length. what() names the output file.
class PlotError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct Series {
  std::string label;
  std::vector<double> x, y;     // same length; NaN y values leave a gap
  std::string style = "lines";  // gnuplot style: lines, points, linespoints, steps, boxes
  int line_width = 2;
  std::string color;  // empty: gnuplot's palette; else e.g. "#1f77b4"
  bool dashed = false;
};

/// A shaded x interval behind a panel's series (e.g. a disturbance phase).
/// Spans with the same label share one key entry.
struct Span {
  double x0 = 0, x1 = 0;
  std::string label;              // empty: no key entry
  std::string color = "#f4c7c3";  // fill colour
};

/// One panel: axes, labels and its series.
struct Panel {
  std::string title, xlabel, ylabel;
  bool log_x = false, log_y = false;
  std::vector<Series> series;
  // Fixed axis ranges; equal bounds (the default) mean automatic.
  double x_min = 0, x_max = 0, y_min = 0, y_max = 0;
  std::vector<Span> spans;
  /// Named x positions (a categorical axis, e.g. movement classes); empty:
  /// numeric tics.
  std::vector<std::pair<double, std::string>> x_tics;
  /// Small panels drawn on top of this one (as the error insets of the
  /// paper's Figs. 10-12), placed by inset_box; insets of insets are ignored.
  std::vector<Panel> insets;
  /// For an inset: left, bottom, width, height as fractions of the parent
  /// panel's area.
  double inset_box[4] = {0.60, 0.55, 0.30, 0.38};
};

/// A figure of panels stacked vertically (one column). Every panel's plot
/// area spans the same horizontal extent (fixed left and right margins, the
/// key in the right margin), so that stacked panels line up.
struct Figure {
  std::string title;
  std::vector<Panel> panels;
  int width = 1100;        // pixels
  int panel_height = 380;  // pixels per panel
};

/// Writes `fig` to `path`: .png (cairo) or .svg, by extension.
void write_figure(const Figure& fig, const std::string& path);

/// Whether gnuplot can be run here (the figures need it; the numbers do not).
bool plotting_available();

}  // namespace mimu::plot
