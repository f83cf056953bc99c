// Shared test helpers: scratch run directories, configs from the shipped files with overrides, metrics rows.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "io/config.h"
#include "train/run_config.h"

namespace msol::testing {

// An empty path under the temp directory, unique per test process.
inline std::filesystem::path fresh_dir(const std::string& name) {
  const std::filesystem::path p =
      std::filesystem::temp_directory_path() / ("msol_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  return p;
}

// configs/<file> with `section.key=value` overrides applied in order.
inline io::Config config_from(const std::string& file, const std::vector<std::string>& sets) {
  io::Config c(train::run_config_schema());
  c.merge_file(std::string(MSOL_SOURCE_DIR) + "/configs/" + file);
  for (const auto& s : sets) c.set(s);
  return c;
}

// metrics.csv rows as column -> text (the files hold no quoted commas).
inline std::vector<std::map<std::string, std::string>> read_csv(const std::filesystem::path& p) {
  std::ifstream f(p);
  std::string line;
  std::getline(f, line);
  std::vector<std::string> header;
  std::stringstream hs(line);
  for (std::string cell; std::getline(hs, cell, ',');) header.push_back(cell);
  std::vector<std::map<std::string, std::string>> rows;
  while (std::getline(f, line)) {
    std::stringstream ls(line);
    std::map<std::string, std::string> row;
    size_t i = 0;
    for (std::string cell; std::getline(ls, cell, ',');) row[header.at(i++)] = cell;
    rows.push_back(row);
  }
  return rows;
}

}  // namespace msol::testing
