#include "mimu/io/opensense.hpp"

#include <fmt/format.h>

#include <charconv>
#include <cmath>
#include <fstream>
#include <map>
#include <system_error>

#include "mimu/io/recording.hpp"

namespace mimu::io {

namespace {

/// A time in seconds to nanosecond resolution with trailing zeros dropped
/// (0.0455, not the 0.04550000000000001 a shortest-round-trip print of a sum
/// of steps gives): recordings are timed in integer nanoseconds.
std::string sto_time(double t) {
  std::string s = fmt::format("{:.9f}", t);
  while (!s.empty() && s.back() == '0') s.pop_back();
  if (!s.empty() && s.back() == '.') s.pop_back();
  return s == "-0" ? "0" : s;
}

}  // namespace

namespace {

constexpr const char* kSuffix = "_imu";

bool ends_with_suffix(const std::string& s) {
  const std::string suffix = kSuffix;
  return s.size() > suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::size_t start = 0;
  for (;;) {
    const std::size_t at = s.find(sep, start);
    out.push_back(s.substr(start, at == std::string::npos ? std::string::npos : at - start));
    if (at == std::string::npos) return out;
    start = at + 1;
  }
}

/// The whole cell must be one number (no trailing text, no blanks).
bool parse_number(const std::string& cell, double& value) {
  const char* end = cell.data() + cell.size();
  const char* begin = cell.data();
  if (begin != end && *begin == '+') ++begin;  // from_chars takes no leading '+'
  const auto [ptr, ec] = std::from_chars(begin, end, value);
  return ec == std::errc() && ptr == end && begin != end;
}

}  // namespace

void write_opensense_sto(const std::filesystem::path& path, const OrientationTable& table) {
  const std::string file = path.string();
  if (!(table.rate_hz > 0) || !std::isfinite(table.rate_hz))
    throw IoError(fmt::format("{}: DataRate must be finite and > 0, got {}", file, table.rate_hz));
  if (table.names.empty()) throw IoError(fmt::format("{}: no orientation column to write", file));
  if (table.names.size() != table.quats.size())
    throw IoError(fmt::format("{}: {} column names for {} quaternion columns", file,
                              table.names.size(), table.quats.size()));
  for (std::size_t c = 0; c < table.names.size(); ++c) {
    const std::string& name = table.names[c];
    if (name.empty() || name.find_first_of("\t,\r\n=") != std::string::npos)
      throw IoError(
          fmt::format("{}: column name '{}' is empty or holds a tab, comma, '=' or line "
                      "break",
                      file, name));
    if (table.quats[c].size() != table.time_s.size())
      throw IoError(fmt::format("{}: column '{}' has {} samples, time has {}", file, name,
                                table.quats[c].size(), table.time_s.size()));
  }
  fmt::memory_buffer out;
  const auto put = std::back_inserter(out);
  fmt::format_to(
      put, "DataRate={:.6f}\nDataType=Quaternion\nversion=3\nOpenSimVersion=4.5\nendheader\ntime",
      table.rate_hz);
  for (const auto& name : table.names) fmt::format_to(put, "\t{}{}", name, kSuffix);
  fmt::format_to(put, "\n");
  for (std::size_t i = 0; i < table.time_s.size(); ++i) {
    fmt::format_to(put, "{}", sto_time(table.time_s[i]));
    for (const auto& column : table.quats) {
      const auto& q = column[i];
      fmt::format_to(put, "\t{:.16g},{:.16g},{:.16g},{:.16g}", q[0], q[1], q[2], q[3]);
    }
    fmt::format_to(put, "\n");
  }
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) throw IoError(fmt::format("{}: cannot create the file", file));
  f.write(out.data(), static_cast<std::streamsize>(out.size()));
  f.close();
  if (!f) {
    std::error_code ignored;
    std::filesystem::remove(path, ignored);
    throw IoError(fmt::format("{}: write failed", file));
  }
}

