// The encoder of the hierarchical policy: its state layers (one autograd node on the batch's distinct one-hot
// rows, StateLayersNode), the option embedding, the last hidden layer relu(state part + option vector) as one node
// of float loops (FeaturesNode), the tabulated states and the master's view of a trained encoder.
#include "models/hierarchical_policy.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <stdexcept>
#include <string>
#include <unordered_map>

#include "models/policy_init.h"
#include "models/row_kernels.h"

namespace msol::models {
using namespace init;  // the gains, init_linear, orthogonal, copy_parameters

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// The distinct rows of one-hot observations [B, k]: `rows` [U, k] in order of first appearance, the batch row
// where each first appears (`first`, [U]) and, per batch row, its distinct row (`inverse`, [B]).
struct DistinctRows {
  torch::Tensor rows, first, inverse;
};

// The hot indices of a row lie in disjoint ranges of [0, radix), so the mixed-radix key (StateTables::key_of)
// identifies the row.
DistinctRows distinct_rows(const torch::Tensor& obs_in, int64_t radix) {
  const torch::Tensor obs = obs_in.to(torch::kInt64).contiguous();
  const int64_t batch = obs.size(0), k = obs.size(1);
  const int64_t* o = obs.data_ptr<int64_t>();
  torch::Tensor inverse = torch::empty({batch}, torch::kInt64);
  int64_t* inv = inverse.data_ptr<int64_t>();
  std::unordered_map<int64_t, int64_t> slot;
  std::vector<int64_t> first_row;
  slot.reserve(size_t(batch));
  for (int64_t i = 0; i < batch; ++i) {
    const auto [it, fresh] = slot.emplace(StateTables::key_of(o + i * k, k, radix), int64_t(first_row.size()));
    if (fresh) first_row.push_back(i);
    inv[i] = it->second;
  }
  torch::Tensor rows = torch::empty({int64_t(first_row.size()), k}, torch::kInt64);
  int64_t* r = rows.data_ptr<int64_t>();
  for (size_t u = 0; u < first_row.size(); ++u) std::copy(o + first_row[u] * k, o + first_row[u] * k + k, r + u * k);
  return {rows, torch::tensor(first_row, torch::kInt64), inverse};
}

// What StateLayersNode reads besides the parameters: the encoder, the batch and, optionally, the rollout table's
// activations under the same parameters.
struct StateLayersInput {
  EncoderImpl* encoder = nullptr;
  torch::Tensor obs;  // [B, k] int64 hot indices
  const EncodedState* table = nullptr;
  const StateLayers* layers = nullptr;
  torch::Tensor table_rows;  // with a table: each batch row's row of it, [B]
};

// The state layers of a one-hot encoder as one autograd node, on the batch's distinct rows u (gathered back to
// every row b at the end):
//   h1 = relu(sum_k W1[idx_k] + b1),   h2 = relu(h1 W2^T + b2) (if there is a second layer),   y = h W3^T + b3
// (h: the last of h1, h2). With g_u = sum of dL/dy_b over the rows b of u:
//   dW3 = g^T h, db3 = sum_u g, dh = g W3;   d2 = dh2 [h2 > 0], dW2 = d2^T h1, db2 = sum_u d2, dh1 = d2 W2;
//   d1 = dh1 [h1 > 0], dW1[idx_k] += d1 (per row u and hot entry k), db1 = sum_u d1.
// These are autograd's own operations for the layers' graph (its addmm, threshold and index_select backwards),
// in one node instead of a dozen. Inputs: W1, b1, [W2, b2,] W3, b3.
class StateLayersNode : public torch::autograd::Function<StateLayersNode> {
 public:
  static torch::Tensor forward(AutogradContext* ctx, at::TensorList params, const StateLayersInput& in) {
    const bool second = params.size() == 6;
    const DistinctRows d = distinct_rows(in.obs, params[0].size(0));
    StateLayers layers;
    torch::Tensor y;
    if (in.table) {
      const torch::Tensor rows = in.table_rows.index_select(0, d.first);
      layers.first = in.layers->first.index_select(0, rows);
      if (second) layers.second = in.layers->second.index_select(0, rows);
      y = in.table->state_part.index_select(0, rows);
    } else {
      y = in.encoder->state_part(d.rows, &layers);
    }
    ctx->save_for_backward({layers.first, layers.second, d.rows, d.inverse});
    ctx->saved_data["params"] = params.vec();
    return d.rows.size(0) == in.obs.size(0) ? y : y.index_select(0, d.inverse);  // distinct rows are in batch order
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_out) {
    const variable_list saved = ctx->get_saved_variables();
    const torch::Tensor &h1 = saved[0], &h2 = saved[1], &rows = saved[2], &inverse = saved[3];
    const std::vector<torch::Tensor> params = ctx->saved_data["params"].toTensorVector();
    const bool second = params.size() == 6;
    const int64_t distinct = rows.size(0), k = rows.size(1);
    variable_list grads(params.size() + 1);  // + the StateLayersInput argument
    const torch::Tensor g = torch::zeros({distinct, grad_out[0].size(1)}).index_add_(0, inverse, grad_out[0]);
    const torch::Tensor& h = second ? h2 : h1;
    const size_t last = params.size() - 2;
    grads[last] = gemm::mm(g.t(), h, gemm::Rows::any);  // [out, in] contiguous, as autograd's addmm backward gives a transposed weight
    grads[last + 1] = g.sum(0);
    torch::Tensor dh1 = gemm::mm(g, params[last], gemm::Rows::any);
    if (second) {
      const torch::Tensor d2 = torch::threshold_backward(dh1, h2, 0);
      grads[2] = gemm::mm(d2.t(), h1, gemm::Rows::any);
      grads[3] = d2.sum(0);
      dh1 = gemm::mm(d2, params[2], gemm::Rows::any);
    }
    const torch::Tensor d1 = torch::threshold_backward(dh1, h1, 0);
    grads[1] = d1.sum(0);
    const torch::Tensor per_entry = k > 1 ? d1.unsqueeze(1).expand({distinct, k, d1.size(1)}).reshape({distinct * k, d1.size(1)}) : d1;
    grads[0] = torch::zeros_like(params[0]).index_add_(0, rows.view({-1}), per_entry);
    return grads;
  }
};

}  // namespace

