// `msol experiment NAME... [--seeds 1,2] [--jobs N] [--budget-scale X] [--out DIR] [--plan]` and
// `msol experiment list`: plans, runs (parallel processes, one thread each) and aggregates the paper's figures,
// defined as data in experiments/.
#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "apps/commands.h"
#include "exp/aggregate.h"
#include "exp/experiment.h"
#include "exp/launcher.h"
#include "exp/slurm.h"
#include "exp/status.h"
#include "inspect/option_maps.h"
#include "io/config.h"
#include "io/fs.h"
#include "train/run_config.h"
#include "train/run_loop.h"

namespace msol::apps {
namespace fs = std::filesystem;
namespace {

struct ExperimentArgs {
  std::vector<std::string> names;
  std::string seeds;
  int jobs = 0;
  double budget_scale = 1.0;
  std::string out = "runs/experiments";
  std::string experiments_dir;
  bool plan_only = false;
  bool quiet = false;
  bool aggregate_only = false;
  std::string launcher = "local";
  exp::SlurmOptions slurm;
  int index = -1;  // `element`: the array element (default $SLURM_ARRAY_TASK_ID)
  bool seeds_given = false, scale_given = false, experiments_given = false;
};

// The experiments folder: --experiments, $MSOL_EXPERIMENTS, ./experiments, or the source tree's.
fs::path experiments_dir(const ExperimentArgs& args) {
  if (!args.experiments_dir.empty()) return args.experiments_dir;
  if (const char* env = std::getenv("MSOL_EXPERIMENTS"); env && *env) return env;
  if (fs::exists("experiments/runs.toml")) return "experiments";
  return fs::path(MSOL_SOURCE_DIR) / "experiments";
}

std::vector<int> parse_seeds(const std::string& text) {
  std::vector<int> seeds;
  if (text.empty()) return seeds;
  std::string item;
  std::stringstream ss(text);
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const long v = std::strtol(item.c_str(), &end, 10);
    if (item.empty() || *end != '\0' || v < 0)
      throw std::runtime_error(fmt::format("--seeds {}: expected integers >= 0 separated by commas (1,2,3)", text));
    seeds.push_back(int(v));
  }
  return seeds;
}

std::string duration(double s) {
  if (!std::isfinite(s)) return "?";
  if (s < 90) return fmt::format("{:.0f} s", s);
  if (s < 5400) return fmt::format("{:.0f} min", s / 60);
  return fmt::format("{:.1f} h", s / 3600);
}

std::string frames_text(double f) {
  if (f >= 1e6) return fmt::format("{:.1f}M", f / 1e6);
  return fmt::format("{:.0f}k", f / 1e3);
}

// Frames per second and evaluation seconds per (config, phase), measured on this machine and cached in
// OUT/speeds.json (runs of equal speed keys share one measurement).
class SpeedBook {
 public:
  explicit SpeedBook(fs::path file) : file_(std::move(file)) {
    std::ifstream f(file_);
    if (f) {
      try {
        cache_ = nlohmann::json::parse(f);
      } catch (const nlohmann::json::exception&) {
        cache_ = nlohmann::json::object();
      }
    }
  }
  // side_by_side > 1: measured with that many copies running at once (what a run meets under --jobs N).
  train::PhaseSpeed of(const exp::PlannedRun& run, const std::string& phase, int side_by_side) {
    const std::string tag = side_by_side > 1 ? fmt::format("\nside by side {}", side_by_side) : "";
    const std::string key = fmt::format("{:016x}", std::hash<std::string>{}(phase + "\n" + run.speed_key + tag));
    if (cache_.contains(key)) return {cache_[key].at("fps").get<double>(), cache_[key].at("eval_seconds").get<double>()};
    io::Config config(train::run_config_schema());
    config.merge_string(run.config_toml, run.config_file.string());
    std::fprintf(stderr, "measuring %s (%s phase%s) on this machine...\n", run.id.c_str(), phase.c_str(),
                 side_by_side > 1 ? fmt::format(", {} side by side", side_by_side).c_str() : "");
    const train::PhaseSpeed s = train::measure_phase_speed(config, phase, 1.0, side_by_side);
    cache_[key] = {{"fps", s.fps}, {"eval_seconds", s.eval_seconds}, {"run", run.id}, {"phase", phase},
                   {"side_by_side", side_by_side}};
    fs::create_directories(file_.parent_path());
    io::write_file_atomic(file_.string(), cache_.dump(2) + "\n");
    return s;
  }

