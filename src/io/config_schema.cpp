// The schema of the config: keys with types, defaults, bounds and choices, what each allows in words, and the
// check of one user value against its key (validation with a fix in the message).
#include "io/config_detail.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace msol::io {
namespace detail {

// Converts a user value to the key's type and checks what the key allows. Returns an empty string and sets
// out on success, otherwise the problem, phrased to follow "'key' = value: ".
std::string check_value(const KeySpec& spec, const Value& in, Value& out) {
  const bool constrained = spec.int_min || spec.int_max || spec.float_min || spec.float_max || !spec.choices.empty();
  const std::string allowed_hint = constrained ? "; allowed: " + spec.allowed() : "";
  const std::string type_error = fmt::format("expected {} {}, got {}", spec.type == ValueType::Int ? "an" : "a",
                                             value_type_name(spec.type), kind_of(in));
  switch (spec.type) {
    case ValueType::Bool:
      if (!std::holds_alternative<bool>(in)) return type_error + " (write true or false)";
      out = in;
      return {};
    case ValueType::Int: {
      if (const auto* d = std::get_if<double>(&in)) {
        // Refused even when integral (3.0, 1e6): a float where an integer belongs is more often a slip than
        // intended, and the message gives the one-edit fix.
        if (std::isfinite(*d) && std::trunc(*d) == *d && std::fabs(*d) < 9.0e15)
          return fmt::format("{}; write {} without a decimal point{}", type_error, int64_t(*d), allowed_hint);
        return type_error + allowed_hint;
      }
      const auto* i = std::get_if<int64_t>(&in);
      if (i == nullptr) return type_error + allowed_hint;
      if ((spec.int_min && *i < *spec.int_min) || (spec.int_max && *i > *spec.int_max))
        return "out of range; allowed: " + spec.allowed();
      out = *i;
      return {};
    }
    case ValueType::Float: {
      double x = 0.0;
      if (const auto* d = std::get_if<double>(&in))
        x = *d;
      else if (const auto* i = std::get_if<int64_t>(&in))
        x = double(*i);
      else
        return type_error + allowed_hint;
      if (std::isnan(x)) return "nan is not allowed" + (constrained ? allowed_hint : "; give a number");
      const bool below = spec.float_min && (spec.min_exclusive ? !(x > *spec.float_min) : !(x >= *spec.float_min));
      const bool above = spec.float_max && (spec.max_exclusive ? !(x < *spec.float_max) : !(x <= *spec.float_max));
      if (below || above) return "out of range; allowed: " + spec.allowed();
      out = x;
      return {};
    }
    case ValueType::String: {
      const auto* s = std::get_if<std::string>(&in);
      if (s == nullptr) return type_error + allowed_hint;
      if (!is_valid_utf8(*s)) return "not valid UTF-8";
      if (!spec.choices.empty() && std::find(spec.choices.begin(), spec.choices.end(), *s) == spec.choices.end()) {
        std::string msg = "not an allowed value; allowed: " + spec.allowed();
        if (auto guess = nearest(*s, spec.choices)) msg += fmt::format("; did you mean \"{}\"?", *guess);
        return msg;
      }
      out = *s;
      return {};
    }
  }
  return "unsupported type";
}

}  // namespace detail

using namespace detail;

const char* value_type_name(ValueType type) {
  switch (type) {
    case ValueType::Bool: return "boolean";
    case ValueType::Int: return "integer";
    case ValueType::Float: return "float";
    case ValueType::String: return "string";
  }
  return "?";
}

std::string KeySpec::section() const { return section_of(key); }
std::string KeySpec::name() const { return name_of(key); }

std::string KeySpec::allowed() const {
  auto num = [](double x) { return fmt::format("{}", x); };
  switch (type) {
    case ValueType::Bool: return "true or false";
    case ValueType::Int:
      if (int_min && int_max) return fmt::format("integer in [{}, {}]", *int_min, *int_max);
      if (int_min) return fmt::format("integer >= {}", *int_min);
      if (int_max) return fmt::format("integer <= {}", *int_max);
      return "integer";
    case ValueType::Float:
      if (float_min && float_max)
        return fmt::format("float in {}{}, {}{}", min_exclusive ? "(" : "[", num(*float_min), num(*float_max),
                           max_exclusive ? ")" : "]");
      if (float_min) return fmt::format("float {} {}", min_exclusive ? ">" : ">=", num(*float_min));
      if (float_max) return fmt::format("float {} {}", max_exclusive ? "<" : "<=", num(*float_max));
      return "float";
    case ValueType::String:
      if (!choices.empty()) return "one of " + join(choices, ", ", choices.size());
      return "string";
  }
  return {};
}

