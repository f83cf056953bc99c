// Reading the experiments folder and planning its runs: see experiment.h.
#include "exp/experiment.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <stdexcept>
#include <toml++/toml.h>

#include "envs/task_family.h"
#include "io/config.h"
#include "io/fs.h"
#include "train/run_config.h"

namespace msol::exp {
namespace fs = std::filesystem;
namespace {

[[noreturn]] void fail(const fs::path& file, const std::string& what) {
  throw std::runtime_error(fmt::format("{}: {}", file.string(), what));
}

void refuse_unknown(const toml::table& t, const std::set<std::string>& known, const fs::path& file,
                    const std::string& where) {
  for (const auto& [k, v] : t)
    if (!known.count(std::string(k.str()))) {
      std::string list;
      for (const auto& n : known) list += (list.empty() ? "" : ", ") + n;
      fail(file, fmt::format("unknown key '{}{}' (known: {})", where, k.str(), list));
    }
}

std::string get_string(const toml::table& t, const std::string& key, const fs::path& file, const std::string& where,
                       bool required) {
  const toml::node* n = t.get(key);
  if (!n) {
    if (required) fail(file, fmt::format("'{}{}' is missing", where, key));
    return {};
  }
  if (!n->is_string()) fail(file, fmt::format("'{}{}' must be a string", where, key));
  return std::string(*n->value<std::string>());
}

std::vector<std::string> get_strings(const toml::table& t, const std::string& key, const fs::path& file,
                                     const std::string& where) {
  std::vector<std::string> out;
  const toml::node* n = t.get(key);
  if (!n) return out;
  const toml::array* a = n->as_array();
  if (!a) fail(file, fmt::format("'{}{}' must be an array of strings", where, key));
  for (const auto& e : *a) {
    if (!e.is_string()) fail(file, fmt::format("'{}{}' must be an array of strings", where, key));
    out.push_back(std::string(*e.value<std::string>()));
  }
  return out;
}

toml::table parse(const fs::path& file) {
  try {
    return toml::parse_file(file.string());
  } catch (const toml::parse_error& e) {
    fail(file, fmt::format("line {}: {}", e.source().begin.line, e.description()));
  }
}

RunDef read_run(const std::string& id, const toml::table& t, const fs::path& file) {
  const std::string where = "runs." + id + ".";
  refuse_unknown(t, {"config", "set", "from", "about"}, file, where);
  RunDef r;
  r.id = id;
  r.config = get_string(t, "config", file, where, true);
  r.sets = get_strings(t, "set", file, where);
  r.from = get_string(t, "from", file, where, false);
  r.about = get_string(t, "about", file, where, false);
  for (const auto& s : r.sets)
    if (s.rfind("seed=", 0) == 0) fail(file, fmt::format("'{}set' must not set the seed; seeds come from --seeds", where));
  return r;
}

ExperimentDef read_experiment(const fs::path& file) {
  const toml::table t = parse(file);
  refuse_unknown(t, {"name", "title", "claim", "seeds", "panel", "render", "in_all"}, file, "");
  ExperimentDef e;
  e.name = get_string(t, "name", file, "", true);
  if (e.name != file.stem().string()) fail(file, fmt::format("name '{}' must equal the file's name", e.name));
  e.title = get_string(t, "title", file, "", true);
  e.claim = get_string(t, "claim", file, "", true);
  e.render = get_string(t, "render", file, "", false);
  if (const toml::node* in_all = t.get("in_all")) {
    if (!in_all->is_boolean()) fail(file, "'in_all' must be true or false");
    e.in_all = *in_all->value<bool>();
  }
  if (const toml::array* seeds = t["seeds"].as_array()) {
    for (const auto& s : *seeds) {
      if (!s.is_integer() || *s.value<int64_t>() < 0) fail(file, "'seeds' must be an array of integers >= 0");
      e.seeds.push_back(int(*s.value<int64_t>()));
    }
  }
  if (e.seeds.empty()) fail(file, "'seeds' must list at least one seed");
  if (const toml::node* panels = t.get("panel")) {
    const toml::array* a = panels->as_array();
    if (!a) fail(file, "'panel' must be an array of tables ([[panel]])");
    for (size_t p = 0; p < a->size(); ++p) {
      const toml::table* pt = (*a)[p].as_table();
      if (!pt) fail(file, "'panel' must be an array of tables ([[panel]])");
      const std::string where = fmt::format("panel[{}].", p);
      refuse_unknown(*pt, {"title", "phase", "curve"}, file, where);
      PanelDef panel;
      panel.title = get_string(*pt, "title", file, where, true);
      const std::string phase = get_string(*pt, "phase", file, where, false);
      const toml::array* curves = (*pt)["curve"].as_array();
      if (!curves || curves->empty()) fail(file, fmt::format("'{}curve' must list the panel's curves", where));
      for (size_t c = 0; c < curves->size(); ++c) {
        const toml::table* ct = (*curves)[c].as_table();
        const std::string cw = fmt::format("{}curve[{}].", where, c);
        if (!ct) fail(file, fmt::format("'{}' must be a table", cw));
        refuse_unknown(*ct, {"label", "run", "phase", "limit"}, file, cw);
        CurveDef curve{get_string(*ct, "label", file, cw, true), get_string(*ct, "run", file, cw, true),
                       get_string(*ct, "phase", file, cw, false)};
        if (const toml::node* limit = ct->get("limit")) {
          if (!limit->is_boolean()) fail(file, fmt::format("'{}limit' must be true or false", cw));
          curve.limit = *limit->value<bool>();
        }
        if (curve.phase.empty()) curve.phase = phase.empty() ? "transfer" : phase;
        if (curve.phase != "train" && curve.phase != "transfer")
          fail(file, fmt::format("'{}phase' is '{}'; use train or transfer", cw, curve.phase));
        panel.curves.push_back(curve);
      }
      e.panels.push_back(panel);
    }
  }
  if (e.panels.empty() && e.render.empty()) fail(file, "an experiment needs [[panel]]s or a 'render' run");
  return e;
}

int64_t scaled(int64_t v, double scale) { return std::max<int64_t>(1, std::llround(double(v) * scale)); }

// The planned run's resolved config: the run's file and overrides, the seed, the scaled budgets.
io::Config resolve(const Catalogue& c, const RunDef& def, int seed, double scale) {
  io::Config config(train::run_config_schema());
  const std::string where = fmt::format("experiments/runs.toml: run '{}'", def.id);
  try {
    config.merge_file((c.root / def.config).string());
    // Every curve of a figure starts at frame 0, so that areas under curves compare over one span.
    config.set_value("eval.at_start", true);
    for (const auto& s : def.sets) config.set(s);
    train::resolve_family_defaults(config);  // as `msol train` writes config.toml
    config.set_value("seed", int64_t(seed));
    if (scale != 1.0) {
      // MLSH learns in whole rollouts: a scaled budget keeps at least one.
      const int64_t unit = config.get_string("algo") == "mlsh"
                               ? config.get_int("env.envs_per_task") * config.get_int("mlsh.rollout_steps")
                               : 1;
      for (const char* key : {"train.frames_per_task", "transfer.frames_per_task"}) {
        const int64_t v = config.get_int(key);
        config.set_value(key, v == 0 ? int64_t(0) : std::max(unit, scaled(v, scale)));
      }
      if (const int64_t v = config.get_int("train.task_reset_interval"); v > 0)
        config.set_value("train.task_reset_interval", scaled(v, scale));
      for (const char* key : {"eval.interval_frames", "log.interval_frames", "log.checkpoint_interval_frames"})
        config.set_value(key, scaled(config.get_int(key), scale));
    }
    train::resolve_run_config(config);
  } catch (const io::ConfigError& e) {
    throw std::runtime_error(fmt::format("{}: {}", where, e.what()));
  }
  return config;
}

// The keys that set speed, not budget or seed: runs with equal keys run at the same frames per second.
std::string speed_key(const io::Config& config, const std::string& phase) {
  io::Config k = config;
  k.set_value("seed", int64_t(0));
  for (const char* key : {"train.frames_per_task", "transfer.frames_per_task", "eval.interval_frames",
                          "log.interval_frames", "log.checkpoint_interval_frames", "train.task_reset_interval"})
    k.set_value(key, int64_t(1));
  return phase + "\n" + k.to_toml();
}

// The first key whose value differs, "" if none.
std::string first_difference(const io::Config& a, const io::Config& b) {
  for (const auto& spec : a.schema().keys())
    if (a.get(spec.key) != b.get(spec.key)) return spec.key;
  return {};
}

std::string show(const io::Value& v) {
  return std::visit([](const auto& x) { return fmt::format("{}", x); }, v);
}

// The run a directory's transfer started from (run.json, written by `msol train --from`), "" none.
std::string started_from(const fs::path& dir) {
  if (!fs::exists(dir / "run.json")) return {};
  try {
    return nlohmann::json::parse(io::read_file((dir / "run.json").string(), "the run record")).value("from", "");
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(fmt::format("{}: unreadable ({}); move the run away or use another --out",
                                         (dir / "run.json").string(), e.what()));
  }
}

// `check_from` false: a record kept elsewhere (exp/records.h), whose `from` the import writes.
RunState state_of(const fs::path& dir, const io::Config& planned, const fs::path& from, bool check_from = true) {
  const char* away = check_from ? "move it away or use another --out" : "remove the record or export it again";
  if (!fs::exists(dir)) return RunState::NotStarted;
  if (!fs::exists(dir / "config.toml")) {
    if (fs::is_empty(dir)) return RunState::NotStarted;
    throw std::runtime_error(fmt::format("{} exists but is not a run directory (no config.toml); {}", dir.string(), away));
  }
  io::Config existing(train::run_config_schema());
  try {
    existing.merge_file((dir / "config.toml").string());
  } catch (const io::ConfigError& e) {
    throw std::runtime_error(fmt::format("{}: its config.toml cannot be read ({}); {}", dir.string(), e.what(), away));
  }
  if (const std::string key = first_difference(planned, existing); !key.empty())
    throw std::runtime_error(fmt::format("{} was run with {} = {}, the plan has {}; {} (or the same --budget-scale as "
                                         "before)", dir.string(), key, show(existing.get(key)), show(planned.get(key)),
                                         check_from ? "use another --out" : "use records of the same configs"));
  if (!check_from) return fs::exists(dir / "summary.json") ? RunState::Finished : RunState::Interrupted;
  const std::string was = started_from(dir), plan = from.empty() ? "" : fs::absolute(from).lexically_normal().string();
  if (fs::path(was).lexically_normal().string() != plan)
    throw std::runtime_error(fmt::format("{} was started from {}, the plan starts it from {}; use another --out",
                                         dir.string(), was.empty() ? "no run" : was, plan.empty() ? "no run" : plan));
  return fs::exists(dir / "summary.json") ? RunState::Finished : RunState::Interrupted;
}

}  // namespace

std::vector<std::string> ExperimentDef::run_ids() const {
  std::vector<std::string> ids;
  auto add = [&ids](const std::string& id) {
    if (!id.empty() && std::find(ids.begin(), ids.end(), id) == ids.end()) ids.push_back(id);
  };
  for (const auto& p : panels)
    for (const auto& c : p.curves) add(c.run);
  add(render);
  return ids;
}

Catalogue Catalogue::load(const fs::path& dir) {
  Catalogue c;
  c.root = fs::absolute(dir).parent_path();
  const fs::path runs_file = dir / "runs.toml";
  if (!fs::exists(runs_file))
    throw std::runtime_error(fmt::format("{}: no such file; experiments live in the repository's experiments/ "
                                         "folder (or set MSOL_EXPERIMENTS)", runs_file.string()));
  const toml::table runs = parse(runs_file);
  refuse_unknown(runs, {"runs"}, runs_file, "");
  const toml::table* rt = runs["runs"].as_table();
  if (!rt) fail(runs_file, "expected [runs.ID] tables");
  for (const auto& [k, v] : *rt) {
    const toml::table* t = v.as_table();
    if (!t) fail(runs_file, fmt::format("runs.{} must be a table", k.str()));
    c.runs.emplace(std::string(k.str()), read_run(std::string(k.str()), *t, runs_file));
  }
  for (const auto& [id, r] : c.runs) {
    if (!r.from.empty() && !c.runs.count(r.from))
      fail(runs_file, fmt::format("run '{}' starts from '{}', which is not a run", id, r.from));
    if (!fs::exists(c.root / r.config))
      fail(runs_file, fmt::format("run '{}': config '{}' does not exist", id, r.config));
    // A chain of `from` must end: no cycles.
    std::set<std::string> seen{id};
    for (std::string f = r.from; !f.empty(); f = c.runs.at(f).from)
      if (!seen.insert(f).second) fail(runs_file, fmt::format("run '{}': its 'from' chain loops", id));
  }
  for (const auto& entry : fs::directory_iterator(dir)) {
    const fs::path p = entry.path();
    if (p.extension() != ".toml" || p.filename() == "runs.toml") continue;
    ExperimentDef e = read_experiment(p);
    for (const auto& id : e.run_ids())
      if (!c.runs.count(id)) fail(p, fmt::format("run '{}' is not defined in runs.toml", id));
    c.experiments.push_back(std::move(e));
  }
  std::sort(c.experiments.begin(), c.experiments.end(),
            [](const ExperimentDef& a, const ExperimentDef& b) { return a.name < b.name; });
  return c;
}

const ExperimentDef& Catalogue::experiment(const std::string& name) const {
  for (const auto& e : experiments)
    if (e.name == name) return e;
  std::string names;
  for (const auto& e : experiments) names += (names.empty() ? "" : ", ") + e.name;
  throw std::runtime_error(fmt::format("unknown experiment '{}' (known: {}, all)", name, names));
}

const RunDef& Catalogue::run(const std::string& id) const { return runs.at(id); }

const char* run_state_name(RunState s) {
  switch (s) {
    case RunState::NotStarted: return "not started";
    case RunState::Interrupted: return "interrupted";
    case RunState::Finished: return "finished";
  }
  return "?";
}

std::vector<int> Plan::seeds_of_experiment(const ExperimentDef& e) const {
  return options.seeds.empty() ? e.seeds : options.seeds;
}

int Plan::index_of(const std::string& id, int seed) const {
  for (size_t i = 0; i < runs.size(); ++i)
    if (runs[i].id == id && runs[i].seed == seed) return int(i);
  return -1;
}

Plan make_plan(const Catalogue& catalogue, const std::vector<std::string>& names, const PlanOptions& options) {
  if (!(options.budget_scale > 0.0)) throw std::runtime_error("--budget-scale must be > 0");
  Plan plan;
  plan.options = options;
  for (const auto& n : names) {
    if (n == "all") {
      for (const auto& e : catalogue.experiments)
        if (e.in_all) plan.experiments.push_back(&e);
    } else {
      plan.experiments.push_back(&catalogue.experiment(n));
    }
  }
  // Each run once, after its `from` run: a depth-first walk from every curve's run.
  std::function<int(const std::string&, int)> add = [&](const std::string& id, int seed) -> int {
    if (const int i = plan.index_of(id, seed); i >= 0) return i;
    const RunDef& def = catalogue.run(id);
    const int dep = def.from.empty() ? -1 : add(def.from, seed);
    const io::Config config = resolve(catalogue, def, seed, options.budget_scale);
    const train::RunConfig rc = train::resolve_run_config(config);
    PlannedRun r;
    r.id = id;
    r.seed = seed;
    r.dir = options.out / "runs" / id / fmt::format("seed{}", seed);
    r.config_file = options.out / "configs" / fmt::format("{}-seed{}.toml", id, seed);
    r.config_toml = config.to_toml();
    r.algo = rc.algo;
    r.family = rc.env.family;
    r.depends_on = dep;
    const auto family = envs::make_family(rc.env.family, rc.env.family_settings);
    auto budget = [&](const train::PhaseSettings& s, envs::Phase phase) {
      PhaseBudget b;
      b.frames_per_task = s.frames_per_task;
      b.tasks = int(family->tasks(phase).size());
      // Every interval, the last update, and (eval.at_start) before the first.
      b.evaluations = s.frames_per_task / std::max<int64_t>(1, rc.eval_interval_frames) + 1 + (rc.eval_at_start ? 1 : 0);
      return b;
    };
    if (rc.run_train) r.train = budget(rc.train, envs::Phase::Train);
    if (rc.run_transfer) r.transfer = budget(rc.transfer, envs::Phase::Test);
    r.speed_key = speed_key(config, "");
    r.state = state_of(r.dir, config, dep >= 0 ? plan.runs[size_t(dep)].dir : fs::path());
    plan.runs.push_back(std::move(r));
    return int(plan.runs.size()) - 1;
  };
  for (const ExperimentDef* e : plan.experiments)
    for (int seed : plan.seeds_of_experiment(*e))
      for (const auto& id : e->run_ids()) add(id, seed);
  return plan;
}

RunState run_dir_state(const fs::path& dir, const Plan& plan, const PlannedRun& r, bool check_from) {
  io::Config planned(train::run_config_schema());
  planned.merge_string(r.config_toml, r.config_file.string());
  return state_of(dir, planned, r.depends_on >= 0 ? plan.runs[size_t(r.depends_on)].dir : fs::path(), check_from);
}

void refresh_states(Plan& plan) {
  for (auto& r : plan.runs) r.state = run_dir_state(r.dir, plan, r);
}

void write_planned_configs(const Plan& plan) {
  for (const auto& r : plan.runs) {
    fs::create_directories(r.config_file.parent_path());
    io::write_file_atomic(r.config_file.string(), "# planned by msol experiment: run " + r.label() + "\n" + r.config_toml);
  }
}

}  // namespace msol::exp
