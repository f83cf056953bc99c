// `msol play` without the terminal: one episode of one task of a family, from a list of actions or from keys,
// reported as renderings or as one JSON object per step. The command reads the keys; everything else is here.
#pragma once

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "envs/env.h"
#include "envs/task_family.h"

namespace msol::envs {

struct PlayRequest {
  std::string family;
  std::string task;
  std::string phase = "train";  // "train" | "test"
  FamilySettings settings;
  uint64_t seed = 1;            // the episode uses the stream of env 0 of a run with this seed
  bool json = false;            // one JSON object per step on `out` (the board then goes to `board`)
};

// The episode's environment, reset: the family and task the request names (std::invalid_argument naming the
// valid ones otherwise), seeded as the engine seeds env 0 of a run.
struct PlaySession {
  explicit PlaySession(const PlayRequest& request);
  PlayRequest request;
  std::unique_ptr<TaskFamily> family;
  Phase phase = Phase::Train;
  int task = 0;
  std::unique_ptr<Env> env;
  Rng rng;
  std::vector<std::string> action_names;
};

// Action numbers separated by whitespace and/or commas; each must be a valid action (std::invalid_argument
// naming the bad one and the valid actions).
std::vector<int> parse_actions(const std::string& text, const std::vector<std::string>& action_names);

// Continuous families: one action per step, steps separated by ';' or newlines, each spec.action_dim numbers
// separated by commas or spaces, e.g. "1,0; 0.5,-0.5". Each must be finite and within the bounds
// (std::invalid_argument naming the step, the component and the bounds).
std::vector<std::vector<float>> parse_continuous_actions(const std::string& text, const EnvSpec& spec);

// Prints episode progress as JSON lines (`out`) or as renderings (`out`, or `board` when JSON is on and the
// player needs to see the board).
class PlayReporter {
 public:
  // footer: printed under every board (the key help when interactive); clear: redraw in place.
  PlayReporter(std::ostream& out, std::ostream& board, bool json, bool show_board,
               std::vector<std::string> action_names, std::string footer = "", bool clear = false);
  void reset(const Env& env);
  void step(const Env& env, int t, int action, const StepOutcome& outcome);
  void step(const Env& env, int t, const std::vector<float>& action, const StepOutcome& outcome);
  void finish(int steps, bool ended, size_t unused_actions);

 private:
  std::ostream& board();
  void draw(const std::string& header, const Env& env);
  void step_done(const Env& env, int t, nlohmann::ordered_json action, const std::string& action_text,
                 const StepOutcome& outcome);
  void flush();
  std::ostream& out_;
  std::ostream& board_;
  bool json_, show_board_, clear_;
  std::vector<std::string> action_names_;
  std::string footer_;
  double episode_return_ = 0.0;
};

// Plays `script` until it runs out or the episode ends.
void play_script(PlaySession& session, const std::vector<int>& script, PlayReporter& report);
void play_script(PlaySession& session, const std::vector<std::vector<float>>& script, PlayReporter& report);

// Keys as the player's terminal gives them, arrows decoded to w/s/d/a; negative: end of input.
inline constexpr int kQuitKey = -1;
inline constexpr int kUnknownKey = -2;
// The action a key means: the digits, '.' (noop) and the family's keys; kQuitKey for q, Ctrl-C, Ctrl-D or the
// end of input, kUnknownKey otherwise.
int action_for_key(int key, const std::vector<KeyBinding>& keys, int num_actions);
// The one line of keys under an interactive board.
std::string key_help(const TaskFamily& family, int num_actions);
// Plays keys from `next_key` until the episode ends or the player quits; an unknown key says so on `messages`.
void play_keys(PlaySession& session, const std::function<int()>& next_key, PlayReporter& report,
               std::ostream& messages);

// The subcommand's help: the generic keys, then each registered family's keys (families with the same keys,
// such as taxi and taxi-large, share a line).
std::string play_help();

}  // namespace msol::envs
