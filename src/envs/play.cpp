// One played episode: the session's environment, the action list, the key map and the reporter's JSON lines
// and boards.
#include "envs/play.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <ostream>
#include <stdexcept>

namespace msol::envs {
namespace {

// "0 noop, 1 up, ..." from the family's action names.
std::string action_list(const std::vector<std::string>& names) {
  std::string out;
  for (size_t a = 0; a < names.size(); ++a) out += fmt::format("{}{} {}", a ? ", " : "", a, names[a]);
  return out;
}

Phase parse_phase(const std::string& phase) {
  if (phase == "train") return Phase::Train;
  if (phase == "test") return Phase::Test;
  throw std::invalid_argument(fmt::format("--phase '{}' is unknown; use train or test", phase));
}

int find_task(const TaskFamily& family, Phase phase, const std::string& name) {
  const std::vector<std::string> tasks = family.tasks(phase);
  for (size_t k = 0; k < tasks.size(); ++k)
    if (tasks[k] == name) return int(k);
  if (name.empty())
    throw std::invalid_argument(fmt::format("--task is required; {} tasks of {}: {}", phase_name(phase), family.name(),
                                            fmt::join(tasks, ", ")));
  throw std::invalid_argument(fmt::format("unknown task '{}' for {} ({} phase); valid tasks: {}", name, family.name(),
                                          phase_name(phase), fmt::join(tasks, ", ")));
}

std::unique_ptr<TaskFamily> family_of(const PlayRequest& r) {
  if (r.family.empty())
    throw std::invalid_argument(fmt::format("FAMILY is required; families: {}", fmt::join(family_names(), ", ")));
  return make_family(r.family, r.settings);
}

// Integral values print as integers ("x": 3), others as the shortest round-trip double.
nlohmann::ordered_json number(double v) {
  if (std::floor(v) == v && std::fabs(v) < 9.0e15) return static_cast<int64_t>(v);
  return v;
}

nlohmann::ordered_json step_json(const Env& env, int t, nlohmann::ordered_json action, const StepOutcome& out) {
  nlohmann::ordered_json j;
  j["t"] = t;
  j["action"] = std::move(action);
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

}  // namespace

PlaySession::PlaySession(const PlayRequest& r)
    : request(r),
      family(family_of(r)),
      phase(parse_phase(r.phase)),
      task(find_task(*family, phase, r.task)),
      env(family->make_env(task, phase)),
      rng(derive_seed(r.seed, 0)),  // the same stream the engine gives env 0 of a run with this seed
      action_names(family->action_names()) {
  env->reset(rng);
}

std::vector<std::vector<float>> parse_continuous_actions(const std::string& text, const EnvSpec& spec) {
  std::vector<std::vector<float>> out;
  size_t begin = 0;
  auto is_space = [](char c) { return c == ',' || c == ' ' || c == '\t' || c == '\r'; };
  while (begin <= text.size()) {
    size_t end = text.find_first_of(";\n", begin);
    if (end == std::string::npos) end = text.size();
    std::vector<float> action;
    size_t i = begin;
    while (i < end) {
      if (is_space(text[i])) {
        ++i;
        continue;
      }
      size_t j = i;
      while (j < end && !is_space(text[j])) ++j;
      const std::string token = text.substr(i, j - i);
      char* stop = nullptr;
      const float value = std::strtof(token.c_str(), &stop);
      if (stop != token.c_str() + token.size())
        throw std::invalid_argument(fmt::format("action {}: '{}' is not a number", out.size() + 1, token));
      action.push_back(value);
      i = j;
    }
    if (!action.empty()) {
      if (int(action.size()) != spec.action_dim)
        throw std::invalid_argument(fmt::format("action {} has {} numbers; this family takes {} per step, e.g. {}",
                                                out.size() + 1, action.size(), spec.action_dim,
                                                fmt::join(std::vector<std::string>(size_t(spec.action_dim), "0"), ",")));
      const std::string why = action_violation(spec, action.data());
      if (!why.empty()) throw std::invalid_argument(fmt::format("action {}: {}", out.size() + 1, why));
      out.push_back(std::move(action));
    }
    begin = end + 1;
  }
  return out;
}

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

PlayReporter::PlayReporter(std::ostream& out, std::ostream& board, bool json, bool show_board,
                           std::vector<std::string> action_names, std::string footer, bool clear)
    : out_(out),
      board_(board),
      json_(json),
      show_board_(show_board),
      clear_(clear),
      action_names_(std::move(action_names)),
      footer_(std::move(footer)) {}

void PlayReporter::reset(const Env& env) {
  if (json_) out_ << step_json(env, 0, nullptr, StepOutcome{}).dump() << "\n";
  if (show_board_) draw("t=0 (reset)\n", env);
  flush();
}

void PlayReporter::step(const Env& env, int t, int action, const StepOutcome& outcome) {
  step_done(env, t, action, fmt::format("{} ({})", action, action_names_[size_t(action)]), outcome);
}

void PlayReporter::step(const Env& env, int t, const std::vector<float>& action, const StepOutcome& outcome) {
  nlohmann::ordered_json values = nlohmann::ordered_json::array();
  std::vector<std::string> parts;
  for (size_t j = 0; j < action.size(); ++j) {
    values.push_back(double(action[j]));
    parts.push_back(fmt::format("{} {:g}", j < action_names_.size() ? action_names_[j] : std::to_string(j), action[j]));
  }
  step_done(env, t, std::move(values), fmt::format("({})", fmt::join(parts, ", ")), outcome);
}

void PlayReporter::step_done(const Env& env, int t, nlohmann::ordered_json action, const std::string& action_text,
                             const StepOutcome& outcome) {
  episode_return_ += outcome.reward;
  if (json_) out_ << step_json(env, t, std::move(action), outcome).dump() << "\n";
  if (show_board_) {
    draw(fmt::format("t={} action {} reward {:g}{}{}\n", t, action_text, outcome.reward,
                     outcome.terminated ? "  TERMINATED" : "", outcome.truncated ? "  TRUNCATED" : ""),
         env);
  }
  flush();
}

void PlayReporter::finish(int steps, bool ended, size_t unused_actions) {
  if (!show_board_) return;
  board() << fmt::format("{} after {} steps, return {:.4g}{}\n", ended ? "episode over" : "stopped", steps,
                         episode_return_, unused_actions ? fmt::format(" ({} actions left unused)", unused_actions) : "");
  flush();
}

std::ostream& PlayReporter::board() { return json_ ? board_ : out_; }

void PlayReporter::draw(const std::string& header, const Env& env) {
  if (clear_) board() << "\033[H\033[2J";
  board() << header << env.render();
  if (!footer_.empty()) board() << footer_ << "\n";
}

void PlayReporter::flush() {
  out_.flush();
  board_.flush();
}

void play_script(PlaySession& s, const std::vector<int>& script, PlayReporter& report) {
  int t = 0;
  bool ended = false;
  size_t next = 0;
  while (!ended && next < script.size()) {
    const int action = script[next++];
    const StepOutcome out = s.env->step(action, s.rng);
    report.step(*s.env, ++t, action, out);
    ended = out.terminated || out.truncated;
  }
  report.finish(t, ended, script.size() - next);
}

void play_script(PlaySession& s, const std::vector<std::vector<float>>& script, PlayReporter& report) {
  int t = 0;
  bool ended = false;
  size_t next = 0;
  while (!ended && next < script.size()) {
    const std::vector<float>& action = script[next++];
    const StepOutcome out = s.env->step_continuous(action.data(), s.rng);
    report.step(*s.env, ++t, action, out);
    ended = out.terminated || out.truncated;
  }
  report.finish(t, ended, script.size() - next);
}

int action_for_key(int key, const std::vector<KeyBinding>& keys, int num_actions) {
  if (key == kUnknownKey) return kUnknownKey;
  if (key < 0 || key == 'q' || key == 'Q' || key == 3 || key == 4) return kQuitKey;  // EOF, q, Ctrl-C, Ctrl-D
  if (key >= '0' && key <= '9') return key - '0' < num_actions ? key - '0' : kUnknownKey;
  if (key == '.') return 0;
  for (const KeyBinding& b : keys)
    if (key == int(static_cast<unsigned char>(b.key))) return b.action;
  return kUnknownKey;
}

std::string key_help(const TaskFamily& family, int num_actions) {
  return fmt::format("0-{} action number; {}; . noop; q quit", num_actions - 1, family.key_hints());
}

void play_keys(PlaySession& s, const std::function<int()>& next_key, PlayReporter& report,
               std::ostream& messages) {
  const std::vector<KeyBinding> keys = s.family->play_keys();
  const int num_actions = s.env->spec().num_actions;
  int t = 0;
  bool ended = false;
  while (!ended) {
    const int action = action_for_key(next_key(), keys, num_actions);
    if (action == kQuitKey) break;
    if (action == kUnknownKey) {
      messages << "not an action key\n";
      continue;
    }
    const StepOutcome out = s.env->step(action, s.rng);
    report.step(*s.env, ++t, action, out);
    ended = out.terminated || out.truncated;
  }
  report.finish(t, ended, 0);
}

std::string play_help() {
  std::vector<std::pair<std::vector<std::string>, std::string>> groups;  // (family names, key hints)
  for (const std::string& name : family_names()) {
    const std::string hints = make_family(name)->key_hints();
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

}  // namespace msol::envs
