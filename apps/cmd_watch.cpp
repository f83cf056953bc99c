// `msol watch RUN`: replays episodes of a trained run in the terminal (the frame, the active option, where it
// terminates and the master chooses, the reward so far) or as one JSON object per step; inspect/replay.h plays,
// inspect/watch_view.h shows.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <iostream>
#include <memory>
#include <string>
#include <thread>

#include "apps/commands.h"
#include "inspect/replay.h"
#include "inspect/watch_view.h"

namespace msol::apps {
namespace {

struct WatchOptions {
  train::ReplayOptions replay;
  int delay_ms = -1;  // < 0: 250 on a terminal, else 0
  int episodes = 1;
  bool json = false;
};

int run_watch(const WatchOptions& o) {
  if (o.episodes < 1) throw std::invalid_argument(fmt::format("--episodes {}: must be at least 1", o.episodes));
  train::Replay replay(o.replay);
  if (replay.checkpoint().size() < 11 || replay.checkpoint().compare(replay.checkpoint().size() - 11, 11, "-final.ckpt") != 0)
    std::cerr << "msol watch: the phase did not finish (no -final.ckpt): watching its newest periodic checkpoint, "
              << replay.checkpoint() << "\n";
  const bool terminal = !o.json && isatty(STDOUT_FILENO) == 1;
  const int delay = o.delay_ms >= 0 ? o.delay_ms : terminal ? 250 : 0;
  const auto pause = [delay] {
    if (delay > 0) std::this_thread::sleep_for(std::chrono::milliseconds(delay));
  };
  train::WatchScreen screen(std::cout, replay, o.replay, terminal);
  for (int e = 1; e <= o.episodes; ++e) {
    if (!o.json) screen.start(e, o.episodes);
    train::ReplayStep s;
    do {
      pause();
      s = replay.step();
      if (o.json) {
        std::cout << train::watch_step_json(replay, e, s).dump() << "\n";
      } else {
        screen.step(s);
      }
    } while (!s.terminated && !s.truncated);
    if (!o.json) screen.finish(s);
  }
  std::cout.flush();
  return 0;
}

}  // namespace

void register_watch(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "watch",
      "Replay episodes of a trained msol, distral or flat run: the frame, the active option (A, B, ...), the moments\n"
      "an option terminates and the master chooses, and the reward so far; --json prints one object per step.");
  auto o = std::make_shared<WatchOptions>();
  sub->add_option("run", o->replay.run_dir, "Run directory (of `msol train`)")->required();
  sub->add_option("--task", o->replay.task, "Task name of the phase, e.g. R-G; default: its first task");
  sub->add_option("--phase", o->replay.phase,
                  "train (the training checkpoint and tasks) or test (the transfer checkpoint and test tasks); "
                  "default: train if the run has it");
  sub->add_option("--seed", o->replay.seed, "Start states (the same as `msol play --seed`) and samples")
      ->capture_default_str();
  sub->add_option("--delay", o->delay_ms, "Milliseconds between steps (default 250 on a terminal, else 0)");
  sub->add_flag("--sampled", o->replay.sampled, "Sample terminations, options and actions instead of argmax");
  sub->add_option("--episodes", o->episodes, "Episodes to replay")->capture_default_str();
  sub->add_flag("--json", o->json,
                "One JSON object per step: episode, t, action, action_name, reward, return, option, option_label, "
                "primitive, terminated_option, master_chose, terminated, truncated, the state");
  sub->callback([o] { select_command([o] { return run_watch(*o); }); });
}

}  // namespace msol::apps
