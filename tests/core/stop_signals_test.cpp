// The stop signals of a run as its caller (Python, a launcher) sees them: the caller's SIGINT and SIGTERM actions
// come back whole after a run (flags and mask too: restoring with std::signal sets SA_RESTART and drops Python's
// SA_ONSTACK, after which Ctrl-C no longer interrupts a blocking read).
#include <gtest/gtest.h>
#include <signal.h>

#include <filesystem>

#include "train/run.h"
#include "test_support.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

extern "C" void callers_handler(int) {}

const std::vector<std::string> kTiny = {
    "train.frames_per_task=300", "transfer.frames_per_task=150", "log.interval_frames=150", "eval.interval_frames=300",
    "log.checkpoint_interval_frames=300", "model.hidden=32", "model.hidden2=16", "model.features=32",
    "model.option_embed=8", "eval.episodes_per_task=1"};

TEST(StopSignals, ARunGivesTheCallersSignalActionsBackWholeFlagsAndMaskIncluded) {
  struct sigaction mine {}, old_int {}, old_term {};
  mine.sa_handler = callers_handler;
  mine.sa_flags = SA_ONSTACK;  // as Python installs its handler: no SA_RESTART
  sigemptyset(&mine.sa_mask);
  sigaddset(&mine.sa_mask, SIGUSR1);
  ASSERT_EQ(sigaction(SIGINT, &mine, &old_int), 0);
  ASSERT_EQ(sigaction(SIGTERM, &mine, &old_term), 0);
  const fs::path out = testing::fresh_dir("stop_signals_restore");
  train::RunOptions options;
  options.out_dir = out.string();
  options.quiet = true;
  train::run(testing::config_from("taxi-msol.toml", kTiny), options);
  for (const int sig : {SIGINT, SIGTERM}) {
    struct sigaction now {};
    ASSERT_EQ(sigaction(sig, nullptr, &now), 0);
    EXPECT_EQ(now.sa_handler, &callers_handler) << sig;
    EXPECT_EQ(now.sa_flags & (SA_ONSTACK | SA_RESTART | SA_SIGINFO), SA_ONSTACK) << sig << ": flags " << now.sa_flags;
    EXPECT_TRUE(sigismember(&now.sa_mask, SIGUSR1)) << sig;
  }
  sigaction(SIGINT, &old_int, nullptr);
  sigaction(SIGTERM, &old_term, nullptr);
  fs::remove_all(out);
}

}  // namespace
}  // namespace msol
