// How the config's messages show what the user wrote: escaped and cut text, quoted keys, values as TOML spells
// them, kinds, positions, and the refusal of non-ASCII text where toml++ 3.3 would misbehave.
#include "io/config_detail.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <sstream>

namespace msol::io::detail {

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

std::string join(const std::vector<std::string>& items, std::string_view sep, size_t max_items) {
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

}  // namespace msol::io::detail
