// MSOL and Distral for continuous actions (`algo = "msol"` or `"distral"` on a MuJoCo family): the Gaussian
// options of models/gaussian_options.h on methods/rollout_method.h, with the sampling and loss terms of
// algos/gaussian_msol.h and the A2C update of the discrete method: the regularised reward (eq. 9) with the fixed
// Bernoulli(alpha) termination prior during option learning and the learned one at transfer, n-step returns with
// the truncation bootstrap, the loss of appendix B with the prior distillation, annealed beta and entropy, task
// resets, RMSprop with the gradient-norm clip; or (optim.method = "ppo") PPO with Adam: before every epoch the
// regularised reward, values and GAE advantages are re-computed under the current posteriors (as the discrete
// MSOL's PPO does), the clipped surrogate takes the sample's ln q^H + ln q^T + ln q^L of the rollout as the old
// log-probability, and the prior NLL is its penalty term. A transfer splits the torso and starts fresh heads for
// the test tasks (soft fine-tuning), or ties the posteriors to the frozen priors (transfer.mode = "frozen").
// normalize.reward divides the environment's rewards by the running std of each env's discounted return before
// the regularised reward is built (SB3's VecNormalize in front of the environment), per phase.
#include "methods/gaussian_msol_method.h"

#include <fmt/format.h>
#include <torch/torch.h>

#include <algorithm>
#include <memory>
#include <optional>
#include <stdexcept>
#include <vector>

#include "algos/fused_optim.h"
#include "algos/gaussian_msol.h"
#include "algos/ppo.h"
#include "algos/returns.h"
#include "algos/running_norm.h"
#include "diag/option_goals.h"
#include "diag/option_stats.h"
#include "envs/env.h"
#include "io/config.h"
#include "train/checkpoint.h"
#include "methods/rollout_method.h"
#include "train/schedule.h"

namespace msol::train {
namespace {

models::GaussianOptionShape option_shape(const RunConfig& rc, const PolicyShape& shape, bool hierarchical) {
  models::GaussianOptionShape s{shape.obs_dim,     shape.action_dim,      hierarchical ? rc.model.options : 1,
                                shape.train_tasks, rc.model.hidden,       rc.model.hidden2,
                                rc.model.features, rc.model.initial_log_std, rc.model.per_option_heads,
                                rc.model.initial_termination, rc.model.prior_trains_torso};
  s.obs_norm = rc.normalize.obs;
  s.clip_obs = rc.normalize.clip_obs;
  s.separate_value = rc.model.separate_value;
  return s;
}

models::GaussianOptionPolicy::TransferSetup transfer_setup(const RunConfig& rc, int tasks) {
  return {tasks, rc.transfer_setup.split_encoders, rc.transfer_setup.reinit_master_encoder,
          rc.transfer_setup.mode == TransferMode::Frozen};
}

class GaussianMsolPolicy : public RolloutPolicy {
 public:
  GaussianMsolPolicy(const RunConfig& rc, const PolicyShape& shape, at::Generator& init, bool hierarchical)
      : rc_(rc), init_(init.clone()),
        ppo_gen_(at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(rc.seed, 4229))),
        bounds_(shape.action_low, shape.action_high),
        net_(std::make_shared<models::GaussianOptionPolicy>(option_shape(rc, shape, hierarchical), init_)) {
    act_.hierarchical = hierarchical;
    act_.termination_alpha = rc.optim.termination_alpha;
    coef_.value = rc.optim.value_coef;
    coef_.prior = rc.optim.prior_coef;
    coef_.hierarchical = hierarchical;
    coef_.action_entropy = rc.optim.action_entropy;
    coef_.squashed_entropy = rc.optim.squashed_entropy;
    start_phase(false);
    z_cur_ = no_options(shape.train_tasks);
  }

  torch::nn::Module& model() override { return *net_; }
  bool transfer_needs_training() const override { return true; }

