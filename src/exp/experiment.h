// Experiments as data: `experiments/runs.toml` defines every run once (a config, overrides, and the run whose
// trained options it starts from), and `experiments/<name>.toml` names the panels and curves of one figure.
// Planning turns experiments, seeds and a budget scale into the run directories to produce, in dependency
// order, each with its resolved config and state on disk (not started, interrupted, finished).
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace msol::exp {

// A run of the pool, per seed: `msol train CONFIG --set ... --set seed=S [--from <from's directory>]`.
struct RunDef {
  std::string id;
  std::string config;              // path relative to the repository root
  std::vector<std::string> sets;   // --set overrides
  std::string from;                // id of the run whose trained networks this run starts from ("" none)
  std::string about;               // one line for `--plan`
};

struct CurveDef {
  std::string label;  // legend and table name, e.g. "MSOL(frozen)"
  std::string run;    // a RunDef id
  std::string phase;  // "train" | "transfer": the phase whose evaluations are drawn
  // A long run's final return drawn as a line across the panel (the paper's "Distral(+action) limit"); it is
  // left out of the panel's common span.
  bool limit = false;
};

struct PanelDef {
  std::string title;
  std::vector<CurveDef> curves;
};

struct ExperimentDef {
  std::string name, title;
  std::string claim;            // what the paper says this figure shows, one sentence
  std::vector<int> seeds;       // the paper's (default for --seeds)
  std::vector<PanelDef> panels;
  std::string render;           // a RunDef id whose options `msol render-options` draws (Fig. 3); "" none
  bool in_all = true;           // `msol experiment all` runs it (false: studies run by name, e.g. many seeds)
  std::vector<std::string> run_ids() const;  // curves' and render's runs, in order of appearance
};

// A catalogue read from an experiments folder: runs.toml and one file per experiment. Errors are
// std::runtime_error with one line naming the file and the key (unknown keys are refused).
struct Catalogue {
  std::filesystem::path root;  // the repository root the configs are relative to (the folder's parent)
  std::map<std::string, RunDef> runs;
  std::vector<ExperimentDef> experiments;  // sorted by name
  static Catalogue load(const std::filesystem::path& experiments_dir);
  const ExperimentDef& experiment(const std::string& name) const;  // throws naming the known ones
  const RunDef& run(const std::string& id) const;
};

enum class RunState { NotStarted, Interrupted, Finished };
const char* run_state_name(RunState s);

struct PhaseBudget {
  int64_t frames_per_task = 0;
  int tasks = 0;
  int64_t evaluations = 0;  // deterministic evaluations the phase runs
  int64_t frames() const { return frames_per_task * tasks; }
};

struct PlannedRun {
  std::string id;
  int seed = 0;
  std::filesystem::path dir;          // OUT/runs/<id>/seed<S>
  std::filesystem::path config_file;  // OUT/configs/<id>-seed<S>.toml: the resolved config it runs
  std::string config_toml;            // its text
  std::string speed_key;              // the config without seed and budgets, per phase: runs of equal speed
  std::string algo, family;
  std::optional<PhaseBudget> train, transfer;
  int depends_on = -1;                // index of the run it starts from, or -1
  RunState state = RunState::NotStarted;
  int64_t frames() const { return (train ? train->frames() : 0) + (transfer ? transfer->frames() : 0); }
  std::string label() const { return id + "/seed" + std::to_string(seed); }
};

struct PlanOptions {
  std::vector<int> seeds;     // empty: each experiment's own
  double budget_scale = 1.0;  // multiplies every frames_per_task and the log/eval/checkpoint intervals
  std::filesystem::path out;  // the experiments' output root
};

struct Plan {
  std::vector<const ExperimentDef*> experiments;
  std::vector<int> seeds_of_experiment(const ExperimentDef& e) const;
  std::vector<PlannedRun> runs;  // every run once, each after the run it depends on
  PlanOptions options;
  int index_of(const std::string& id, int seed) const;  // -1 if absent
};

// Plans `names` ("all" for every experiment). Resolves and validates every run's config (a config error names
// the run and the key), reads each directory's state, and refuses a directory whose config differs from the
// planned one (naming the first differing key) or that started from another run than the planned `from`. Writes
// nothing.
Plan make_plan(const Catalogue& catalogue, const std::vector<std::string>& names, const PlanOptions& options);
// Re-reads each run's state from its directory with make_plan's checks, under OUT/.lock (a launch that waited, or
// a re-submission, may find runs finished or started since planning, by another launch with other options).
void refresh_states(Plan& plan);
// make_plan's checks of one directory `dir` holding run `r` of the plan: its state, or a std::runtime_error naming
// the first differing config key (or, with `check_from`, another `from` than the planned one).
RunState run_dir_state(const std::filesystem::path& dir, const Plan& plan, const PlannedRun& r, bool check_from = true);
// Writes each run's resolved config to its config_file (the launcher runs from these).
void write_planned_configs(const Plan& plan);

}  // namespace msol::exp
