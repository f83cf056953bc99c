// `msol experiment NAME... [--seeds 1,2] [--jobs N] [--budget-scale X] [--out DIR] [--plan]` and
// `msol experiment list | status NAME... | element MANIFEST`: the arguments of exp::run_experiment (exp/session.h),
// which plans, runs (parallel processes, one thread each, or Slurm job arrays) and aggregates the paper's figures.
#include <CLI/CLI.hpp>

#include <filesystem>
#include <memory>

#include "apps/commands.h"
#include "exp/session.h"

namespace msol::apps {

void register_experiment(CLI::App& app) {
  auto* sub = app.add_subcommand("experiment", "Run a figure of the paper (or `list` them): planned runs in parallel, "
                                               "then curves, tables and plots");
  auto args = std::make_shared<exp::ExperimentRequest>();
  sub->add_option("names", args->names,
                  "fig2a fig2b fig2c fig3 fig4a fig4b fig4c fig5 fig6, all, or list; `status NAME... --out DIR` shows "
                  "each run of a launch (finished, running, queued, interrupted, failed, not started)")
      ->required();
  auto* seeds = sub->add_option("--seeds", args->seeds, "Comma-separated seeds (default: each experiment's, the paper's 5)");
  sub->add_option("--jobs", args->jobs, "Parallel runs, one thread each (default: the number of cores)")
      ->check(CLI::Range(1, 1024));
  auto* scale = sub->add_option("--budget-scale", args->budget_scale,
                                "Multiply every budget (frames per task) and log/eval/checkpoint interval by this")
                    ->check(CLI::PositiveNumber);
  sub->add_option("--out", args->out, "Output root: runs/, logs/, configs/, results/<name>/ (default runs/experiments)");
  auto* dir = sub->add_option("--experiments", args->experiments_dir, "Folder of experiment files (default: experiments/)");
  sub->add_flag("--plan", args->plan_only, "Print the runs, their frames and predicted time; run nothing");
  sub->add_flag("--quiet", args->quiet, "No live progress line");
  sub->add_option("--launcher", args->launcher,
                  "local: run here, --jobs at a time (default); slurm: submit job arrays with sbatch and return")
      ->check(CLI::IsMember({"local", "slurm"}));
  sub->add_option("--partition", args->slurm.partition, "Slurm: the partition (default: the cluster's)");
  sub->add_option("--time", args->slurm.time, "Slurm: time limit of each run, HH:MM:SS (default: the partition's)");
  sub->add_option("--sbatch-arg", args->slurm.sbatch_args,
                  "Slurm: a further sbatch argument for every job, e.g. --sbatch-arg=--account=rl (repeatable)")
      ->allow_extra_args(false);
  sub->add_option("--records", args->records,
                  "Folder of run records to keep, e.g. in the repository: finished runs OUT lacks are taken from it "
                  "first, and every finished run is written to it after the launch or aggregation");
  sub->add_flag("--aggregate-only", args->aggregate_only, "Write curves, tables and figures of the finished runs; run nothing");
  sub->add_option("--index", args->index, "`element`: the array element (default $SLURM_ARRAY_TASK_ID)");
  sub->callback([args, seeds, scale, dir] {
    args->seeds_given = seeds->count() > 0;
    args->scale_given = scale->count() > 0;
    args->experiments_given = dir->count() > 0;
    select_command([args] {
      exp::ExperimentRequest request = *args;
      request.msol_binary = std::filesystem::canonical("/proc/self/exe");
      request.source_dir = MSOL_SOURCE_DIR;
      return exp::run_experiment(request);
    });
  });
}

}  // namespace msol::apps