  torch::Tensor act(const ActInput& in, at::Generator& gen) override {
    const int m = net_->shape().options;
    torch::Tensor& current = in.evaluation ? eval_z_ : z_cur_;
    if (!current.defined() || current.size(0) != in.obs.size(0)) current = torch::full({in.obs.size(0)}, m, torch::kInt64);
    const torch::Tensor z_prev = torch::where(in.start > 0.5, torch::full_like(current, m), current);
    // normalize.obs: the statistics learn from option learning's observations and stay as they are from then on.
    if (!in.evaluation && !transfer_) net_->observe(in.obs);
    models::GaussianOptionPass pass(*net_, in.obs, in.tasks);
    algos::ActOptions o = act_;
    o.greedy = in.evaluation;
    const algos::GaussianDecision d = algos::decide_gaussian(pass, z_prev, in.start, o, gen);
    current = d.z;
    if (in.evaluation) {
      eval_decision_ = d.mask;
      eval_ended_ = d.b;
    } else {
      steps_.push_back({z_prev, d.z, d.b, d.b_tilde, d.mask, d.pre_tanh, d.action_log_ratio, d.termination_log_ratio,
                        d.master_entropy});
    }
    return bounds_.to_bounds(d.action);
  }

  void evaluation_flags(float* decision, float* ended, int n) const override {
    std::copy_n(eval_decision_.contiguous().data_ptr<float>(), n, decision);
    std::copy_n(eval_ended_.contiguous().data_ptr<float>(), n, ended);
  }

  std::vector<std::string> update_columns() const override {
    return {"value_loss", "policy_loss", "prior_loss", "entropy", "kl_option", "kl_termination", "termination_rate",
            "beta", "entropy_coef"};
  }

  void before_rollout(int64_t u) override {
    beta_ = beta_schedule_.at(u);
    coef_.entropy = entropy_schedule_.at(u);
    if (!transfer_ && settings().task_reset_interval > 0 && u > 0 && u % settings().task_reset_interval == 0)
      reset_tasks();
  }

  std::vector<double> update(const Rollout& r) override {
    const int64_t s = r.obs.size(0), n = r.obs.size(1);
    if (int64_t(steps_.size()) != s)
      throw std::logic_error(fmt::format("{} (continuous): {} decisions for a rollout of {} steps", name(),
                                         steps_.size(), s));
    auto stacked = [this](torch::Tensor Step::*field) {
      std::vector<torch::Tensor> v;
      for (const Step& st : steps_) v.push_back(st.*field);
      return torch::stack(v);
    };
    const torch::Tensor z = stacked(&Step::z), b = stacked(&Step::b), mask = stacked(&Step::mask);
    const torch::Tensor kl_option = -stacked(&Step::action_log_ratio), kl_termination = -stacked(&Step::termination_log_ratio);
    if (act_.hierarchical) add_option_stats(z, b, r.done, kl_option, stacked(&Step::master_entropy), r.obs, r.tasks);
    algos::GaussianMsolBatch batch{stacked(&Step::z_prev).reshape({s * n}), b.reshape({s * n}), z.reshape({s * n}),
                                   stacked(&Step::pre_tanh).reshape({s * n, -1}), stacked(&Step::b_tilde).reshape({s * n}),
                                   mask.reshape({s * n}), torch::Tensor()};
    steps_.clear();
    const torch::Tensor obs = r.obs.reshape({s * n, -1}), tasks = r.tasks.repeat({s});
    const int m = net_->shape().options;
    const torch::Tensor next_z_prev = torch::where(r.done[s - 1] > 0.5, torch::full_like(z_cur_, m), z_cur_);
    // The task reward with the truncation bootstrap (a truncated state is not terminal: gamma V(s_T, z_T) folded
    // in), under the current parameters.
    // Under normalize.reward the environment's rewards are first divided by the running std of the discounted
    // return (SB3's VecNormalize in front of the environment); the regularised reward is built on them.
    const torch::Tensor env_rewards = scaled_rewards(scaler_.get(), r);
    auto task_rewards = [&] {
      if (!rc_.optim.truncation_bootstrap) return env_rewards;
      models::GaussianOptionPass final_pass(*net_, r.final_obs.reshape({s * n, -1}), tasks);
      return algos::bootstrap_truncated(env_rewards, final_pass.value(batch.z).reshape({s, n}), r.done - r.terminated,
                                        rc_.optim.gamma);
    };
    double losses[4];
    if (rc_.ppo.enabled) {
      ppo_update(r, obs, tasks, batch, next_z_prev, task_rewards, losses);
    } else {
      {
        torch::NoGradGuard no_grad;
        const torch::Tensor rewards = algos::regularised_reward(task_rewards(), -kl_option, -kl_termination, mask, beta_);
        models::GaussianOptionPass next(*net_, r.next_obs, r.tasks);
        batch.returns = algos::n_step_returns(rewards, r.done, next.value(next_z_prev), rc_.optim.gamma).reshape({s * n});
      }
      models::GaussianOptionPass pass(*net_, obs, tasks);
      const algos::MsolTerms terms = algos::gaussian_msol_terms(pass, batch, coef_);
      algos::PolicyAdvantage scale;
      if (rc_.optim.task_advantage_norm) scale = {tasks, net_->shape().tasks};
      const algos::MsolLoss loss = algos::msol_loss_from_terms(terms, batch.returns, coef_, scale);
      optimizer_->zero_grad();
      loss.total.backward();
      torch::nn::utils::clip_grad_norm_(net_->trainable_parameters(), rc_.optim.max_grad_norm);
      optimizer_->step();
      const torch::Tensor l = torch::stack({loss.value, loss.policy, loss.prior, loss.entropy}).to(torch::kFloat64);
      std::copy_n(l.data_ptr<double>(), 4, losses);
    }
    const torch::Tensor sums = torch::stack({kl_option.mean(), kl_termination.sum() / mask.sum().clamp_min(1.0),
                                             (b * mask).sum() / mask.sum().clamp_min(1.0)})
                                   .to(torch::kFloat64);
    const double* v = sums.data_ptr<double>();
    // Distral's one option ends every step: its rate is 1, as the discrete method writes it.
    return {losses[0], losses[1], losses[2], losses[3], v[0], v[1], v[2], beta_, coef_.entropy};
  }

