// `msol play FAMILY --task NAME`: plays one episode of one task, from a list of actions (--actions or
// stdin) or interactively from the keyboard, printing the rendering or one JSON object per step.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <iostream>
#include <iterator>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/commands.h"
#include "envs/task_family.h"

namespace msol::apps {
namespace {

struct PlayOptions {
  std::string family;
  std::string task;
  std::string phase = "train";
  std::string split = "all";
  std::string actions;
  bool actions_given = false;
  uint64_t seed = 1;
  int shift = 0;
  int time_limit = 50;
  double scramble = 0.0;
  bool plus_action = false;
  bool json = false;
};

// "0 noop, 1 up, ..." from the family's action names.
std::string action_list(const std::vector<std::string>& names) {
  std::string out;
  for (size_t a = 0; a < names.size(); ++a) out += fmt::format("{}{} {}", a ? ", " : "", a, names[a]);
  return out;
}

envs::Phase parse_phase(const std::string& phase) {
  if (phase == "train") return envs::Phase::Train;
  if (phase == "test") return envs::Phase::Test;
  throw std::invalid_argument(fmt::format("--phase '{}' is unknown; use train or test", phase));
}

int find_task(const envs::TaskFamily& family, envs::Phase phase, const std::string& name) {
  const std::vector<std::string> tasks = family.tasks(phase);
  for (size_t k = 0; k < tasks.size(); ++k)
    if (tasks[k] == name) return int(k);
  if (name.empty())
    throw std::invalid_argument(fmt::format("--task is required; {} tasks of {}: {}", envs::phase_name(phase),
                                            family.name(), fmt::join(tasks, ", ")));
  throw std::invalid_argument(fmt::format("unknown task '{}' for {} ({} phase); valid tasks: {}", name, family.name(),
                                          envs::phase_name(phase), fmt::join(tasks, ", ")));
}

// Action numbers separated by whitespace and/or commas; each must be a valid action of the environment.
std::vector<int> parse_actions(const std::string& text, const std::vector<std::string>& action_names) {
  const int num_actions = int(action_names.size());
  std::vector<int> out;
  size_t i = 0;
  auto is_sep = [](char c) { return c == ',' || c == ' ' || c == '\t' || c == '\n' || c == '\r'; };
  while (i < text.size()) {
    if (is_sep(text[i])) {
      ++i;
      continue;
    }
    size_t j = i;
    while (j < text.size() && !is_sep(text[j])) ++j;
    const std::string token = text.substr(i, j - i);
    int value = 0;
    const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), value);
    if (ec != std::errc() || end != token.data() + token.size())
      throw std::invalid_argument(fmt::format("action '{}' (number {}) is not an integer", token, out.size() + 1));
    if (value < 0 || value >= num_actions)
      throw std::invalid_argument(fmt::format("action {} (number {}) is out of range; actions are {}", value,
                                              out.size() + 1, action_list(action_names)));
    out.push_back(value);
    i = j;
  }
  return out;
}

// Integral values print as integers ("x": 3), others as the shortest round-trip double.
nlohmann::ordered_json number(double v) {
  if (std::floor(v) == v && std::fabs(v) < 9.0e15) return static_cast<int64_t>(v);
  return v;
}

nlohmann::ordered_json step_json(const envs::Env& env, int t, std::optional<int> action, const envs::StepOutcome& out) {
  nlohmann::ordered_json j;
  j["t"] = t;
  j["action"] = action ? nlohmann::ordered_json(*action) : nlohmann::ordered_json(nullptr);
  // Rewards are floats; round to 6 decimals so that -0.1 prints as -0.1.
  j["reward"] = number(std::round(double(out.reward) * 1e6) / 1e6);
  j["terminated"] = out.terminated;
  j["truncated"] = out.truncated;
  const int active = env.spec().obs_active;
  if (active == 0) {
    j["obs_index"] = nullptr;
  } else {
    std::vector<int64_t> idx(static_cast<size_t>(active));
    env.write_obs_index(idx.data());
    j["obs_index"] = active == 1 ? nlohmann::ordered_json(idx[0]) : nlohmann::ordered_json(idx);
  }
  for (const auto& [name, value] : env.readable_state()) j[name] = number(value);
  return j;
}

// Prints episode progress as JSON lines (stdout) or as renderings (stdout, or stderr when JSON is on and the
// player needs to see the board).
class Reporter {
 public:
  // footer: printed under every board (the key help when interactive); clear: redraw in place.
  Reporter(bool json, bool show_board, std::vector<std::string> action_names, std::string footer = "",
           bool clear = false)
      : json_(json),
        show_board_(show_board),
        clear_(clear),
        action_names_(std::move(action_names)),
        footer_(std::move(footer)) {}

