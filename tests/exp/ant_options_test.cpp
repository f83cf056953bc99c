// scripts/ant_options.py, the verdict on whether a run's options walk (issue 41's criterion: every option at
// least 2 m in 10 s, every two headings at least 60 degrees apart), on option paths written here by hand in the
// format of `msol render-options` (option-maps/option-paths.csv: layout, option, step, x, y).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "../common/shell.h"
#include "../io/temp_dir.h"

namespace msol::exp {
namespace {
namespace fs = std::filesystem;

const fs::path kSource = MSOL_SOURCE_DIR;

struct Walk {
  double heading_deg, metres_per_step;
  int steps = 1000;  // fewer: the ant fell there
};

// A run directory whose option z walks straight along walks[z] from the same start in each of 4 layouts.
fs::path write_run(const fs::path& root, const std::string& name, const std::vector<Walk>& walks) {
  const fs::path run = root / name;
  fs::create_directories(run / "option-maps");
  std::ofstream f(run / "option-maps" / "option-paths.csv");
  f << "layout,option,step,x,y\n";
  for (int layout = 0; layout < 4; ++layout)
    for (size_t z = 0; z < walks.size(); ++z) {
      const double a = walks[z].heading_deg * M_PI / 180.0;
      for (int t = 0; t <= walks[z].steps; ++t)
        f << layout << "," << z << "," << t << "," << 0.1 * layout + t * walks[z].metres_per_step * std::cos(a) << ","
          << t * walks[z].metres_per_step * std::sin(a) << "\n";
    }
  return run;
}

msol::testing::ShellResult verdict(const fs::path& run) {
  return msol::testing::shell("/usr/bin/python3 " + (kSource / "scripts/ant_options.py").string() + " " + run.string());
}

TEST(AntOptions, FourOptionsWalkingApartPassAndTheTableGivesEachDistanceAndHeading) {
  io::testing::TempDir tmp;
  // 0.015 m per step: 3 m in the first 200 steps (10 s); headings 0, 90, 180 and -90 degrees.
  const auto r = verdict(write_run(tmp.path(), "apart", {{0, 0.015}, {90, 0.015}, {180, 0.015}, {-90, 0.015}}));
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("| 0 | 3.00 | 0 | 1.00 |"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("| 1 | 3.00 | 90 | 1.00 |"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("| 3 | 3.00 | -90 | 1.00 |"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("passes (slowest option 3.00 m, closest headings 90 deg apart, 4 of 4"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("1/1 runs"), std::string::npos) << r.out;
}

TEST(AntOptions, ASlowOptionOrTwoAlikeFailAndAFallCountsWhereTheAntFell) {
  io::testing::TempDir tmp;
  // Option 3 walks 3 m but 20 degrees from option 0: 3 distinct directions of 4.
  const auto alike = verdict(write_run(tmp.path(), "alike", {{0, 0.015}, {90, 0.015}, {180, 0.015}, {20, 0.015}}));
  ASSERT_EQ(alike.status, 0) << alike.out;
  EXPECT_NE(alike.out.find("fails (slowest option 3.00 m, closest headings 20 deg apart, 3 of 4"), std::string::npos)
      << alike.out;
  // Option 1 falls after 50 steps (0.75 m): its distance is where it fell, below 2 m.
  const auto fell = verdict(write_run(tmp.path(), "fell", {{0, 0.015}, {90, 0.015, 50}, {180, 0.015}, {-90, 0.015}}));
  ASSERT_EQ(fell.status, 0) << fell.out;
  EXPECT_NE(fell.out.find("| 1 | 0.75 | 90 |"), std::string::npos) << fell.out;
  EXPECT_NE(fell.out.find("fails (slowest option 0.75 m, closest headings 90 deg apart, 3 of 4"), std::string::npos)
      << fell.out;
  EXPECT_NE(fell.out.find("0/1 runs"), std::string::npos) << fell.out;
}

}  // namespace
}  // namespace msol::exp
