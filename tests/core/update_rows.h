// The metrics rows of updates: metrics.csv without the evaluation row before each phase's first update
// (update 0, eval.at_start), for tests that read the training numbers.
#pragma once

#include <algorithm>
#include <map>
#include <string>
#include <vector>

namespace msol::testing {

inline std::vector<std::map<std::string, std::string>> update_rows(std::vector<std::map<std::string, std::string>> rows) {
  rows.erase(std::remove_if(rows.begin(), rows.end(),
                            [](const auto& row) { return row.count("update") && row.at("update") == "0"; }),
             rows.end());
  return rows;
}

}  // namespace msol::testing
