// `msol watch` as a user sees it: the frame in a terminal (under tmux), one JSON object per step whose rewards
// add up to the return and whose options change only where one terminated, the Moving Bandits trace, bad input.
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "../common/shell.h"
#include "test_support.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

using Result = testing::ShellResult;
using testing::shell;
Result msol(const std::string& args) { return testing::run_msol(args); }

std::vector<std::string> lines(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string l; std::getline(ss, l);) out.push_back(l);
  return out;
}

const char* kSmallWatch =
    " --set model.hidden=32 --set model.hidden2=16 --set model.option_embed=8 --set model.features=32"
    " --set log.interval_frames=300 --set eval.interval_frames=600 --set eval.episodes_per_task=1 --set threads=1";

// Tiny trained runs, made once for the whole file.
class Watch : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = testing::fresh_dir("watch");
    fs::create_directories(root_);
    const std::string configs = std::string(MSOL_SOURCE_DIR) + "/configs/";
    const Result taxi = msol("train " + configs + "taxi-msol.toml --quiet --out " + taxi_run() + kSmallWatch +
                             " --set train.frames_per_task=3000 --set transfer.frames_per_task=300");
    ASSERT_EQ(taxi.status, 0) << taxi.out;
    const Result bandits = msol("train " + configs + "moving-bandits-msol.toml --quiet --out " + bandit_run() +
                                kSmallWatch + " --set env.bandit_tasks=2 --set phases=train --set train.frames_per_task=600");
    ASSERT_EQ(bandits.status, 0) << bandits.out;
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static std::string taxi_run() { return (root_ / "taxi").string(); }
  static std::string bandit_run() { return (root_ / "bandits").string(); }
  static fs::path root_;
};
fs::path Watch::root_;

std::vector<nlohmann::json> json_steps(const std::string& out) {
  std::vector<nlohmann::json> steps;
  for (const std::string& l : lines(out)) steps.push_back(nlohmann::json::parse(l));
  return steps;
}

TEST_F(Watch, JsonStepsAddUpToTheReturnAndOptionsChangeOnlyWhereOneTerminated) {
  for (const char* mode : {"", " --sampled"}) {
    const Result r = msol("watch " + taxi_run() + " --task G-Y --seed 4 --episodes 2 --json" + mode);
    ASSERT_EQ(r.status, 0) << r.out;
    const std::vector<nlohmann::json> steps = json_steps(r.out);
    ASSERT_FALSE(steps.empty());
    double sum = 0.0;
    int previous_option = -1, episodes = 0, t = 0;
    for (const nlohmann::json& s : steps) {
      for (const char* key : {"episode", "t", "action", "action_name", "reward", "return", "option", "option_label",
                              "terminated_option", "master_chose", "terminated", "truncated", "x", "y", "passenger"})
        ASSERT_TRUE(s.contains(key)) << key << " missing in " << s.dump();
      EXPECT_EQ(s.at("t").get<int>(), ++t);
      sum += s.at("reward").get<double>();
      EXPECT_NEAR(s.at("return").get<double>(), sum, 1e-6);
      const int option = s.at("option");
      if (t == 1) {
        EXPECT_TRUE(s.at("master_chose").get<bool>());
        EXPECT_FALSE(s.at("terminated_option").get<bool>());
      } else if (option != previous_option) {
        EXPECT_TRUE(s.at("terminated_option").get<bool>()) << "option changed without a termination at " << s.dump();
      }
      previous_option = option;
      if (s.at("terminated").get<bool>() || s.at("truncated").get<bool>()) {
        // Taxi: -0.1 per step, but +2 for the dropoff that ends the episode.
        const double expected = s.at("terminated").get<bool>() ? -0.1 * (t - 1) + 2.0 : -0.1 * t;
        EXPECT_NEAR(sum, expected, 1e-5);
        ++episodes;
        sum = 0.0;
        t = 0;
      }
    }
    EXPECT_EQ(episodes, 2);
    EXPECT_EQ(steps.back().at("episode").get<int>(), 2);
  }
}

TEST_F(Watch, TheSameSeedReplaysTheSameGreedyEpisode) {
  const Result a = msol("watch " + taxi_run() + " --task R-B --seed 9 --json");
  const Result b = msol("watch " + taxi_run() + " --task R-B --seed 9 --json");
  ASSERT_EQ(a.status, 0) << a.out;
  EXPECT_EQ(a.out, b.out);
}

TEST_F(Watch, TransferPhaseReplaysTheTestTasks) {
  const Result r = msol("watch " + taxi_run() + " --phase test --task Y-B --json");
  ASSERT_EQ(r.status, 0) << r.out;
  // Test tasks start with the passenger waiting.
  EXPECT_EQ(json_steps(r.out).front().at("passenger").get<double>(), 0.0);
}