OrientationTable read_opensense_sto(const std::filesystem::path& path) {
  const std::string file = path.string();
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(fmt::format("{}: cannot open", file));
  OrientationTable table;
  std::map<std::string, std::string> header;
  std::string line;
  std::size_t line_no = 0;
  auto fail = [&](const std::string& what) {
    return IoError(fmt::format("{}:{}: {}", file, line_no, what));
  };
  auto next_line = [&]() {
    if (!std::getline(in, line)) return false;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    return true;
  };

  bool ended = false;
  while (next_line()) {
    if (line == "endheader") {
      ended = true;
      break;
    }
    const std::size_t eq = line.find('=');
    if (eq == std::string::npos || eq == 0)
      throw fail(fmt::format("expected a key=value header line or endheader, found '{}'", line));
    const std::string key = line.substr(0, eq);
    if (!header.emplace(key, line.substr(eq + 1)).second)
      throw fail(fmt::format("header key '{}' given twice", key));
  }
  if (!ended) throw IoError(fmt::format("{}: no endheader line", file));
  auto it = header.find("DataType");
  if (it == header.end()) throw IoError(fmt::format("{}: header has no DataType line", file));
  if (it->second != "Quaternion")
    throw IoError(fmt::format("{}: DataType is '{}', expected Quaternion", file, it->second));
  it = header.find("DataRate");
  if (it == header.end()) throw IoError(fmt::format("{}: header has no DataRate line", file));
  if (!parse_number(it->second, table.rate_hz) || !(table.rate_hz > 0) ||
      !std::isfinite(table.rate_hz))
    throw IoError(fmt::format("{}: DataRate '{}' is not a number > 0", file, it->second));

  if (!next_line()) throw IoError(fmt::format("{}: no column line after endheader", file));
  const auto labels = split(line, '\t');
  if (labels.front() != "time")
    throw fail(fmt::format("first column is '{}', expected time", labels.front()));
  if (labels.size() < 2) throw fail("no orientation column after time");
  for (std::size_t c = 1; c < labels.size(); ++c) {
    if (!ends_with_suffix(labels[c]))
      throw fail(fmt::format("column '{}' does not end in {}", labels[c], kSuffix));
    table.names.push_back(labels[c].substr(0, labels[c].size() - std::string(kSuffix).size()));
  }
  table.quats.resize(table.names.size());

  while (next_line()) {
    if (line.empty()) {
      // Only trailing blank lines may follow the data.
      while (next_line())
        if (!line.empty()) throw fail("data after a blank line");
      break;
    }
    const auto cells = split(line, '\t');
    if (cells.size() != labels.size())
      throw fail(fmt::format("expected {} cells as in the column line, found {}", labels.size(),
                             cells.size()));
    double t = 0;
    if (!parse_number(cells[0], t) || !std::isfinite(t))
      throw fail(fmt::format("column 'time': '{}' is not a number", cells[0]));
    if (!table.time_s.empty() && !(t > table.time_s.back()))
      throw fail(
          fmt::format("time {} does not increase (previous {})", cells[0], table.time_s.back()));
    table.time_s.push_back(t);
    for (std::size_t c = 1; c < cells.size(); ++c) {
      const auto comps = split(cells[c], ',');
      if (comps.size() != 4)
        throw fail(fmt::format("column '{}': expected w,x,y,z, found '{}'", labels[c], cells[c]));
      math::Quat<double> q;
      for (int k = 0; k < 4; ++k)
        if (!parse_number(comps[static_cast<std::size_t>(k)], q[k]))
          throw fail(fmt::format("column '{}': '{}' is not a number", labels[c],
                                 comps[static_cast<std::size_t>(k)]));
      table.quats[c - 1].push_back(q);
    }
  }
  if (table.time_s.empty()) throw IoError(fmt::format("{}: no data row", file));
  return table;
}

}  // namespace mimu::io
