// The hierarchical policy: its heads and shared priors, the surgery of a task reset and of a transfer (split,
// frozen or re-initialised encoders, new heads that start at the priors), and PolicyPass, one batch's forward pieces.
#include "models/hierarchical_policy.h"

#include <stdexcept>
#include <string>

#include "models/policy_init.h"

namespace msol::models {
using namespace init;  // the gains, init_linear, copy_parameters

HierarchicalPolicyImpl::HierarchicalPolicyImpl(const PolicyConfig& c) : config_(c) {
  if (c.num_tasks <= 0 || c.num_actions <= 0) throw std::invalid_argument("policy: num_tasks and num_actions must be positive");
  rebuild_encoders(1, {0, 0, 0});
  master_ = register_module("master", TaskHeads(c.num_tasks, c.features, c.num_options, kPolicyGain));
  termination_ = register_module("termination", TaskHeads(c.num_tasks, c.features, 2, kPolicyGain));
  option_policy_ = register_module("option_policy", TaskHeads(c.num_tasks, c.features, c.num_actions, kPolicyGain));
  value_ = register_module("value", TaskHeads(c.num_tasks, c.features, 1, kValueGain));
  prior_policy_ = register_module("prior_policy", torch::nn::Linear(c.features, c.num_actions));
  prior_termination_ = register_module("prior_termination", torch::nn::Linear(c.features, 2));
  init_linear(prior_policy_, kPolicyGain);
  init_linear(prior_termination_, kPolicyGain);
  // Posteriors start at their priors (the KL terms start at zero), or keep their own initialisation.
  for (int t = 0; t < c.num_tasks && c.posteriors_from_priors; ++t) {
    option_policy_->copy_task_from(t, prior_policy_);
    termination_->copy_task_from(t, prior_termination_);
  }
}

void HierarchicalPolicyImpl::rebuild_encoders(int count, std::array<int, 3> roles) {
  while (int(encoders_.size()) < count) {
    const std::string name = "encoder" + std::to_string(encoders_.size());
    encoders_.push_back(register_module(name, Encoder(config_)));
  }
  role_encoder_ = roles;
}

void HierarchicalPolicyImpl::reset_task(int task) {
  master_->reset_task(task);
  value_->reset_task(task);
  option_policy_->copy_task_from(task, prior_policy_);
  termination_->copy_task_from(task, prior_termination_);
}

void HierarchicalPolicyImpl::prepare_transfer(const TransferSetup& s) {
  if (num_encoders() != 1) throw std::logic_error("prepare_transfer: the policy has already been prepared for transfer");
  if (s.primitives && !s.tie_posteriors)
    throw std::logic_error("prepare_transfer: primitive actions are offered beside hard (tied) options only");
  config_.num_tasks = s.num_tasks;
  config_.num_primitives = s.primitives ? config_.num_actions : 0;
  tie_posteriors_ = s.tie_posteriors;
  // Hard options need an encoder the master can train without moving the options: never share it then.
  const bool split = s.split_encoders || s.tie_posteriors;
  if (split) {
    rebuild_encoders(3, {0, s.tie_posteriors ? 0 : 1, 2});
    copy_parameters(*encoders_[0], *encoders_[1]);
    if (s.reinit_master_encoder)
      encoders_[2]->reset_parameters();
    else
      copy_parameters(*encoders_[0], *encoders_[2]);
    for (auto& p : encoders_[0]->parameters()) p.set_requires_grad(false);
    if (s.tie_posteriors)
      for (auto& p : encoders_[1]->parameters()) p.set_requires_grad(false);  // unused copy: keep it out of the optimiser
  }
  master_ = replace_module("master", TaskHeads(s.num_tasks, config_.features, config_.num_options + config_.num_primitives,
                                                kPolicyGain));
  termination_ = replace_module("termination", TaskHeads(s.num_tasks, config_.features, 2, kPolicyGain));
  option_policy_ = replace_module("option_policy", TaskHeads(s.num_tasks, config_.features, config_.num_actions, kPolicyGain));
  value_ = replace_module("value", TaskHeads(s.num_tasks, config_.features, 1, kValueGain));
  if (s.posteriors_from_priors || s.tie_posteriors)
    for (int t = 0; t < s.num_tasks; ++t) {
      option_policy_->copy_task_from(t, prior_policy_);
      termination_->copy_task_from(t, prior_termination_);
    }
  if (s.tie_posteriors) {
    for (auto& p : option_policy_->parameters()) p.set_requires_grad(false);
    for (auto& p : termination_->parameters()) p.set_requires_grad(false);
  }
  for (auto& p : prior_policy_->parameters()) p.set_requires_grad(false);
  for (auto& p : prior_termination_->parameters()) p.set_requires_grad(false);
}

std::vector<torch::Tensor> HierarchicalPolicyImpl::trainable_parameters() {
  std::vector<torch::Tensor> out;
  for (auto& p : parameters())
    if (p.requires_grad()) out.push_back(p);
  return out;
}

PolicyPass::PolicyPass(HierarchicalPolicyImpl& policy, const torch::Tensor& obs, const StateTables* tables)
    : policy_(policy), encoded_(size_t(policy.num_encoders())), obs_(obs), tables_(tables) {
  no_option_ = torch::full({obs.size(0)}, policy.config().num_options, torch::kInt64);
}

torch::Tensor PolicyPass::features(Role role, const torch::Tensor& option) {
  const int e = policy_.encoder_of(role);
  for (const Cached& c : cache_)
    if (c.encoder == e && c.option == option.data_ptr()) return c.features;
  if (!encoded_[size_t(e)]) {
    EncoderImpl& encoder = *policy_.encoders_[size_t(e)];
    const bool with_grad = torch::GradMode::is_enabled() && encoder.trained();
    const bool kept = tables_ && size_t(e) < tables_->layers.size() && tables_->layers[size_t(e)].first.defined();
    if (tables_ && with_grad && kept) {
      encoded_[size_t(e)] = encoder.forward_from_table(obs_, tables_->per_encoder[size_t(e)], tables_->layers[size_t(e)],
                                                       table_rows());
    } else if (tables_ && !with_grad) {
      const EncodedState& table = tables_->per_encoder[size_t(e)];
      encoded_[size_t(e)] = EncodedState{table.state_part.index_select(0, table_rows()), table.option_part};
    } else {
      encoded_[size_t(e)] = policy_.encoders_[size_t(e)]->forward(obs_);
    }
  }
  cache_.push_back(Cached{e, option.data_ptr(), EncoderImpl::features(*encoded_[size_t(e)], option)});
  // Keep the option tensor alive so that its address cannot be reused by another tensor in this pass.
  keep_alive_.push_back(option);
  return cache_.back().features;
}

const torch::Tensor& PolicyPass::table_rows() {
  if (!table_rows_.defined()) table_rows_ = tables_->rows_of(obs_);
  return table_rows_;
}

PolicyPass::Rows PolicyPass::encoded_rows(Role role) {
  const int e = policy_.encoder_of(role);
  if (tables_) {
    const EncodedState& table = tables_->per_encoder[size_t(e)];
    return {table.state_part.contiguous(), table.option_part.contiguous(), table_rows().contiguous()};
  }
  if (!encoded_[size_t(e)]) encoded_[size_t(e)] = policy_.encoders_[size_t(e)]->forward(obs_);
  return {encoded_[size_t(e)]->state_part.contiguous(), encoded_[size_t(e)]->option_part.contiguous(), {}};
}

torch::Tensor PolicyPass::option_index(const torch::Tensor& z_prev) {
  if (policy_.config().num_primitives == 0) return z_prev;
  for (const auto& [from, to] : mapped_)
    if (from.data_ptr() == z_prev.data_ptr()) return to;
  mapped_.emplace_back(z_prev, z_prev.clamp_max(policy_.config().num_options));
  return mapped_.back().second;
}

torch::Tensor PolicyPass::option_only(const torch::Tensor& z) {
  if (policy_.config().num_primitives == 0) return z;
  for (const auto& [from, to] : mapped_options_)
    if (from.data_ptr() == z.data_ptr()) return to;
  const int m = policy_.config().num_options;
  mapped_options_.emplace_back(z, torch::where(z >= m, torch::zeros_like(z), z));
  return mapped_options_.back().second;
}

torch::Tensor PolicyPass::with_primitives(const torch::Tensor& logp, const torch::Tensor& z) {
  const int m = policy_.config().num_options;
  if (policy_.config().num_primitives == 0) return logp;
  // A point mass as log-probabilities: 0 on the primitive's action, a large negative (not -inf, so that
  // p ln p is 0 rather than NaN) elsewhere.
  const torch::Tensor primitive = z >= m;
  const torch::Tensor action = torch::where(primitive, z - m, torch::zeros_like(z));
  const torch::Tensor point = torch::full_like(logp, -1e30f).scatter_(1, action.unsqueeze(1), 0.0);
  return torch::where(primitive.unsqueeze(1), point, logp);
}

torch::Tensor PolicyPass::master_logp() {
  return torch::log_softmax(policy_.master_->forward(features(Role::Master, no_option_)), -1);
}

torch::Tensor PolicyPass::termination_logp(const torch::Tensor& z_prev) {
  if (policy_.tied()) return prior_termination_logp(z_prev);
  return torch::log_softmax(policy_.termination_->forward(features(Role::Option, option_index(z_prev))), -1);
}

torch::Tensor PolicyPass::value(const torch::Tensor& z_prev) {
  return policy_.value_->forward(features(Role::Master, option_index(z_prev))).squeeze(-1);
}

torch::Tensor PolicyPass::action_logp(const torch::Tensor& z) {
  if (policy_.tied()) return prior_action_logp(z);
  return torch::log_softmax(policy_.option_policy_->forward(features(Role::Option, z)), -1);
}

torch::Tensor PolicyPass::prior_action_logp(const torch::Tensor& z) {
  const torch::Tensor logp = torch::log_softmax(policy_.prior_policy_->forward(features(Role::Prior, option_only(z))), -1);
  return with_primitives(logp, z);
}

torch::Tensor PolicyPass::prior_termination_logp(const torch::Tensor& z_prev) {
  return torch::log_softmax(policy_.prior_termination_->forward(features(Role::Prior, option_index(z_prev))), -1);
}

bool tabulation_pays(const PolicyConfig& config, int64_t rows) {
  return config.obs_active == 1 && config.obs_dim <= rows;
}

StateTables tabulate_states(HierarchicalPolicyImpl& policy) {
  torch::NoGradGuard no_grad;  // a rollout's tables: never differentiated
  StateTables t;
  for (int e = 0; e < policy.num_encoders(); ++e) t.per_encoder.push_back(policy.encoder(e)->forward_all_states());
  return t;
}

}  // namespace msol::models
