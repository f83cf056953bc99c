// `msol experiment`'s actions on a plan: status table, aggregation (curves, tables, figures, Fig. 3's option
// maps), Slurm submission and the local launch, each with what it prints.
#include "exp/session.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <thread>

#include "exp/aggregate.h"
#include "exp/experiment.h"
#include "exp/forecast.h"
#include "exp/launch_record.h"
#include "exp/launcher.h"
#include "exp/records.h"
#include "exp/status.h"
#include "inspect/option_maps.h"

namespace msol::exp {
namespace fs = std::filesystem;
namespace {

int cores() { return int(std::max(1u, std::thread::hardware_concurrency())); }

LaunchRecord record_of(const ExperimentRequest& r, const fs::path& experiments) {
  return {r.names, r.seeds, r.budget_scale, fs::absolute(experiments)};
}

// `status`: the flags not given default to those of the last launch into --out.
void apply_saved_launch(ExperimentRequest& r) {
  const std::optional<LaunchRecord> saved = read_launch(r.out);
  if (!saved) return;
  if (!r.scale_given) r.budget_scale = saved->budget_scale;
  if (!r.seeds_given) r.seeds = saved->seeds;
  if (!r.experiments_given) r.experiments_dir = saved->experiments.string();
}

void list_experiments(const Catalogue& catalogue) {
  for (const auto& e : catalogue.experiments)
    std::printf("%-11s %s (%zu seed%s)\n            paper: %s\n", e.name.c_str(), e.title.c_str(), e.seeds.size(),
                e.seeds.size() == 1 ? "" : "s", e.claim.c_str());
}

int print_status(const Plan& plan) {
  const auto queue = slurm_queue();
  const std::vector<RunStatusRow> rows = run_statuses(plan, queue);
  std::map<RunStatus, int> counts;
  std::printf("%-34s %5s %-12s %s\n", "run", "seed", "state", "detail");
  for (const auto& row : rows) {
    const PlannedRun& r = plan.runs[row.run];
    std::printf("%-34s %5d %-12s %s\n", r.id.c_str(), r.seed, run_status_name(row.status), row.detail.c_str());
    ++counts[row.status];
  }
  std::string summary;
  for (const auto s : {RunStatus::Finished, RunStatus::Running, RunStatus::Queued, RunStatus::Interrupted,
                       RunStatus::Failed, RunStatus::NotStarted})
    if (counts[s]) summary += fmt::format("{}{} {}", summary.empty() ? "" : ", ", counts[s], run_status_name(s));
  std::printf("\n%zu runs: %s%s\n", rows.size(), summary.c_str(), queue ? "" : " (no Slurm queue here)");
  return 0;
}

// Fig. 3: the option maps of each finished seed of the experiment's render run, drawn beside its results.
void render_option_maps(const Plan& plan, const ExperimentDef& e, const fs::path& scripts) {
  for (int seed : plan.seeds_of_experiment(e)) {
    const int i = plan.index_of(e.render, seed);
    if (i < 0 || plan.runs[size_t(i)].state != RunState::Finished) continue;
    const fs::path dir = plan.options.out / "results" / e.name / fmt::format("seed{}", seed);
    train::OptionMapRequest req;
    req.run_dir = plan.runs[size_t(i)].dir.string();
    train::write_option_maps(train::option_maps(req), dir.string());
    const std::string cmd =
        fmt::format("/usr/bin/python3 '{}' '{}' >/dev/null 2>&1", (scripts / "plot_option_maps.py").string(), dir.string());
    if (std::system(cmd.c_str()) != 0) std::fprintf(stderr, "msol experiment: could not draw %s\n", dir.c_str());
  }
}

// Curves, tables and figures of every experiment of the plan, from its finished runs.
void aggregate_plan(const Plan& plan, const fs::path& scripts) {
  for (const ExperimentDef* e : plan.experiments) {
    const ExperimentResult r = aggregate_experiment(plan, *e);
    if (!e->panels.empty()) {
      const std::string md = write_results(r);
      if (const std::string why = plot_results(r, "/usr/bin/python3", scripts / "plot_experiment.py"); !why.empty())
        std::fprintf(stderr, "msol experiment: %s: %s\n", e->name.c_str(), why.c_str());
      std::printf("%s", md.c_str());
    }
    if (!e->render.empty()) render_option_maps(plan, *e, scripts);
    std::printf("results: %s\n\n", r.dir.c_str());
  }
}

int aggregate_only(const Plan& plan, const fs::path& scripts) {
  aggregate_plan(plan, scripts);
  int finished = 0;
  for (const auto& r : plan.runs) finished += r.state == RunState::Finished;
  std::printf("%d of %zu runs finished\n", finished, plan.runs.size());
  return 0;
}

int submit(const ExperimentRequest& req, Plan& plan, const fs::path& experiments, const fs::path& scripts) {
  SlurmOptions o = req.slurm;
  o.msol_binary = req.msol_binary;
  const LaunchRecord record = record_of(req, experiments);
  o.aggregate_args = replan_args(record, plan.options.out);
  save_launch(record, plan.options.out);
  const SlurmSubmission sub = submit_slurm(plan, o);
  if (sub.array_jobs.empty()) {
    std::printf("all %d runs have finished; nothing to submit\n", sub.finished);
    aggregate_plan(plan, scripts);
    return 0;
  }
  for (size_t l = 0; l < sub.array_jobs.size(); ++l)
    std::printf("submitted job array %s: %d run(s)%s\n", sub.array_jobs[l].c_str(), sub.array_sizes[l],
                l ? fmt::format(", after job {}", sub.array_jobs[l - 1]).c_str() : "");
  std::printf("submitted job %s: aggregation, after the arrays\n", sub.aggregate_job.c_str());
  std::printf("%d run(s) submitted, %d already finished; scripts in %s\n", sub.submitted, sub.finished, sub.dir.c_str());
  std::printf("follow it: msol experiment status %s --out %s\n", fmt::format("{}", fmt::join(req.names, " ")).c_str(),
              plan.options.out.c_str());
  return 0;
}

// --records: the finished runs' records, written after a launch or an aggregation.
void export_to_records(const ExperimentRequest& req, Plan& plan, const Catalogue& catalogue) {
  if (req.records.empty()) return;
  refresh_states(plan);
  const RecordCount n = export_records(plan, catalogue, req.records);
  std::printf("records: %d written, %d unchanged in %s", n.copied, n.present, req.records.c_str());
  if (n.pruned) std::printf("; %d training checkpoint(s) pruned (every run that starts from them has a record)", n.pruned);
  std::printf("\n");
}

int launch_here(const ExperimentRequest& req, Plan& plan, const Catalogue& catalogue, const fs::path& experiments,
                const fs::path& scripts, int jobs) {
  save_launch(record_of(req, experiments), plan.options.out);
  LaunchOptions launch_options;
  launch_options.jobs = jobs;
  launch_options.msol_binary = req.msol_binary;
  launch_options.quiet = req.quiet;
  const LaunchResult result = launch(plan, launch_options);
  export_to_records(req, plan, catalogue);
  if (result.signal) {
    std::fprintf(stderr, "msol experiment: stopped by signal %d; run the same command again to continue\n", result.signal);
    return 128 + result.signal;
  }
  aggregate_plan(plan, scripts);
  std::printf("%d runs finished now, %d already finished, %d failed, %d not run\n", result.finished, result.skipped,
              result.failed, result.not_run);
  for (const auto& f : result.failures) std::fprintf(stderr, "msol experiment: failed: %s\n", f.c_str());
  return result.failed > 0 || result.not_run > 0 ? 1 : 0;
}

}  // namespace

int run_experiment(ExperimentRequest req) {
  if (!req.names.empty() && req.names[0] == "element") {
    if (req.names.size() != 2)
      throw std::runtime_error("usage: msol experiment element MANIFEST [--index I] (run by Slurm array elements)");
    return run_element(req.names[1], req.index);
  }
  const bool status = !req.names.empty() && req.names[0] == "status";
  if (status) {
    req.names.erase(req.names.begin());
    if (req.names.empty()) throw std::runtime_error("usage: msol experiment status NAME... --out DIR");
    apply_saved_launch(req);
  }
  const fs::path experiments = find_experiments_dir(req.experiments_dir, req.source_dir);
  const fs::path scripts = req.source_dir / "scripts";  // the plotting scripts of this build
  const Catalogue catalogue = Catalogue::load(experiments);
  if (req.names.size() == 1 && req.names[0] == "list") {
    list_experiments(catalogue);
    return 0;
  }
  PlanOptions options;
  options.seeds = parse_seeds(req.seeds);
  options.budget_scale = req.budget_scale;
  options.out = fs::absolute(req.out);
  Plan plan = make_plan(catalogue, req.names, options);
  if (!req.records.empty() && !status) {
    const RecordCount n = import_records(plan, req.records, /*dry_run=*/req.plan_only);
    if (n.copied) std::printf("records: %d finished run(s) %s from %s\n", n.copied,
                              req.plan_only ? "would be taken" : "taken", req.records.c_str());
    if (n.rerun)
      std::printf("records: %d training run(s) %s again here: their checkpoints were pruned and a run that starts "
                  "from them has no record\n", n.rerun, req.plan_only ? "would run" : "run");
    if (n.rerun_dependents)
      std::printf("records: %d recorded run(s) %s again from them here, so that each starts from the training it is "
                  "drawn with\n", n.rerun_dependents, req.plan_only ? "would run" : "run");
  }
  const int jobs = req.jobs > 0 ? req.jobs : cores();
  if (status) return print_status(plan);
  if (req.plan_only) {
    SpeedBook speeds(plan.options.out / "speeds.json", measure_on_this_machine());
    std::printf("%s", plan_table(plan, forecast_plan(plan, jobs, speeds, cores()), jobs).c_str());
    return 0;
  }
  if (req.aggregate_only) {
    aggregate_only(plan, scripts);
    export_to_records(req, plan, catalogue);
    return 0;
  }
  if (req.launcher == "slurm") return submit(req, plan, experiments, scripts);
  return launch_here(req, plan, catalogue, experiments, scripts, jobs);
}

}  // namespace msol::exp
