// Settings structs bound to their config keys once: each key is one line naming the field it fills, its
// documentation and range; the schema's default is the field's default in a default-constructed struct, and
// read() fills a struct from a resolved config. A default is therefore written once, in the struct.
//
//   io::Binding<MlshSettings> b;
//   b.add("mlsh.duration", &MlshSettings::duration, "steps between the master's choices", 1, 100000);
//   b.add_to(schema);                        // the key, its default (MlshSettings{}.duration), doc and range
//   MlshSettings s = b.read(config);
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "io/config.h"

namespace msol::io {

template <class S>
class Binding {
 public:
  // A field reached through a member pointer or through an accessor (for nested structs), typed by the field.
  template <class T>
  using Field = std::function<T&(S&)>;

  Binding& add(std::string key, Field<bool> field, std::string doc) {
    const bool def = field(defaults_);
    add_.push_back([=](ConfigSchema& s) { s.add_bool(key, def, doc); });
    read_.push_back([=](const Config& c, S& out) { field(out) = c.get_bool(key); });
    return *this;
  }
  Binding& add(std::string key, Field<int> field, std::string doc, std::optional<int64_t> min = {},
               std::optional<int64_t> max = {}) {
    const int64_t def = field(defaults_);
    add_.push_back([=](ConfigSchema& s) { s.add_int(key, def, doc, min, max); });
    read_.push_back([=](const Config& c, S& out) { field(out) = static_cast<int>(c.get_int(key)); });
    return *this;
  }
  Binding& add(std::string key, Field<int64_t> field, std::string doc, std::optional<int64_t> min = {},
               std::optional<int64_t> max = {}) {
    const int64_t def = field(defaults_);
    add_.push_back([=](ConfigSchema& s) { s.add_int(key, def, doc, min, max); });
    read_.push_back([=](const Config& c, S& out) { field(out) = c.get_int(key); });
    return *this;
  }
  Binding& add(std::string key, Field<double> field, std::string doc, std::optional<double> min = {},
               std::optional<double> max = {}, bool min_exclusive = false, bool max_exclusive = false) {
    const double def = field(defaults_);
    add_.push_back([=](ConfigSchema& s) { s.add_float(key, def, doc, min, max, min_exclusive, max_exclusive); });
    read_.push_back([=](const Config& c, S& out) { field(out) = c.get_float(key); });
    return *this;
  }
  Binding& add(std::string key, Field<std::string> field, std::string doc, std::vector<std::string> choices = {}) {
    const std::string def = field(defaults_);
    add_.push_back([=](ConfigSchema& s) { s.add_string(key, def, doc, choices); });
    read_.push_back([=](const Config& c, S& out) { field(out) = c.get_string(key); });
    return *this;
  }
  // A string key whose choices map to values of the field (an enum or a flag): choices in the order given.
  template <class T>
  Binding& choice(std::string key, Field<T> field, std::string doc, std::vector<std::pair<std::string, T>> choices) {
    std::vector<std::string> names;
    std::string def;
    for (const auto& [name, value] : choices) {
      names.push_back(name);
      if (value == field(defaults_) && def.empty()) def = name;
    }
    add_.push_back([=](ConfigSchema& s) { s.add_string(key, def, doc, names); });
    read_.push_back([=](const Config& c, S& out) {
      const std::string& v = c.get_string(key);
      for (const auto& [name, value] : choices)
        if (name == v) field(out) = value;
    });
    return *this;
  }
  Binding& add(std::string key, Field<uint64_t> field, std::string doc, std::optional<int64_t> min = {},
               std::optional<int64_t> max = {}) {
    const auto def = static_cast<int64_t>(field(defaults_));
    add_.push_back([=](ConfigSchema& s) { s.add_int(key, def, doc, min, max); });
    read_.push_back([=](const Config& c, S& out) { field(out) = static_cast<uint64_t>(c.get_int(key)); });
    return *this;
  }
  // Fields that follow from the bound ones (e.g. a constant schedule's end from its start), after them.
  Binding& then(std::function<void(S&)> derive) {
    read_.push_back([derive](const Config&, S& out) { derive(out); });
    return *this;
  }
  // Member-pointer shorthands.
  template <class T, class... Rest>
  Binding& add(std::string key, T S::*member, std::string doc, Rest&&... rest) {
    return add(std::move(key), Field<T>([member](S& s) -> T& { return s.*member; }), std::move(doc),
               std::forward<Rest>(rest)...);
  }

  void add_to(ConfigSchema& schema) const {
    for (const auto& f : add_) f(schema);
  }
  // Fills `out` from the config (keys not bound here are left as they are).
  void read_into(const Config& config, S& out) const {
    for (const auto& f : read_) f(config, out);
  }
  S read(const Config& config) const {
    S out;
    read_into(config, out);
    return out;
  }

 private:
  S defaults_{};
  std::vector<std::function<void(ConfigSchema&)>> add_;
  std::vector<std::function<void(const Config&, S&)>> read_;
};

}  // namespace msol::io
