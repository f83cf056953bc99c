// Parsing of ASCII grid maps and the built-in maps of docs/ENVIRONMENTS.md.
#include "envs/grid_map.h"

#include <fmt/format.h>

#include <map>
#include <stdexcept>

namespace msol::envs {

GridMap GridMap::parse(std::string_view ascii, std::string name) {
  std::vector<std::string> rows;
  std::string row;
  for (char c : ascii) {
    if (c == '\n') {
      if (!row.empty()) rows.push_back(row);
      row.clear();
    } else if (c != '\r' && c != ' ') {
      row.push_back(c);
    }
  }
  if (!row.empty()) rows.push_back(row);
  if (rows.size() < 3) throw std::invalid_argument(fmt::format("map '{}': needs at least 3 rows", name));
  const size_t w = rows[0].size();
  if (w < 3) throw std::invalid_argument(fmt::format("map '{}': needs at least 3 columns", name));
  GridMap m;
  m.name_ = std::move(name);
  m.width_ = static_cast<int>(w) - 2;
  m.height_ = static_cast<int>(rows.size()) - 2;
  m.blocked_.assign(w * rows.size(), 0);
  std::array<bool, 4> seen{};
  for (size_t y = 0; y < rows.size(); ++y) {
    if (rows[y].size() != w)
      throw std::invalid_argument(fmt::format("map '{}': row {} has {} columns, expected {}", m.name_, y, rows[y].size(), w));
    for (size_t x = 0; x < w; ++x) {
      const char c = rows[y][x];
      const bool border = y == 0 || x == 0 || y + 1 == rows.size() || x + 1 == w;
      if (border && c != '#')
        throw std::invalid_argument(fmt::format("map '{}': border cell ({},{}) must be '#'", m.name_, x, y));
      if (c == '#') {
        m.blocked_[y * w + x] = 1;
        continue;
      }
      if (c == '.') continue;
      bool known = false;
      for (size_t l = 0; l < 4; ++l) {
        if (c == kLandmarkLetters[l]) {
          if (seen[l]) throw std::invalid_argument(fmt::format("map '{}': landmark '{}' appears twice", m.name_, c));
          seen[l] = true;
          m.landmarks_[l] = Cell{static_cast<int>(x), static_cast<int>(y)};
          known = true;
        }
      }
      if (!known) throw std::invalid_argument(fmt::format("map '{}': unknown character '{}' (use '#', '.', R, G, Y, B)", m.name_, c));
    }
  }
  for (size_t l = 0; l < 4; ++l)
    if (!seen[l]) throw std::invalid_argument(fmt::format("map '{}': landmark '{}' is missing", m.name_, kLandmarkLetters[l]));
  for (int y = 1; y <= m.height_; ++y) {
    for (int x = 1; x <= m.width_; ++x) {
      if (m.blocked(x, y)) continue;
      ++m.walkable_;
      bool is_landmark = false;
      for (const Cell& c : m.landmarks_) is_landmark |= (c == Cell{x, y});
      if (!is_landmark) m.start_cells_.push_back(Cell{x, y});
    }
  }
  return m;
}

std::string GridMap::ascii() const {
  std::string out;
  for (int y = 0; y < height_ + 2; ++y) {
    for (int x = 0; x < width_ + 2; ++x) {
      char c = blocked(x, y) ? '#' : '.';
      for (size_t l = 0; l < 4; ++l)
        if (landmarks_[l] == Cell{x, y}) c = kLandmarkLetters[l];
      out.push_back(c);
    }
    out.push_back('\n');
  }
  return out;
}

namespace {

// docs/ENVIRONMENTS.md. Shifted maps move every landmark one (shift1) or two (shift2) cells towards the
// middle row; the blocked cells stay where they are.
const std::map<std::string, std::string_view>& map_sources() {
  static const std::map<std::string, std::string_view> sources = {
      {"small",
       "########\n"
       "#R.#..G#\n"
       "#..#...#\n"
       "#......#\n"
       "#......#\n"
       "#.#.#..#\n"
       "#Y#.#B.#\n"
       "########\n"},
      {"small-shift1",
       "########\n"
       "#..#...#\n"
       "#R.#..G#\n"
       "#......#\n"
       "#......#\n"
       "#Y#.#B.#\n"
       "#.#.#..#\n"
       "########\n"},
      {"small-shift2",
       "########\n"
       "#..#...#\n"
       "#..#...#\n"
       "#R....G#\n"
       "#Y...B.#\n"
       "#.#.#..#\n"
       "#.#.#..#\n"
       "########\n"},
      {"large",
       "##########\n"
       "#R..#...G#\n"
       "#...#....#\n"
       "#........#\n"
       "#........#\n"
       "#........#\n"
       "#........#\n"
       "#.#..#...#\n"
       "#Y#..#B..#\n"
       "##########\n"},
      {"large-shift1",
       "##########\n"
       "#...#....#\n"
       "#R..#...G#\n"
       "#........#\n"
       "#........#\n"
       "#........#\n"
       "#........#\n"
       "#Y#..#B..#\n"
       "#.#..#...#\n"
       "##########\n"},
      {"large-shift2",
       "##########\n"
       "#...#....#\n"
       "#...#....#\n"
       "#R......G#\n"
       "#........#\n"
       "#........#\n"
       "#Y....B..#\n"
       "#.#..#...#\n"
       "#.#..#...#\n"
       "##########\n"},
  };
  return sources;
}

}  // namespace

std::vector<std::string> builtin_map_names() {
  std::vector<std::string> names;
  for (const auto& [name, src] : map_sources()) names.push_back(name);
  return names;
}

const GridMap& builtin_map(const std::string& name) {
  static const std::map<std::string, GridMap> parsed = [] {
    std::map<std::string, GridMap> m;
    for (const auto& [n, src] : map_sources()) m.emplace(n, GridMap::parse(src, n));
    return m;
  }();
  auto it = parsed.find(name);
  if (it == parsed.end()) {
    throw std::invalid_argument(fmt::format("unknown map '{}'; known maps: {}", name, fmt::join(builtin_map_names(), ", ")));
  }
  return it->second;
}

}  // namespace msol::envs
