// The committed results are what the records give: every paper figure's table recomputed from
// docs/results/experiments/scale1/records (`msol experiment NAME --aggregate-only`, about 4 s each) equals its
// committed table.md but for the "Ran with" line; and the Results text of README.md and docs/RESULTS.md equals
// what scripts/results_summary.py writes from the committed results.json files (with every relative link of
// README.md and docs/*.md naming a file).
#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <sstream>
#include <string>

#include "../common/shell.h"
#include "../io/temp_dir.h"
#include "exp_fixture.h"

namespace msol::exp {
namespace {
namespace fs = std::filesystem;

const fs::path kSource = MSOL_SOURCE_DIR;
const fs::path kScale1 = kSource / "docs/results/experiments/scale1";

std::string without_ran_with(const std::string& text) {
  std::istringstream in(text);
  std::string line, out;
  while (std::getline(in, line))
    if (line.rfind("Ran with", 0) != 0) out += line + "\n";
  return out;
}

class CommittedTables : public ::testing::TestWithParam<std::string> {
 protected:
  static void SetUpTestSuite() {  // one copy of the records for every figure
    tmp_ = std::make_unique<io::testing::TempDir>();
    fs::copy(kScale1 / "records", tmp_->path() / "records", fs::copy_options::recursive);
  }
  static void TearDownTestSuite() { tmp_.reset(); }
  static std::unique_ptr<io::testing::TempDir> tmp_;
};
std::unique_ptr<io::testing::TempDir> CommittedTables::tmp_;

TEST_P(CommittedTables, RecomputedFromTheRecordsMatch) {
  const std::string name = GetParam();
  const fs::path out = tmp_->path() / ("out-" + name);
  const auto r = msol::testing::shell("cd " + kSource.string() + " && " + std::string(MSOL_BINARY) + " experiment " +
                                      name + " --out " + out.string() + " --records " +
                                      (tmp_->path() / "records").string() + " --aggregate-only --quiet");
  ASSERT_EQ(r.status, 0) << r.out;
  const fs::path table = out / "results" / name / "table.md";
  ASSERT_TRUE(fs::exists(table)) << r.out;
  EXPECT_EQ(without_ran_with(testing::slurp(table)), without_ran_with(testing::slurp(kScale1 / name / "table.md")))
      << "docs/results/experiments/scale1/" << name << "/table.md differs from what its records give";
}

INSTANTIATE_TEST_SUITE_P(PaperFigures, CommittedTables,
                         ::testing::Values("fig2a", "fig2b", "fig2c", "fig4a", "fig4b", "fig4c", "fig5", "fig6"));

TEST(ResultsSummary, ReadmeAndResultsPageMatchTheJsonAndEveryLinkResolves) {
  const auto r = msol::testing::shell("/usr/bin/python3 " + (kSource / "scripts/results_summary.py").string() +
                                      " --check --root " + kSource.string());
  EXPECT_EQ(r.status, 0) << r.out;
}

}  // namespace
}  // namespace msol::exp
