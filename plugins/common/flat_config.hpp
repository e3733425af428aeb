// The plugins' view of their JSON configuration: a flat object of numbers,
// e.g. {"window_s": 2, "f_min_hz": 3}. Plugins include only plugin_abi.h from
// the hub, so they carry this small reader instead of a JSON library; it
// reports an unknown key or a value that is not a number, so a typo in a
// client's config is an error instead of a silently ignored setting.
#pragma once

#include <cctype>
#include <cstdlib>
#include <initializer_list>
#include <map>
#include <string>

namespace mimu_plugin {

/// Parses `json` into key -> number. Returns false with a message in `error`
/// for anything but a flat object of numbers (and true/false, read as 1/0),
/// or for a key not in `known`.
inline bool parse_flat_config(const char* json, std::initializer_list<const char*> known,
                              std::map<std::string, double>& out, std::string& error) {
  const char* p = json;
  auto skip = [&] {
    while (*p != '\0' && std::isspace(static_cast<unsigned char>(*p))) ++p;
  };
  skip();
  if (*p != '{') {
    error = "config: expected a JSON object";
    return false;
  }
  ++p;
  skip();
  if (*p == '}') return true;
  while (true) {
    skip();
    if (*p != '"') {
      error = "config: expected a quoted key";
      return false;
    }
    const char* k0 = ++p;
    while (*p != '\0' && *p != '"') ++p;
    if (*p != '"') {
      error = "config: unterminated key";
      return false;
    }
    const std::string key(k0, p);
    ++p;
    skip();
    if (*p != ':') {
      error = "config: expected ':' after key '" + key + "'";
      return false;
    }
    ++p;
    skip();
    bool ok_key = false;
    for (const char* k : known) ok_key = ok_key || key == k;
    if (!ok_key) {
      error = "config: unknown key '" + key + "'";
      return false;
    }
    double value = 0.0;
    if (std::string(p, 4) == "true") {
      value = 1.0;
      p += 4;
    } else if (std::string(p, 5) == "false") {
      value = 0.0;
      p += 5;
    } else {
      char* end = nullptr;
      value = std::strtod(p, &end);
      if (end == p) {
        error = "config: key '" + key + "': expected a number";
        return false;
      }
      p = end;
    }
    out[key] = value;
    skip();
    if (*p == ',') {
      ++p;
      continue;
    }
    if (*p == '}') return true;
    error = "config: expected ',' or '}' after key '" + key + "'";
    return false;
  }
}

inline double get(const std::map<std::string, double>& m, const char* key, double fallback) {
  const auto it = m.find(key);
  return it == m.end() ? fallback : it->second;
}

/// Copies `msg` into the hub's error buffer, always NUL-terminated.
inline void set_error(char* err, std::size_t size, const std::string& msg) {
  if (err == nullptr || size == 0) return;
  const std::size_t n = msg.size() < size - 1 ? msg.size() : size - 1;
  msg.copy(err, n);
  err[n] = '\0';
}

}  // namespace mimu_plugin
