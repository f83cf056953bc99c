// `msol envs [--json]`: lists the environment families with observation size, actions, task lists and a
// one-line description, as a table or as a JSON array for scripts.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <iostream>
#include <memory>
#include <string>

#include "apps/commands.h"
#include "envs/task_family.h"

namespace msol::apps {
namespace {

nlohmann::ordered_json family_json(const envs::TaskFamily& f) {
  const envs::EnvSpec& s = f.spec();
  return {{"name", f.name()},
          {"description", f.description()},
          {"obs_dim", s.obs_dim},
          {"obs_active", s.obs_active},
          {"num_actions", s.num_actions},
          {"action_space", s.continuous() ? "continuous" : "discrete"},
          {"action_dim", s.action_dim},
          {"action_low", s.action_low},
          {"action_high", s.action_high},
          {"action_names", f.action_names()},
          {"time_limit", s.time_limit},
          {"tasks", f.tasks(envs::Phase::Train)},
          {"test_tasks", f.tasks(envs::Phase::Test)}};
}

// "6" for six discrete actions, "2 in [-1,1]" for a continuous action of two floats with those bounds.
std::string actions_text(const envs::EnvSpec& s) {
  if (!s.continuous()) return std::to_string(s.num_actions);
  const bool same = std::all_of(s.action_low.begin(), s.action_low.end(), [&](float lo) { return lo == s.action_low[0]; }) &&
                    std::all_of(s.action_high.begin(), s.action_high.end(), [&](float hi) { return hi == s.action_high[0]; });
  return same ? fmt::format("{} in [{:g},{:g}]", s.action_dim, s.action_low[0], s.action_high[0])
              : fmt::format("{} floats", s.action_dim);
}

void print_table() {
  std::cout << fmt::format("{:<18} {:>7} {:>13} {:>11} {:>11} {:>6}  {}\n", "family", "obs_dim", "actions",
                           "train tasks", "test tasks", "limit", "description");
  for (const auto& name : envs::family_names()) {
    const auto f = envs::make_family(name);
    const envs::EnvSpec& s = f->spec();
    std::cout << fmt::format("{:<18} {:>7} {:>13} {:>11} {:>11} {:>6}  {}\n", name, s.obs_dim, actions_text(s),
                             f->tasks(envs::Phase::Train).size(), f->tasks(envs::Phase::Test).size(), s.time_limit,
                             f->description());
  }
  std::cout << "\nTaxi tasks are pickup-dropoff pairs (R-G, R-Y, ...); Moving Bandits tasks name the correct goal.\n"
               "Settings (config [env] section; `msol play` flags): shift 0|1|2 (test landmarks moved), split all|gen\n"
               "(gen: train 8, test R-B G-Y B-G Y-R), plus_action (one-hot last action appended), scramble P\n"
               "(taxi-directional), time_limit N, bandit_tasks N.  `msol envs --json` for the task lists.\n"
               "point-bandits and the ant families are MuJoCo bodies with continuous actions (\"2 in [-1,1]\": two floats\n"
               "per step, each within the bounds); `msol play` drives them with --actions 'a,b; a,b; ...'.\n";
}

}  // namespace

void register_envs(CLI::App& app) {
  auto* sub = app.add_subcommand("envs", "List environment families with observation size, actions and tasks");
  auto json = std::make_shared<bool>(false);
  sub->add_flag("--json", *json,
                "Print a JSON array of {name, description, obs_dim, obs_active, num_actions, action_space, action_dim, "
                "action_low, action_high, action_names, time_limit, tasks, test_tasks}");
  sub->callback([json] {
    select_command([json] {
      if (*json) {
        nlohmann::ordered_json arr = nlohmann::ordered_json::array();
        for (const auto& name : envs::family_names()) arr.push_back(family_json(*envs::make_family(name)));
        std::cout << arr.dump() << "\n";
      } else {
        print_table();
      }
      return 0;
    });
  });
}

}  // namespace msol::apps
