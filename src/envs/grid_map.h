// Grid maps are data: an ASCII picture with '#' for blocked cells and letters for landmarks, parsed once.
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <vector>

namespace msol::envs {

struct Cell {
  int x = 0;  // 1..width on the interior, 0 and width+1 are the border
  int y = 0;  // 1..height, y = 1 at the top
  bool operator==(const Cell& o) const { return x == o.x && y == o.y; }
  bool operator!=(const Cell& o) const { return !(*this == o); }
};

// The four Taxi landmarks in the canonical order used by task names.
enum class Landmark : int { R = 0, G = 1, Y = 2, B = 3 };
constexpr std::array<char, 4> kLandmarkLetters = {'R', 'G', 'Y', 'B'};

class GridMap {
 public:
  // Parses rows of equal length; the outer ring must be '#'. Letters R, G, Y, B mark landmarks
  // (walkable). Throws std::invalid_argument naming the problem on a malformed map.
  static GridMap parse(std::string_view ascii, std::string name);

  const std::string& name() const { return name_; }
  int width() const { return width_; }    // interior width
  int height() const { return height_; }  // interior height
  int num_cells() const { return width_ * height_; }
  bool blocked(int x, int y) const { return blocked_[static_cast<size_t>(y * (width_ + 2) + x)] != 0; }
  Cell landmark(Landmark l) const { return landmarks_[static_cast<size_t>(l)]; }
  // Walkable interior cells that are not landmarks, row by row: the Taxi start cells.
  const std::vector<Cell>& start_cells() const { return start_cells_; }
  int walkable_count() const { return walkable_; }
  std::string ascii() const;

 private:
  std::string name_;
  int width_ = 0, height_ = 0, walkable_ = 0;
  std::vector<char> blocked_;  // (width+2)*(height+2), including the border
  std::array<Cell, 4> landmarks_{};
  std::vector<Cell> start_cells_;
};

// Maps of docs/ENVIRONMENTS.md, by name: "small", "small-shift1", "small-shift2", "large", "large-shift1",
// "large-shift2". Throws std::invalid_argument listing the known names for an unknown one.
const GridMap& builtin_map(const std::string& name);
std::vector<std::string> builtin_map_names();

}  // namespace msol::envs
