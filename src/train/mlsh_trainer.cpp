// MLSH's training run: option learning on the training tasks with the master re-initialised every task
// iteration (W warm-up rollouts, U joint rollouts), then transfer to the test tasks with frozen sub-policies
// and fresh masters; the same run directory, metrics, evaluation, checkpoints and --resume as MSOL (the loop
// around the learner is baseline::BaselineRun's).
#include "train/mlsh_trainer.h"

#include <fmt/format.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>

#include "models/hierarchical_policy.h"
#include "train/act.h"
#include "train/baseline_run.h"
#include "train/baselines.h"
#include "train/option_goals.h"
#include "train/run_config.h"

namespace msol::train {
namespace fs = std::filesystem;
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr const char* kCheckpointKind = "msol-mlsh";
constexpr double kAdamEps = 1e-5;  // as the baselines' MPI Adam that MLSH used

nlohmann::json structure_json(const algos::MlshNetConfig& c) {
  return {{"obs_dim", c.obs_dim}, {"num_actions", c.num_actions}, {"num_subpolicies", c.num_subpolicies},
          {"num_tasks", c.num_tasks}, {"hidden", c.hidden}, {"layers", c.layers}};
}

algos::MlshNetConfig structure_from_json(const nlohmann::json& j) {
  algos::MlshNetConfig c;
  c.obs_dim = j.at("obs_dim");
  c.num_actions = j.at("num_actions");
  c.num_subpolicies = j.at("num_subpolicies");
  c.num_tasks = j.at("num_tasks");
  c.hidden = j.at("hidden");
  c.layers = j.at("layers");
  return c;
}

}  // namespace

MlshSettings mlsh_settings(const io::Config& c) {
  MlshSettings s;
  s.subpolicies = int(c.get_int("model.options"));
  s.duration = int(c.get_int("mlsh.duration"));
  s.epsilon = c.get_float("mlsh.epsilon");
  s.rollout_steps = int(c.get_int("mlsh.rollout_steps"));
  s.hidden = int(c.get_int("mlsh.hidden"));
  s.layers = int(c.get_int("mlsh.layers"));
  s.schedule.warmup = int(c.get_int("mlsh.warmup"));
  s.schedule.joint = int(c.get_int("mlsh.joint"));
  for (algos::PpoSettings* p : {&s.master_ppo, &s.subpolicy_ppo}) {
    p->clip = c.get_float("mlsh.clip");
    p->epochs = int(c.get_int("mlsh.epochs"));
    p->value_coef = c.get_float("mlsh.value_coef");
    p->entropy_coef = c.get_float("mlsh.entropy");
    p->normalize_advantages = true;
    p->max_grad_norm = 0.0;
  }
  s.master_ppo.minibatch_rows = c.get_int("mlsh.master_minibatch");
  s.subpolicy_ppo.minibatches = int(c.get_int("mlsh.subpolicy_minibatches"));
  s.master_lr = c.get_float("mlsh.master_lr");
  s.subpolicy_lr = c.get_float("mlsh.subpolicy_lr");
  s.returns.gamma = c.get_float("mlsh.gamma");
  s.returns.lambda = c.get_float("mlsh.gae_lambda");
  s.returns.truncation_bootstrap = c.get_bool("optim.truncation_bootstrap");
  s.diagnostic_episodes = int(c.get_int("mlsh.goal_episodes"));
  return s;
}

MlshLearner::MlshLearner(algos::MlshPolicy policy, const envs::TaskFamily& family, envs::Phase phase, int envs_per_task,
                         const MlshSettings& settings, bool transfer, uint64_t seed, uint64_t stream, at::Generator& gen)
    : policy_(std::move(policy)), settings_(settings), transfer_(transfer),
      env_(family, phase, envs_per_task, seed, stream), gen_(gen) {
  if (policy_->config().num_tasks != env_.num_tasks())
    throw std::logic_error("mlsh learner: the policy's masters do not match the engine's tasks");
  const int n = env_.num_envs();
  rollout_.allocate(settings_.rollout_steps, n, env_.spec().obs_dim);
  z_cur_ = torch::zeros({n}, torch::kInt64);
  steps_left_ = torch::zeros({n}, torch::kInt64);
  new_master_optimizer();
  subpolicy_opt_ = std::make_unique<torch::optim::Adam>(
      policy_->subpolicy_parameters(), torch::optim::AdamOptions(settings_.subpolicy_lr).eps(kAdamEps));
  env_.reset();
}

