// `msol envs [--json]`: lists the environment families (placeholder until the full command lands).
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <iostream>

#include "apps/commands.h"
#include "envs/task_family.h"

namespace msol::apps {

void register_envs(CLI::App& app) {
  auto* sub = app.add_subcommand("envs", "List environment families with observation size, actions and tasks");
  auto json = std::make_shared<bool>(false);
  sub->add_flag("--json", *json, "Print a JSON array");
  sub->callback([json] {
    select_command([json] {
      nlohmann::json arr = nlohmann::json::array();
      for (const auto& name : envs::family_names()) {
        auto f = envs::make_family(name);
        arr.push_back({{"name", name}, {"obs_dim", f->spec().obs_dim}, {"num_actions", f->spec().num_actions},
                       {"tasks", f->tasks(envs::Phase::Train)}});
      }
      std::cout << arr.dump(*json ? -1 : 2) << "\n";
      return 0;
    });
  });
}

void register_play(CLI::App& app) { app.add_subcommand("play", "Play an episode (not yet implemented)"); }

}  // namespace msol::apps
