// The policy probes of diag/policy_probes.h.
#include "diag/policy_probes.h"

#include <vector>

namespace msol::train {

OptionDistances prior_option_distances(models::HierarchicalPolicyImpl& policy, const torch::Tensor& obs) {
  torch::NoGradGuard no_grad;
  const int m = policy.config().num_options;
  const int64_t rows = obs.size(0);
  models::PolicyPass pass(policy, obs);
  // The pass caches features by the option tensor's storage: every option tensor stays alive until the end.
  std::vector<torch::Tensor> options, probs;
  for (int k = 0; k < m; ++k) {
    options.push_back(torch::full({rows}, k, torch::kInt64));
    probs.push_back(pass.prior_action_logp(options.back()).exp());
  }
  const torch::Tensor p = torch::stack(probs, 1).contiguous();  // [rows, m, A]
  return option_distances(p.data_ptr<float>(), rows, m, int(p.size(2)));
}

double dead_feature_share(models::HierarchicalPolicyImpl& policy, const torch::Tensor& obs) {
  torch::NoGradGuard no_grad;
  const int m = policy.config().num_options;
  const int64_t rows = obs.size(0);
  models::PolicyPass pass(policy, obs);
  std::vector<torch::Tensor> options;
  torch::Tensor active;
  for (int k = 0; k <= m; ++k) {  // k = m: no option (what the master reads)
    options.push_back(torch::full({rows}, k, torch::kInt64));
    const torch::Tensor on = (pass.features(models::Role::Option, options.back()) > 0).any(0);
    active = active.defined() ? active.logical_or(on) : on;
  }
  return 1.0 - active.to(torch::kFloat64).mean().item<double>();
}

}  // namespace msol::train
