// Inverse-CDF categorical sampling.
#include "models/categorical.h"

namespace msol::models {

torch::Tensor sample_categorical(const torch::Tensor& logp, at::Generator& gen, RowSlice rows) {
  const int64_t k = logp.size(-1);
  torch::Tensor cdf = logp.exp().cumsum(-1);
  torch::Tensor u = rows.total > 0 ? torch::rand({rows.total, 1}, gen, torch::kFloat).narrow(0, rows.first, logp.size(0))
                                   : torch::rand({logp.size(0), 1}, gen, torch::kFloat);
  return (cdf < u).sum(-1).clamp_max(k - 1);
}

}  // namespace msol::models