void MlshLearner::new_master_optimizer() {
  master_opt_ = std::make_unique<torch::optim::Adam>(policy_->master_parameters(),
                                                      torch::optim::AdamOptions(settings_.master_lr).eps(kAdamEps));
}

baseline::LearnerState MlshLearner::state() {
  return {{{"master", master_opt_.get()}, {"subpolicy", subpolicy_opt_.get()}}, &env_,
          {{"subpolicy", &z_cur_}, {"steps_left", &steps_left_}}};
}

void MlshLearner::collect() {
  torch::NoGradGuard no_grad;
  const int64_t n = env_.num_envs(), dim = env_.spec().obs_dim, steps = settings_.rollout_steps;
  rollout_.decision.zero_();
  rollout_.final_obs.zero_();
  float* obs = rollout_.obs.data_ptr<float>();
  float* final_obs = rollout_.final_obs.data_ptr<float>();
  float* decision = rollout_.decision.data_ptr<float>();
  float* reward = rollout_.reward.data_ptr<float>();
  float* terminated = rollout_.terminated.data_ptr<float>();
  float* truncated = rollout_.truncated.data_ptr<float>();
  int64_t* z_store = rollout_.z.data_ptr<int64_t>();
  int64_t* a_store = rollout_.a.data_ptr<int64_t>();
  int64_t* z = z_cur_.data_ptr<int64_t>();
  int64_t* left = steps_left_.data_ptr<int64_t>();
  for (int64_t t = 0; t < steps; ++t) {
    const int64_t row0 = t * n;
    baseline::write_dense_obs(env_, obs + row0 * dim);
    const torch::Tensor obs_t = rollout_.obs[t];
    // The master chooses at every episode start and then every `duration` steps: a fixed option duration.
    const uint8_t* start = env_.episode_start();
    bool any = false;
    for (int64_t i = 0; i < n; ++i) any |= start[i] || left[i] <= 0;
    if (any) {
      const torch::Tensor choice =
          algos::choose_subpolicies(policy_->master_logp(obs_t), settings_.epsilon, false, gen_).contiguous();
      const int64_t* c = choice.data_ptr<int64_t>();
      for (int64_t i = 0; i < n; ++i)
        if (start[i] || left[i] <= 0) {
          z[i] = c[i];
          left[i] = settings_.duration;
          decision[row0 + i] = 1.0f;
        }
    }
    for (int64_t i = 0; i < n; ++i) {
      --left[i];
      z_store[row0 + i] = z[i];
    }
    const torch::Tensor a =
        models::sample_categorical(policy_->subpolicy_logp(obs_t, z_cur_), gen_).contiguous();
    std::memcpy(a_store + row0, a.data_ptr<int64_t>(), size_t(n) * sizeof(int64_t));
    env_.step(a_store + row0);
    for (int64_t i = 0; i < n; ++i) {
      reward[row0 + i] = env_.rewards()[i];
      terminated[row0 + i] = env_.terminated()[i];
      truncated[row0 + i] = env_.truncated()[i];
      if (env_.truncated()[i]) baseline::write_dense_final_obs(env_, int(i), final_obs + (row0 + i) * dim);
    }
  }
  baseline::write_dense_obs(env_, rollout_.next_obs.data_ptr<float>());
}

