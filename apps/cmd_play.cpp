// `msol play FAMILY --task NAME`: plays one episode of one task (envs/play.h), from a list of actions (--actions or
// stdin) or interactively from the keyboard, printing the rendering or one JSON object per step.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <termios.h>
#include <unistd.h>

#include <iostream>
#include <iterator>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/commands.h"
#include "envs/play.h"

namespace msol::apps {
namespace {

struct PlayOptions {
  envs::PlayRequest request;
  std::string actions;
  bool actions_given = false;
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

// Reads one key; decodes ESC [ A/B/C/D (arrow keys) to w/s/d/a.
int read_player_key() {
  int key = read_key();
  if (key != 27) return key;
  if (read_key() != '[') return envs::kUnknownKey;
  switch (read_key()) {
    case 'A': return 'w';
    case 'B': return 's';
    case 'C': return 'd';
    case 'D': return 'a';
    default: return envs::kUnknownKey;
  }
}

// Continuous families: scripted float actions only (--actions or stdin), reported like discrete ones.
int run_play_continuous(const PlayOptions& o, envs::PlaySession& session) {
  const envs::EnvSpec& spec = session.env->spec();
  if (!o.actions_given && isatty(STDIN_FILENO) == 1)
    throw std::invalid_argument(fmt::format("{} has continuous actions ({} floats per step); pass them with --actions "
                                            "'a,b,...; a,b,...' or on stdin", session.family->name(), spec.action_dim));
  const std::string text = o.actions_given ? o.actions
                                           : std::string{std::istreambuf_iterator<char>(std::cin),
                                                         std::istreambuf_iterator<char>()};
  const std::vector<std::vector<float>> script = envs::parse_continuous_actions(text, spec);
  envs::PlayReporter report(std::cout, std::cerr, o.request.json, !o.request.json, session.action_names);
  report.reset(*session.env);
  envs::play_script(session, script, report);
  return 0;
}

int run_play(const PlayOptions& o) {
  envs::PlaySession session(o.request);
  if (session.env->spec().continuous()) return run_play_continuous(o, session);
  const bool interactive = !o.actions_given && isatty(STDIN_FILENO) == 1;
  std::vector<int> script;
  if (o.actions_given) {
    script = envs::parse_actions(o.actions, session.action_names);
  } else if (!interactive) {
    const std::string text{std::istreambuf_iterator<char>(std::cin), std::istreambuf_iterator<char>()};
    script = envs::parse_actions(text, session.action_names);
  }
  const envs::PlayRequest& r = o.request;
  const std::string footer =
      interactive ? fmt::format("{} {} ({} phase, seed {}). Keys: {}", session.family->name(), r.task, r.phase, r.seed,
                                envs::key_help(*session.family, session.env->spec().num_actions))
                  : "";
  const bool clear = interactive && isatty(r.json ? STDERR_FILENO : STDOUT_FILENO) == 1;
  envs::PlayReporter report(std::cout, std::cerr, r.json, interactive || !r.json, session.action_names, footer, clear);
  report.reset(*session.env);
  if (!interactive) {
    envs::play_script(session, script, report);
    return 0;
  }
  RawTerminal raw;
  envs::play_keys(session, read_player_key, report, std::cerr);
  return 0;
}

}  // namespace

void register_play(CLI::App& app) {
  auto* sub = app.add_subcommand("play", envs::play_help());
  auto o = std::make_shared<PlayOptions>();
  sub->add_option("family", o->request.family, "Environment family (see `msol envs`)");
  sub->add_option("--task", o->request.task, "Task name, e.g. R-G (taxi) or goal0-0 (moving-bandits)");
  sub->add_option("--phase", o->request.phase, "train or test (test: passenger never on board, shifted maps)")
      ->capture_default_str();
  sub->add_option("--seed", o->request.seed, "Run seed; the episode uses the stream of env 0 of that run")
      ->capture_default_str();
  auto* actions = sub->add_option("--actions", o->actions,
                                  "Comma- or space-separated action numbers, e.g. 3,3,5; continuous families: "
                                  "';'-separated steps of comma-separated floats, e.g. '1,0; 0.5,-0.5'");
  sub->add_flag("--json", o->request.json,
                "One JSON object per line: t, action (a number, or a list for continuous families), reward, "
                "terminated, truncated, obs_index, state");
  envs::FamilySettings& settings = o->request.settings;
  sub->add_option("--shift", settings.shift, "Taxi: test-phase landmarks moved by 0, 1 or 2 cells")->capture_default_str();
  sub->add_option("--split", settings.split, "Taxi: all or gen (train 8 tasks, test the 4 held out)")
      ->capture_default_str();
  sub->add_flag("--plus-action", settings.plus_action, "Append a one-hot of the last action to the observation");
  sub->add_option("--scramble", settings.scramble, "taxi-directional: probability an action is ignored and rot re-drawn")
      ->capture_default_str();
  sub->add_option("--time-limit", settings.time_limit, "Steps before truncation (0: the family's own)")->capture_default_str();
  sub->callback([o, actions] {
    o->actions_given = actions->count() > 0;
    select_command([o] { return run_play(*o); });
  });
}

}  // namespace msol::apps
