// What the config's files share but its users never see (namespace io::detail): the text of its one-line messages
// (values, keys and positions as shown, the TOML spelling of a float), the suggestions for a misspelt key, section
// or choice, and the check of one value against its key.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "io/config.h"

namespace msol::io::detail {

inline constexpr uint64_t kMaxConfigFileBytes = uint64_t(16) << 20;
inline constexpr size_t kMaxBaseDepth = 32;
inline constexpr size_t kMaxShownChars = 60;  // longer user text is cut in messages to keep them one readable line

// The text of messages.
[[noreturn]] void fail(const std::string& message);
bool is_bare_key_char(char c);
bool is_valid_utf8(std::string_view s);
// The body of a TOML basic string: control characters escaped, so the result is always one line. With
// escape_high, bytes >= 0x80 become \xNN (for showing invalid UTF-8 in messages; not valid TOML).
std::string escape(std::string_view s, bool escape_high);
std::string toml_quote(std::string_view s);
// User text for a message, without quotes: escaped, cut to a readable length.
std::string shown_bare(std::string_view s);
std::string shown_text(std::string_view s);
// A key for a message, in single quotes like the schema's own spelling.
std::string shown_key(std::string_view key);
// The shortest text that reads back as the same double, always spelled as a TOML float.
std::string format_float(double x);
std::string format_value(const Value& v);
std::string shown_value(const Value& v);
// "a string", "an integer", ... for "got ..." in messages.
std::string kind_of(const Value& v);
std::string join(const std::vector<std::string>& items, std::string_view sep, size_t max_items = 12);
std::string lower(std::string_view s);
std::string section_of(std::string_view key);
std::string name_of(std::string_view key);
std::string trim(std::string_view s);
// "line:column" of a byte offset, columns counted in characters as toml++ does.
std::string position_of(std::string_view text, size_t offset);
// toml++ 3.3 reaches undefined behaviour when it meets some non-ASCII characters where it expects whitespace
// (upstream issues #190 and #295). TOML allows non-ASCII text only inside strings and comments, so text with
// it anywhere else is refused here, with its position, before toml++ sees it.
struct TextProblem {
  size_t offset = 0;
  std::string what;
};
std::optional<TextProblem> find_unsafe_non_ascii(std::string_view text);

// Suggestions.
// Optimal string alignment distance: edits, with a swap of neighbours counting once ("tarin" -> "train").
size_t edit_distance(std::string_view a_in, std::string_view b_in);
// Whether b is a plausible intended spelling of a, d being their edit distance: a few edits for the
// length, or one containing the other ("lr_rate" for "lr").
bool plausible(std::string_view a, std::string_view b, size_t d);
// The closest plausible candidate, if any: a suggestion should look like a typo fix, not noise.
std::optional<std::string> nearest(std::string_view word, const std::vector<std::string>& candidates);
std::vector<std::string> all_keys(const ConfigSchema& schema);
[[noreturn]] void fail_unknown_key(const ConfigSchema& schema, const std::string& where, const std::string& key);
[[noreturn]] void fail_unknown_section(const ConfigSchema& schema, const std::string& where,
                                       const std::string& section);

// Validation.
// Converts a user value to the key's type and checks what the key allows. Returns an empty string and sets
// out on success, otherwise the problem, phrased to follow "'key' = value: ".
std::string check_value(const KeySpec& spec, const Value& in, Value& out);

}  // namespace msol::io::detail