TEST_F(Watch, MovingBanditsPrintsOneReadableTraceLinePerStep) {
  const Result r = msol("watch " + bandit_run());
  ASSERT_EQ(r.status, 0) << r.out;
  const std::vector<std::string> l = lines(r.out);
  ASSERT_GE(l.size(), 52u) << r.out;  // title, the start, 50 steps, the end
  EXPECT_NE(l[0].find("moving-bandits, task"), std::string::npos) << l[0];
  int steps = 0;
  for (const std::string& line : l)
    if (line.rfind("t=", 0) == 0 && line.rfind("t=0 ", 0) != 0) {
      ++steps;
      EXPECT_NE(line.find(" option "), std::string::npos) << line;
      EXPECT_NE(line.find("agent ("), std::string::npos) << line;
    }
  EXPECT_EQ(steps, 50);
  EXPECT_NE(l.back().find("over after 50 steps"), std::string::npos) << l.back();
}

// Continuous actions (point-bandits): MSOL's Gaussian options and the flat Gaussian policy replay with one float
// vector per step within the bounds, the rewards adding up to the return, the option changing only where the
// master chose, the same steps from the same seed.
TEST_F(Watch, ContinuousRunsReplayTheirForceVectorsWithOptionsAndReturns) {
  const std::string configs = std::string(MSOL_SOURCE_DIR) + "/configs/";
  const std::string small = " --quiet --set env.bandit_tasks=2 --set env.envs_per_task=2 --set eval.episodes_per_task=1";
  const fs::path point = root_ / "point-msol", flat = root_ / "point-flat";
  ASSERT_EQ(msol("train " + configs + "point-bandits-msol.toml --out " + point.string() + small +
                 " --set train.frames_per_task=500 --set transfer.frames_per_task=200").status, 0);
  ASSERT_EQ(msol("train " + configs + "point-bandits-flat.toml --out " + flat.string() + small +
                 " --set transfer.frames_per_task=200").status, 0);
  for (const auto& [run, options] : {std::pair{point, 2}, std::pair{flat, 1}}) {
    for (const char* mode : {"", " --sampled"}) {
      const std::string args = "watch " + run.string() + " --task goal1-1 --phase test --seed 3 --json" + mode;
      const Result r = msol(args);
      ASSERT_EQ(r.status, 0) << args << ": " << r.out.substr(0, 400);
      const std::vector<nlohmann::json> steps = json_steps(r.out);
      ASSERT_EQ(steps.size(), 50u) << args;  // one episode of the 50-step limit
      double sum = 0.0;
      int last_option = -1;
      for (const nlohmann::json& j : steps) {
        ASSERT_TRUE(j.at("action").is_array()) << j.dump();
        ASSERT_EQ(j.at("action").size(), 2u);
        for (const auto& f : j.at("action")) EXPECT_TRUE(f.get<double>() >= -1.0 && f.get<double>() <= 1.0) << j.dump();
        EXPECT_TRUE(j.at("action_name").is_null());
        sum += j.at("reward").get<double>();
        EXPECT_NEAR(j.at("return").get<double>(), sum, 1e-6);
        const int option = j.at("option").get<int>();
        EXPECT_TRUE(option >= 0 && option < options) << j.dump();
        if (!j.at("master_chose").get<bool>()) {
          EXPECT_EQ(option, last_option) << j.dump();
        }
        last_option = option;
      }
      EXPECT_TRUE(steps.front().at("master_chose").get<bool>());
      EXPECT_TRUE(steps.back().at("truncated").get<bool>());
      EXPECT_EQ(msol(args).out, r.out) << "the same seed gives other steps";
    }
  }
  // The terminal view names the force vector.
  const Result view = msol("watch " + point.string() + " --task goal1-1 --phase test");
  ASSERT_EQ(view.status, 0) << view.out;
  EXPECT_NE(view.out.find("t=1 option "), std::string::npos) << view.out.substr(0, 400);
  EXPECT_NE(view.out.find(" action ("), std::string::npos) << view.out.substr(0, 400);
}

TEST_F(Watch, BadInputIsOneLineAndANonZeroExit) {
  const fs::path mlsh = root_ / "mlsh";
  fs::create_directories(mlsh);
  std::ofstream(mlsh / "config.toml") << testing::config_from("moving-bandits-mlsh.toml", {}).to_toml();
  const fs::path point = root_ / "point";  // a continuous run: its config and a (never read) final checkpoint
  fs::create_directories(point / "checkpoints");
  std::ofstream(point / "config.toml") << testing::config_from("point-bandits-msol.toml", {}).to_toml();
  std::ofstream(point / "checkpoints" / "train-final.ckpt") << "x";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"watch " + (root_ / "nowhere").string(), "does not exist"},
      {"watch " + taxi_run() + " --task X-Y", "unknown task 'X-Y'"},
      {"watch " + taxi_run() + " --phase middle", "--phase 'middle' is unknown"},
      {"watch " + bandit_run() + " --phase test", "has no transfer checkpoint"},
      {"watch " + mlsh.string(), "watch supports msol, distral and flat runs"},
      {"watch " + point.string(), "train-final.ckpt': not a msol checkpoint"},
  };
  for (const auto& [args, message] : cases) {
    const Result r = msol(args);
    EXPECT_NE(r.status, 0) << args;
    EXPECT_EQ(lines(r.out).size(), 1u) << r.out;
    EXPECT_NE(r.out.find(message), std::string::npos) << args << ": " << r.out;
  }
}