EncoderImpl::EncoderImpl(const PolicyConfig& c) : config_(c) {
  if (c.obs_dim <= 0 || c.num_options <= 0 || c.hidden <= 0 || c.features <= 0 || c.option_embed <= 0)
    throw std::invalid_argument("encoder: obs_dim, num_options, hidden, features and option_embed must be positive");
  const bool one_hot = c.obs_active > 0;
  first_weight_ = register_parameter("first_weight", one_hot ? torch::empty({c.obs_dim, c.hidden}) : torch::empty({c.hidden, c.obs_dim}));
  first_bias_ = register_parameter("first_bias", torch::zeros({c.hidden}));
  const int state_dim = c.hidden2 > 0 ? c.hidden2 : c.hidden;
  if (c.hidden2 > 0) second_ = register_module("second", torch::nn::Linear(c.hidden, c.hidden2));
  option_embed_ = register_module("option_embed", torch::nn::Linear(c.num_options, c.option_embed));
  last_state_weight_ = register_parameter("last_state_weight", torch::empty({c.features, state_dim}));
  last_option_weight_ = register_parameter("last_option_weight", torch::empty({c.features, c.option_embed}));
  last_bias_ = register_parameter("last_bias", torch::zeros({c.features}));
  reset_parameters();
}

void EncoderImpl::reset_parameters() {
  torch::NoGradGuard g;
  const bool one_hot = config_.obs_active > 0;
  torch::Tensor w1 = orthogonal(config_.hidden, config_.obs_dim, kEncoderGain);
  first_weight_.copy_(one_hot ? w1.t() : w1);
  first_bias_.zero_();
  if (second_) init_linear(second_, kEncoderGain);
  init_linear(option_embed_, config_.option_embed_gain);
  // The last layer is one Linear on [state embedding, option embedding]; initialise it whole, then split.
  const int64_t state_dim = last_state_weight_.size(1);
  torch::Tensor w = orthogonal(config_.features, state_dim + config_.option_embed, kEncoderGain);
  last_state_weight_.copy_(w.narrow(1, 0, state_dim));
  last_option_weight_.copy_(w.narrow(1, state_dim, config_.option_embed));
  last_bias_.zero_();
}

torch::Tensor EncoderImpl::state_part(const torch::Tensor& obs, StateLayers* layers) {
  // One-hot encoders' layers multiply on oneDNN (models/gemm.h). Dense observations (Moving Bandits) keep
  // LibTorch's products: their 64-wide layers ran no faster on oneDNN, and with oneDNN fewer of their seeds
  // learned (docs/results/perf-round-2.md section 11).
  const bool dense = config_.obs_active == 0;
  auto layer = [&](const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b, gemm::KeptInMajor& kept) {
    return dense ? torch::addmm(b, x, w.t()) : gemm::linear(x, w, b, kept);
  };
  torch::Tensor h;
  if (!dense) {
    const int64_t batch = obs.size(0);
    h = first_weight_.index_select(0, obs.reshape({-1}));
    if (config_.obs_active > 1) h = h.view({batch, config_.obs_active, config_.hidden}).sum(1);
    h = torch::relu(h + first_bias_);
  } else {
    h = torch::relu(torch::addmm(first_bias_, obs, first_weight_.t()));
  }
  if (layers) layers->first = h;
  if (second_) h = torch::relu(layer(h, second_->weight, second_->bias, kept_in_major_[0]));
  if (layers && second_) layers->second = h;
  return layer(h, last_state_weight_, last_bias_, kept_in_major_[1]);
}