MlshLearner::Report MlshLearner::iterate(int64_t rollout) {
  Report r;
  r.step = settings_.schedule.at(rollout, transfer_);
  if (r.step.reset_masters) {
    policy_->reset_masters(gen_);
    new_master_optimizer();
  }
  collect();
  const algos::MlshTargets targets = algos::mlsh_targets(*policy_, rollout_, settings_.returns);
  if (r.step.update_masters) r.master = algos::update_masters(*policy_, targets, settings_.master_ppo, *master_opt_, gen_);
  if (r.step.update_subpolicies)
    r.subpolicy = algos::update_subpolicies(*policy_, targets, settings_.subpolicy_ppo, *subpolicy_opt_, gen_);
  torch::NoGradGuard no_grad;
  const int m = policy_->config().num_subpolicies;
  const torch::Tensor chosen =
      (torch::one_hot(rollout_.z, m).to(torch::kFloat) * rollout_.decision.unsqueeze(-1)).flatten(0, 1).sum(0).to(torch::kFloat64);
  const torch::Tensor usage = chosen / chosen.sum().clamp_min(1.0);
  r.usage.assign(usage.data_ptr<double>(), usage.data_ptr<double>() + m);
  return r;
}

EvalResult evaluate_mlsh(algos::MlshPolicyImpl& policy, const envs::TaskFamily& family, envs::Phase phase,
                         int episodes_per_task, int duration, uint64_t seed, uint64_t stream) {
  torch::NoGradGuard no_grad;
  envs::VecEnv env(family, phase, episodes_per_task, seed, stream);
  env.reset();
  const double optimum = baseline::optimal_start_return(env);
  const int n = env.num_envs(), dim = env.spec().obs_dim;
  torch::Tensor obs = torch::zeros({n, dim});
  torch::Tensor z = torch::zeros({n}, torch::kInt64);
  std::vector<int> left(size_t(n), 0);
  std::vector<double> returns(size_t(n), 0.0);
  std::vector<char> finished(size_t(n), 0);
  at::Generator unused = at::make_generator<at::CPUGeneratorImpl>(seed);
  double decisions = 0.0, steps = 0.0;
  int remaining = n;
  while (remaining > 0) {
    baseline::write_dense_obs(env, obs.data_ptr<float>());
    const torch::Tensor choice = algos::choose_subpolicies(policy.master_logp(obs), 0.0, true, unused).contiguous();
    int64_t* zp = z.data_ptr<int64_t>();
    for (int i = 0; i < n; ++i) {
      const bool start = env.episode_start()[i] != 0;
      const bool decide = start || left[size_t(i)] <= 0;
      if (decide) {
        zp[i] = choice.data_ptr<int64_t>()[i];
        left[size_t(i)] = duration;
      }
      if (!finished[size_t(i)] && !start) {
        steps += 1.0;
        decisions += decide;
      }
      --left[size_t(i)];
    }
    const torch::Tensor a = policy.subpolicy_logp(obs, z).argmax(-1).contiguous();
    env.step(a.data_ptr<int64_t>());
    for (int i = 0; i < n; ++i) {
      if (finished[size_t(i)]) continue;
      returns[size_t(i)] += env.rewards()[i];
      if (env.terminated()[i] || env.truncated()[i]) {
        finished[size_t(i)] = 1;
        --remaining;
      }
    }
  }
  EvalResult r;
  r.task_returns.assign(size_t(env.num_tasks()), 0.0);
  for (int i = 0; i < n; ++i) r.task_returns[size_t(env.task_of(i))] += returns[size_t(i)] / episodes_per_task;
  for (double t : r.task_returns) r.mean_return += t / double(r.task_returns.size());
  r.optimal_return = optimum;
  r.termination_rate = steps > 0 ? decisions / steps : 0.0;
  return r;
}

