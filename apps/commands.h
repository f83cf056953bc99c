// Subcommand registration: each apps/cmd_*.cpp adds one subcommand whose callback selects what runs.
#pragma once

#include <functional>

namespace CLI {
class App;
}

namespace msol::apps {

// Called from a subcommand's parse callback: the function main() runs once parsing succeeded.
void select_command(std::function<int()> fn);
int run_selected(CLI::App& app);

void register_envs(CLI::App& app);
void register_play(CLI::App& app);
void register_train(CLI::App& app);
void register_bench(CLI::App& app);
void register_experiment(CLI::App& app);
void register_render_options(CLI::App& app);
void register_watch(CLI::App& app);

}  // namespace msol::apps
