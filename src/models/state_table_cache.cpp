// Re-tabulation of the encoders whose parameters changed.
#include "models/state_table_cache.h"

namespace msol::models {

StateTableCache::Stamp StateTableCache::stamp_of(EncoderImpl& encoder) {
  Stamp s;
  for (const torch::Tensor& p : encoder.parameters()) {
    s.params.push_back(p);
    s.data.push_back(p.data_ptr());
    s.versions.push_back(p._version());
  }
  return s;
}

bool StateTableCache::unchanged(const Stamp& before, const Stamp& now) {
  if (before.params.size() != now.params.size()) return false;
  for (size_t i = 0; i < now.params.size(); ++i)
    if (!before.params[i].is_same(now.params[i]) || before.data[i] != now.data[i] ||
        before.versions[i] != now.versions[i])
      return false;
  return true;
}

const StateTables& StateTableCache::tabulate(HierarchicalPolicyImpl& policy) {
  torch::NoGradGuard no_grad;
  const size_t encoders = size_t(policy.num_encoders());
  tables_.per_encoder.resize(encoders);
  stamps_.resize(encoders);
  for (size_t e = 0; e < encoders; ++e) {
    EncoderImpl& encoder = *policy.encoder(int(e));
    Stamp now = stamp_of(encoder);
    if (tables_.per_encoder[e].state_part.defined() && unchanged(stamps_[e], now)) continue;
    tables_.per_encoder[e] = encoder.forward_all_states();
    stamps_[e] = std::move(now);
  }
  return tables_;
}

}  // namespace msol::models
