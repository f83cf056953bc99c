// A straightforward re-implementation of the policy's forward pass from its parameters: dense one-hot input,
// concatenation of state and option embeddings, one Linear per task head applied row by row. The optimised
// model must agree with it exactly (up to float rounding).
#pragma once

#include <torch/torch.h>

#include "models/hierarchical_policy.h"

namespace msol::testing {

struct ReferencePolicy {
  models::HierarchicalPolicyImpl& p;

  torch::Tensor dense_obs(const torch::Tensor& obs) const {
    const auto& c = p.config();
    if (c.obs_active == 0) return obs;
    torch::Tensor d = torch::zeros({obs.size(0), c.obs_dim});
    for (int64_t i = 0; i < obs.size(0); ++i)
      for (int64_t k = 0; k < obs.size(1); ++k) d[i][obs[i][k].item<int64_t>()] = 1.0;
    return d;
  }

  // features(s, z) for encoder e, with z == num_options meaning the zero option input.
  torch::Tensor features(int e, const torch::Tensor& obs, const torch::Tensor& z) const {
    const auto& c = p.config();
    auto params = p.encoder(e)->named_parameters();
    torch::Tensor w1 = params["first_weight"];
    if (c.obs_active > 0) w1 = w1.t();
    torch::Tensor h = torch::relu(torch::mm(dense_obs(obs), w1.t()) + params["first_bias"]);
    if (c.hidden2 > 0) h = torch::relu(torch::mm(h, params["second.weight"].t()) + params["second.bias"]);
    torch::Tensor onehot = torch::zeros({z.size(0), c.num_options});
    for (int64_t i = 0; i < z.size(0); ++i)
      if (z[i].item<int64_t>() < c.num_options) onehot[i][z[i].item<int64_t>()] = 1.0;
    torch::Tensor emb = torch::mm(onehot, params["option_embed.weight"].t()) + params["option_embed.bias"];
    torch::Tensor w_last = torch::cat({params["last_state_weight"], params["last_option_weight"]}, 1);
    return torch::relu(torch::mm(torch::cat({h, emb}, 1), w_last.t()) + params["last_bias"]);
  }

  // Row i belongs to task i / rows_per_task.
  static torch::Tensor task_heads(const models::TaskHeads& heads, const torch::Tensor& f) {
    const int64_t tasks = heads->weight_.size(0), rows = f.size(0) / tasks;
    std::vector<torch::Tensor> out;
    for (int64_t i = 0; i < f.size(0); ++i) {
      const int64_t t = i / rows;
      out.push_back(torch::mv(heads->weight_[t].t(), f[i]) + heads->bias_[t]);
    }
    return torch::stack(out);
  }
};

}  // namespace msol::testing
