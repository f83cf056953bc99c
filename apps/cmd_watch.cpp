// `msol watch RUN`: replays episodes of a trained run in the terminal (the frame, the active option, where it
// terminates and the master chooses, the reward so far) or as one JSON object per step; inspect/replay.h plays.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "apps/commands.h"
#include "inspect/replay.h"

namespace msol::apps {
namespace {

struct WatchOptions {
  train::ReplayOptions replay;
  int delay_ms = -1;  // < 0: 250 on a terminal, else 0
  int episodes = 1;
  bool json = false;
};

// Integral values print as integers, rewards rounded to 6 decimals so that -0.1 prints as -0.1.
nlohmann::ordered_json number(double v) {
  const double r = std::round(v * 1e6) / 1e6;
  if (std::floor(r) == r && std::fabs(r) < 9.0e15) return static_cast<int64_t>(r);
  return r;
}

nlohmann::ordered_json step_json(const train::Replay& replay, int episode, const train::ReplayStep& s) {
  nlohmann::ordered_json j;
  j["episode"] = episode;
  j["t"] = s.t;
  j["action"] = s.action;
  j["action_name"] = replay.action_names().at(size_t(s.action));
  j["reward"] = number(s.reward);
  j["return"] = number(s.return_so_far);
  j["option"] = s.option;
  j["option_label"] = replay.option_label(s.option);
  j["primitive"] = s.primitive;
  j["terminated_option"] = s.terminated_option;
  j["master_chose"] = s.master_chose;
  j["terminated"] = s.terminated;
  j["truncated"] = s.truncated;
  for (const auto& [name, value] : s.state) j[name] = number(value);
  return j;
}

// The terminal view: a header, what happened at this step, the frame and the options' timeline so far.
class Screen {
 public:
  Screen(const train::Replay& replay, const WatchOptions& o, bool terminal)
      : replay_(replay), clear_(terminal), trace_(count_lines(replay.frame()) <= 1),
        title_(fmt::format("msol watch {}: {} {}, task {} ({} phase), {}, seed {}", o.replay.run_dir, replay.algo(),
                           replay.family(), replay.task(), replay.phase(), o.replay.sampled ? "sampled" : "greedy",
                           o.replay.seed)) {}

  void start(int episode, int episodes) {
    timeline_.clear();
    episode_ = fmt::format("episode {}/{}", episode, episodes);
    if (trace_) {
      std::cout << title_ << ", " << episode_ << "\n" << "t=0 " << replay_.frame();
      return;
    }
    draw("t=0 (start)", "", replay_.frame());
  }

  void step(const train::ReplayStep& s) {
    const std::string label = replay_.option_label(s.option);
    if (s.terminated_option) timeline_ += '|';
    timeline_ += s.primitive ? std::string("*") : label;
    std::string event;
    if (s.terminated_option)
      event = fmt::format("option {} terminated; the master chose {}", previous_label_, label);
    else if (s.master_chose && replay_.hierarchical())
      event = fmt::format("the master chose {}", label);
    if (s.terminated) event += fmt::format("{}episode terminated", event.empty() ? "" : "; ");
    if (s.truncated) event += fmt::format("{}time limit", event.empty() ? "" : "; ");
    previous_label_ = label;
    const std::string line = fmt::format("t={} option {} action {} ({}) reward {:g} return {:.2f}", s.t, label,
                                         s.action, replay_.action_names().at(size_t(s.action)), s.reward,
                                         s.return_so_far);
    if (trace_) {
      std::cout << line << (event.empty() ? "" : "  <- " + event) << " | " << s.frame;
      return;
    }
    draw(line, event, s.frame);
  }

  void finish(const train::ReplayStep& s) {
    std::cout << fmt::format("{} over after {} steps: return {:.2f}{}\n", episode_, s.t, s.return_so_far,
                             s.terminated ? "" : " (time limit)");
    std::cout.flush();
  }

 private:
  static int count_lines(const std::string& text) {
    int n = 0;
    for (char c : text) n += c == '\n';
    return n;
  }
  void draw(const std::string& line, const std::string& event, const std::string& frame) {
    if (clear_) std::cout << "\033[H\033[2J";
    std::cout << title_ << ", " << episode_ << "\n" << line << "\n" << (event.empty() ? "" : "  " + event) << "\n"
              << frame;
    if (replay_.hierarchical())
      std::cout << "options: " << timeline_ << "   ('|': the option terminated and the master chose)\n";
    if (!clear_) std::cout << "\n";
    std::cout.flush();
  }

  const train::Replay& replay_;
  bool clear_, trace_;
  std::string title_, episode_, timeline_, previous_label_;
};

int run_watch(const WatchOptions& o) {
  if (o.episodes < 1) throw std::invalid_argument(fmt::format("--episodes {}: must be at least 1", o.episodes));
  train::Replay replay(o.replay);
  const bool terminal = !o.json && isatty(STDOUT_FILENO) == 1;
  const int delay = o.delay_ms >= 0 ? o.delay_ms : terminal ? 250 : 0;
  const auto pause = [delay] {
    if (delay > 0) std::this_thread::sleep_for(std::chrono::milliseconds(delay));
  };
  Screen screen(replay, o, terminal);
  for (int e = 1; e <= o.episodes; ++e) {
    if (!o.json) screen.start(e, o.episodes);
    train::ReplayStep s;
    do {
      pause();
      s = replay.step();
      if (o.json) {
        std::cout << step_json(replay, e, s).dump() << "\n";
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