torch::Tensor EncoderImpl::state_part_node(const torch::Tensor& obs, const EncodedState* table, const StateLayers* layers,
                                           const torch::Tensor& table_rows) {
  std::vector<torch::Tensor> params{first_weight_, first_bias_};
  if (second_) {
    params.push_back(second_->weight);
    params.push_back(second_->bias);
  }
  params.push_back(last_state_weight_);
  params.push_back(last_bias_);
  return StateLayersNode::apply(at::TensorList(params), StateLayersInput{this, obs, table, layers, table_rows});
}

torch::Tensor EncoderImpl::option_part() {
  // Without autograd the vectors are kept while the three parameters they read are unchanged
  // (models/parameter_stamp.h): a rollout computes them once, not per step.
  const bool no_grad = !torch::GradMode::is_enabled();
  const std::array<torch::Tensor, 3> read{option_embed_->weight, option_embed_->bias, last_option_weight_};
  if (no_grad && kept_option_stamp_.holds(read)) return kept_option_part_;  // holds only after the take below
  // Row z is E onehot(z) + b_E; the last row (no option) is b_E alone.
  torch::Tensor embed = torch::cat({option_embed_->weight.t() + option_embed_->bias, option_embed_->bias.unsqueeze(0)}, 0);
  torch::Tensor out = torch::mm(embed, last_option_weight_.t());
  if (no_grad) {
    kept_option_part_ = out;
    kept_option_stamp_.take(read);
  }
  return out;
}

EncodedState EncoderImpl::forward(const torch::Tensor& obs) {
  EncodedState out;
  out.option_part = option_part();
  if (config_.obs_active == 0) {
    out.state_part = state_part(obs);
    return out;
  }
  if (torch::GradMode::is_enabled() && trained()) {
    out.state_part = state_part_node(obs, nullptr, nullptr, torch::Tensor());
    return out;
  }
  // One key per distinct observation: the hot indices of a row lie in disjoint ranges, so a mixed-radix key
  // identifies the row.
  torch::Tensor keys = obs.select(1, 0);
  for (int k = 1; k < config_.obs_active; ++k) keys = keys * config_.obs_dim + obs.select(1, k);
  const auto [unique_keys, inverse, counts] = at::_unique2(keys, /*sorted=*/false, /*return_inverse=*/true);
  if (unique_keys.size(0) == obs.size(0)) {
    out.state_part = state_part(obs);
    return out;
  }
  std::vector<torch::Tensor> cols(size_t(config_.obs_active));
  torch::Tensor rest = unique_keys;
  for (int k = config_.obs_active - 1; k > 0; --k) {
    cols[size_t(k)] = rest.remainder(config_.obs_dim);
    rest = rest.div(config_.obs_dim, "floor");
  }
  cols[0] = rest;
  out.state_part = state_part(torch::stack(cols, 1)).index_select(0, inverse);
  return out;
}

EncodedState EncoderImpl::forward_all_states(StateLayers* layers) {
  if (config_.obs_active != 1) throw std::logic_error("forward_all_states: needs one-hot observations with one hot entry");
  EncodedState out;
  out.option_part = option_part();
  out.state_part = state_part(torch::arange(config_.obs_dim, torch::kInt64).unsqueeze(1), layers);
  return out;
}

EncodedState EncoderImpl::forward_from_table(const torch::Tensor& obs, const EncodedState& table,
                                             const StateLayers& layers, const torch::Tensor& table_rows) {
  if (config_.obs_active == 0 || !layers.first.defined() || !trained() || !torch::GradMode::is_enabled())
    throw std::logic_error("forward_from_table: needs a trained one-hot encoder, autograd on and a table with its layers");
  return EncodedState{state_part_node(obs, &table, &layers, table_rows), option_part()};
}

