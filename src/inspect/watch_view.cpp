// The JSON of a replayed step and the terminal view of `msol watch`.
#include "inspect/watch_view.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cmath>
#include <ostream>

namespace msol::train {
namespace {

// Integral values print as integers, rewards rounded to 6 decimals so that -0.1 prints as -0.1.
nlohmann::ordered_json number(double v) {
  const double r = std::round(v * 1e6) / 1e6;
  if (std::floor(r) == r && std::fabs(r) < 9.0e15) return static_cast<int64_t>(r);
  return r;
}

int count_lines(const std::string& text) {
  int n = 0;
  for (char c : text) n += c == '\n';
  return n;
}

}  // namespace

nlohmann::ordered_json watch_step_json(const Replay& replay, int episode, const ReplayStep& s) {
  nlohmann::ordered_json j;
  j["episode"] = episode;
  j["t"] = s.t;
  if (replay.continuous()) {
    nlohmann::ordered_json force = nlohmann::ordered_json::array();
    for (float f : s.force) force.push_back(number(f));
    j["action"] = force;
    j["action_name"] = nullptr;
  } else {
    j["action"] = s.action;
    j["action_name"] = replay.action_names().at(size_t(s.action));
  }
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

WatchScreen::WatchScreen(std::ostream& out, const Replay& replay, const ReplayOptions& o, bool clear)
    : out_(out), replay_(replay), clear_(clear), trace_(count_lines(replay.frame()) <= 1),
      title_(fmt::format("msol watch {}: {} {}, task {} ({} phase), {}, seed {}", o.run_dir, replay.algo(),
                         replay.family(), replay.task(), replay.phase(), o.sampled ? "sampled" : "greedy", o.seed)) {}

void WatchScreen::start(int episode, int episodes) {
  timeline_.clear();
  episode_ = fmt::format("episode {}/{}", episode, episodes);
  if (trace_) {
    out_ << title_ << ", " << episode_ << "\n" << "t=0 " << replay_.frame();
    return;
  }
  draw("t=0 (start)", "", replay_.frame());
}

void WatchScreen::step(const ReplayStep& s) {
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
  const std::string action = replay_.continuous()
                                 ? fmt::format("({:.2f})", fmt::join(s.force, ", "))
                                 : fmt::format("{} ({})", s.action, replay_.action_names().at(size_t(s.action)));
  const std::string line =
      fmt::format("t={} option {} action {} reward {:g} return {:.2f}", s.t, label, action, s.reward, s.return_so_far);
  if (trace_) {
    out_ << line << (event.empty() ? "" : "  <- " + event) << " | " << s.frame;
    return;
  }
  draw(line, event, s.frame);
}

void WatchScreen::finish(const ReplayStep& s) {
  out_ << fmt::format("{} over after {} steps: return {:.2f}{}\n", episode_, s.t, s.return_so_far,
                      s.terminated ? "" : " (time limit)");
  out_.flush();
}

void WatchScreen::draw(const std::string& line, const std::string& event, const std::string& frame) {
  if (clear_) out_ << "\033[H\033[2J";
  out_ << title_ << ", " << episode_ << "\n" << line << "\n" << (event.empty() ? "" : "  " + event) << "\n" << frame;
  if (replay_.hierarchical()) out_ << "options: " << timeline_ << "   ('|': the option terminated and the master chose)\n";
  if (!clear_) out_ << "\n";
  out_.flush();
}

}  // namespace msol::train
