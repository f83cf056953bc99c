// Schema bookkeeping, TOML merging with `base` chains, --set parsing, validation with one-line messages that
// name the source, key, value and a fix, and the resolved TOML/JSON writers.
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

#include "io/fs.h"

namespace msol::io {
namespace {

constexpr uint64_t kMaxConfigFileBytes = uint64_t(16) << 20;
constexpr size_t kMaxBaseDepth = 32;
constexpr size_t kMaxShownChars = 60;  // longer user text is cut in messages to keep them one readable line

[[noreturn]] void fail(const std::string& message) {
  std::string line = message;
  std::replace_if(
      line.begin(), line.end(), [](char c) { return c == '\n' || c == '\r'; }, ' ');
  throw ConfigError(line);
}

bool is_bare_key_char(char c) { return std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '_' || c == '-'; }

bool is_valid_utf8(std::string_view s) {
  size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    size_t extra = 0;
    uint32_t cp = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xE0) == 0xC0) {
      extra = 1;
      cp = c & 0x1Fu;
    } else if ((c & 0xF0) == 0xE0) {
      extra = 2;
      cp = c & 0x0Fu;
    } else if ((c & 0xF8) == 0xF0) {
      extra = 3;
      cp = c & 0x07u;
    } else {
      return false;
    }
    if (i + extra >= s.size()) return false;
    for (size_t k = 1; k <= extra; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + k]);
      if ((cc & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (cc & 0x3Fu);
    }
    const uint32_t min_for_length[4] = {0, 0x80, 0x800, 0x10000};
    if (cp < min_for_length[extra] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
    i += extra + 1;
  }
  return true;
}

// The body of a TOML basic string: control characters escaped, so the result is always one line. With
// escape_high, bytes >= 0x80 become \xNN (for showing invalid UTF-8 in messages; not valid TOML).
std::string escape(std::string_view s, bool escape_high) {
  std::string out;
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    switch (ch) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      case '\b': out += "\\b"; break;
      case '\f': out += "\\f"; break;
      default:
        if (c < 0x20 || c == 0x7F)
          out += fmt::format("\\u{:04X}", unsigned(c));
        else if (c >= 0x80 && escape_high)
          out += fmt::format("\\x{:02X}", unsigned(c));
        else
          out += ch;
    }
  }
  return out;
}

std::string toml_quote(std::string_view s) { return "\"" + escape(s, false) + "\""; }

// User text for a message, without quotes: escaped, cut to a readable length.
std::string shown_bare(std::string_view s) {
  size_t n = std::min(s.size(), kMaxShownChars);
  while (n > 0 && n < s.size() && (static_cast<unsigned char>(s[n]) & 0xC0) == 0x80) --n;  // whole characters
  const std::string_view cut = s.substr(0, n);
  return escape(cut, !is_valid_utf8(cut)) + (s.size() > kMaxShownChars ? "..." : "");
}

std::string shown_text(std::string_view s) { return "\"" + shown_bare(s) + "\""; }

// A key for a message, in single quotes like the schema's own spelling.
std::string shown_key(std::string_view key) { return "'" + shown_bare(key) + "'"; }

// The shortest text that reads back as the same double, always spelled as a TOML float.
std::string format_float(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  std::string s = fmt::format("{}", x);
  if (s.find_first_of(".eE") == std::string::npos) s += ".0";
  return s;
}

std::string format_value(const Value& v) {
  if (const auto* b = std::get_if<bool>(&v)) return *b ? "true" : "false";
  if (const auto* i = std::get_if<int64_t>(&v)) return std::to_string(*i);
  if (const auto* d = std::get_if<double>(&v)) return format_float(*d);
  return toml_quote(std::get<std::string>(v));
}

std::string shown_value(const Value& v) {
  if (const auto* s = std::get_if<std::string>(&v)) return shown_text(*s);
  return format_value(v);
}

// "a string", "an integer", ... for "got ..." in messages.
std::string kind_of(const Value& v) {
  switch (v.index()) {
    case 0: return "a boolean";
    case 1: return "an integer";
    case 2: return "a float";
    default: return "a string";
  }
}