  // PPO's epochs on the rollout (rows s-major, as `batch`): losses[] gets the means of the value, policy, prior
  // and entropy terms over the minibatch steps.
  template <class TaskRewards>
  void ppo_update(const Rollout& r, const torch::Tensor& obs, const torch::Tensor& tasks, algos::GaussianMsolBatch& batch,
                  const torch::Tensor& next_z_prev, TaskRewards&& task_rewards, double* losses) {
    const int64_t s = r.obs.size(0), n = r.obs.size(1), rows = s * n;
    algos::PpoSettings ps;
    ps.clip = rc_.ppo.clip;
    ps.value_coef = rc_.optim.value_coef;
    ps.entropy_coef = coef_.entropy;
    ps.normalize_advantages = rc_.ppo.normalize_advantages;
    ps.max_grad_norm = rc_.optim.max_grad_norm;
    ps.epochs = rc_.ppo.epochs;
    ps.minibatches = rc_.ppo.minibatches;
    torch::Tensor old_logp;
    {
      torch::NoGradGuard no_grad;  // the rollout's policy: the surrogate's reference
      models::GaussianOptionPass pass(*net_, obs, tasks);
      old_logp = algos::gaussian_msol_terms(pass, batch, coef_).log_q;
    }
    const std::vector<int64_t> counts = {rows};
    const int count = algos::minibatch_count(counts, ps);
    const int task_count = net_->shape().tasks;
    double sum[4] = {0, 0, 0, 0};
    int64_t steps = 0;
    for (int epoch = 0; epoch < rc_.ppo.epochs; ++epoch) {
      torch::Tensor advantages, returns;
      {
        // The regularised reward, values and advantages under the current posteriors, before every epoch.
        torch::NoGradGuard no_grad;
        models::GaussianOptionPass pass(*net_, obs, tasks);
        const algos::LogRatios ratios =
            algos::gaussian_log_ratios(pass, batch.z_prev, batch.b, batch.z, batch.pre_tanh, batch.mask, act_);
        const torch::Tensor action_ratio = ratios.action.reshape({s, n}), termination_ratio = ratios.termination.reshape({s, n});
        const torch::Tensor rewards = algos::regularised_reward(task_rewards(), action_ratio, termination_ratio,
                                                                batch.mask.reshape({s, n}), beta_);
        const torch::Tensor values = pass.value(batch.z_prev).reshape({s, n});
        models::GaussianOptionPass next(*net_, r.next_obs, r.tasks);
        const algos::Advantages a = algos::gae(rewards, values, algos::shifted_values(values, next.value(next_z_prev)),
                                               r.done, rc_.optim.gamma, rc_.ppo.gae_lambda);
        advantages = a.advantages.reshape({rows});
        returns = a.returns.reshape({rows});
        if (ps.normalize_advantages && rc_.ppo.advantage_norm == PpoRunSettings::AdvantageNorm::Task)
          advantages = algos::standardize_per_task(advantages, tasks, task_count);
        else if (ps.normalize_advantages)
          advantages = (advantages - advantages.mean()) / (advantages.std(/*unbiased=*/false) + 1e-8);
      }
      for (const algos::Minibatch& mb : algos::epoch_minibatches(counts, count, ppo_gen_)) {
        const torch::Tensor idx = mb.position.reshape({-1});
        algos::GaussianMsolBatch part{batch.z_prev.index_select(0, idx), batch.b.index_select(0, idx),
                                      batch.z.index_select(0, idx),      batch.pre_tanh.index_select(0, idx),
                                      batch.b_tilde.index_select(0, idx), batch.mask.index_select(0, idx),
                                      returns.index_select(0, idx)};
        models::GaussianOptionPass pass(*net_, obs.index_select(0, idx), tasks.index_select(0, idx));
        const algos::MsolTerms t = algos::gaussian_msol_terms(pass, part, coef_);
        algos::PpoSamples samples;
        samples.new_logp = t.log_q.view({1, -1});
        samples.old_logp = old_logp.index_select(0, idx).view({1, -1});
        samples.advantages = advantages.index_select(0, idx).view({1, -1});
        samples.values = t.value.view({1, -1});
        samples.returns = part.returns.view({1, -1});
        samples.entropy = t.entropy.view({1, -1});
        if (coef_.learn_priors) {
          samples.penalty = t.prior_nll.view({1, -1});
          samples.penalty_coef = coef_.prior;
        }
        samples.weight = mb.weight;
        const algos::PpoLoss loss = algos::ppo_loss(samples, ps);
        optimizer_->zero_grad();
        loss.total.backward();
        if (ps.max_grad_norm > 0.0) torch::nn::utils::clip_grad_norm_(net_->trainable_parameters(), ps.max_grad_norm);
        optimizer_->step();
        sum[0] += loss.value;
        sum[1] += loss.policy;
        sum[2] += loss.penalty;
        sum[3] += loss.entropy;
        ++steps;
      }
    }
    for (int k = 0; k < 4; ++k) losses[k] = sum[k] / double(std::max<int64_t>(steps, 1));
  }

