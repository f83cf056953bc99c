// msol command-line entry point: dispatches to the subcommands in apps/cmd_*.cpp.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>

#include "apps/commands.h"
#include "models/gemm.h"

int main(int argc, char** argv) {
  CLI::App app{"msol: Multitask Soft Option Learning (training, transfer, baselines, environments)"};
  app.require_subcommand(1);
  msol::apps::register_envs(app);
  msol::apps::register_play(app);
  msol::apps::register_train(app);
  msol::apps::register_bench(app);
  msol::apps::register_experiment(app);
  msol::apps::register_render_options(app);
  msol::apps::register_watch(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  try {
    msol::models::gemm::check_choice();
    return msol::apps::run_selected(app);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "msol: error: %s\n", e.what());
    return 2;
  }
}