std::string join(const std::vector<std::string>& items, std::string_view sep, size_t max_items = 12) {
  std::string out;
  for (size_t i = 0; i < items.size() && i < max_items; ++i) {
    if (i > 0) out += sep;
    out += items[i];
  }
  if (items.size() > max_items) out += fmt::format("{}... ({} more)", sep, items.size() - max_items);
  return out;
}

std::string lower(std::string_view s) {
  std::string out(s.substr(0, 64));  // bounded: suggestions need no more, and distance is quadratic
  for (char& c : out) c = char(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// Optimal string alignment distance: edits, with a swap of neighbours counting once ("tarin" -> "train").
size_t edit_distance(std::string_view a_in, std::string_view b_in) {
  const std::string a = lower(a_in), b = lower(b_in);
  const size_t n = a.size(), m = b.size();
  std::vector<std::vector<size_t>> d(n + 1, std::vector<size_t>(m + 1, 0));
  for (size_t i = 0; i <= n; ++i) d[i][0] = i;
  for (size_t j = 0; j <= m; ++j) d[0][j] = j;
  for (size_t i = 1; i <= n; ++i) {
    for (size_t j = 1; j <= m; ++j) {
      const size_t cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  }
  return d[n][m];
}

// Whether b is a plausible intended spelling of a, d being their edit distance: a few edits for the
// length, or one containing the other ("lr_rate" for "lr").
bool plausible(std::string_view a, std::string_view b, size_t d) {
  const std::string la = lower(a), lb = lower(b);
  const size_t longer = std::max(la.size(), lb.size()), shorter = std::min(la.size(), lb.size());
  if (d <= std::max(size_t(1), longer / 3)) return true;
  return shorter >= 2 && (la.find(lb) != std::string::npos || lb.find(la) != std::string::npos);
}

// The closest plausible candidate, if any: a suggestion should look like a typo fix, not noise.
std::optional<std::string> nearest(std::string_view word, const std::vector<std::string>& candidates) {
  std::optional<std::string> best;
  size_t best_distance = std::numeric_limits<size_t>::max();
  for (const auto& c : candidates) {
    const size_t d = edit_distance(word, c);
    if (d < best_distance && plausible(word, c, d)) {
      best_distance = d;
      best = c;
    }
  }
  return best;
}

std::string section_of(std::string_view key) {
  const size_t dot = key.find('.');
  return dot == std::string_view::npos ? std::string() : std::string(key.substr(0, dot));
}

std::string name_of(std::string_view key) {
  const size_t dot = key.find('.');
  return std::string(dot == std::string_view::npos ? key : key.substr(dot + 1));
}

std::string trim(std::string_view s) {
  const size_t b = s.find_first_not_of(" \t");
  if (b == std::string_view::npos) return {};
  const size_t e = s.find_last_not_of(" \t");
  return std::string(s.substr(b, e - b + 1));
}

// "line:column" of a byte offset, columns counted in characters as toml++ does.
std::string position_of(std::string_view text, size_t offset) {
  size_t line = 1, column = 1;
  for (size_t i = 0; i < offset && i < text.size(); ++i) {
    if (text[i] == '\n') {
      ++line;
      column = 1;
    } else if ((static_cast<unsigned char>(text[i]) & 0xC0) != 0x80) {
      ++column;
    }
  }
  return fmt::format("{}:{}", line, column);
}

// toml++ 3.3 reaches undefined behaviour when it meets some non-ASCII characters where it expects whitespace
// (upstream issues #190 and #295). TOML allows non-ASCII text only inside strings and comments, so text with
// it anywhere else is refused here, with its position, before toml++ sees it.
struct TextProblem {
  size_t offset = 0;
  std::string what;
};

std::optional<TextProblem> find_unsafe_non_ascii(std::string_view text) {
  enum class State { Normal, Comment, Basic, Literal, MultiBasic, MultiLiteral };
  const auto high = [&](size_t i) { return static_cast<unsigned char>(text[i]) >= 0x80; };
  const auto starts = [&](size_t i, std::string_view what) { return text.substr(i, what.size()) == what; };
  const auto problem = [](size_t i, std::string_view what) { return TextProblem{i, std::string(what)}; };
  State state = State::Normal;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    switch (state) {
      case State::Normal:
        if (high(i)) return problem(i, "non-ASCII character outside a string or comment");
        if (c == '#') {
          state = State::Comment;
        } else if (starts(i, "\"\"\"")) {
          state = State::MultiBasic;
          i += 2;
        } else if (c == '"') {
          state = State::Basic;
        } else if (starts(i, "\'\'\'")) {
          state = State::MultiLiteral;
          i += 2;
        } else if (c == '\'') {
          state = State::Literal;
        }
        break;
      case State::Comment:
        if (c == '\n') state = State::Normal;
        break;
      case State::Basic:
        if (c == '\\' && i + 1 < text.size() && text[i + 1] != '\n')
          ++i;
        else if (c == '"' || c == '\n')
          state = State::Normal;
        break;
      case State::Literal:
        if (c == '\'' || c == '\n') state = State::Normal;
        break;
      case State::MultiBasic:
        if (c == '\\') {
          // A backslash before whitespace: toml++ trims the whitespace, testing each character for it.
          size_t j = i + 1;
          while (j < text.size() && std::string_view(" \t\r\n").find(text[j]) != std::string_view::npos) ++j;
          if (j > i + 1 && j < text.size() && high(j))
            return problem(j, "non-ASCII character right after a line-ending backslash (unsupported by toml++ 3.3)");
          i = j > i + 1 ? j - 1 : i + 1;
        } else if (starts(i, "\"\"\"")) {
          i += 2;
          while (i + 1 < text.size() && text[i + 1] == '"') ++i;  // up to two quotes may end the content
          state = State::Normal;
        }
        break;
      case State::MultiLiteral:
        if (starts(i, "\'\'\'")) {
          i += 2;
          while (i + 1 < text.size() && text[i + 1] == '\'') ++i;
          state = State::Normal;
        }
        break;
    }
  }
  return std::nullopt;
}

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

std::vector<std::string> all_keys(const ConfigSchema& schema) {
  std::vector<std::string> keys;
  for (const auto& k : schema.keys()) keys.push_back(k.key);
  return keys;
}

[[noreturn]] void fail_unknown_key(const ConfigSchema& schema, const std::string& where, const std::string& key) {
  // A key spelled right but put in the wrong section is the likeliest mistake after a typo.
  const std::string name = name_of(key);
  for (const auto& k : schema.keys())
    if (lower(k.name()) == lower(name) && k.key != key)
      fail(fmt::format("{}: unknown key {}; did you mean '{}'?", where, shown_key(key), k.key));
  // Within the key's own section the names are compared, elsewhere the whole keys.
  const std::string section_part = section_of(key);
  std::optional<std::string> guess;
  size_t best_distance = std::numeric_limits<size_t>::max();
  for (const auto& k : schema.keys()) {
    const bool same_section = k.section() == section_part;
    const std::string a = same_section ? name : key, b = same_section ? k.name() : k.key;
    const size_t d = edit_distance(a, b);
    if (d < best_distance && plausible(a, b, d)) {
      best_distance = d;
      guess = k.key;
    }
  }
  if (guess) fail(fmt::format("{}: unknown key {}; did you mean '{}'?", where, shown_key(key), *guess));
  const std::string section = section_of(key);
  if (!section.empty() && schema.has_section(section)) {
    std::vector<std::string> names;
    for (const auto& k : schema.keys())
      if (k.section() == section) names.push_back(k.name());
    fail(fmt::format("{}: unknown key {}; keys of [{}]: {}", where, shown_key(key), section, join(names, ", ")));
  }
  fail(fmt::format("{}: unknown key {}; valid keys: {}", where, shown_key(key), join(all_keys(schema), ", ")));
}

[[noreturn]] void fail_unknown_section(const ConfigSchema& schema, const std::string& where,
                                       const std::string& section) {
  const std::vector<std::string> sections = schema.sections();
  if (auto guess = nearest(section, sections))
    fail(fmt::format("{}: unknown section [{}]; did you mean [{}]?", where, shown_bare(section), *guess));
  fail(fmt::format("{}: unknown section [{}]; sections: {}", where, shown_bare(section), join(sections, ", ")));
}

}  // namespace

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
