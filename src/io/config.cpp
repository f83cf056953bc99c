// Parsing: TOML merged with `base` chains, --set assignments, each value checked against the schema
// (config_schema.cpp) with one-line messages naming the source, key, value and a fix (config_text.cpp,
// config_suggest.cpp), and the resolved TOML/JSON writers.
#include "io/config.h"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "io/config_detail.h"
#include "io/fs.h"

namespace msol::io {
using namespace detail;
namespace {

std::string where_of(const toml::node& node, const std::string& fallback) {
  const auto& src = node.source();
  if (src.begin.line == 0) return fallback;
  return fmt::format("{}:{}:{}", src.path ? *src.path : fallback, src.begin.line, src.begin.column);
}

std::optional<Value> scalar_of(const toml::node& node) {
  if (const auto* b = node.as_boolean()) return Value(b->get());
  if (const auto* i = node.as_integer()) return Value(int64_t(i->get()));
  if (const auto* f = node.as_floating_point()) return Value(f->get());
  if (const auto* s = node.as_string()) return Value(s->get());
  return std::nullopt;
}

// Appends a TOML node as text for a message, stopping once it is long enough to be cut.
void append_node(const toml::node& node, std::string& out) {
  if (out.size() > kMaxShownChars) return;
  if (const auto* array = node.as_array()) {
    out += "[";
    for (size_t i = 0; i < array->size() && out.size() <= kMaxShownChars; ++i) {
      if (i > 0) out += ", ";
      append_node(*array->get(i), out);
    }
    out += "]";
  } else if (node.is_table()) {
    out += "{...}";
  } else if (const auto scalar = scalar_of(node)) {
    out += format_value(*scalar);
  } else {
    std::ostringstream os;
    node.visit([&os](const auto& n) { os << n; });  // dates and times, in TOML's own spelling
    out += os.str();
  }
}

// A TOML node as text for a message (used for dates, arrays and tables, which no key accepts).
std::string shown_node(const toml::node& node) {
  std::string text;
  append_node(node, text);
  std::replace_if(
      text.begin(), text.end(), [](char c) { return c == '\n' || c == '\r'; }, ' ');
  if (text.size() > kMaxShownChars) text = text.substr(0, kMaxShownChars) + "...";
  return text;
}

std::string kind_of_node(const toml::node& node) {
  switch (node.type()) {
    case toml::node_type::table: return "a table";
    case toml::node_type::array: return "an array";
    case toml::node_type::date: return "a date";
    case toml::node_type::time: return "a time";
    case toml::node_type::date_time: return "a date-time";
    default: return "an unsupported value";
  }
}

// Command-line text read as one TOML value: a scalar, or a description of an array/table/date, or neither
// (a bare word, which the caller takes as a string).
struct TomlText {
  std::optional<Value> scalar;
  std::string non_scalar;  // e.g. "[1, 2]: an array"
};

TomlText parse_toml_value(const std::string& text) {
  TomlText out;
  const std::string line = "v = " + text;
  if (find_unsafe_non_ascii(line)) return out;
  try {
    const toml::table t = toml::parse(line);
    const toml::node* node = t.get("v");
    if (t.size() != 1 || node == nullptr) return out;  // the text held more than one value, e.g. a line break
    out.scalar = scalar_of(*node);
    if (!out.scalar) out.non_scalar = fmt::format("{}: {}", shown_node(*node), kind_of_node(*node));
  } catch (const toml::parse_error&) {
  }
  return out;
}

}  // namespace

// The files being merged, outermost first, to detect a base chain that loops.
struct Config::MergeContext {
  std::vector<std::string> canonical;
  std::vector<std::string> shown;
};

Config::Config(const ConfigSchema& schema) : schema_(std::make_shared<const ConfigSchema>(schema)) {
  for (const auto& k : schema_->keys()) values_.push_back(k.default_value);
}

void Config::merge_file(const std::string& path) {
  std::vector<Value> staged = values_;
  MergeContext context;
  merge_path(path, "", staged, context);
  values_ = std::move(staged);
}

void Config::merge_string(std::string_view toml, const std::string& source_name) {
  std::vector<Value> staged = values_;
  MergeContext context;
  merge_text(toml, source_name, staged, context);
  values_ = std::move(staged);
}

void Config::merge_path(const std::string& path, const std::string& included_from, std::vector<Value>& values,
                        MergeContext& context) const {
  const std::string prefix = included_from.empty() ? "" : included_from + ": base: ";
  std::error_code ec;
  std::string canonical = std::filesystem::weakly_canonical(path, ec).string();
  if (ec) canonical = path;
  if (std::find(context.canonical.begin(), context.canonical.end(), canonical) != context.canonical.end()) {
    std::vector<std::string> chain = context.shown;
    chain.push_back(path);
    fail(fmt::format("{}base '{}' forms a cycle: {}; remove one of the base lines", prefix, path,
                     join(chain, " -> ", chain.size())));
  }
  if (context.canonical.size() >= kMaxBaseDepth)
    fail(fmt::format("{}base chain deeper than {} files at '{}'", prefix, kMaxBaseDepth, path));
  std::string text;
  try {
    text = read_file(path, "config file", kMaxConfigFileBytes);
  } catch (const IoError& e) {
    fail(prefix + e.what());
  }
  context.canonical.push_back(canonical);
  context.shown.push_back(path);
  merge_text(text, path, values, context);
  context.canonical.pop_back();
  context.shown.pop_back();
}

void Config::merge_text(std::string_view toml_text, const std::string& source_name, std::vector<Value>& values,
                        MergeContext& context) const {
  if (const auto problem = find_unsafe_non_ascii(toml_text))
    fail(fmt::format("{}:{}: TOML syntax error: {}", source_name, position_of(toml_text, problem->offset),
                     problem->what));
  toml::table root;
  try {
    root = toml::parse(toml_text, source_name);
  } catch (const toml::parse_error& e) {
    fail(fmt::format("{}:{}:{}: TOML syntax error: {}", source_name, e.source().begin.line, e.source().begin.column,
                     e.description()));
  }
  const ConfigSchema& schema = *schema_;

  if (const toml::node* base = root.get("base")) {
    const auto* base_path = base->as_string();
    if (base_path == nullptr)
      fail(fmt::format("{}: 'base' = {}: expected a string, the path of a TOML file to merge first",
                       where_of(*base, source_name), shown_node(*base)));
    std::filesystem::path resolved(base_path->get());
    if (resolved.is_relative()) resolved = std::filesystem::path(source_name).parent_path() / resolved;
    merge_path(resolved.string(), source_name, values, context);
  }

  auto apply = [&](const std::string& key, const toml::node& node) {
    const std::string where = where_of(node, source_name);
    const auto index = schema.index_of(key);
    if (!index) fail_unknown_key(schema, where, key);
    const KeySpec& spec = schema.keys()[*index];
    if (node.is_array())
      fail(fmt::format("{}: {} = {}: arrays are not supported; every key takes one {}", where, shown_key(key),
                       shown_node(node), value_type_name(spec.type)));
    const auto scalar = scalar_of(node);
    if (!scalar)
      fail(fmt::format("{}: {} = {}: expected {} {}, got {}", where, shown_key(key), shown_node(node),
                       spec.type == ValueType::Int ? "an" : "a", value_type_name(spec.type), kind_of_node(node)));
    Value checked;
    const std::string problem = check_value(spec, *scalar, checked);
    if (!problem.empty()) fail(fmt::format("{}: {} = {}: {}", where, shown_key(key), shown_value(*scalar), problem));
    values[*index] = std::move(checked);
  };

  for (const auto& [k, node] : root) {
    const std::string name(k.str());
    const std::string where = where_of(node, source_name);
    if (name == "base") continue;
    if (const auto* table = node.as_table()) {
      if (!schema.has_section(name)) {
        if (schema.find(name) != nullptr)
          fail(fmt::format("{}: {} is a top-level key, not a section; write {} = ... before any [section]", where,
                           shown_key(name), name));
        fail_unknown_section(schema, where, name);
      }
      for (const auto& [k2, child] : *table) {
        const std::string key = name + "." + std::string(k2.str());
        if (child.is_table())
          fail(fmt::format("{}: {} is a nested table; sections are one level deep ([section] then key = value)",
                           where_of(child, source_name), shown_key(key)));
        apply(key, child);
      }
    } else if (schema.has_section(name)) {
      fail(fmt::format("{}: {} is a section, not a key; write its keys under [{}]{}", where, shown_key(name), name,
                       node.is_array() ? " (arrays of tables are not supported)" : ""));
    } else {
      apply(name, node);
    }
  }
}

void Config::set(const std::string& assignment) {
  const size_t eq = assignment.find('=');
  if (eq == std::string::npos)
    fail(fmt::format("--set {}: missing '='; expected section.key=value, e.g. train.lr=3e-4", shown_text(assignment)));
  const std::string key = trim(std::string_view(assignment).substr(0, eq));
  const std::string text = trim(std::string_view(assignment).substr(eq + 1));
  if (key.empty()) fail(fmt::format("--set {}: empty key; expected section.key=value", shown_text(assignment)));
  if (key == "base") fail("--set: 'base' is only valid inside a config file; merge the file itself instead");
  const ConfigSchema& schema = *schema_;
  const auto index = schema.index_of(key);
  if (!index) fail_unknown_key(schema, "--set", key);
  const KeySpec& spec = schema.keys()[*index];

  const TomlText parsed = parse_toml_value(text);
  if (!parsed.non_scalar.empty() && spec.type != ValueType::String)
    fail(fmt::format("--set: {} = {} is not supported; expected {} {}", shown_key(key), parsed.non_scalar,
                     spec.type == ValueType::Int ? "an" : "a", value_type_name(spec.type)));
  // A string key takes the text as written (run.name=2024), unless it is a quoted TOML string.
  Value value = text;
  if (parsed.scalar && (spec.type != ValueType::String || std::holds_alternative<std::string>(*parsed.scalar)))
    value = *parsed.scalar;

  Value checked;
  const std::string problem = check_value(spec, value, checked);
  if (!problem.empty()) fail(fmt::format("--set: {} = {}: {}", shown_key(key), shown_value(value), problem));
  values_[*index] = std::move(checked);
}

void Config::set_value(const std::string& key, Value value) {
  const auto index = schema_->index_of(key);
  if (!index) fail_unknown_key(*schema_, "set_value", key);
  Value checked;
  const std::string problem = check_value(schema_->keys()[*index], value, checked);
  if (!problem.empty()) fail(fmt::format("set_value: {} = {}: {}", shown_key(key), shown_value(value), problem));
  values_[*index] = std::move(checked);
}

size_t Config::spec_index(const std::string& key, ValueType type) const {
  const auto index = schema_->index_of(key);
  if (!index) throw std::logic_error(fmt::format("config: no key '{}' in the schema", key));
  const ValueType actual = schema_->keys()[*index].type;
  if (actual != type)
    throw std::logic_error(
        fmt::format("config: '{}' is a {}, read as a {}", key, value_type_name(actual), value_type_name(type)));
  return *index;
}

bool Config::get_bool(const std::string& key) const {
  return std::get<bool>(values_[spec_index(key, ValueType::Bool)]);
}
int64_t Config::get_int(const std::string& key) const {
  return std::get<int64_t>(values_[spec_index(key, ValueType::Int)]);
}
double Config::get_float(const std::string& key) const {
  return std::get<double>(values_[spec_index(key, ValueType::Float)]);
}
const std::string& Config::get_string(const std::string& key) const {
  return std::get<std::string>(values_[spec_index(key, ValueType::String)]);
}

const Value& Config::get(const std::string& key) const {
  const auto index = schema_->index_of(key);
  if (!index) throw std::logic_error(fmt::format("config: no key '{}' in the schema", key));
  return values_[*index];
}

std::string Config::to_toml() const {
  const auto& keys = schema_->keys();
  std::string out = "# msol config, fully resolved: every key with its value.\n";
  auto write_key = [&](size_t i) {
    const KeySpec& spec = keys[i];
    std::string doc = spec.doc;
    // Control characters are not allowed in TOML comments.
    std::replace_if(
        doc.begin(), doc.end(), [](char c) { return (static_cast<unsigned char>(c) < 0x20 && c != '\n') || c == 0x7F; },
        ' ');
    std::istringstream lines(doc);
    std::string line, last;
    std::vector<std::string> doc_lines;
    while (std::getline(lines, line)) doc_lines.push_back(line);
    const std::string allowed = "[" + spec.allowed() + "]";
    if (doc_lines.empty()) doc_lines.push_back("");
    doc_lines.back() += doc_lines.back().empty() ? allowed : " " + allowed;
    out += '\n';  // a blank line between keys, a line break after a [section] header
    for (const auto& l : doc_lines) out += "# " + l + "\n";
    out += fmt::format("{} = {}\n", spec.name(), format_value(values_[i]));
  };
  for (size_t i = 0; i < keys.size(); ++i)
    if (keys[i].section().empty()) write_key(i);
  for (const auto& section : schema_->sections()) {
    out += fmt::format("\n[{}]", section);
    for (size_t i = 0; i < keys.size(); ++i)
      if (keys[i].section() == section) write_key(i);
  }
  return out;
}

nlohmann::json Config::to_json() const {
  nlohmann::json j = nlohmann::json::object();
  const auto& keys = schema_->keys();
  for (size_t i = 0; i < keys.size(); ++i) {
    nlohmann::json v;
    std::visit([&v](const auto& x) { v = x; }, values_[i]);
    if (const auto* d = std::get_if<double>(&values_[i]); d && !std::isfinite(*d)) v = nullptr;
    const std::string section = keys[i].section();
    if (section.empty())
      j[keys[i].name()] = v;
    else
      j[section][keys[i].name()] = v;
  }
  return j;
}

bool Config::operator==(const Config& other) const {
  const auto& a = schema_->keys();
  const auto& b = other.schema_->keys();
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (a[i].key != b[i].key || a[i].type != b[i].type) return false;
  return values_ == other.values_;
}

}  // namespace msol::io
