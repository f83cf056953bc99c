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
Result run_env(const std::string& env, const std::string& args) {
  return msol::testing::shell(env + " " + std::string(MSOL_BINARY) + " " + args);
}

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
  ASSERT_EQ(j.size(), 9u);
  EXPECT_EQ(j[0].at("name"), "taxi");
  EXPECT_EQ(j[0].at("obs_dim"), 72);
  EXPECT_EQ(j[0].at("num_actions"), 6);
  EXPECT_EQ(j[0].at("action_space"), "discrete");
  EXPECT_EQ(j[0].at("tasks").size(), 12u);
  EXPECT_EQ(j[4].at("name"), "point-bandits");
  EXPECT_EQ(j[4].at("action_space"), "continuous");
  EXPECT_EQ(j[4].at("action_dim"), 2);
  EXPECT_EQ(j[4].at("action_low"), nlohmann::json::array({-1.0, -1.0}));
  EXPECT_EQ(j[5].at("name"), "ant-movement");
  EXPECT_EQ(j[5].at("obs_dim"), 27);
  EXPECT_EQ(j[6].at("action_names").size(), 8u);
  EXPECT_EQ(j[8].at("name"), "ant-directions");
  EXPECT_EQ(j[8].at("obs_dim"), 33);
}

TEST(Cli, EnvsTableShowsContinuousActionSpacesWithTheirBounds) {
  const Result r = run("envs");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("point-bandits            8   2 in [-1,1]"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("ant-movement            27   8 in [-1,1]"), std::string::npos) << r.out;
}

TEST(Cli, PlayJsonDrivesAContinuousFamilyWithScriptedFloatActions) {
  const Result r = run("play point-bandits --task goal0-0 --seed 2 --actions '1,0; 1,0; 0,-1' --json");
  ASSERT_EQ(r.status, 0) << r.out;
  const auto l = lines(r.out);
  ASSERT_EQ(l.size(), 4u) << r.out;
  const auto second = nlohmann::json::parse(l[2]), third = nlohmann::json::parse(l[3]);
  EXPECT_EQ(second.at("action"), nlohmann::json::array({1.0, 0.0}));
  EXPECT_GT(second.at("x").get<double>(), nlohmann::json::parse(l[1]).at("x").get<double>()) << "pushed along +x";
  EXPECT_LT(third.at("vy").get<double>(), 0.0);
  for (const char* k : {"x", "y", "vx", "vy", "g0x", "g0y", "g1x", "g1y", "correct"}) EXPECT_TRUE(third.contains(k)) << k;
}

TEST(Cli, PlayRefusesANanOrOutOfBoundsOrWronglySizedFloatActionInOneLine) {
  for (const auto& [actions, says] :
       {std::pair{"'0,0,0,0,0,0,0,0; nan,0,0,0,0,0,0,0'", "action 2: component 0 = nan is not finite"},
        std::pair{"'0,1.01,0,0,0,0,0,0'", "action 1: component 1 = 1.01 is outside [-1, 1]"},
        std::pair{"'0,0,0,0,0,0,0'", "action 1 has 7 numbers; this family takes 8"}}) {
    const Result r = run(std::string("play ant-bandits --task goal1-1 --actions ") + actions);
    EXPECT_EQ(r.status, 2) << r.out;
    EXPECT_NE(r.out.find(says), std::string::npos) << r.out;
  }
}

TEST(Cli, AMissingModelFileStopsPlayWithOneLineNamingIt) {
  const Result r = run_env("MSOL_ASSETS_DIR=/nonexistent", "play ant-movement --task +x --actions '0,0,0,0,0,0,0,0'");
  EXPECT_NE(r.status, 0);
  EXPECT_EQ(lines(r.out).size(), 1u) << r.out;
  EXPECT_NE(r.out.find("model file /nonexistent/ant.xml: "), std::string::npos) << r.out;
}

TEST(Cli, TrainingADiscreteMethodOnAContinuousFamilyExitsTwoNamingTheMethodsThatCan) {
  const fs::path out = fs::temp_directory_path() / ("msol_cli_continuous_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const Result r = run(std::string("train ") + MSOL_SOURCE_DIR + "/configs/taxi-option-critic.toml --set "
                       "env.family=point-bandits --out " + out.string());
  EXPECT_EQ(r.status, 2) << r.out;
  EXPECT_NE(r.out.find("algo = \"option-critic\" picks discrete actions and env.family = \"point-bandits\" takes 2 "
                       "floats per step; the methods that train continuous actions so far: msol, distral, mlsh, flat, "
                       "random"),
            std::string::npos) << r.out;
  EXPECT_EQ(lines(r.out).size(), 1u) << r.out;
  EXPECT_FALSE(fs::exists(out));
}

// What MSOL with continuous actions cannot do (primitive actions), and a transfer without trained options: one line each, exit 2,
// no run directory.
TEST(Cli, ContinuousMsolRefusesPrimitiveActionsAndATransferWithoutTrainedOptions) {
  const fs::path out = fs::temp_directory_path() / ("msol_cli_continuous_msol_" + std::to_string(::getpid()));
  const std::string config = std::string(MSOL_SOURCE_DIR) + "/configs/point-bandits-msol.toml";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"--set transfer.mode=frozen-primitives", "transfer.mode = \"frozen-primitives\" adds the primitive actions to "
                                                "the master's choices; env.family = \"point-bandits\" has continuous "
                                                "actions: use \"soft\" or \"frozen\""},
      {"--set phases=transfer", "phases = \"transfer\" needs a trained checkpoint: pass --from RUN_DIR_OR_CHECKPOINT"}};
  for (const auto& [sets, says] : cases) {
    fs::remove_all(out);
    const Result r = run("train " + config + " " + sets + " --out " + out.string());
    EXPECT_EQ(r.status, 2) << sets << ": " << r.out;
    EXPECT_NE(r.out.find(says), std::string::npos) << r.out;
    EXPECT_EQ(lines(r.out).size(), 1u) << r.out;
    EXPECT_FALSE(fs::exists(out)) << sets;
  }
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