namespace {

// The extra metrics columns: five PPO terms per level, the number of master re-initialisations, then usage.
enum Column : size_t { kMasterTerms = 0, kSubTerms = 5, kMastersReset = 10, kUsage = 11 };
std::vector<std::string> extra_columns(int m) {
  std::vector<std::string> c = {"master_policy_loss", "master_value_loss", "master_entropy", "master_clip_fraction",
                                "master_approx_kl", "sub_policy_loss", "sub_value_loss", "sub_entropy",
                                "sub_clip_fraction", "sub_approx_kl", "masters_reset"};
  for (int k = 0; k < m; ++k) c.push_back(fmt::format("usage_{}", k));
  return c;
}

// Means over the rollouts since the last metrics row; a level that did not update in the window logs NaN.
// Float64 tensors, so that checkpoints carry them exactly.
struct Window {
  torch::Tensor sums, counts;
  explicit Window(size_t width)
      : sums(torch::zeros({int64_t(width)}, torch::kFloat64)), counts(torch::zeros({int64_t(width)}, torch::kFloat64)) {}
  void add(size_t i, double v) {
    sums.data_ptr<double>()[i] += v;
    counts.data_ptr<double>()[i] += 1.0;
  }
  std::vector<double> take() {
    const double* s = sums.data_ptr<double>();
    const double* c = counts.data_ptr<double>();
    std::vector<double> out(size_t(sums.numel()));
    for (size_t i = 0; i < out.size(); ++i) out[i] = c[i] > 0 ? s[i] / c[i] : kNaN;
    sums.zero_();
    counts.zero_();
    return out;
  }
};

void add_report(Window& w, const MlshLearner::Report& r) {
  auto add_ppo = [&](size_t at, const algos::PpoStats& s) {
    if (s.steps == 0) return;  // this level did not learn on this rollout
    for (double v : {s.policy, s.value, s.entropy, s.clip_fraction, s.approx_kl}) w.add(at++, v);
  };
  add_ppo(kMasterTerms, r.master);
  add_ppo(kSubTerms, r.subpolicy);
  w.sums.data_ptr<double>()[kMastersReset] += r.step.reset_masters ? 1.0 : 0.0;  // a count over the window, not a mean
  w.counts.data_ptr<double>()[kMastersReset] = 1.0;
  for (size_t k = 0; k < r.usage.size(); ++k) w.add(kUsage + k, r.usage[k]);
}

}  // namespace