  void reset(const envs::Env& env) {
    if (json_) std::cout << step_json(env, 0, std::nullopt, envs::StepOutcome{}).dump() << "\n";
    if (show_board_) draw("t=0 (reset)\n", env);
    flush();
  }

  void step(const envs::Env& env, int t, int action, const envs::StepOutcome& out) {
    episode_return_ += out.reward;
    if (json_) std::cout << step_json(env, t, action, out).dump() << "\n";
    if (show_board_) {
      draw(fmt::format("t={} action {} ({}) reward {:g}{}{}\n", t, action, action_names_[size_t(action)],
                       out.reward, out.terminated ? "  TERMINATED" : "", out.truncated ? "  TRUNCATED" : ""),
           env);
    }
    flush();
  }

  void finish(int steps, bool ended, size_t unused_actions) {
    if (!show_board_) return;
    board() << fmt::format("{} after {} steps, return {:.4g}{}\n", ended ? "episode over" : "stopped", steps,
                           episode_return_,
                           unused_actions ? fmt::format(" ({} actions left unused)", unused_actions) : "");
    flush();
  }

 private:
  std::ostream& board() { return json_ ? std::cerr : std::cout; }
  void draw(const std::string& header, const envs::Env& env) {
    if (clear_) board() << "\033[H\033[2J";
    board() << header << env.render();
    if (!footer_.empty()) board() << footer_ << "\n";
  }
  void flush() {
    std::cout.flush();
    std::cerr.flush();
  }
  bool json_, show_board_, clear_;
  std::vector<std::string> action_names_;
  std::string footer_;
  double episode_return_ = 0.0;
};

// Puts the terminal into single-key mode (no line buffering, no echo, Ctrl-C as a key) and restores it.
class RawTerminal {
 public:
  RawTerminal() {
    if (tcgetattr(STDIN_FILENO, &saved_) != 0) return;
    termios raw = saved_;
    raw.c_lflag &= ~tcflag_t(ICANON | ECHO | ISIG);
    raw.c_cc[VMIN] = 1;
    raw.c_cc[VTIME] = 0;
    active_ = tcsetattr(STDIN_FILENO, TCSANOW, &raw) == 0;
  }
  ~RawTerminal() {
    if (active_) tcsetattr(STDIN_FILENO, TCSANOW, &saved_);
  }
  RawTerminal(const RawTerminal&) = delete;
  RawTerminal& operator=(const RawTerminal&) = delete;

 private:
  termios saved_{};
  bool active_ = false;
};

// Returns the byte read, or -1 at end of input.
int read_key() {
  unsigned char c = 0;
  return read(STDIN_FILENO, &c, 1) == 1 ? int(c) : -1;
}

// The generic keys around the family's own.
std::string key_help(const envs::TaskFamily& family, int num_actions) {
  return fmt::format("0-{} action number; {}; . noop; q quit", num_actions - 1, family.key_hints());
}

constexpr int kQuit = -1;
constexpr int kUnknownKey = -2;

// Maps a key (after decoding arrow escape sequences to 'w', 's', 'd', 'a') to an action, kQuit or kUnknownKey.
int action_for_key(int key, const std::vector<envs::KeyBinding>& keys, int num_actions) {
  if (key == kUnknownKey) return kUnknownKey;
  if (key < 0 || key == 'q' || key == 'Q' || key == 3 || key == 4) return kQuit;  // EOF, q, Ctrl-C, Ctrl-D
  if (key >= '0' && key <= '9') return key - '0' < num_actions ? key - '0' : kUnknownKey;
  if (key == '.') return 0;
  for (const envs::KeyBinding& b : keys)
    if (key == int(static_cast<unsigned char>(b.key))) return b.action;
  return kUnknownKey;
}

// Reads one key; decodes ESC [ A/B/C/D (arrow keys) to w/s/d/a.
int read_player_key() {
  int key = read_key();
  if (key != 27) return key;
  if (read_key() != '[') return kUnknownKey;
  switch (read_key()) {
    case 'A': return 'w';
    case 'B': return 's';
    case 'C': return 'd';
    case 'D': return 'a';
    default: return kUnknownKey;
  }
}

