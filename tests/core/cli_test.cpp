// The msol command line as a user runs it: exit codes, output formats, bad input.
#include <gtest/gtest.h>

#include "../common/shell.h"

#include <array>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <sys/wait.h>

namespace {
namespace fs = std::filesystem;

using Result = msol::testing::ShellResult;
Result run(const std::string& args) { return msol::testing::run_msol(args); }

std::vector<std::string> lines(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string l; std::getline(ss, l);) out.push_back(l);
  return out;
}

TEST(Cli, EnvsJsonListsEveryFamilyWithItsSpec) {
  const Result r = run("envs --json");
  ASSERT_EQ(r.status, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j.size(), 4u);
  EXPECT_EQ(j[0].at("name"), "taxi");
  EXPECT_EQ(j[0].at("obs_dim"), 72);
  EXPECT_EQ(j[0].at("num_actions"), 6);
  EXPECT_EQ(j[0].at("tasks").size(), 12u);
}

TEST(Cli, PlayJsonPrintsTheResetStateThenOneObjectPerStepUntilDropoff) {
  const Result r = run("play taxi --task R-G --seed 3 --actions 1,5,1,1 --json");
  ASSERT_EQ(r.status, 0) << r.out;
  const auto l = lines(r.out);
  ASSERT_EQ(l.size(), 3u) << r.out;
  const auto first = nlohmann::json::parse(l[0]), last = nlohmann::json::parse(l[2]);
  EXPECT_EQ(first.at("t"), 0);
  EXPECT_TRUE(first.at("action").is_null());
  EXPECT_NEAR(last.at("reward").get<double>(), 2.0, 1e-6);
  EXPECT_TRUE(last.at("terminated").get<bool>());
  for (const char* k : {"t", "action", "reward", "terminated", "truncated", "obs_index", "x", "y", "passenger"})
    EXPECT_TRUE(last.contains(k)) << k;
}

TEST(Cli, PlayWithAnUnknownTaskExitsTwoNamingTheValidTasks) {
  const Result r = run("play taxi --task X-Y --actions 1");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.out.find("R-G"), std::string::npos) << r.out;
}

TEST(Cli, TrainWithAnUnknownConfigKeyExitsTwoSuggestsTheKeyAndWritesNothing) {
  const fs::path out = fs::temp_directory_path() / ("msol_cli_typo_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const Result r = run("train " + std::string(MSOL_SOURCE_DIR) + "/configs/quick.toml --set train.lr_rate=0.1 --out " + out.string());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.out.find("train.lr"), std::string::npos) << r.out;
  EXPECT_EQ(lines(r.out).size(), 1u) << r.out;
  EXPECT_FALSE(fs::exists(out));
}

TEST(Cli, TrainWithAnOutOfRangeValueExitsTwo) {
  const Result r = run("train --set train.lr=-1 --out /nonexistent/x");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.out.find("train.lr"), std::string::npos) << r.out;
}

TEST(Cli, TrainFromAMissingCheckpointExitsTwo) {
  const fs::path out = fs::temp_directory_path() / ("msol_cli_from_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const Result r = run("train --set phases=transfer --from /nonexistent.ckpt --out " + out.string());
  EXPECT_EQ(r.status, 2) << r.out;
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
