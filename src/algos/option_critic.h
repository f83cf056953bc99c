// Option-Critic (Bacon et al. 2017) trained A2C style on several tasks at once, the task id an extra input
// (paper section 6.3; docs/FIDELITY.md, "The construction we follow"): a critic Q(s, o), terminations beta(s, o), intra-option
// policies pi(a|s, o) and an epsilon-greedy policy over options, V(s) = (1-eps) max_o Q(s,o) + eps mean_o Q(s,o).
#pragma once

#include <torch/torch.h>

#include "models/mlp.h"

namespace msol::algos {

struct OptionCriticSettings {
  double epsilon = 0.1;     // epsilon-greedy over options
  double xi = 0.01;         // termination regulariser: terminating must beat continuing by xi
  double entropy = 0.01;    // entropy bonus of the intra-option policies
  double value_coef = 0.5;  // weight of the critic's squared error
};

// V(s) of the epsilon-greedy policy over options: (1 - eps) max_o Q(s, o) + eps mean_o Q(s, o).  [B]
torch::Tensor option_value(const torch::Tensor& q, double epsilon);
// U(s, o) = (1 - beta(s, o)) Q(s, o) + beta(s, o) V(s): the value of arriving in s with option o.  [B]
torch::Tensor arrival_value(const models::OptionCriticOutput& out, const torch::Tensor& option, double epsilon);

// One step's choices. z_prev = num_options at episode starts (start = 1), where a new option is always chosen.
struct OptionCriticDecision {
  torch::Tensor b;  // float [N]: 1 = an option was (re)chosen at this step
  torch::Tensor z;  // int64 [N]
  torch::Tensor a;  // int64 [N]
};
// Sampling: b ~ Bernoulli(beta(s, z_prev)), a new option epsilon-greedy on Q, a ~ pi(.|s, z).
// Greedy (deterministic evaluation): b = [beta > 0.5], z = argmax Q, a = argmax pi.
OptionCriticDecision option_critic_decide(const models::OptionCriticOutput& out, const torch::Tensor& z_prev,
                                          const torch::Tensor& start, double epsilon, bool greedy, at::Generator& gen);

// One update's samples, rows aligned ([B]).
struct OptionCriticBatch {
  torch::Tensor z_prev;   // int64, num_options at episode starts
  torch::Tensor z, a;     // int64
  torch::Tensor mask;     // float, 0 at episode starts (no termination decision)
  torch::Tensor returns;  // float, n-step returns bootstrapped with U(s_{t+n}, o_{t+n-1})
};

struct OptionCriticLoss {
  torch::Tensor total, critic, policy, termination, entropy;
};
// With G_t the n-step return of (s_t, o_t):
//   critic:       c_V (G_t - Q(s_t, o_t))^2
//   intra-option: -(G_t - Q(s_t, o_t)) ln pi(a_t | s_t, o_t) - c_H H(pi(.|s_t, o_t))  (Bacon et al. theorem 1,
//                 baseline Q(s, o))
//   termination:  beta(s_t, o_{t-1}) (Q(s_t, o_{t-1}) - V(s_t) + xi) * mask_t  (theorem 2 with the xi
//                 regulariser; the advantage is held constant)
// averaged over the rows. Only beta gets the termination gradient and only pi the intra-option one.
OptionCriticLoss option_critic_loss(const models::OptionCriticOutput& out, const OptionCriticBatch& batch,
                                    const OptionCriticSettings& settings);

}  // namespace msol::algos