  // MSOL's option diagnostics, as the discrete method's: shares, durations, termination rates, the KL of each
  // option's posterior to its prior, the master's entropy, and the collapse measure of the priors p^L (the
  // Gaussian bound) on the states of the last rollout. Distral has one option: none.
  OptionColumnSet option_column_set() const override {
    return act_.hierarchical ? OptionColumnSet{net_->shape().options, true, true} : OptionColumnSet{};
  }
  OptionReport take_option_report() override {
    OptionReport report;
    report.window = stats().take();  // a full row of NaN before the phase's first rollout
    if (last_obs_.defined()) {
      torch::NoGradGuard no_grad;
      const int m = net_->shape().options;
      models::GaussianOptionPass pass(*net_, last_obs_, last_tasks_);
      std::vector<torch::Tensor> means, log_stds;
      for (int k = 0; k < m; ++k) {
        const models::SquashedGaussian p = pass.prior_option(torch::full({last_obs_.size(0)}, k, torch::kInt64));
        means.push_back(p.mean);
        log_stds.push_back(p.log_std.expand_as(p.mean));
      }
      const torch::Tensor mean = torch::stack(means, 1).contiguous(), log_std = torch::stack(log_stds, 1).contiguous();
      const OptionDistances d = gaussian_option_distances(mean.data_ptr<float>(), log_std.data_ptr<float>(),
                                                          mean.size(0), m, int(mean.size(2)));
      report.closest = d.closest;
      report.mean_tv = d.mean_tv;
    }
    return report;
  }

  // point-bandits: which goal each option's prior reaches alone (its mean force; the episodes of MLSH's
  // diagnostic, stream 200).
  nlohmann::json summary_extra() override {
    nlohmann::json extra = nlohmann::json::object();
    if (!act_.hierarchical || rc_.env.family != "point-bandits") return extra;
    const ContinuousOptionActor prior = [this](const float* obs, int64_t rows, int dim, int option, float* actions) {
      torch::NoGradGuard no_grad;
      const torch::Tensor o = torch::from_blob(const_cast<float*>(obs), {rows, dim}, torch::kFloat);
      models::GaussianOptionPass pass(*net_, o, torch::zeros({rows}, torch::kInt64));
      const torch::Tensor a =
          bounds_.to_bounds(models::mode_squashed(pass.prior_option(torch::full({rows}, option, torch::kInt64))))
              .contiguous();
      std::copy_n(a.data_ptr<float>(), a.numel(), actions);
    };
    const std::vector<OptionGoal> goals = point_bandits_option_goals(
        prior, net_->shape().options, 100, rc_.env.family_settings.time_limit, rc_.seed, 200);
    extra["option_goals"] = option_goals_json(goals);
    if (net_->shape().options >= 2) extra["option_goal_verdict"] = option_goal_verdict_json(option_goal_verdict(goals));
    return extra;
  }

