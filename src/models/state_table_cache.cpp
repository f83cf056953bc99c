// Re-tabulation of the encoders whose parameters changed.
#include "models/state_table_cache.h"

#include <algorithm>
#include <stdexcept>

namespace msol::models {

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
  const std::vector<torch::Tensor> params = encoder.parameters();
  if (!partial_[e] && tables_.per_encoder[e].state_part.defined() && stamps_[e].holds(params)) return false;
  tables_.layers[e] = StateLayers{};
  tables_.per_encoder[e] = encoder.forward_all_states(encoder.trained() ? &tables_.layers[e] : nullptr);
  stamps_[e].take(params);
  partial_[e] = false;
  return true;
}

const StateTables& StateTableCache::tabulate(HierarchicalPolicyImpl& policy) {
  torch::NoGradGuard no_grad;
  const size_t encoders = fit(policy);
  for (size_t e = 0; e < encoders; ++e) refresh(policy, e);
  tables_.covered.clear();
  tables_.slot_of_key.clear();
  tables_.key_radix = 0;
  return tables_;
}

void StateTableCache::start_lazy(HierarchicalPolicyImpl& policy) {
  torch::NoGradGuard no_grad;
  const size_t encoders = fit(policy);
  const PolicyConfig& c = policy.config();
  if (c.obs_active == 0) throw std::logic_error("StateTableCache::start_lazy: needs one-hot observations");
  // Several hot entries: the rollout's observations get rows as they come (every encoder, frozen ones too: they
  // have no table of every observation).
  const bool keyed = c.obs_active > 1;
  const int64_t rows = keyed ? keyed_rows_ : c.obs_dim;
  for (size_t e = 0; e < encoders; ++e) {
    EncoderImpl& encoder = *policy.encoder(int(e));
    if (!encoder.trained() && !keyed) {
      refresh(policy, e);
      continue;
    }
    // Rows set by cover().
    tables_.per_encoder[e] = EncodedState{torch::empty({rows, c.features}), encoder.option_part()};
    tables_.layers[e] = encoder.trained() ? StateLayers{torch::empty({rows, c.hidden}), c.hidden2 > 0 ? torch::empty({rows, c.hidden2}) : torch::Tensor()}
                                          : StateLayers{};
    stamps_[e].take(encoder.parameters());
    partial_[e] = true;
  }
  tables_.covered.assign(keyed ? 0 : size_t(c.obs_dim), 0);
  tables_.slot_of_key.clear();
  tables_.key_radix = keyed ? c.obs_dim : 0;
  lazy_policy_ = &policy;
}

const StateTables& StateTableCache::cover(const torch::Tensor& obs_in) {
  if (!lazy_policy_) throw std::logic_error("StateTableCache::cover before start_lazy");
  torch::NoGradGuard no_grad;
  const torch::Tensor obs = obs_in.to(torch::kInt64).contiguous();
  const int64_t batch = obs.size(0), k = obs.size(1);
  const int64_t* o = obs.data_ptr<int64_t>();
  // The rows of obs to encode, and where their encodings go.
  std::vector<int64_t> fresh, target;
  for (int64_t i = 0; i < batch; ++i) {
    if (tables_.key_radix > 0) {
      const auto [it, inserted] = tables_.slot_of_key.emplace(StateTables::key_of(o + i * k, k, tables_.key_radix),
                                                              int64_t(tables_.slot_of_key.size()));
      if (!inserted) continue;
      fresh.push_back(i);
      target.push_back(it->second);
    } else {
      char& seen = tables_.covered.at(size_t(o[i]));
      if (!seen) {
        fresh.push_back(i);
        target.push_back(o[i]);
      }
      seen = 1;
    }
  }
  if (fresh.empty()) return tables_;
  if (tables_.key_radix > 0) grow(int64_t(tables_.slot_of_key.size()));
  const torch::Tensor rows = obs.index_select(0, torch::tensor(fresh, torch::kInt64));
  const torch::Tensor index = torch::tensor(target, torch::kInt64);
  for (size_t e = 0; e < tables_.per_encoder.size(); ++e) {
    if (!partial_[e]) continue;
    StateLayers& layers = tables_.layers[e];
    StateLayers fresh_layers;
    const torch::Tensor part = lazy_policy_->encoder(int(e))->state_part(rows, layers.first.defined() ? &fresh_layers : nullptr);
    tables_.per_encoder[e].state_part.index_copy_(0, index, part);
    if (layers.first.defined()) layers.first.index_copy_(0, index, fresh_layers.first);
    if (layers.second.defined()) layers.second.index_copy_(0, index, fresh_layers.second);
  }
  return tables_;
}

void StateTableCache::grow(int64_t rows) {
  if (rows <= keyed_rows_) return;
  keyed_rows_ = std::max(rows, 2 * keyed_rows_);
  for (size_t e = 0; e < tables_.per_encoder.size(); ++e) {
    if (!partial_[e]) continue;
    for (torch::Tensor* t : {&tables_.per_encoder[e].state_part, &tables_.layers[e].first, &tables_.layers[e].second}) {
      if (!t->defined()) continue;
      torch::Tensor bigger = torch::empty({keyed_rows_, t->size(1)});
      bigger.narrow(0, 0, t->size(0)).copy_(*t);
      *t = bigger;
    }
  }
}

const StateTables* StateTableCache::current(HierarchicalPolicyImpl& policy) const {
  if (tables_.per_encoder.empty() || size_t(policy.num_encoders()) != tables_.per_encoder.size()) return nullptr;
  for (size_t e = 0; e < tables_.per_encoder.size(); ++e)
    if (!tables_.per_encoder[e].state_part.defined() || !stamps_[e].holds(policy.encoder(int(e))->parameters()))
      return nullptr;
  return &tables_;
}

}  // namespace msol::models