torch::Tensor StateTables::rows_of(const torch::Tensor& obs_in) const {
  const torch::Tensor obs = obs_in.to(torch::kInt64).contiguous();
  const int64_t batch = obs.size(0), k = obs.size(1);
  const int64_t* o = obs.data_ptr<int64_t>();
  if (key_radix == 0) {
    if (k != 1) throw std::logic_error("state tables: observations with several hot entries need keyed tables");
    if (!covered.empty())
      for (int64_t i = 0; i < batch; ++i)
        if (!covered.at(size_t(o[i]))) throw std::logic_error(fmt::format("state tables: state {} is not in the rollout's table", o[i]));
    return obs.view({-1});
  }
  torch::Tensor rows = torch::empty({batch}, torch::kInt64);
  int64_t* r = rows.data_ptr<int64_t>();
  for (int64_t i = 0; i < batch; ++i) {
    const auto it = slot_of_key.find(key_of(o + i * k, k, key_radix));
    if (it == slot_of_key.end())
      throw std::logic_error(fmt::format("state tables: observation {} is not in the rollout's table", fmt::join(o + i * k, o + i * k + k, ",")));
    r[i] = it->second;
  }
  return rows;
}

void EncoderImpl::copy_master_view(EncoderImpl& from) {
  if (config_.num_options != 1) throw std::invalid_argument("copy_master_view: the target encoder must have one option");
  torch::NoGradGuard g;
  auto src = from.named_parameters(true);
  for (auto& p : named_parameters(true)) {
    if (p.key() == "option_embed.weight") {
      p.value().zero_();  // c_0 = W_o (0 + b_E), the source's no-option vector
      continue;
    }
    const torch::Tensor& s = src[p.key()];
    if (!s.sizes().equals(p.value().sizes()))
      throw std::invalid_argument(fmt::format("copy_master_view: layer {} is {} in the trained encoder and {} here",
                                              p.key(), fmt::join(s.sizes(), "x"), fmt::join(p.value().sizes(), "x")));
    p.value().copy_(s);
  }
}

namespace {

// relu(state_part + option_part.index_select(0, option)) as one node of float loops: the tensor expression's values
// and gradients bit for bit (the option rows' gradient summed in row order, as index_add_ does), without its six
// operations, the gathered [B, F] copy, and index_add_'s one kernel call per row (measured: 2% of PPO-MSOL's time,
// 5% of Taxi MSOL's).
class FeaturesNode : public torch::autograd::Function<FeaturesNode> {
 public:
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& state_part, const torch::Tensor& option_part,
                               const torch::Tensor& option) {
    const torch::Tensor s = state_part.contiguous(), o = option_part.contiguous(), z = option.contiguous();
    const int64_t rows = s.size(0), width = s.size(1), options = o.size(0);
    const int64_t* zs = z.data_ptr<int64_t>();
    for (int64_t r = 0; r < rows; ++r)
      if (zs[r] < 0 || zs[r] >= options)
        throw std::out_of_range(fmt::format("features: row {} has option {}, outside 0..{}", r, zs[r], options - 1));
    torch::Tensor out = torch::empty({rows, width});
    const float *sp = s.data_ptr<float>(), *op = o.data_ptr<float>();
    float* y = out.data_ptr<float>();
    for (int64_t r = 0; r < rows; ++r) rows::relu_sum(sp + r * width, op + zs[r] * width, width, y + r * width);
    ctx->save_for_backward({out, z});
    ctx->saved_data["options"] = options;
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_out) {
    const variable_list saved = ctx->get_saved_variables();
    const torch::Tensor& out = saved[0];
    const int64_t rows = out.size(0), width = out.size(1), options = ctx->saved_data["options"].toInt();
    const torch::Tensor g = grad_out[0].contiguous();
    const float *gp = g.data_ptr<float>(), *y = out.data_ptr<float>();
    const int64_t* zs = saved[1].data_ptr<int64_t>();
    // threshold_backward: the gradient where the output is positive; both addends receive it.
    torch::Tensor d_state = torch::empty({rows, width});
    float* ds = d_state.data_ptr<float>();
    rows::relu_grad(y, gp, rows * width, ds);
    torch::Tensor d_option;
    if (ctx->needs_input_grad(1)) {
      d_option = torch::zeros({options, width});
      float* dop = d_option.data_ptr<float>();
      for (int64_t r = 0; r < rows; ++r) rows::add(ds + r * width, width, dop + zs[r] * width);
    }
    return {ctx->needs_input_grad(0) ? d_state : torch::Tensor(), d_option, torch::Tensor()};
  }
};

}  // namespace

torch::Tensor EncoderImpl::features(const EncodedState& enc, const torch::Tensor& option) {
  const torch::Tensor& s = enc.state_part;
  const torch::Tensor& o = enc.option_part;
  const bool plain = s.dim() == 2 && o.dim() == 2 && s.size(1) == o.size(1) && s.scalar_type() == torch::kFloat &&
                     o.scalar_type() == torch::kFloat && option.dim() == 1 && option.scalar_type() == torch::kInt64 &&
                     option.size(0) == s.size(0);
  if (!plain) return torch::relu(s + o.index_select(0, option));
  return FeaturesNode::apply(s, o, option);
}

}  // namespace msol::models