RunSummary run_mlsh(const io::Config& config, const RunOptions& options) {
  const RunConfig rc = resolve_run_config(config);
  const MlshSettings ms = mlsh_settings(config);
  const int64_t frames_per_rollout = int64_t(rc.env.envs_per_task) * ms.rollout_steps;
  for (const auto& [name, frames, on] : {std::tuple{"train", rc.train.frames_per_task, rc.run_train},
                                         std::tuple{"transfer", rc.transfer.frames_per_task, rc.run_transfer}})
    if (on && frames < frames_per_rollout)
      throw io::ConfigError(fmt::format("{}.frames_per_task = {} is less than one MLSH rollout ({} frames per task = "
                                        "env.envs_per_task x mlsh.rollout_steps); raise it", name, frames,
                                        frames_per_rollout));
  baseline::BaselineRun run(config, rc, options, kCheckpointKind);
  pin_threads(rc.threads);
  torch::manual_seed(rc.seed);
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(rc.seed, 7919));

  const auto family = envs::make_family(rc.env.family, rc.env.family_settings);
  const envs::EnvSpec& es = family->spec();
  const int train_tasks = int(family->tasks(envs::Phase::Train).size());
  const int test_tasks = int(family->tasks(envs::Phase::Test).size());

  algos::MlshNetConfig net{es.obs_dim, es.num_actions, ms.subpolicies, train_tasks, ms.hidden, ms.layers};
  algos::MlshPolicy policy{nullptr};
  if (const baseline::ModuleCheckpoint* c = run.start()) {
    const algos::MlshNetConfig saved = structure_from_json(c->meta.at("structure"));
    if (saved.obs_dim != net.obs_dim || saved.num_actions != net.num_actions || saved.num_subpolicies != net.num_subpolicies ||
        saved.hidden != net.hidden || saved.layers != net.layers)
      throw std::runtime_error(fmt::format("{}: the checkpoint's networks (obs_dim {}, actions {}, sub-policies {}, "
                                           "{}x{}) do not fit this config", run.start_label(), saved.obs_dim,
                                           saved.num_actions, saved.num_subpolicies, saved.layers, saved.hidden));
    policy = algos::MlshPolicy(saved, gen);
    baseline::load_module(*policy, *c);
  } else {
    policy = algos::MlshPolicy(net, gen);
  }
  run.restore_rng(gen);
  const int64_t train_rollouts = rc.train.frames_per_task / frames_per_rollout;
  run.open(extra_columns(ms.subpolicies), std::max(train_tasks, test_tasks), train_rollouts);

  auto run_phase = [&](const baseline::PhasePlan& plan) {
    MlshLearner learner(policy, *family, plan.env_phase, rc.env.envs_per_task, ms, plan.transfer, rc.seed,
                        plan.engine_stream, gen);
    Window window(extra_columns(ms.subpolicies).size());
    auto state = [&] {  // rebuilt at each save: a master re-initialisation replaces the masters' optimiser
      baseline::LearnerState st = learner.state();
      st.tensors.insert(st.tensors.end(), {{"window_sums", &window.sums}, {"window_counts", &window.counts}});
      return st;
    };
    if (const baseline::ModuleCheckpoint* c = run.resume_of(plan.name)) baseline::load_learner_state(*c, state());
    baseline::PhaseHooks hooks;
    hooks.update = [&](int64_t r) { add_report(window, learner.iterate(r)); };
    hooks.take_window = [&](int64_t, int64_t) { return window.take(); };
    hooks.evaluate = [&] {
      return evaluate_mlsh(*policy, *family, plan.env_phase, rc.eval_episodes_per_task, ms.duration, rc.seed,
                           plan.eval_stream);
    };
    hooks.save = [&](const std::string& path, nlohmann::json meta) {
      meta["structure"] = structure_json(policy->config());
      const baseline::LearnerState st = state();
      baseline::save_module_checkpoint(path, kCheckpointKind, *policy, meta, &gen, &st);
    };
    run.run_phase(plan, learner.engine(), plan.frames_per_task / frames_per_rollout, frames_per_rollout, "rollout",
                  hooks);
  };

  if (run.runs("train")) run_phase({"train", envs::Phase::Train, rc.train.frames_per_task, false, 0, 100, 0});
  nlohmann::json extra;
  extra["subpolicy_goals"] = nullptr;
  if (const auto& train = run.summary().train) {
    const int64_t per_iteration = ms.schedule.warmup + ms.schedule.joint;
    extra["train_iterations"] = double(train->updates) / double(per_iteration);
    extra["train_ends_at_iteration_position"] = train->updates % per_iteration;
  }
  // Sub-policies never change at transfer, so a run resumed there reports the same goals.
  if (rc.env.family == "moving-bandits")
    extra["subpolicy_goals"] = option_goals_json(moving_bandits_option_goals(
        mlsh_subpolicy_actor(*policy), ms.subpolicies, ms.diagnostic_episodes, rc.env.family_settings.time_limit,
        rc.env.family_settings.plus_action, rc.seed, 200));
  if (run.runs("transfer")) {
    // Hard options: the sub-policies are kept as they are; fresh masters learn the test tasks.
    if (!run.resume_of("transfer")) policy->replace_masters(test_tasks, gen);
    run_phase({"transfer", envs::Phase::Test, rc.transfer.frames_per_task, true, 1, 101, rc.run_train ? train_rollouts : 0});
  }
  extra["mlsh"] = {{"subpolicies", ms.subpolicies}, {"duration", ms.duration}, {"rollout_steps", ms.rollout_steps},
                   {"frames_per_rollout", frames_per_rollout}, {"warmup", ms.schedule.warmup}, {"joint", ms.schedule.joint}};
  return run.finish(extra);
}

}  // namespace msol::train