int run_play(const PlayOptions& o) {
  if (o.family.empty())
    throw std::invalid_argument(fmt::format("FAMILY is required; families: {}", fmt::join(envs::family_names(), ", ")));
  envs::FamilySettings settings;
  settings.shift = o.shift;
  settings.split = o.split;
  settings.plus_action = o.plus_action;
  settings.scramble = o.scramble;
  settings.time_limit = o.time_limit;
  const auto family = envs::make_family(o.family, settings);
  const envs::Phase phase = parse_phase(o.phase);
  const int task = find_task(*family, phase, o.task);
  const std::unique_ptr<envs::Env> env = family->make_env(task, phase);
  const std::vector<std::string> action_names = family->action_names();
  const int num_actions = env->spec().num_actions;

  const bool interactive = !o.actions_given && isatty(STDIN_FILENO) == 1;
  std::vector<int> script;
  if (o.actions_given) {
    script = parse_actions(o.actions, action_names);
  } else if (!interactive) {
    const std::string text{std::istreambuf_iterator<char>(std::cin), std::istreambuf_iterator<char>()};
    script = parse_actions(text, action_names);
  }

  // The same stream the engine gives env 0 of a run with this seed.
  envs::Rng rng(envs::derive_seed(o.seed, 0));
  env->reset(rng);
  const std::string footer =
      interactive ? fmt::format("{} {} ({} phase, seed {}). Keys: {}", family->name(), o.task, o.phase, o.seed,
                                key_help(*family, num_actions))
                  : "";
  const bool clear = interactive && isatty(o.json ? STDERR_FILENO : STDOUT_FILENO) == 1;
  Reporter report(o.json, interactive || !o.json, action_names, footer, clear);
  report.reset(*env);

  int t = 0;
  bool ended = false;
  if (interactive) {
    const std::vector<envs::KeyBinding> keys = family->play_keys();
    RawTerminal raw;
    while (!ended) {
      const int action = action_for_key(read_player_key(), keys, num_actions);
      if (action == kQuit) break;
      if (action == kUnknownKey) {
        std::cerr << "not an action key\n";
        continue;
      }
      const envs::StepOutcome out = env->step(action, rng);
      report.step(*env, ++t, action, out);
      ended = out.terminated || out.truncated;
    }
    report.finish(t, ended, 0);
    return 0;
  }
  size_t next = 0;
  while (!ended && next < script.size()) {
    const int action = script[next++];
    const envs::StepOutcome out = env->step(action, rng);
    report.step(*env, ++t, action, out);
    ended = out.terminated || out.truncated;
  }
  report.finish(t, ended, script.size() - next);
  return 0;
}

// The subcommand's help: the generic keys, then each registered family's keys (families with the same keys,
// such as taxi and taxi-large, share a line).
std::string play_help() {
  std::vector<std::pair<std::vector<std::string>, std::string>> groups;  // (family names, key hints)
  for (const std::string& name : envs::family_names()) {
    const std::string hints = envs::make_family(name)->key_hints();
    const auto same = std::find_if(groups.begin(), groups.end(), [&](const auto& g) { return g.second == hints; });
    if (same == groups.end())
      groups.push_back({{name}, hints});
    else
      same->first.push_back(name);
  }
  std::string out =
      "Play one episode of one task. With --actions (or actions piped on stdin) the actions are applied in order\n"
      "until the episode ends; with stdin a terminal, keys choose the actions:\n"
      "  all families: digits = action number, '.' = noop, q (or Ctrl-C/Ctrl-D) = quit\n";
  for (const auto& [names, hints] : groups) out += fmt::format("  {}: {}\n", fmt::join(names, ", "), hints);
  return out + "Output: the rendering and reward after each step, or with --json one JSON object per line (reset first).";
}

}  // namespace

void register_play(CLI::App& app) {
  auto* sub = app.add_subcommand("play", play_help());
  auto o = std::make_shared<PlayOptions>();
  sub->add_option("family", o->family, "Environment family (see `msol envs`)");
  sub->add_option("--task", o->task, "Task name, e.g. R-G (taxi) or goal0-0 (moving-bandits)");
  sub->add_option("--phase", o->phase, "train or test (test: passenger never on board, shifted maps)")
      ->capture_default_str();
  sub->add_option("--seed", o->seed, "Run seed; the episode uses the stream of env 0 of that run")
      ->capture_default_str();
  auto* actions = sub->add_option("--actions", o->actions, "Comma- or space-separated action numbers, e.g. 3,3,5");
  sub->add_flag("--json", o->json, "One JSON object per line: t, action, reward, terminated, truncated, obs_index, state");
  sub->add_option("--shift", o->shift, "Taxi: test-phase landmarks moved by 0, 1 or 2 cells")->capture_default_str();
  sub->add_option("--split", o->split, "Taxi: all or gen (train 8 tasks, test the 4 held out)")->capture_default_str();
  sub->add_flag("--plus-action", o->plus_action, "Append a one-hot of the last action to the observation");
  sub->add_option("--scramble", o->scramble, "taxi-directional: probability an action is ignored and rot re-drawn")
      ->capture_default_str();
  sub->add_option("--time-limit", o->time_limit, "Steps before truncation")->capture_default_str();
  sub->callback([o, actions] {
    o->actions_given = actions->count() > 0;
    select_command([o] { return run_play(*o); });
  });
}

}  // namespace msol::apps
