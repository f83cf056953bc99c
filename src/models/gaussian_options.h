// Soft options over continuous actions (MSOL and Distral on the MuJoCo families): the hierarchical policy of
// models/hierarchical_policy.h with each option's action distribution a tanh-squashed diagonal Gaussian.
//
// A torso (two tanh layers over the observation) feeds the last hidden layer, into which the option enters as
// one learned vector per option: features(s, z) = tanh(W s_emb + b + c_z), row m of c meaning "no option" (the
// master's input). With per_option_heads each option also has its own action-mean head (posteriors and priors). On these features sit per-task posterior heads (master q^H over the m options, termination
// q^T(b|s, z_prev), value V(s, z_prev), option mean of q^L(a|s, z) with a learned log-std per task, option and
// action dimension) and the shared priors (mean of p^L with a log-std per option and dimension, p^T). During
// option learning one torso serves every head; a transfer splits it, as the discrete policy does, into a frozen
// prior copy, a fine-tuned option copy and a master copy (optionally re-initialised). With separate_value the
// value V(s, z_prev) reads a torso of its own (SB3's PPO keeps the value apart from the policy), which a
// transfer keeps and fine-tunes.
#pragma once

#include <ATen/core/Generator.h>
#include <torch/nn/module.h>

#include <array>
#include <optional>
#include <vector>

#include "models/gaussian.h"
#include "models/obs_norm.h"

namespace msol::models {

struct GaussianOptionShape {
  int obs_dim = 0, action_dim = 0;
  int options = 2, tasks = 1;
  int hidden = 64, hidden2 = 64, features = 64;
  double initial_log_std = -0.5;
  bool per_option_heads = false;     // a mean head per option (posteriors and priors) instead of one shared
  double initial_termination = 0.5;  // q^T and p^T's probability of ending the option at the start
  // The prior distillation's gradient reaches the shared torso (the paper's form) or the prior heads only (the
  // priors read the torso's features as the posteriors shape them).
  bool prior_trains_torso = true;
  // Running observation statistics (buffers obs_mean, obs_var, obs_count): every pass reads standardised
  // observations clipped to +-clip_obs; they are updated during option learning and frozen at transfer, so
  // that the frozen priors keep reading what they were trained on.
  bool obs_norm = false;
  double clip_obs = 10.0;
  bool separate_value = false;  // V(s, z_prev) on a torso of its own (value_torso_*), not the master's
};

class GaussianOptionPolicy : public torch::nn::Module {
 public:
  enum Role : int { Prior = 0, Option = 1, Master = 2, Value = 3 };

  GaussianOptionPolicy(const GaussianOptionShape& shape, at::Generator& init);
  const GaussianOptionShape& shape() const { return shape_; }

  // Transfer to new tasks: fresh master and value heads, q^L and q^T copied from the priors, priors frozen.
  // split_torsos: a frozen prior copy, an option copy and a master copy of the torso (reinit_master: the master
  // copy starts afresh). tie_posteriors: q^L = p^L and q^T = p^T exactly (frozen options).
  struct TransferSetup {
    int tasks = 1;
    bool split_torsos = true, reinit_master = true, tie_posteriors = false;
  };
  void prepare_transfer(const TransferSetup& setup, at::Generator& init);
  // Task reset during option learning: fresh master and value heads for `task`, its posteriors copied from the
  // priors.
  void reset_task(int task, at::Generator& init);
  bool tied() const { return tied_; }
  // Merges raw observations [B, D] into the running statistics (nothing without obs_norm); standardises them.
  void observe(const at::Tensor& raw) { obs_norm_.observe(raw); }
  at::Tensor normalize(const at::Tensor& raw) const { return obs_norm_.normalize(raw); }
  int torsos() const { return int(torsos_.size()); }
  // The parameters an optimiser updates (the frozen priors excluded); the per-task heads' parameters, whose
  // optimiser rows a task reset clears.
  std::vector<at::Tensor> trainable_parameters();
  std::vector<at::Tensor> task_head_parameters();

  struct Torso {
    at::Tensor w1, b1, w2, b2, last_w, last_b, option_vec;  // [D,H] [H] [H,H2] [H2] [H2,F] [F] [m+1,F]
  };
  struct Heads {
    at::Tensor master_w, master_b;            // [T, F, m], [T, m]
    at::Tensor termination_w, termination_b;  // [T, F, 2], [T, 2]
    at::Tensor value_w, value_b;              // [T, F], [T]
    at::Tensor mean_w, mean_b, log_std;       // [T, F, A], [T, A], [T, m, A] (per option: [T, m, F, A], [T, m, A])
    at::Tensor prior_mean_w, prior_mean_b, prior_log_std;  // [F, A], [A], [m, A] (per option: [m, F, A], [m, A])
    at::Tensor prior_termination_w, prior_termination_b;   // [F, 2], [2]
  };
  const Torso& torso(Role r) const { return torsos_[size_t(role_torso_[size_t(r)])]; }
  const Heads& heads() const { return heads_; }

 private:
  friend class GaussianOptionPass;
  Torso make_torso(const std::string& prefix, at::Generator& init);
  void fresh_task_heads(int tasks, at::Generator& init);
  void copy_posteriors_from_priors(int task);
  at::Tensor put(const std::string& name, at::Tensor value);

  GaussianOptionShape shape_;
  std::vector<Torso> torsos_;
  std::array<int, 4> role_torso_{0, 0, 0, 0};
  Heads heads_;
  ObsNormalizer obs_norm_;
  bool tied_ = false, priors_frozen_ = false;
};

// One forward evaluation on raw observations [B, D] (standardised here under obs_norm) of envs of tasks [B]
// (int64): each torso's state embedding once, each (torso, option tensor) feature map once.
class GaussianOptionPass {
 public:
  GaussianOptionPass(GaussianOptionPolicy& policy, const at::Tensor& obs, const at::Tensor& tasks);
  int options() const { return policy_.shape().options; }
  at::Tensor master_logp();                                         // log q^H(z|s)             [B, m]
  at::Tensor termination_logp(const at::Tensor& z_prev);            // log q^T(b|s, z_prev)     [B, 2]
  at::Tensor value(const at::Tensor& z_prev);                       // V(s, z_prev)             [B]
  SquashedGaussian option(const at::Tensor& z);                     // q^L(.|s, z)              [B, A]
  SquashedGaussian prior_option(const at::Tensor& z);               // p^L(.|s, z)              [B, A]
  at::Tensor prior_termination_logp(const at::Tensor& z_prev);      // log p^T_theta(b|s, z_prev) [B, 2]

 private:
  at::Tensor features(GaussianOptionPolicy::Role role, const at::Tensor& option);
  at::Tensor prior_features(const at::Tensor& option);  // detached unless the distillation trains the torso
  GaussianOptionPolicy& policy_;
  at::Tensor obs_, tasks_, no_option_;
  std::vector<std::optional<at::Tensor>> state_part_;  // per torso: W s_emb + b, [B, F]
  struct Cached {
    int torso;
    const void* option;
    at::Tensor features;
  };
  std::vector<Cached> cache_;
  std::vector<at::Tensor> keep_alive_;
};

}  // namespace msol::models