  void before_transfer(int tasks) override {
    net_->prepare_transfer(transfer_setup(rc_, tasks), init_);
    z_cur_ = no_options(tasks);
    start_phase(true);
  }

  void save(CheckpointWriter& out) override {
    out.optimizer("optimizer", *optimizer_);
    out.tensor("option", z_cur_);
    out.tensor("reset_round", torch::tensor({reset_round_}, torch::kInt64));
    out.tensor("init_rng", init_.get_state());
    out.tensor("ppo_rng", ppo_gen_.get_state());
    if (act_.hierarchical) out.tensor("option_stats", torch::tensor(stats().state(), torch::kFloat64));
    if (scaler_) out.tensor("reward_scale", torch::tensor(scaler_->state(), torch::kFloat64));
  }
  void load(const Checkpoint& in) override {
    in.load_optimizer("optimizer", *optimizer_);
    in.load_tensor("option", z_cur_);
    torch::Tensor round = torch::zeros({1}, torch::kInt64);
    in.load_tensor("reset_round", round);
    reset_round_ = round.item<int64_t>();
    torch::Tensor state = init_.get_state();
    in.load_tensor("init_rng", state);
    init_.set_state(state);
    torch::Tensor ppo_state = ppo_gen_.get_state();
    in.load_tensor("ppo_rng", ppo_state);
    ppo_gen_.set_state(ppo_state);
    if (act_.hierarchical) {
      torch::Tensor saved = torch::zeros({int64_t(stats().state().size())}, torch::kFloat64);
      in.load_tensor("option_stats", saved);
      stats().set_state({saved.data_ptr<double>(), saved.data_ptr<double>() + saved.numel()});
    }
    if (scaler_) {
      torch::Tensor st = torch::zeros({int64_t(scaler_->state().size())}, torch::kFloat64);
      in.load_tensor("reward_scale", st);
      try {
        scaler_->load_state(std::vector<double>(st.data_ptr<double>(), st.data_ptr<double>() + st.numel()));
      } catch (const std::invalid_argument& e) {
        throw std::runtime_error(fmt::format("checkpoint '{}': {}", in.path(), e.what()));
      }
    }
  }

 private:
  struct Step {
    torch::Tensor z_prev, z, b, b_tilde, mask, pre_tanh, action_log_ratio, termination_log_ratio, master_entropy;
  };
  const char* name() const { return act_.hierarchical ? "msol" : "distral"; }
  // The phase's option statistics, over its envs (as many as z_cur_ has).
  OptionStats& stats() {
    if (!option_stats_) option_stats_.emplace(net_->shape().options, int(z_cur_.size(0)));
    return *option_stats_;
  }
  void add_option_stats(const torch::Tensor& z, const torch::Tensor& chosen, const torch::Tensor& done,
                        const torch::Tensor& kl, const torch::Tensor& master_entropy, const torch::Tensor& obs,
                        const torch::Tensor& tasks) {
    const torch::Tensor zc = z.contiguous(), bc = chosen.contiguous(), dc = done.contiguous(), kc = kl.contiguous(),
                        hc = master_entropy.contiguous();
    stats().add({zc.size(0), zc.data_ptr<int64_t>(), bc.data_ptr<float>(), dc.data_ptr<float>(), kc.data_ptr<float>(),
                 hc.data_ptr<float>()});
    last_obs_ = obs.reshape({-1, obs.size(2)});
    last_tasks_ = tasks.repeat({obs.size(0)});
  }
  const PhaseSettings& settings() const { return transfer_ ? rc_.transfer : rc_.train; }
  // "No option" for every env of `tasks` tasks: what a phase starts from (every env starts an episode).
  torch::Tensor no_options(int tasks) const {
    return torch::full({int64_t(tasks) * rc_.env.envs_per_task}, net_->shape().options, torch::kInt64);
  }

