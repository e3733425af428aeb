// `mimu params`: every filter parameter with its default, allowed values, unit
// and meaning, printed from the parameter tables (fusion/params_table.hpp),
// the same rows that read and write parameter files. --markdown gives
// docs/params.md, --python-stub the TypedDicts of python/mimu/_mimu.pyi (CTest
// `params_doc` checks both against the tables).
#include <fmt/format.h>

#include <iostream>
#include <memory>
#include <string>

#include "commands.hpp"
#include "mimu/fusion/registry.hpp"

namespace mimu::cli {
namespace {

struct ParamsArgs {
  std::string table;  // empty: every table
  bool json = false;
  bool markdown = false;
  bool python_stub = false;
};

std::string default_text(const nlohmann::json& v) {
  if (v.is_boolean()) return v.get<bool>() ? "true" : "false";
  if (v.is_number_integer()) return std::to_string(v.get<long long>());
  return fmt::format("{:.10g}", v.get<double>());
}

std::string type_name_for_python(const std::string& type) {
  if (type == "bool") return "bool";
  if (type == "int") return "int";
  return "float";
}

/// "robust" -> "RobustParams", "gyro_bias" -> "GyroBiasParams".
std::string stub_class_name(const std::string& table) {
  std::string out;
  bool upper = true;
  for (char c : table) {
    if (c == '_') {
      upper = true;
      continue;
    }
    out += upper ? static_cast<char>(std::toupper(static_cast<unsigned char>(c))) : c;
    upper = false;
  }
  return out + "Params";
}

void print_table(const std::string& name, const nlohmann::json& rows) {
  std::size_t width = 4;
  for (const auto& r : rows) width = std::max(width, r["name"].get<std::string>().size());
  fmt::print("{}\n", name);
  for (const auto& r : rows) {
    const std::string unit = r["unit"].get<std::string>();
    const std::string bound = r["bound"].get<std::string>();
    fmt::print("  {:<{}}  {:>12} {:<14} {:<4}  {}\n", r["name"].get<std::string>(), width,
               default_text(r["default"]), unit, bound == "any" ? "" : bound,
               r["doc"].get<std::string>());
  }
}

/// A table cell: a '|' of the text (| |a| - g |) must not end the cell.
std::string cell(const std::string& text) {
  std::string out;
  for (char c : text) {
    if (c == '|') out += '\\';
    out += c;
  }
  return out;
}

void print_markdown(const std::string& name, const nlohmann::json& rows) {
  fmt::print("## {}\n\n| field | default | unit | allowed | meaning |\n|---|---:|---|---|---|\n",
             name);
  for (const auto& r : rows)
    fmt::print("| `{}` | {} | {} | {} | {} |\n", r["name"].get<std::string>(),
               default_text(r["default"]), r["unit"].get<std::string>(),
               r["bound"].get<std::string>(), cell(r["doc"].get<std::string>()));
  fmt::print("\n");
}

/// One TypedDict per table (total=False: a parameter file may hold any
/// subset). An adaptive variance is a nested TypedDict of its three numbers.
void print_python_stub(const std::string& name, const nlohmann::json& rows) {
  const std::string cls = stub_class_name(name);
  fmt::print("{} = TypedDict(\n    \"{}\",\n    {{\n", cls, cls);
  std::string last_group;
  for (const auto& r : rows) {
    const std::string field = r["name"].get<std::string>();
    const auto dot = field.find('.');
    if (dot != std::string::npos) {
      const std::string group = field.substr(0, dot);
      if (group != last_group) fmt::print("        \"{}\": AdaptiveVarianceParams,\n", group);
      last_group = group;
      continue;
    }
    fmt::print("        \"{}\": {},\n", field, type_name_for_python(r["type"].get<std::string>()));
  }
  fmt::print("    }},\n    total=False,\n)\n");
}

void run_params(const ParamsArgs& a) {
  const auto& names =
      a.table.empty() ? fusion::params_table_names() : std::vector<std::string>{a.table};
  if (a.json) {
    nlohmann::json all = nlohmann::json::object();
    for (const auto& n : names) all[n] = fusion::describe_params(n);
    std::cout << all.dump(2) << "\n";
    return;
  }
  if (a.python_stub) {
    // The adaptive variance's fields, from the rows of its first use (EKF#2's
    // "q.variance", ...), not written here a second time.
    std::string fields, group;
    for (const auto& r : fusion::describe_params("ekf2")) {
      const std::string field = r["name"].get<std::string>();
      const auto dot = field.find('.');
      if (dot == std::string::npos) continue;
      if (group.empty()) group = field.substr(0, dot);
      if (field.compare(0, dot, group) != 0) break;
      fields += fmt::format("{}\"{}\": {}", fields.empty() ? "" : ", ", field.substr(dot + 1),
                            type_name_for_python(r["type"].get<std::string>()));
    }
    fmt::print(
        "AdaptiveVarianceParams = TypedDict(\n    \"AdaptiveVarianceParams\",\n    {{{}}},\n"
        "    total=False,\n)\n",
        fields);
  }
  for (const auto& n : names) {
    const nlohmann::json rows = fusion::describe_params(n);
    if (a.markdown)
      print_markdown(n, rows);
    else if (a.python_stub)
      print_python_stub(n, rows);
    else
      print_table(n, rows);
  }
}

}  // namespace

void add_params_command(CLI::App& app) {
  auto args = std::make_shared<ParamsArgs>();
  auto* cmd = app.add_subcommand(
      "params",
      "Every filter parameter: default, unit, allowed values and meaning (from the parameter "
      "tables that read and write parameter files)");
  cmd->add_option("table", args->table,
                  "One table: robust, ekf2, ekf1, madgwick, mahony, gyro_bias")
      ->check(CLI::IsMember(fusion::params_table_names()));
  auto* fmt_json = cmd->add_flag("--json", args->json, "The rows as JSON");
  auto* fmt_md = cmd->add_flag("--markdown", args->markdown, "Markdown tables (docs/params.md)");
  auto* fmt_py =
      cmd->add_flag("--python-stub", args->python_stub, "TypedDicts for python/mimu/_mimu.pyi");
  fmt_json->excludes(fmt_md)->excludes(fmt_py);
  fmt_md->excludes(fmt_py);
  cmd->callback([args] { run_params(*args); });
}

}  // namespace mimu::cli