// A run whose phase did not finish (periodic checkpoints only) is watched from its newest checkpoint, saying so;
// one with no checkpoint of the phase gets a message naming what its checkpoints folder holds.
TEST_F(Watch, APhaseWithoutItsFinalCheckpointIsWatchedFromItsNewestOneOrNamesWhatExists) {
  const fs::path partial = root_ / "partial";
  const std::string configs = std::string(MSOL_SOURCE_DIR) + "/configs/";
  const Result stopped = msol("train " + configs + "taxi-msol.toml --quiet --out " + partial.string() + kSmallWatch +
                              " --set train.frames_per_task=3000 --stop-after-updates 5");
  ASSERT_EQ(stopped.status, 128 + 15) << stopped.out;
  const Result periodic = msol("watch " + partial.string() + " --json --task G-Y");
  EXPECT_EQ(periodic.status, 0) << periodic.out;
  EXPECT_NE(periodic.out.find("the phase did not finish (no -final.ckpt): watching its newest periodic checkpoint"),
            std::string::npos) << periodic.out.substr(0, 400);
  const Result other = msol("watch " + partial.string() + " --phase test");
  EXPECT_NE(other.status, 0);
  EXPECT_EQ(lines(other.out).size(), 1u) << other.out;
  EXPECT_NE(other.out.find("checkpoints/ holds train-"), std::string::npos) << other.out;
  EXPECT_NE(other.out.find("--phase train watches the training phase"), std::string::npos) << other.out;
  for (const auto& e : fs::directory_iterator(partial / "checkpoints")) fs::remove(e.path());
  const Result none = msol("watch " + partial.string());
  EXPECT_NE(none.status, 0);
  EXPECT_NE(none.out.find("no checkpoint at all yet"), std::string::npos) << none.out;
}

// Under tmux (a real terminal): the last frame of the replay stays on screen and shows the taxi where the JSON
// replay of the same seed says it ends.
TEST_F(Watch, InATerminalShowsTheFrameOfTheSameEpisodeAsTheJson) {
  if (shell("tmux -V").status != 0) GTEST_SKIP() << "tmux is not installed (scripts/setup.sh installs it)";
  const Result json = msol("watch " + taxi_run() + " --task G-Y --seed 4 --json");
  ASSERT_EQ(json.status, 0) << json.out;
  const nlohmann::json last = json_steps(json.out).back();

  const std::string session = "msol_watch_test_" + std::to_string(::getpid());
  ASSERT_EQ(shell("tmux new-session -d -s " + session + " -x 200 -y 50 sh").status, 0);
  shell("tmux send-keys -t " + session + " '" + std::string(MSOL_BINARY) + " watch " + taxi_run() +
        " --task G-Y --seed 4 --delay 5' Enter");
  std::string screen;
  for (int i = 0; i < 200 && screen.find("over after") == std::string::npos; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    screen = shell("tmux capture-pane -p -t " + session).out;
  }
  shell("tmux kill-session -t " + session);
  ASSERT_NE(screen.find("over after"), std::string::npos) << screen;

  const std::vector<std::string> l = lines(screen);
  size_t top = 0;
  while (top < l.size() && l[top].rfind("msol watch", 0) != 0) ++top;
  ASSERT_LT(top + 11, l.size()) << screen;
  EXPECT_NE(l[top].find("taxi, task G-Y (train phase), greedy, seed 4, episode 1/1"), std::string::npos) << l[top];
  const int t = last.at("t");
  EXPECT_EQ(l[top + 1].rfind(fmt::format("t={} option {}", t, last.at("option_label").get<std::string>()), 0), 0u)
      << l[top + 1];
  // The grid: 8 rows under the title, the step and the event line; the taxi at (x, y), T with the passenger.
  const std::vector<std::string> grid(l.begin() + int(top) + 3, l.begin() + int(top) + 11);
  EXPECT_EQ(grid.front(), "########");
  EXPECT_EQ(grid.back(), "########");
  const int x = last.at("x"), y = last.at("y");
  const char taxi = last.at("passenger").get<double>() > 0 ? 'T' : 't';
  EXPECT_EQ(grid[size_t(y)][size_t(x)], taxi) << screen;
  // The options' timeline ends with the option of the last step.
  EXPECT_NE(screen.find(last.at("option_label").get<std::string>() + "   ('|': the option terminated"), std::string::npos)
      << screen;
  EXPECT_NE(screen.find(fmt::format("episode 1/1 over after {} steps: return {:.2f}", t,
                                    last.at("return").get<double>())),
            std::string::npos)
      << screen;
}

}  // namespace
}  // namespace msol
