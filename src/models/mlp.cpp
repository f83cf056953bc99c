// Grouped MLPs and the Option-Critic network.
#include "models/mlp.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace msol::models {

void orthogonal_(torch::Tensor w, double gain, at::Generator& gen) {
  torch::NoGradGuard g;
  const int64_t rows = w.size(-2), cols = w.size(-1);
  const int64_t count = w.numel() / std::max<int64_t>(rows * cols, 1);
  torch::Tensor flat = w.view({count, rows, cols});
  for (int64_t k = 0; k < count; ++k) {
    // QR of a Gaussian matrix, signs fixed by R's diagonal (Saxe et al. 2014).
    const bool tall = rows >= cols;
    torch::Tensor a = torch::randn({tall ? rows : cols, tall ? cols : rows}, gen, torch::kFloat);
    auto [q, r] = torch::linalg_qr(a, "reduced");
    q = q * torch::sign(torch::diagonal(r)).unsqueeze(0);
    flat[k].copy_((tall ? q : q.t()) * gain);
  }
}

GroupedMlpImpl::GroupedMlpImpl(int groups, int in, int hidden, int layers, int out, Activation activation,
                               double out_gain, at::Generator& gen)
    : groups_(groups), out_(out), activation_(activation), out_gain_(out_gain) {
  if (groups < 1 || in < 1 || out < 1 || layers < 0 || (layers > 0 && hidden < 1))
    throw std::invalid_argument("grouped mlp: groups, in, out must be positive, layers >= 0 and hidden positive");
  int width = in;
  for (int l = 0; l <= layers; ++l) {
    const int next = l == layers ? out : hidden;
    weights_.push_back(register_parameter("w" + std::to_string(l), torch::empty({groups, width, next})));
    biases_.push_back(register_parameter("b" + std::to_string(l), torch::zeros({groups, 1, next})));
    width = next;
  }
  reset_parameters(gen);
}

void GroupedMlpImpl::reset_parameters(at::Generator& gen) {
  torch::NoGradGuard g;
  const double hidden_gain = activation_ == Activation::Tanh ? 1.0 : std::sqrt(2.0);
  for (size_t l = 0; l < weights_.size(); ++l) {
    orthogonal_(weights_[l], l + 1 == weights_.size() ? out_gain_ : hidden_gain, gen);
    biases_[l].zero_();
  }
}

void GroupedMlpImpl::reset_group(int group, at::Generator& gen) {
  if (group < 0 || group >= groups_) throw std::invalid_argument("grouped mlp: no group " + std::to_string(group));
  torch::NoGradGuard g;
  const double hidden_gain = activation_ == Activation::Tanh ? 1.0 : std::sqrt(2.0);
  for (size_t l = 0; l < weights_.size(); ++l) {
    orthogonal_(weights_[l][group], l + 1 == weights_.size() ? out_gain_ : hidden_gain, gen);
    biases_[l][group].zero_();
  }
}

torch::Tensor GroupedMlpImpl::forward(const torch::Tensor& x) {
  torch::Tensor h = x;
  for (size_t l = 0; l < weights_.size(); ++l) {
    h = torch::baddbmm(biases_[l], h, weights_[l]);
    if (l + 1 < weights_.size()) h = activation_ == Activation::Tanh ? torch::tanh(h) : torch::relu(h);
  }
  return h;
}

torch::Tensor GroupedMlpImpl::forward_all(const torch::Tensor& x) {
  return forward(x.unsqueeze(0).expand({groups_, x.size(0), x.size(1)}));
}

OptionCriticNetImpl::OptionCriticNetImpl(const OptionCriticNetConfig& c, at::Generator& gen) : config_(c) {
  if (c.obs_dim < 1 || c.task_slots < 1 || c.num_options < 1 || c.num_actions < 1 || c.hidden < 1 || c.hidden2 < 0)
    throw std::invalid_argument("option-critic net: sizes must be positive");
  torch::NoGradGuard g;
  first_weight_ = register_parameter("first_weight", torch::empty({c.obs_dim + c.task_slots, c.hidden}));
  // One orthogonal matrix over [s, onehot(task)], as for a Linear layer on the concatenation.
  torch::Tensor w = torch::empty({c.hidden, c.obs_dim + c.task_slots});
  orthogonal_(w, std::sqrt(2.0), gen);
  first_weight_.copy_(w.t());
  first_bias_ = register_parameter("first_bias", torch::zeros({c.hidden}));
  int width = c.hidden;
  auto linear = [&](const char* name, int in, int out, double gain) {
    torch::nn::Linear l = register_module(name, torch::nn::Linear(in, out));
    orthogonal_(l->weight, gain, gen);
    l->bias.zero_();
    return l;
  };
  if (c.hidden2 > 0) {
    second_ = linear("second", c.hidden, c.hidden2, std::sqrt(2.0));
    width = c.hidden2;
  }
  q_ = linear("q", width, c.num_options, 1.0);
  termination_ = linear("termination", width, c.num_options, 0.01);
  policy_ = linear("policy", width, c.num_options * c.num_actions, 0.01);
}

OptionCriticOutput OptionCriticNetImpl::forward(const torch::Tensor& obs, const torch::Tensor& task_slot) {
  // [s, onehot(k)] W = s W_s + W_task[k]: the one-hot part is a row look-up.
  torch::Tensor h = torch::addmm(first_bias_, obs, first_weight_.narrow(0, 0, config_.obs_dim));
  h = torch::relu(h + first_weight_.narrow(0, config_.obs_dim, config_.task_slots).index_select(0, task_slot));
  if (second_) h = torch::relu(second_->forward(h));
  OptionCriticOutput out;
  out.q = q_->forward(h);
  out.termination = torch::sigmoid(termination_->forward(h));
  out.action_logp =
      torch::log_softmax(policy_->forward(h).view({obs.size(0), config_.num_options, config_.num_actions}), -1);
  return out;
}

}  // namespace msol::models
