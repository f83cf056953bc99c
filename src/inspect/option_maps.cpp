// Per-cell pictures of trained options (msol render-options): see option_maps.h.
#include "inspect/option_maps.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "envs/grid_map.h"
#include "envs/task_family.h"
#include "io/checkpoint_file.h"
#include "io/config.h"
#include "io/fs.h"
#include "algos/gaussian_msol.h"
#include "methods/gaussian_msol_method.h"
#include "methods/msol_method.h"
#include "train/run_config.h"

namespace msol::train {
namespace fs = std::filesystem;
namespace {

// Observations of `envs_in` as the policy reads them, each repeated for every task (the pass is task-major).
torch::Tensor observations(const std::vector<std::unique_ptr<envs::Env>>& envs_in, const envs::EnvSpec& spec,
                           int tasks) {
  const int64_t n = int64_t(envs_in.size());
  torch::Tensor obs;
  if (spec.obs_active > 0) {
    obs = torch::empty({n, spec.obs_active}, torch::kInt64);
    for (int64_t i = 0; i < n; ++i) envs_in[size_t(i)]->write_obs_index(obs[i].data_ptr<int64_t>());
  } else {
    obs = torch::empty({n, spec.obs_dim}, torch::kFloat);
    for (int64_t i = 0; i < n; ++i) envs_in[size_t(i)]->write_obs(obs[i].data_ptr<float>());
  }
  return obs.repeat({tasks, 1});
}

struct Distributions {
  torch::Tensor action_logp;       // [n, A] of the chosen rows
  torch::Tensor terminate_prob;    // [n]
};

// The option's action distribution and termination probability on `obs` (task-major, n rows per task).
Distributions option_distributions(models::HierarchicalPolicyImpl& policy, const torch::Tensor& obs, int64_t n, int z,
                                   int task) {
  models::PolicyPass pass(policy, obs);
  const torch::Tensor option = torch::full({obs.size(0)}, int64_t(z), torch::kInt64);
  const bool priors = task < 0;
  const torch::Tensor a = priors ? pass.prior_action_logp(option) : pass.action_logp(option);
  const torch::Tensor b = priors ? pass.prior_termination_logp(option) : pass.termination_logp(option);
  const int64_t row = priors ? 0 : int64_t(task) * n;
  return {a.slice(0, row, row + n), b.slice(0, row, row + n).select(1, 1).exp()};
}

// The run a request names, checked: its resolved config and the checkpoint of the phase (final, else the newest).
struct TrainedRun {
  RunConfig rc;
  std::string checkpoint;
};

TrainedRun read_trained_run(const OptionMapRequest& request) {
  const fs::path dir(request.run_dir);
  if (!fs::exists(dir / "config.toml"))
    throw std::runtime_error(fmt::format("{}: not a run directory (no config.toml)", request.run_dir));
  if (request.phase != "train" && request.phase != "transfer")
    throw std::runtime_error(fmt::format("--phase {}: use train or transfer", request.phase));
  io::Config config(run_config_schema());
  config.merge_file((dir / "config.toml").string());
  TrainedRun run{resolve_run_config(config), (dir / "checkpoints" / (request.phase + "-final.ckpt")).string()};
  if (run.rc.algo != "msol" && run.rc.algo != "distral")
    throw std::runtime_error(fmt::format("{} is an algo = \"{}\" run; render-options draws the options of msol and "
                                         "distral runs", request.run_dir, run.rc.algo));
  if (!fs::exists(run.checkpoint)) {
    const auto periodic = io::list_checkpoints((dir / "checkpoints").string(), request.phase);
    if (periodic.empty())
      throw std::runtime_error(fmt::format("{} has no {} checkpoint yet (it has not run its {} phase)", request.run_dir,
                                           request.phase, request.phase));
    run.checkpoint = periodic.back();
  }
  return run;
}

// Every walkable cell of the map, without and with the passenger: each option's likeliest action there, its
// probability, and the option's termination probability.
void add_grid_cells(OptionMaps& out, const envs::GridMap& map, const envs::TaskFamily& family, envs::Phase phase,
                    models::HierarchicalPolicyImpl& policy, int task) {
  std::string ascii = map.ascii();
  for (size_t p = 0; (p = ascii.find('\n')) != std::string::npos;) {
    out.map_rows.push_back(ascii.substr(0, p));
    ascii.erase(0, p + 1);
  }
  if (!ascii.empty()) out.map_rows.push_back(ascii);
  std::vector<std::unique_ptr<envs::Env>> cells;
  std::vector<OptionCell> where;
  for (bool passenger : {false, true})
    for (int y = 1; y <= map.height(); ++y)
      for (int x = 1; x <= map.width(); ++x) {
        if (map.blocked(x, y)) continue;
        cells.push_back(family.make_env(0, phase));
        family.place(*cells.back(), envs::Cell{x, y}, passenger, 0);
        OptionCell c;
        c.passenger = passenger;
        c.x = x;
        c.y = y;
        where.push_back(c);
      }
  const int64_t n = int64_t(cells.size());
  const torch::Tensor obs = observations(cells, family.spec(), policy.config().num_tasks);
  for (int z = 0; z < out.num_options; ++z) {
    const Distributions d = option_distributions(policy, obs, n, z, task);
    const auto [best, arg] = d.action_logp.max(1);
    const auto best_a = best.exp().contiguous(), arg_a = arg.contiguous(), term = d.terminate_prob.contiguous();
    for (int64_t i = 0; i < n; ++i) {
      OptionCell c = where[size_t(i)];
      c.option = z;
      c.action = int(arg_a[i].item<int64_t>());
      c.action_prob = best_a[i].item<float>();
      c.termination = term[i].item<float>();
      out.cells.push_back(c);
    }
  }
}

// No grid (Moving Bandits): each option's most likely actions followed from a few start layouts.
void add_option_paths(OptionMaps& out, const envs::TaskFamily& family, envs::Phase phase,
                      models::HierarchicalPolicyImpl& policy, int task, uint64_t seed) {
  const envs::EnvSpec& spec = family.spec();
  const int num_tasks = policy.config().num_tasks;
  const auto value = [](const envs::Env& e, const char* name) {
    for (const auto& [k, v] : e.readable_state())
      if (k == name) return v;
    return 0.0;
  };
  for (uint64_t layout = 0; layout < 4; ++layout) {
    envs::Rng rng(envs::derive_seed(seed, 900 + layout));
    auto start = family.make_env(0, phase);
    start->reset(rng);
    OptionPathLayout l;
    l.goals[0] = {value(*start, "g0x"), value(*start, "g0y")};
    l.goals[1] = {value(*start, "g1x"), value(*start, "g1y")};
    for (int z = 0; z < out.num_options; ++z) {
      std::vector<std::unique_ptr<envs::Env>> one;
      one.push_back(family.make_env(0, phase));
      one.back()->load_state(start->save_state());
      std::vector<std::pair<double, double>> path = {{value(*one[0], "x"), value(*one[0], "y")}};
      for (int t = 0; t < spec.time_limit; ++t) {
        const Distributions d = option_distributions(policy, observations(one, spec, num_tasks), 1, z, task);
        const auto out_of_step = one[0]->step(int(d.action_logp.argmax(1)[0].item<int64_t>()), rng);
        path.emplace_back(value(*one[0], "x"), value(*one[0], "y"));
        if (out_of_step.terminated || out_of_step.truncated) break;
      }
      l.paths.push_back(path);
    }
    out.layouts.push_back(l);
  }
}

double state_value(const envs::Env& e, const char* name) {
  for (const auto& [k, v] : e.readable_state())
    if (k == name) return v;
  return 0.0;
}

// Continuous actions (Gaussian options): from 4 start states, each option's mean action followed for an episode
// (the priors, or task `task`'s posteriors), and one episode of the greedy hierarchical policy of `task` (task 0
// when drawing the priors).
void add_gaussian_paths(OptionMaps& out, const envs::TaskFamily& family, envs::Phase phase,
                        models::GaussianOptionPolicy& policy, int task, uint64_t seed) {
  const envs::EnvSpec& spec = family.spec();
  const int a_dim = spec.action_dim;
  const torch::Tensor low = torch::tensor(spec.action_low), high = torch::tensor(spec.action_high);
  const int master_task = std::max(task, 0);
  out.master_task = family.tasks(phase)[size_t(master_task)];
  auto observe = [&](const envs::Env& e) {
    torch::Tensor obs = torch::empty({1, spec.obs_dim});
    e.write_obs(obs.data_ptr<float>());
    return obs;
  };
  auto step = [&](envs::Env& e, const torch::Tensor& squashed, envs::Rng& rng) {
    const torch::Tensor a = torch::min(torch::max(low + (squashed.view({a_dim}) + 1.0) * 0.5 * (high - low), low), high)
                                .contiguous();
    return e.step_continuous(a.data_ptr<float>(), rng);
  };
  const torch::Tensor task_row = torch::full({1}, int64_t(master_task), torch::kInt64);
  for (uint64_t layout = 0; layout < 4; ++layout) {
    envs::Rng rng(envs::derive_seed(seed, 900 + layout));
    auto start = family.make_env(master_task, phase);
    start->reset(rng);
    OptionPathLayout l;
    l.has_goals = family.goal_radius() > 0.0;
    l.goals[0] = {state_value(*start, "g0x"), state_value(*start, "g0y")};
    l.goals[1] = {state_value(*start, "g1x"), state_value(*start, "g1y")};
    for (int z = 0; z < out.num_options; ++z) {
      auto env = family.make_env(master_task, phase);
      env->load_state(start->save_state());
      std::vector<std::pair<double, double>> path = {{state_value(*env, "x"), state_value(*env, "y")}};
      const torch::Tensor option = torch::full({1}, int64_t(z), torch::kInt64);
      for (int t = 0; t < spec.time_limit; ++t) {
        models::GaussianOptionPass pass(policy, observe(*env), task_row);
        const models::SquashedGaussian d = task < 0 ? pass.prior_option(option) : pass.option(option);
        const envs::StepOutcome o = step(*env, models::mode_squashed(d), rng);
        path.emplace_back(state_value(*env, "x"), state_value(*env, "y"));
        if (o.terminated || o.truncated) break;
      }
      l.paths.push_back(path);
    }
    // The whole policy: b, z and a by argmax, z_prev carried between steps ("no option" at the start).
    auto env = family.make_env(master_task, phase);
    env->load_state(start->save_state());
    l.master_path = {{state_value(*env, "x"), state_value(*env, "y")}};
    algos::ActOptions greedy;
    greedy.greedy = true;
    greedy.hierarchical = policy.shape().options > 1;
    torch::Tensor z_prev = torch::full({1}, int64_t(policy.shape().options), torch::kInt64);
    at::Generator unused = at::make_generator<at::CPUGeneratorImpl>(0);  // greedy: only b~'s draw reads it
    for (int t = 0; t < spec.time_limit; ++t) {
      models::GaussianOptionPass pass(policy, observe(*env), task_row);
      const torch::Tensor start_flag = torch::full({1}, t == 0 ? 1.0f : 0.0f);
      const algos::GaussianDecision d = algos::decide_gaussian(pass, z_prev, start_flag, greedy, unused);
      z_prev = d.z;
      const envs::StepOutcome o = step(*env, d.action, rng);
      l.master_path.emplace_back(state_value(*env, "x"), state_value(*env, "y"));
      l.master_options.push_back(int(d.z[0].item<int64_t>()));
      if (o.terminated || o.truncated) break;
    }
    out.layouts.push_back(l);
  }
}

}  // namespace

OptionMaps option_maps(const OptionMapRequest& request) {
  const TrainedRun run = read_trained_run(request);
  torch::NoGradGuard no_grad;
  const auto family = envs::make_family(run.rc.env.family, run.rc.env.family_settings);
  const envs::Phase phase = request.phase == "train" ? envs::Phase::Train : envs::Phase::Test;
  const std::vector<std::string> tasks = family->tasks(phase);
  if (family->spec().continuous()) {
    const auto policy = load_gaussian_options(run.rc, *family, run.checkpoint);
    if (request.task >= policy->shape().tasks || request.task >= int(tasks.size()))
      throw std::runtime_error(fmt::format("--task {}: the {} phase has tasks 0..{}", request.task, request.phase,
                                           std::min<int>(policy->shape().tasks, int(tasks.size())) - 1));
    OptionMaps out;
    out.family = run.rc.env.family;
    out.checkpoint = run.checkpoint;
    out.policy = request.task < 0 ? "priors" : fmt::format("task {} posteriors", tasks[size_t(request.task)]);
    out.num_options = policy->shape().options;
    out.action_names = family->action_names();
    out.goal_radius = family->goal_radius();
    add_gaussian_paths(out, *family, phase, *policy, request.task, run.rc.seed);
    return out;
  }
  MsolCheckpoint ck = load_msol_checkpoint(run.checkpoint);
  models::HierarchicalPolicyImpl& policy = *ck.policy;
  policy.eval();
  const int num_tasks = policy.config().num_tasks;
  if (request.task >= num_tasks || request.task >= int(tasks.size()))
    throw std::runtime_error(fmt::format("--task {}: the {} phase has tasks 0..{}", request.task, request.phase,
                                         std::min<int>(num_tasks, int(tasks.size())) - 1));
  OptionMaps out;
  out.family = run.rc.env.family;
  out.checkpoint = run.checkpoint;
  out.policy = request.task < 0 ? "priors" : fmt::format("task {} posteriors", tasks[size_t(request.task)]);
  out.num_options = policy.config().num_options;
  out.action_names = family->action_names();
  out.goal_radius = family->goal_radius();
  if (const envs::GridMap* map = family->grid_map(phase))
    add_grid_cells(out, *map, *family, phase, policy, request.task);
  else
    add_option_paths(out, *family, phase, policy, request.task, run.rc.seed);
  return out;
}

void write_option_maps(const OptionMaps& maps, const std::string& dir) {
  fs::create_directories(dir);
  nlohmann::json meta = {{"family", maps.family},       {"policy", maps.policy},
                         {"checkpoint", maps.checkpoint}, {"num_options", maps.num_options},
                         {"action_names", maps.action_names}, {"map", maps.map_rows}};
  if (!maps.cells.empty()) {
    std::string csv = "option,passenger,x,y,action,action_name,action_prob,termination\n";
    for (const auto& c : maps.cells)
      csv += fmt::format("{},{},{},{},{},{},{:.6f},{:.6f}\n", c.option, c.passenger ? 1 : 0, c.x, c.y, c.action,
                         maps.action_names[size_t(c.action)], c.action_prob, c.termination);
    io::write_file_atomic((fs::path(dir) / "option-maps.csv").string(), csv);
  } else {
    std::string csv = "layout,option,step,x,y\n", master = "layout,step,x,y,option\n";
    nlohmann::json layouts = nlohmann::json::array();
    for (size_t l = 0; l < maps.layouts.size(); ++l) {
      const auto& L = maps.layouts[l];
      nlohmann::json layout = nlohmann::json::object();
      if (L.has_goals) layout["goals"] = {{L.goals[0].first, L.goals[0].second}, {L.goals[1].first, L.goals[1].second}};
      else layout["goals"] = nlohmann::json::array();
      layouts.push_back(layout);
      for (size_t z = 0; z < L.paths.size(); ++z)
        for (size_t t = 0; t < L.paths[z].size(); ++t)
          csv += fmt::format("{},{},{},{},{}\n", l, z, t, L.paths[z][t].first, L.paths[z][t].second);
      for (size_t t = 0; t < L.master_path.size(); ++t)  // the option that moved the body to step t (-1 at the start)
        master += fmt::format("{},{},{},{},{}\n", l, t, L.master_path[t].first, L.master_path[t].second,
                              t == 0 ? -1 : L.master_options[t - 1]);
    }
    meta["layouts"] = layouts;
    meta["goal_radius"] = maps.goal_radius;
    io::write_file_atomic((fs::path(dir) / "option-paths.csv").string(), csv);
    if (!maps.master_task.empty()) {
      meta["master_task"] = maps.master_task;
      io::write_file_atomic((fs::path(dir) / "option-master.csv").string(), master);
    }
  }
  io::write_file_atomic((fs::path(dir) / "option-maps.json").string(), meta.dump(2) + "\n");
}

}  // namespace msol::train
