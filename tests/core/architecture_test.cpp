// docs/ARCHITECTURE.md is the one-page map: at most 120 lines of at most 400 characters, and its room table
// names every file stem of every room of src/ and nothing that is not there. No function of src/ or apps/ is
// longer than 80 lines (scripts/function_lengths.py).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <string>
#include <vector>

#include "../common/shell.h"

namespace {
namespace fs = std::filesystem;

std::vector<std::string> map_lines() {
  std::ifstream in(std::string(MSOL_SOURCE_DIR) + "/docs/ARCHITECTURE.md");
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

TEST(Architecture, TheMapIsOnePage) {
  const std::vector<std::string> lines = map_lines();
  ASSERT_FALSE(lines.empty());
  EXPECT_LE(lines.size(), 120u);
  for (size_t i = 0; i < lines.size(); ++i) EXPECT_LE(lines[i].size(), 400u) << "line " << i + 1;
}

TEST(Architecture, TheRoomTableNamesEveryFileStemOfEveryRoomOfSrc) {
  // Rows "| `src/ROOM/` | what | `a`, `b`, ... |": the files cell's backticked names.
  const std::regex row(R"(^\| `src/([a-z_]+)/` \|[^|]*\|(.*)\|\s*$)"), name("`([a-z_0-9]+)`");
  std::map<std::string, std::set<std::string>> listed;
  for (const std::string& line : map_lines()) {
    std::smatch m;
    if (!std::regex_match(line, m, row)) continue;
    const std::string cell = m[2];
    for (auto it = std::sregex_iterator(cell.begin(), cell.end(), name); it != std::sregex_iterator(); ++it)
      listed[m[1]].insert((*it)[1]);
  }
  std::map<std::string, std::set<std::string>> tree;
  for (const auto& room : fs::directory_iterator(fs::path(MSOL_SOURCE_DIR) / "src")) {
    if (!room.is_directory()) continue;
    auto& stems = tree[room.path().filename().string()];
    for (const auto& f : fs::directory_iterator(room.path()))
      if (f.path().extension() == ".h" || f.path().extension() == ".cpp") stems.insert(f.path().stem().string());
  }
  for (const auto& [room, stems] : tree) {
    ASSERT_TRUE(listed.count(room)) << "src/" << room << "/ has no row in docs/ARCHITECTURE.md";
    for (const std::string& s : stems) EXPECT_TRUE(listed[room].count(s)) << "src/" << room << "/" << s << " is not on the map";
    for (const std::string& s : listed[room]) EXPECT_TRUE(stems.count(s)) << "the map names src/" << room << "/" << s << ", which is not in the tree";
  }
  for (const auto& [room, names] : listed) EXPECT_TRUE(tree.count(room)) << "the map has a room src/" << room << "/ not in the tree";
}

TEST(Architecture, NoFunctionIsLongerThanEightyLines) {
  const auto r = msol::testing::shell("/usr/bin/python3 " + std::string(MSOL_SOURCE_DIR) +
                                      "/scripts/function_lengths.py --check --max 80");
  EXPECT_EQ(r.status, 0) << r.out;
}

}  // namespace