 private:
  fs::path file_;
  nlohmann::json cache_ = nlohmann::json::object();
};

double predicted_seconds(SpeedBook& speeds, const exp::PlannedRun& r, int side_by_side) {
  if (r.state == exp::RunState::Finished) return 0.0;
  double s = 0.0;
  for (const auto& [phase, budget] : {std::pair{"train", r.train}, std::pair{"transfer", r.transfer}}) {
    if (!budget) continue;
    const train::PhaseSpeed v = speeds.of(r, phase, side_by_side);
    s += double(budget->frames()) / v.fps + double(budget->evaluations) * v.eval_seconds;
  }
  return s;
}

int print_plan(exp::Plan& plan, int jobs) {
  SpeedBook speeds(plan.options.out / "speeds.json");
  // Alone for one process; with --jobs N, as N runs side by side slow each other down (caches, memory bus), each
  // run's speed is measured with N copies at once (at most one per core).
  const int side_by_side = std::clamp(jobs, 1, int(std::max(1u, std::thread::hardware_concurrency())));
  std::vector<double> seconds, shared;
  for (const auto& r : plan.runs) {
    seconds.push_back(predicted_seconds(speeds, r, 1));
    shared.push_back(side_by_side > 1 ? predicted_seconds(speeds, r, side_by_side) : seconds.back());
  }
  std::printf("%-34s %5s %-14s %-17s %9s %9s %-12s %9s\n", "run", "seed", "algo", "family", "train", "transfer", "state",
              "predicted");
  double frames = 0, serial = 0;
  for (size_t i = 0; i < plan.runs.size(); ++i) {
    const auto& r = plan.runs[i];
    std::printf("%-34s %5d %-14s %-17s %9s %9s %-12s %9s\n", r.id.c_str(), r.seed, r.algo.c_str(), r.family.c_str(),
                r.train ? frames_text(double(r.train->frames())).c_str() : "-",
                r.transfer ? frames_text(double(r.transfer->frames())).c_str() : "-", exp::run_state_name(r.state),
                duration(shared[i]).c_str());
    if (r.state != exp::RunState::Finished) frames += double(r.frames()), serial += seconds[i];
  }
  std::printf("\n%zu runs, %s frames to run; one process: %s; with --jobs %d: %s (predicted on this machine from "
              "frames/s and evaluation time measured alone and %d side by side, one thread per run)\n",
              plan.runs.size(), frames_text(frames).c_str(), duration(serial).c_str(), jobs,
              duration(exp::predict_wall_seconds(plan, shared, jobs)).c_str(), side_by_side);
  return 0;
}

void render_fig3(const exp::Plan& plan, const exp::ExperimentDef& e, const fs::path& scripts) {
  for (int seed : plan.seeds_of_experiment(e)) {
    const int i = plan.index_of(e.render, seed);
    if (i < 0 || plan.runs[size_t(i)].state != exp::RunState::Finished) continue;
    const fs::path dir = plan.options.out / "results" / e.name / fmt::format("seed{}", seed);
    train::OptionMapRequest req;
    req.run_dir = plan.runs[size_t(i)].dir.string();
    train::write_option_maps(train::option_maps(req), dir.string());
    const std::string cmd =
        fmt::format("/usr/bin/python3 '{}' '{}' >/dev/null 2>&1", (scripts / "plot_option_maps.py").string(), dir.string());
    if (std::system(cmd.c_str()) != 0) std::fprintf(stderr, "msol experiment: could not draw %s\n", dir.c_str());
  }
}

// What `status` and the aggregation job need to plan the same runs again: OUT/launch.json, written by each launch.
void save_launch(const ExperimentArgs& args, const exp::Plan& plan, const fs::path& experiments) {
  nlohmann::json j = {{"names", args.names}, {"budget_scale", args.budget_scale},
                      {"experiments", fs::absolute(experiments).string()}};
  if (!args.seeds.empty()) j["seeds"] = args.seeds;
  fs::create_directories(plan.options.out);
  io::write_file_atomic((plan.options.out / "launch.json").string(), j.dump(2) + "\n");
}

// `status`: the flags not given default to those of the last launch into --out.
void apply_saved_launch(ExperimentArgs& args) {
  const fs::path file = fs::absolute(args.out) / "launch.json";
  if (!fs::exists(file)) return;
  try {
    const nlohmann::json j = nlohmann::json::parse(io::read_file(file.string(), "the launch record"));
    if (!args.scale_given) args.budget_scale = j.value("budget_scale", 1.0);
    if (!args.seeds_given) args.seeds = j.value("seeds", std::string());
    if (!args.experiments_given) args.experiments_dir = j.value("experiments", std::string());
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(fmt::format("{}: unreadable ({}); pass --seeds and --budget-scale of the launch",
                                         file.string(), e.what()));
  }
}

int print_status(const exp::Plan& plan) {
  const auto queue = exp::slurm_queue();
  const std::vector<exp::RunStatusRow> rows = exp::run_statuses(plan, queue);
  std::map<exp::RunStatus, int> counts;
  std::printf("%-34s %5s %-12s %s\n", "run", "seed", "state", "detail");
  for (const auto& row : rows) {
    const exp::PlannedRun& r = plan.runs[row.run];
    std::printf("%-34s %5d %-12s %s\n", r.id.c_str(), r.seed, exp::run_status_name(row.status), row.detail.c_str());
    ++counts[row.status];
  }
  std::string summary;
  for (const auto s : {exp::RunStatus::Finished, exp::RunStatus::Running, exp::RunStatus::Queued,
                       exp::RunStatus::Interrupted, exp::RunStatus::Failed, exp::RunStatus::NotStarted})
    if (counts[s]) summary += fmt::format("{}{} {}", summary.empty() ? "" : ", ", counts[s], exp::run_status_name(s));
  std::printf("\n%zu runs: %s%s\n", rows.size(), summary.c_str(), queue ? "" : " (no Slurm queue here)");
  return 0;
}

// Curves, tables and figures of every experiment of the plan, from its finished runs.
void aggregate_plan(const exp::Plan& plan) {
  const fs::path scripts = fs::path(MSOL_SOURCE_DIR) / "scripts";  // the plotting scripts of this build
  for (const exp::ExperimentDef* e : plan.experiments) {
    const exp::ExperimentResult r = exp::aggregate_experiment(plan, *e);
    if (!e->panels.empty()) {
      const std::string md = exp::write_results(r);
      if (const std::string why = exp::plot_results(r, "/usr/bin/python3", scripts / "plot_experiment.py"); !why.empty())
        std::fprintf(stderr, "msol experiment: %s: %s\n", e->name.c_str(), why.c_str());
      std::printf("%s", md.c_str());
    }
    if (!e->render.empty()) render_fig3(plan, *e, scripts);
    std::printf("results: %s\n\n", r.dir.c_str());
  }
}

// The `msol` arguments that plan the same runs again (the Slurm aggregation job).
std::vector<std::string> replan_args(const ExperimentArgs& args, const exp::Plan& plan, const fs::path& experiments) {
  std::vector<std::string> a = {"experiment"};
  a.insert(a.end(), args.names.begin(), args.names.end());
  a.insert(a.end(), {"--out", plan.options.out.string(), "--experiments", fs::absolute(experiments).string(),
                     "--budget-scale", fmt::format("{}", args.budget_scale), "--aggregate-only"});
  if (!args.seeds.empty()) a.insert(a.end(), {"--seeds", args.seeds});
  return a;
}

int submit(const ExperimentArgs& args, exp::Plan& plan, const fs::path& experiments) {
  exp::SlurmOptions o = args.slurm;
  o.msol_binary = fs::canonical("/proc/self/exe");
  o.aggregate_args = replan_args(args, plan, experiments);
  save_launch(args, plan, experiments);
  const exp::SlurmSubmission sub = exp::submit_slurm(plan, o);
  if (sub.array_jobs.empty()) {
    std::printf("all %d runs have finished; nothing to submit\n", sub.finished);
    aggregate_plan(plan);
    return 0;
  }
  for (size_t l = 0; l < sub.array_jobs.size(); ++l)
    std::printf("submitted job array %s: %d run(s)%s\n", sub.array_jobs[l].c_str(), sub.array_sizes[l],
                l ? fmt::format(", after job {}", sub.array_jobs[l - 1]).c_str() : "");
  std::printf("submitted job %s: aggregation, after the arrays\n", sub.aggregate_job.c_str());
  std::printf("%d run(s) submitted, %d already finished; scripts in %s\n", sub.submitted, sub.finished, sub.dir.c_str());
  std::printf("follow it: msol experiment status %s --out %s\n", fmt::format("{}", fmt::join(args.names, " ")).c_str(),
              plan.options.out.c_str());
  return 0;
}

int run_experiment(ExperimentArgs args) {
  if (!args.names.empty() && args.names[0] == "element") {
    if (args.names.size() != 2)
      throw std::runtime_error("usage: msol experiment element MANIFEST [--index I] (run by Slurm array elements)");
    return exp::run_element(args.names[1], args.index);
  }
  const bool status = !args.names.empty() && args.names[0] == "status";
  if (status) {
    args.names.erase(args.names.begin());
    if (args.names.empty()) throw std::runtime_error("usage: msol experiment status NAME... --out DIR");
    apply_saved_launch(args);
  }
  const fs::path experiments = experiments_dir(args);
  const exp::Catalogue catalogue = exp::Catalogue::load(experiments);
  if (args.names.size() == 1 && args.names[0] == "list") {
    for (const auto& e : catalogue.experiments) {
      std::printf("%-11s %s (%zu seed%s)\n            paper: %s\n", e.name.c_str(), e.title.c_str(), e.seeds.size(),
                  e.seeds.size() == 1 ? "" : "s", e.claim.c_str());
    }
    return 0;
  }
  exp::PlanOptions options;
  options.seeds = parse_seeds(args.seeds);
  options.budget_scale = args.budget_scale;
  options.out = fs::absolute(args.out);
  exp::Plan plan = exp::make_plan(catalogue, args.names, options);
  const int jobs = args.jobs > 0 ? args.jobs : int(std::max(1u, std::thread::hardware_concurrency()));
  if (status) return print_status(plan);
  if (args.plan_only) return print_plan(plan, jobs);
  if (args.aggregate_only) {
    aggregate_plan(plan);
    int finished = 0;
    for (const auto& r : plan.runs) finished += r.state == exp::RunState::Finished;
    std::printf("%d of %zu runs finished\n", finished, plan.runs.size());
    return 0;
  }
  if (args.launcher == "slurm") return submit(args, plan, experiments);

  save_launch(args, plan, experiments);
  exp::LaunchOptions launch;
  launch.jobs = jobs;
  launch.msol_binary = fs::canonical("/proc/self/exe");
  launch.quiet = args.quiet;
  const exp::LaunchResult result = exp::launch(plan, launch);
  if (result.signal) {
    std::fprintf(stderr, "msol experiment: stopped by signal %d; run the same command again to continue\n", result.signal);
    return 128 + result.signal;
  }
  aggregate_plan(plan);
  std::printf("%d runs finished now, %d already finished, %d failed, %d not run\n", result.finished, result.skipped,
              result.failed, result.not_run);
  for (const auto& f : result.failures) std::fprintf(stderr, "msol experiment: failed: %s\n", f.c_str());
  return result.failed > 0 || result.not_run > 0 ? 1 : 0;
}

}  // namespace

void register_experiment(CLI::App& app) {
  auto* sub = app.add_subcommand("experiment", "Run a figure of the paper (or `list` them): planned runs in parallel, "
                                               "then curves, tables and plots");
  auto args = std::make_shared<ExperimentArgs>();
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
  sub->add_flag("--aggregate-only", args->aggregate_only, "Write curves, tables and figures of the finished runs; run nothing");
  sub->add_option("--index", args->index, "`element`: the array element (default $SLURM_ARRAY_TASK_ID)");
  sub->callback([args, seeds, scale, dir] {
    args->seeds_given = seeds->count() > 0;
    args->scale_given = scale->count() > 0;
    args->experiments_given = dir->count() > 0;
    select_command([args] { return run_experiment(*args); });
  });
}

}  // namespace msol::apps
