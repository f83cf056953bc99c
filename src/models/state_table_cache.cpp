// Re-tabulation of the encoders whose parameters changed.
#include "models/state_table_cache.h"

#include <stdexcept>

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

size_t StateTableCache::fit(const HierarchicalPolicyImpl& policy) {
  const size_t encoders = size_t(policy.num_encoders());
  tables_.per_encoder.resize(encoders);
  tables_.layers.resize(encoders);
  stamps_.resize(encoders);
  partial_.resize(encoders, false);
  return encoders;
}

bool StateTableCache::refresh(HierarchicalPolicyImpl& policy, size_t e) {
  EncoderImpl& encoder = *policy.encoder(int(e));
  Stamp now = stamp_of(encoder);
  if (!partial_[e] && tables_.per_encoder[e].state_part.defined() && unchanged(stamps_[e], now)) return false;
  tables_.layers[e] = StateLayers{};
  tables_.per_encoder[e] = encoder.forward_all_states(encoder.trained() ? &tables_.layers[e] : nullptr);
  stamps_[e] = std::move(now);
  partial_[e] = false;
  return true;
}

const StateTables& StateTableCache::tabulate(HierarchicalPolicyImpl& policy) {
  torch::NoGradGuard no_grad;
  const size_t encoders = fit(policy);
  for (size_t e = 0; e < encoders; ++e) refresh(policy, e);
  tables_.covered.clear();
  return tables_;
}

void StateTableCache::start_lazy(HierarchicalPolicyImpl& policy) {
  torch::NoGradGuard no_grad;
  const size_t encoders = fit(policy);
  const PolicyConfig& c = policy.config();
  for (size_t e = 0; e < encoders; ++e) {
    EncoderImpl& encoder = *policy.encoder(int(e));
    if (!encoder.trained()) {
      refresh(policy, e);
      continue;
    }
    // Rows set by cover().
    tables_.per_encoder[e] = EncodedState{torch::empty({c.obs_dim, c.features}), encoder.option_part()};
    tables_.layers[e] = StateLayers{torch::empty({c.obs_dim, c.hidden}),
                                    c.hidden2 > 0 ? torch::empty({c.obs_dim, c.hidden2}) : torch::Tensor()};
    stamps_[e] = stamp_of(encoder);
    partial_[e] = true;
  }
  tables_.covered.assign(size_t(c.obs_dim), 0);
  lazy_policy_ = &policy;
}

const StateTables& StateTableCache::cover(const torch::Tensor& obs) {
  if (!lazy_policy_) throw std::logic_error("StateTableCache::cover before start_lazy");
  torch::NoGradGuard no_grad;
  const torch::Tensor states = obs.reshape({-1}).to(torch::kInt64).contiguous();
  const int64_t* s = states.data_ptr<int64_t>();
  std::vector<int64_t> fresh;
  for (int64_t i = 0; i < states.size(0); ++i) {
    char& seen = tables_.covered.at(size_t(s[i]));
    if (!seen) fresh.push_back(s[i]);
    seen = 1;
  }
  if (fresh.empty()) return tables_;
  const torch::Tensor index = torch::from_blob(fresh.data(), {int64_t(fresh.size())}, torch::kInt64).clone();
  for (size_t e = 0; e < tables_.per_encoder.size(); ++e) {
    if (!partial_[e]) continue;
    StateLayers fresh_layers;
    tables_.per_encoder[e].state_part.index_copy_(0, index, lazy_policy_->encoder(int(e))->state_part(index.unsqueeze(1), &fresh_layers));
    StateLayers& layers = tables_.layers[e];
    layers.first.index_copy_(0, index, fresh_layers.first);
    if (layers.second.defined()) layers.second.index_copy_(0, index, fresh_layers.second);
  }
  return tables_;
}

const StateTables* StateTableCache::current(HierarchicalPolicyImpl& policy) const {
  if (tables_.per_encoder.empty() || size_t(policy.num_encoders()) != tables_.per_encoder.size()) return nullptr;
  for (size_t e = 0; e < tables_.per_encoder.size(); ++e)
    if (!tables_.per_encoder[e].state_part.defined() || !unchanged(stamps_[e], stamp_of(*policy.encoder(int(e)))))
      return nullptr;
  return &tables_;
}

}  // namespace msol::models
