// Suggestions in the config's messages: the nearest plausible spelling of a misspelt key, section or choice
// (optimal string alignment distance), and the unknown-key and unknown-section errors that offer them.
#include "io/config_detail.h"

#include <fmt/format.h>

#include <algorithm>
#include <limits>

namespace msol::io::detail {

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

}  // namespace msol::io::detail
