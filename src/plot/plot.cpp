#include "mimu/plot/plot.hpp"

#include <fmt/format.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "mimu/io/file_format.hpp"

namespace mimu::plot {

namespace {

/// gnuplot string literal: single quotes, with embedded quotes doubled.
std::string quoted(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("''") : std::string(1, c);
  return out + "'";
}

/// Text for titles, labels and key entries: gnuplot's enhanced mode reads
/// '_' as a subscript, which would garble trial and file names.
std::string text(const std::string& s) {
  std::string escaped;
  for (char c : s) escaped += c == '_' ? std::string("\\_") : std::string(1, c);
  return (quoted)(escaped);  // parenthesised: not std::quoted by ADL
}

std::string series_data(const Series& s, std::size_t index) {
  std::string out = fmt::format("$d{} << EOD\n", index);
  for (std::size_t i = 0; i < s.x.size(); ++i) {
    if (std::isfinite(s.x[i]) && std::isfinite(s.y[i]))
      out += fmt::format("{:.9g} {:.9g}\n", s.x[i], s.y[i]);
    else
      out += "\n";  // a blank line breaks the line: gaps stay gaps
  }
  return out + "EOD\n";
}

/// Shaded spans as rectangles behind the series, and one key entry per
/// distinct label (keyentry, gnuplot >= 5.2.6).
std::string span_objects(const Panel& p, std::string& key_entries) {
  std::string s;
  std::vector<std::string> labelled;
  int id = 100;  // ids below 100 are left to the inset backgrounds
  for (const Span& sp : p.spans) {
    s += fmt::format(
        "set object {} rect from {:.9g}, graph 0 to {:.9g}, graph 1 fc rgb {} fs solid 0.55 "
        "noborder behind\n",
        id++, sp.x0, sp.x1, quoted(sp.color));
    if (!sp.label.empty() &&
        std::find(labelled.begin(), labelled.end(), sp.label) == labelled.end()) {
      labelled.push_back(sp.label);
      key_entries += fmt::format(", keyentry with boxes fc rgb {} fs solid 0.55 title {}",
                                 quoted(sp.color), text(sp.label));
    }
  }
  return s;
}

/// Axes, labels, spans and the plot command of one panel; `index` counts
/// the data blocks in the order series_data wrote them.
std::string panel_commands(const Panel& p, std::size_t& index) {
  std::string s;
  s += "set title " + text(p.title) + "\n";
  s += "set xlabel " + text(p.xlabel) + "\nset ylabel " + text(p.ylabel) + "\n";
  s += p.log_x ? "set logscale x\nset format x '10^{%L}'\n"
               : "unset logscale x\nset format x '%g'\n";
  s += p.log_y ? "set logscale y\nset format y '10^{%L}'\n"
               : "unset logscale y\nset format y '%g'\n";
  s += p.x_min < p.x_max ? fmt::format("set xrange [{:.9g}:{:.9g}]\n", p.x_min, p.x_max)
                         : "set autoscale x\n";
  s += p.y_min < p.y_max ? fmt::format("set yrange [{:.9g}:{:.9g}]\n", p.y_min, p.y_max)
                         : "set autoscale y\n";
  if (p.x_tics.empty()) {
    s += "set xtics autofreq\n";
  } else {
    std::string tics;
    for (const auto& [x, label] : p.x_tics)
      tics += fmt::format("{}{} {:.9g}", tics.empty() ? "" : ", ", text(label), x);
    s += "set xtics (" + tics + ")\n";
  }
  std::string key_entries;
  s += span_objects(p, key_entries);
  std::string plot_cmd = "plot ";
  for (std::size_t k = 0; k < p.series.size(); ++k, ++index) {
    const Series& se = p.series[k];
    std::string spec = fmt::format("$d{} using 1:2 with {} lw {}", index, se.style, se.line_width);
    if (!se.color.empty()) spec += " lc rgb " + quoted(se.color);
    if (se.dashed) spec += " dt 2";
    spec += " title " + text(se.label);
    plot_cmd += (k ? ", " : "") + spec;
  }
  if (p.series.empty()) plot_cmd += "NaN notitle";
  s += plot_cmd + key_entries + "\n";
  if (!p.spans.empty()) s += "unset object\n";
  return s;
}

/// The plot area of every panel spans the same screen columns, whatever the
/// width of its tic labels or key: stacked panels line up (the key sits in the
/// right margin).
constexpr const char* kPanelMargins = "set lmargin at screen 0.075\nset rmargin at screen 0.72\n";

bool has_insets(const Figure& fig) {
  for (const auto& p : fig.panels)
    if (!p.insets.empty()) return true;
  return false;
}

/// Panels stacked by hand (set origin/size), so that each panel's insets can
/// be placed inside it; a white box under each inset hides the panel there.
std::string manual_layout(const Figure& fig, std::size_t& index) {
  std::string s = "set multiplot title " + text(fig.title) + "\n";
  const double top = fig.title.empty() ? 1.0 : 0.96;
  const double h = top / static_cast<double>(std::max<std::size_t>(fig.panels.size(), 1));
  for (std::size_t i = 0; i < fig.panels.size(); ++i) {
    const Panel& p = fig.panels[i];
    const double oy = top - static_cast<double>(i + 1) * h;
    s += fmt::format("set origin 0,{:.6f}\nset size 1,{:.6f}\n", oy, h);
    s += panel_commands(p, index);
    for (const Panel& in : p.insets) {
      const double x0 = in.inset_box[0], y0 = oy + in.inset_box[1] * h;
      const double w = in.inset_box[2], ih = in.inset_box[3] * h;
      s += fmt::format("set origin {:.6f},{:.6f}\nset size {:.6f},{:.6f}\n", x0, y0, w, ih);
      s += fmt::format(
          "set object 1 rect from screen {:.6f},{:.6f} to screen {:.6f},{:.6f} fc rgb '#ffffff' "
          "fs solid 1.0 border lc rgb '#999999' behind\n",
          x0, y0, x0 + w, y0 + ih);
      s += "set key off\nset tics font ',8'\nset title font ',9' offset 0,-0.6\n"
           "set lmargin 7\nset rmargin 2\nset tmargin 1.6\nset bmargin 1.4\n";
      Panel bare = in;
      bare.insets.clear();
      s += panel_commands(bare, index);
      s += "unset object 1\nset key on\nset tics font ',10'\nset title font ',10' offset 0,0\n"
           "unset tmargin\nunset bmargin\n" +
           std::string(kPanelMargins);
    }
  }
  return s + "unset multiplot\n";
}

std::string script(const Figure& fig, const std::string& path, bool png) {
  const int height =
      fig.panel_height * static_cast<int>(std::max<std::size_t>(fig.panels.size(), 1));
  std::string s;
  if (png)
    s += fmt::format("set terminal pngcairo size {},{} enhanced font 'Sans,10'\n", fig.width,
                     height);
  else
    s += fmt::format("set terminal svg size {},{} enhanced font 'Sans,10' background '#ffffff'\n",
                     fig.width, height);
  s += "set output " + quoted(path) + "\n";
  std::size_t index = 0;
  for (const auto& p : fig.panels) {
    for (const auto& se : p.series) s += series_data(se, index++);
    for (const auto& in : p.insets)
      for (const auto& se : in.series) s += series_data(se, index++);
  }
  s += "set grid\nset key outside right top\n";
  s += kPanelMargins;
  index = 0;
  if (has_insets(fig)) return s + manual_layout(fig, index);
  const bool multi = fig.panels.size() > 1 || !fig.title.empty();
  if (multi)
    s += fmt::format("set multiplot layout {},1 title {}\n",
                     std::max<std::size_t>(fig.panels.size(), 1), text(fig.title));
  for (const auto& p : fig.panels) s += panel_commands(p, index);
  if (multi) s += "unset multiplot\n";
  return s;
}

}  // namespace

bool plotting_available() {
  return std::system("gnuplot --version > /dev/null 2>&1") == 0;
}

void write_figure(const Figure& fig, const std::string& path) {
  const std::string ext = io::lower_extension(path);
  if (ext != ".png" && ext != ".svg")
    throw PlotError(fmt::format("{}: a figure is written as .png or .svg", path));
  auto check = [&path](const Panel& p) {
    for (const auto& s : p.series)
      if (s.x.size() != s.y.size())
        throw PlotError(fmt::format("{}: series '{}' has {} x and {} y values", path, s.label,
                                    s.x.size(), s.y.size()));
  };
  for (const auto& p : fig.panels) {
    check(p);
    for (const auto& in : p.insets) check(in);
  }
  const auto parent = std::filesystem::path(path).parent_path();
  if (!parent.empty() && !std::filesystem::is_directory(parent))
    throw PlotError(fmt::format("{}: folder {} does not exist", path, parent.string()));
  std::FILE* pipe = popen("gnuplot 2>&1 > /dev/null", "w");
  if (!pipe) throw PlotError(fmt::format("{}: cannot start gnuplot", path));
  const std::string text = script(fig, path, ext == ".png");
  std::fwrite(text.data(), 1, text.size(), pipe);
  const int status = pclose(pipe);
  if (status != 0 || !std::filesystem::exists(path))
    throw PlotError(fmt::format(
        "{}: gnuplot failed (exit status {}); is gnuplot-nox installed (scripts/install-deps.sh)?",
        path, WIFEXITED(status) ? WEXITSTATUS(status) : status));
}

}  // namespace mimu::plot
