// Small networks of the baselines: G independent MLPs evaluated in one batched pass (MLSH's per-task masters
// and its shared sub-policies), and the Option-Critic network with the task id as an extra input.
//
// Every initialisation draws from an explicit generator, so that a re-initialisation in the middle of a run
// (MLSH re-initialises its masters every task iteration) is fixed by the run seed.
#pragma once

#include <torch/torch.h>

#include <vector>

namespace msol::models {

enum class Activation { Tanh, Relu };

// Fills w ([..., rows, cols] viewed as one matrix per leading index) with orthogonal matrices times gain.
void orthogonal_(torch::Tensor w, double gain, at::Generator& gen);

// G independent MLPs with identical shapes: in -> hidden x layers (activation) -> out, weights stacked as
// [G, in, out] and applied with baddbmm. Init: orthogonal, gain 1 for tanh and sqrt(2) for relu layers,
// out_gain for the output layer, zero biases (ours; MLSH's 2x32 tanh nets use a normalised-column init).
class GroupedMlpImpl : public torch::nn::Module {
 public:
  GroupedMlpImpl(int groups, int in, int hidden, int layers, int out, Activation activation, double out_gain,
                 at::Generator& gen);
  // x: [G, R, in] -> [G, R, out]; group g's rows go through network g.
  torch::Tensor forward(const torch::Tensor& x);
  // x: [B, in] through every network -> [G, B, out].
  torch::Tensor forward_all(const torch::Tensor& x);
  void reset_parameters(at::Generator& gen);
  // Re-initialises network `group` alone, as reset_parameters initialises each network.
  void reset_group(int group, at::Generator& gen);
  int groups() const { return groups_; }
  int out_dim() const { return out_; }

  std::vector<torch::Tensor> weights_, biases_;  // layer l: [G, in_l, out_l], [G, 1, out_l]

 private:
  int groups_, out_;
  Activation activation_;
  double out_gain_;
};
TORCH_MODULE(GroupedMlp);

struct OptionCriticNetConfig {
  int obs_dim = 0;
  int task_slots = 1;  // size of the task-id one-hot appended to the observation
  int num_options = 4;
  int num_actions = 0;
  int hidden = 512, hidden2 = 256;  // relu trunk; hidden2 = 0: one layer
};

struct OptionCriticOutput {
  torch::Tensor q;            // Q(s, o)              [B, m]
  torch::Tensor termination;  // beta(s, o)           [B, m], probabilities
  torch::Tensor action_logp;  // ln pi(a | s, o)      [B, m, A]
};

// Option-Critic (Bacon et al. 2017) as the paper ran it on several tasks: one network on [s, onehot(task)]
// (the one-hot enters as a look-up of first-layer columns), with heads Q(s, .), beta(s, .), pi(.|s, .).
// Init: orthogonal, sqrt(2) for the trunk, 1 for Q, 0.01 for the termination and policy heads.
class OptionCriticNetImpl : public torch::nn::Module {
 public:
  OptionCriticNetImpl(const OptionCriticNetConfig& config, at::Generator& gen);
  // obs: float [B, obs_dim]; task_slot: int64 [B].
  OptionCriticOutput forward(const torch::Tensor& obs, const torch::Tensor& task_slot);
  const OptionCriticNetConfig& config() const { return config_; }

 private:
  OptionCriticNetConfig config_;
  torch::Tensor first_weight_, first_bias_;  // [obs_dim + task_slots, hidden], [hidden]
  torch::nn::Linear second_{nullptr}, q_{nullptr}, termination_{nullptr}, policy_{nullptr};
};
TORCH_MODULE(OptionCriticNet);

}  // namespace msol::models