ConfigSchema& ConfigSchema::add(KeySpec spec) {
  const std::string& key = spec.key;
  const auto bad = [&key](const std::string& why) {
    throw std::logic_error(fmt::format("config schema: key '{}': {}", key, why));
  };
  if (std::count(key.begin(), key.end(), '.') > 1) bad("at most one dot (section.name)");
  const std::string section = section_of(key), name = name_of(key);
  if (name.empty() || (key.find('.') != std::string::npos && section.empty())) bad("empty section or name");
  if (!std::all_of(section.begin(), section.end(), is_bare_key_char) ||
      !std::all_of(name.begin(), name.end(), is_bare_key_char))
    bad("only letters, digits, '_' and '-' are allowed");
  if (key == "base") bad("'base' is reserved for base-file inheritance");
  if (index_.count(key) != 0) bad("added twice");
  if (section.empty() && has_section(key)) bad("a top-level key cannot share its name with a section");
  if (!section.empty() && index_.count(section) != 0) bad("its section is already a top-level key");
  if (!is_valid_utf8(spec.doc)) bad("doc is not valid UTF-8");
  if (spec.int_min && spec.int_max && *spec.int_min > *spec.int_max) bad("min > max");
  if ((spec.float_min && std::isnan(*spec.float_min)) || (spec.float_max && std::isnan(*spec.float_max)))
    bad("nan bound");
  if (spec.float_min && spec.float_max && *spec.float_min > *spec.float_max) bad("min > max");
  for (const auto& c : spec.choices)
    if (!is_valid_utf8(c)) bad("a choice is not valid UTF-8");
  Value checked;
  const std::string problem = check_value(spec, spec.default_value, checked);
  if (!problem.empty()) bad(fmt::format("default {}: {}", format_value(spec.default_value), problem));
  spec.default_value = checked;
  index_.emplace(key, keys_.size());
  keys_.push_back(std::move(spec));
  return *this;
}

ConfigSchema& ConfigSchema::add_bool(std::string key, bool def, std::string doc) {
  KeySpec spec;
  spec.key = std::move(key);
  spec.type = ValueType::Bool;
  spec.default_value = def;
  spec.doc = std::move(doc);
  return add(std::move(spec));
}

ConfigSchema& ConfigSchema::add_int(std::string key, int64_t def, std::string doc, std::optional<int64_t> min,
                                    std::optional<int64_t> max) {
  KeySpec spec;
  spec.key = std::move(key);
  spec.type = ValueType::Int;
  spec.default_value = def;
  spec.doc = std::move(doc);
  spec.int_min = min;
  spec.int_max = max;
  return add(std::move(spec));
}

ConfigSchema& ConfigSchema::add_float(std::string key, double def, std::string doc, std::optional<double> min,
                                      std::optional<double> max, bool min_exclusive, bool max_exclusive) {
  KeySpec spec;
  spec.key = std::move(key);
  spec.type = ValueType::Float;
  spec.default_value = def;
  spec.doc = std::move(doc);
  spec.float_min = min;
  spec.float_max = max;
  spec.min_exclusive = min_exclusive;
  spec.max_exclusive = max_exclusive;
  return add(std::move(spec));
}

ConfigSchema& ConfigSchema::add_string(std::string key, std::string def, std::string doc,
                                       std::vector<std::string> choices) {
  KeySpec spec;
  spec.key = std::move(key);
  spec.type = ValueType::String;
  spec.default_value = std::move(def);
  spec.doc = std::move(doc);
  spec.choices = std::move(choices);
  return add(std::move(spec));
}

const KeySpec* ConfigSchema::find(std::string_view key) const {
  const auto it = index_.find(key);
  return it == index_.end() ? nullptr : &keys_[it->second];
}

std::optional<size_t> ConfigSchema::index_of(std::string_view key) const {
  const auto it = index_.find(key);
  if (it == index_.end()) return std::nullopt;
  return it->second;
}

bool ConfigSchema::has_section(std::string_view section) const {
  if (section.empty()) return false;
  return std::any_of(keys_.begin(), keys_.end(), [&](const KeySpec& k) { return k.section() == section; });
}

std::vector<std::string> ConfigSchema::sections() const {
  std::vector<std::string> out;
  for (const auto& k : keys_) {
    const std::string s = k.section();
    if (!s.empty() && std::find(out.begin(), out.end(), s) == out.end()) out.push_back(s);
  }
  return out;
}

}  // namespace msol::io
