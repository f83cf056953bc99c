// Diagnostics read off one forward pass of the discrete hierarchical policy (models/hierarchical_policy.h): how
// far apart the option priors act, and whether the options' last hidden layer is dead.
#pragma once

#include <torch/torch.h>

#include "diag/option_stats.h"
#include "models/hierarchical_policy.h"

namespace msol::train {

// The collapse measure of the option priors p^L(.|s, z) at the observations `obs` (rows as PolicyPass takes them).
OptionDistances prior_option_distances(models::HierarchicalPolicyImpl& policy, const torch::Tensor& obs);
// The share of the options' last hidden layer units (the option encoder's) that are zero at every one of `obs`
// for every option and for none: 1 when the layer is dead.
double dead_feature_share(models::HierarchicalPolicyImpl& policy, const torch::Tensor& obs);

}  // namespace msol::train
