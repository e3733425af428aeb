#include "mimu/plot/plot.hpp"

#include <fmt/format.h>
#include <sys/wait.h>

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
  for (const auto& p : fig.panels)
    for (const auto& se : p.series) s += series_data(se, index++);
  s += "set grid\nset key outside right top\n";
  if (fig.panels.size() > 1 || !fig.title.empty())
    s += fmt::format("set multiplot layout {},1 title {}\n",
                     std::max<std::size_t>(fig.panels.size(), 1), quoted(fig.title));
  index = 0;
  for (const auto& p : fig.panels) {
    s += "set title " + quoted(p.title) + "\n";
    s += "set xlabel " + quoted(p.xlabel) + "\nset ylabel " + quoted(p.ylabel) + "\n";
    s += p.log_x ? "set logscale x\nset format x '10^{%L}'\n"
                 : "unset logscale x\nset format x '%g'\n";
    s += p.log_y ? "set logscale y\nset format y '10^{%L}'\n"
                 : "unset logscale y\nset format y '%g'\n";
    s += p.x_min < p.x_max ? fmt::format("set xrange [{:.9g}:{:.9g}]\n", p.x_min, p.x_max)
                           : "set autoscale x\n";
    s += p.y_min < p.y_max ? fmt::format("set yrange [{:.9g}:{:.9g}]\n", p.y_min, p.y_max)
                           : "set autoscale y\n";
    std::string plot_cmd = "plot ";
    for (std::size_t k = 0; k < p.series.size(); ++k, ++index) {
      const Series& se = p.series[k];
      std::string spec =
          fmt::format("$d{} using 1:2 with {} lw {}", index, se.style, se.line_width);
      if (!se.color.empty()) spec += " lc rgb " + quoted(se.color);
      if (se.dashed) spec += " dt 2";
      spec += " title " + quoted(se.label);
      plot_cmd += (k ? ", " : "") + spec;
    }
    if (p.series.empty()) plot_cmd += "NaN notitle";
    s += plot_cmd + "\n";
  }
  if (fig.panels.size() > 1 || !fig.title.empty()) s += "unset multiplot\n";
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
  for (const auto& p : fig.panels)
    for (const auto& s : p.series)
      if (s.x.size() != s.y.size())
        throw PlotError(fmt::format("{}: series '{}' has {} x and {} y values", path, s.label,
                                    s.x.size(), s.y.size()));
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
