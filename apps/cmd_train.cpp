// `msol train [CONFIG.toml] [--set section.key=value ...] [--out DIR] [--from CHECKPOINT]`: runs the phases the
// config names and writes the run directory; with WORLD_SIZE (torchrun) or in a Slurm step of several tasks, as
// one rank of a run across processes: the arguments of train::train_command (train/train_command.h).
#include <CLI/CLI.hpp>

#include <memory>

#include "apps/commands.h"
#include "train/train_command.h"

namespace msol::apps {

void register_train(CLI::App& app) {
  auto* sub = app.add_subcommand("train", "Train options on the training tasks, then transfer to the test tasks");
  auto args = std::make_shared<train::TrainRequest>();
  sub->add_option("config", args->config_path, "TOML config (default: the paper's Taxi MSOL settings)");
  sub->add_option("--set", args->sets, "Override a config key: section.key=value (repeatable)")->take_all();
  sub->add_option("--out", args->out, "Run directory (default runs/<config>-seed<seed>; must not exist)");
  sub->add_option("--from", args->from, "Trained run directory or checkpoint to start the transfer from");
  sub->add_option("--resume", args->resume, "Continue the run in this directory from its last checkpoint");
  sub->add_flag("--quiet", args->quiet, "No progress output");
  sub->add_option("--stop-after-updates", args->stop_after_updates, "Testing: stop as on SIGTERM after N updates")
      ->group("");
  sub->callback([args] { select_command([args] { return train::train_command(*args); }); });
}

}  // namespace msol::apps