  void start_phase(bool transfer) {
    transfer_ = transfer;
    option_stats_.reset();
    last_obs_ = last_tasks_ = torch::Tensor();
    act_.fixed_termination_prior = !transfer;
    coef_.learn_priors = !transfer;
    const PhaseSettings& phase = settings();
    const int64_t total_updates = phase.frames_per_task / (int64_t(rc_.env.envs_per_task) * rc_.optim.n_steps);
    beta_schedule_ = LinearSchedule{phase.beta_start, phase.beta_end, total_updates};
    entropy_schedule_ = LinearSchedule{phase.entropy_start, phase.entropy_end, total_updates};
    optimizer_ = phase_optimizer(rc_, net_->trainable_parameters(), phase.lr);
    scaler_.reset();  // every phase scales its own returns from the start, as the flat method
    if (rc_.normalize.reward)
      scaler_ = std::make_unique<algos::RewardScaler>(net_->shape().tasks * rc_.env.envs_per_task, rc_.optim.gamma,
                                                      rc_.normalize.clip_reward);
  }


  void reset_tasks() {
    const int tasks = net_->shape().tasks;
    const int count = std::min(settings().tasks_per_reset, tasks);
    for (int i = 0; i < count; ++i) {
      const int task = int((reset_round_ + int64_t(i) * tasks / count) % tasks);
      net_->reset_task(task, init_);
      algos::reset_optimizer_rows(*optimizer_, net_->task_head_parameters(), task);
    }
    ++reset_round_;
  }

  const RunConfig& rc_;
  at::Generator init_;     // fresh heads (transfer, task resets) are drawn from it; saved in checkpoints
  at::Generator ppo_gen_;  // PPO's minibatch shuffles; saved in checkpoints
  std::unique_ptr<algos::RewardScaler> scaler_;  // normalize.reward: this phase's return statistics
  models::ActionBounds bounds_;
  std::shared_ptr<models::GaussianOptionPolicy> net_;
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  algos::ActOptions act_;
  algos::MsolCoefficients coef_;
  LinearSchedule beta_schedule_, entropy_schedule_;
  double beta_ = 0.0;
  bool transfer_ = false;
  int64_t reset_round_ = 0;
  torch::Tensor z_cur_, eval_z_;                // the option of each training (evaluation) env after its last step
  torch::Tensor eval_decision_, eval_ended_;    // the evaluation's last decision flags
  std::vector<Step> steps_;                     // this rollout's decisions
  std::optional<OptionStats> option_stats_;     // MSOL: this phase's option diagnostics
  torch::Tensor last_obs_, last_tasks_;         // the last rollout's states, for the collapse measure
};

}  // namespace

std::unique_ptr<Method> make_gaussian_msol_method(const MethodContext& ctx, bool hierarchical) {
  if (ctx.rc.transfer_setup.mode == TransferMode::FrozenPrimitives)
    throw io::ConfigError(fmt::format("transfer.mode = \"frozen-primitives\" adds the primitive actions to the master's "
                                      "choices; env.family = \"{}\" has continuous actions: use \"soft\" or \"frozen\"",
                                      ctx.rc.env.family));
  return make_rollout_method(ctx, hierarchical ? "msol" : "distral",
                             [hierarchical](const MethodContext& c, const PolicyShape& shape, at::Generator& init) {
                               return std::make_unique<GaussianMsolPolicy>(c.rc, shape, init, hierarchical);
                             });
}

std::shared_ptr<models::GaussianOptionPolicy> load_gaussian_options(const RunConfig& rc, const envs::TaskFamily& family,
                                                                    const std::string& checkpoint) {
  const Checkpoint c = Checkpoint::read(checkpoint);
  const nlohmann::json& st = c.structure();
  const std::string method = st.value("method", "");
  if ((method != "msol" && method != "distral") || !st.contains("action_dim"))
    throw std::runtime_error(fmt::format("checkpoint '{}' is not of MSOL or Distral with continuous actions", checkpoint));
  PolicyShape shape;
  shape.obs_dim = family.spec().obs_dim;
  shape.action_dim = family.spec().action_dim;
  shape.train_tasks = int(family.tasks(envs::Phase::Train).size());
  at::Generator init = at::make_generator<at::CPUGeneratorImpl>(0);  // every value is the checkpoint's
  auto net = std::make_shared<models::GaussianOptionPolicy>(option_shape(rc, shape, method == "msol"), init);
  if (st.value("transfer_prepared", false))
    net->prepare_transfer(transfer_setup(rc, int(family.tasks(envs::Phase::Test).size())), init);
  load_inspected_model(c, *net);
  return net;
}

}  // namespace msol::train
