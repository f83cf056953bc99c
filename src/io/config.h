// The one config system: a schema of typed, documented keys with defaults, and a config of values merged from
// TOML files (with `base` inheritance) and `--set section.key=value` overrides, every value validated.
//
// Keys are "section.name" (written under [section] in TOML) or a top-level "name" such as "seed". Values are
// scalars only: bool, integer, float, string. The precedence is the order of the calls: defaults, then each
// merge_file / merge_string / set in turn, later ones winning.
//
// A file may start with `base = "other.toml"` (relative to the file's directory): the base is merged first,
// recursively, then the file's own keys override it.
//
// Every user error is a ConfigError with one line naming the source (file:line:column or --set), the key, the
// value and what is allowed or a likely fix. A failed merge leaves the config unchanged.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace msol::io {

// A user mistake in a config file or override; the message is one line.
struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

using Value = std::variant<bool, int64_t, double, std::string>;

enum class ValueType { Bool, Int, Float, String };
const char* value_type_name(ValueType type);  // "boolean", "integer", "float", "string"

// One key of the schema and what it accepts.
struct KeySpec {
  std::string key;  // "section.name" or "name"
  ValueType type = ValueType::Bool;
  Value default_value;
  std::string doc;
  std::optional<int64_t> int_min, int_max;
  std::optional<double> float_min, float_max;
  bool min_exclusive = false, max_exclusive = false;
  std::vector<std::string> choices;  // strings only; empty means any string

  std::string section() const;  // "" for a top-level key
  std::string name() const;
  // What the key accepts, for docs and error messages: "float > 0", "integer in [1, 64]", "one of: a, b".
  std::string allowed() const;
};

// Schema mistakes (malformed or duplicate key, a default that breaks its own bounds) are programming errors
// and throw std::logic_error.
class ConfigSchema {
 public:
  ConfigSchema& add_bool(std::string key, bool def, std::string doc);
  ConfigSchema& add_int(std::string key, int64_t def, std::string doc, std::optional<int64_t> min = {},
                        std::optional<int64_t> max = {});
  ConfigSchema& add_float(std::string key, double def, std::string doc, std::optional<double> min = {},
                          std::optional<double> max = {}, bool min_exclusive = false, bool max_exclusive = false);
  // Empty choices accept any string.
  ConfigSchema& add_string(std::string key, std::string def, std::string doc, std::vector<std::string> choices = {});

  const std::vector<KeySpec>& keys() const { return keys_; }  // in the order they were added
  const KeySpec* find(std::string_view key) const;            // nullptr if absent
  std::optional<size_t> index_of(std::string_view key) const;
  bool has_section(std::string_view section) const;
  std::vector<std::string> sections() const;  // in order of first appearance

 private:
  ConfigSchema& add(KeySpec spec);

  std::vector<KeySpec> keys_;
  std::map<std::string, size_t, std::less<>> index_;
};

class Config {
 public:
  explicit Config(const ConfigSchema& schema);  // every key at its default

  // Merges a TOML file (and its `base` chain). A missing file is a ConfigError naming the path.
  void merge_file(const std::string& path);
  // Merges TOML text; source_name names it in messages, and a `base` in it is taken relative to
  // source_name's directory (the current directory if it has none).
  void merge_string(std::string_view toml, const std::string& source_name);
  // One command-line override "section.key=value". The value is read as a TOML value (1e-3, true, "x");
  // text that is not a TOML value is taken as a string (env.family=taxi). For a string key the text is
  // always the string (run.name=2024), unless it is a quoted TOML string.
  void set(const std::string& assignment);
  // A programmatic override, validated like the others; an integer is accepted for a float key.
  void set_value(const std::string& key, Value value);

  // Getters throw std::logic_error for a key not in the schema or of another type (a programming error).
  bool get_bool(const std::string& key) const;
  int64_t get_int(const std::string& key) const;
  double get_float(const std::string& key) const;
  const std::string& get_string(const std::string& key) const;
  const Value& get(const std::string& key) const;

  // The fully resolved config: every key, top-level keys first, then one table per section, each key under
  // a comment with its doc and what it accepts. Merging it into a fresh Config of the same schema gives an
  // equal Config.
  std::string to_toml() const;
  // {"section": {"key": value}, "seed": ...}. JSON has no infinity: an infinite float is written as null.
  nlohmann::json to_json() const;

  const ConfigSchema& schema() const { return *schema_; }
  // Equal keys (names and types) and equal values.
  bool operator==(const Config& other) const;
  bool operator!=(const Config& other) const { return !(*this == other); }

 private:
  struct MergeContext;
  void merge_text(std::string_view toml, const std::string& source_name, std::vector<Value>& values,
                  MergeContext& context) const;
  void merge_path(const std::string& path, const std::string& included_from, std::vector<Value>& values,
                  MergeContext& context) const;
  size_t spec_index(const std::string& key, ValueType type) const;

  std::shared_ptr<const ConfigSchema> schema_;
  std::vector<Value> values_;  // parallel to schema_->keys()
};

}  // namespace msol::io
