// The hierarchical policy of MSOL (docs/FIDELITY.md, "The construction we follow"): a shared encoder with the option injected before
// the last hidden layer, per-task posterior heads (master q^H, termination q^T, intra-option q^L, value V)
// and shared learned priors (p^L, p^T).
//
// The option enters the last hidden layer through a linear map, so its contribution is one vector per
// option: features(s, z) = relu(W_s enc(s) + b + c_z) with c_z = W_o (E onehot(z) + b_E). We compute the
// state part once and add c_z for whichever option a head needs; this is exactly the concatenation of the
// paper's architecture, without the repeated multiply. Option index m (= num_options) means "no option"
// (the master's input, z zeroed).
#pragma once

#include <torch/torch.h>

#include <array>
#include <optional>
#include <unordered_map>
#include <utility>
#include <vector>

#include "models/gemm.h"
#include "models/parameter_stamp.h"
#include "models/policy_config.h"

namespace msol::models {

// The state-dependent part of the last hidden layer and the option vectors c_0..c_m (row m: no option).
struct EncodedState {
  torch::Tensor state_part;   // [B, F], pre-activation
  torch::Tensor option_part;  // [m+1, F]
};

// The state layers' relu outputs, row for row with a state_part: what the backward pass of the state layers
// reads. The rollout's tables keep them for trained encoders so that the update need not run the layers again.
struct StateLayers {
  torch::Tensor first;   // [B, hidden]
  torch::Tensor second;  // [B, hidden2]; undefined without a second layer
};

// Encodings of every state (or, for lazy tables, of the states a rollout has reached), one per encoder, valid
// while the parameters do not change (one rollout).
//
// Which row holds an observation: row k is state k (obs_active == 1), where `covered`, if not empty, says which
// rows of the trained encoders' lazy tables are set. Keyed tables (key_radix > 0, for observations with several hot
// entries: (state, last action)) hold the observations a rollout has reached, row slot_of_key[key] for the
// mixed-radix key of the hot indices, in every encoder's table.
struct StateTables {
  std::vector<EncodedState> per_encoder;
  std::vector<StateLayers> layers;  // per encoder; defined for trained encoders whose table keeps them
  std::vector<char> covered;
  std::unordered_map<int64_t, int64_t> slot_of_key;
  int64_t key_radix = 0;
  // The table row of each observation of obs [B, k] (int64 [B]); throws std::logic_error for one not held.
  torch::Tensor rows_of(const torch::Tensor& obs) const;
  static int64_t key_of(const int64_t* hot, int64_t k, int64_t radix) {
    int64_t key = hot[0];
    for (int64_t j = 1; j < k; ++j) key = key * radix + hot[j];
    return key;
  }
};

class EncoderImpl : public torch::nn::Module {
 public:
  explicit EncoderImpl(const PolicyConfig& config);
  // One-hot observations repeat heavily within a batch (Taxi has 72 states): the state layers run once per
  // distinct observation and the rows are gathered back, which is the same function with fewer FLOPs.
  //
  // With autograd on and trained parameters, one-hot observations take one autograd node for the state layers
  // whose backward is derived by hand (hierarchical_policy.cpp, StateLayersNode), on the distinct rows only.
  EncodedState forward(const torch::Tensor& obs);
  // forward with the state layers' activations read from a table of this encoder under the current parameters
  // (the rollout's, kept with `layers`; table_rows: StateTables::rows_of(obs)): the same values and gradients
  // without running the layers again.
  EncodedState forward_from_table(const torch::Tensor& obs, const EncodedState& table, const StateLayers& layers,
                                  const torch::Tensor& table_rows);
  // The encoding of every state of a one-hot environment with one hot entry (obs_active == 1): state_part
  // row k is the encoding of state k. With `layers`, also the state layers' activations of every state.
  EncodedState forward_all_states(StateLayers* layers = nullptr);
  bool trained() const { return first_weight_.requires_grad(); }
  // relu(state_part + c_option) for an int64 option per row ([B], values 0..m).
  static torch::Tensor features(const EncodedState& enc, const torch::Tensor& option);
  void reset_parameters();
  // Flat policies on a trained encoder: this one-option encoder becomes `from` as its master sees states (every
  // layer copied; the option vector c_0 set to from's no-option vector c_m), so features(s, 0) here equal
  // from's features(s, m). Throws std::invalid_argument when the layer widths differ.
  void copy_master_view(EncoderImpl& from);
  // The two parts on their own: state_part of every row of obs (no de-duplication), [B, F]; c_0..c_m, [m+1, F].
  // With `layers`, the state layers' relu outputs of every row too.
  torch::Tensor state_part(const torch::Tensor& obs, StateLayers* layers = nullptr);
  torch::Tensor option_part();

 private:
  PolicyConfig config_;
  torch::Tensor first_weight_;  // one-hot: [obs_dim, hidden] rows looked up; dense: [hidden, obs_dim]
  torch::Tensor first_bias_;
  torch::nn::Linear second_{nullptr};
  torch::nn::Linear option_embed_{nullptr};  // onehot(z) -> option_embed
  torch::Tensor last_state_weight_, last_option_weight_, last_bias_;
  torch::Tensor kept_option_part_;  // option_part() without autograd, while its parameters are unchanged
  ParameterStamp kept_option_stamp_;
  // The one-hot encoder's state layers' weights as [in, out] for products of few rows (models/gemm.h,
  // gemm::linear): second, last_state.
  std::array<gemm::KeptInMajor, 2> kept_in_major_;
  // The state part through StateLayersNode (one-hot, autograd on); table/layers/covered: the cached activations.
  torch::Tensor state_part_node(const torch::Tensor& obs, const EncodedState* table, const StateLayers* layers,
                                const torch::Tensor& table_rows);
};
TORCH_MODULE(Encoder);

// n independent linear heads, one per task, applied to rows laid out task-major ([T*R, in]).
class TaskHeadsImpl : public torch::nn::Module {
 public:
  TaskHeadsImpl(int tasks, int in, int out, double gain);
  torch::Tensor forward(const torch::Tensor& x);  // [T*R, in] -> [T*R, out]
  // One rank of a run across processes holds every task's head but runs only tasks first .. first+count-1:
  // forward then takes rows of those tasks alone ([count*R, in]). count < 0: every task (the default).
  void set_task_window(int first, int count) {
    window_first_ = first;
    window_count_ = count;
  }
  void reset_task(int task);
  void copy_task_from(int task, const torch::nn::Linear& shared);
  int tasks() const { return int(weight_.size(0)); }
  // The tasks forward reads: first_task() .. first_task()+window_tasks()-1, and their weights and biases.
  int first_task() const { return window_count_ >= 0 ? window_first_ : 0; }
  int window_tasks() const { return window_count_ >= 0 ? window_count_ : tasks(); }
  std::pair<torch::Tensor, torch::Tensor> window_parameters() const;
  // forward's product for given weights [T', in, out] and biases [T', out] on x [T'*R, in]: row by row in plain
  // float code (models/row_kernels.h), as one autograd node whose backward is `backward` below. With 1-6 outputs
  // per task a batched matrix product spends most of its time packing (perf: 12% of PPO-MSOL's time went to the
  // heads' batched products; perf-round-2 section 9).
  static torch::Tensor apply(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b);
  // The gradients of apply's product for dL/dy = dy [T'*R, out]: dW [T', in, out], db [T', out] and dx [T'*R, in]
  // (dW and dx undefined when not asked for).
  struct Grads {
    torch::Tensor weight, bias, x;
  };
  static Grads backward(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& dy, bool weight, bool x_grad);
  torch::Tensor weight_, bias_;  // [T, in, out], [T, out]

 private:
  double gain_;
  int window_first_ = 0, window_count_ = -1;
};
TORCH_MODULE(TaskHeads);

// Which encoder each part of the policy reads. During option learning all three are the one shared encoder;
// at transfer the authors split it into a frozen prior copy, a fine-tuned option copy and a master copy.
enum class Role : int { Prior = 0, Option = 1, Master = 2 };

class HierarchicalPolicyImpl : public torch::nn::Module {
 public:
  explicit HierarchicalPolicyImpl(const PolicyConfig& config);
  const PolicyConfig& config() const { return config_; }

  // Transfer to new tasks: new task heads, q^L and q^T copied from the priors, fresh master and value heads,
  // priors frozen. split_encoders: separate prior (frozen), option and master encoders; reinit_master: the
  // master copy is re-initialised. tie_posteriors: q^L = p^L and q^T = p^T exactly (hard/frozen options).
  // primitives: the master also chooses among the |A| primitive actions (needs tie_posteriors).
  struct TransferSetup {
    int num_tasks = 1;
    bool split_encoders = true;
    bool reinit_master_encoder = true;
    bool tie_posteriors = false;
    bool primitives = false;
    bool posteriors_from_priors = true;  // false: the new posteriors keep their fresh initialisation
  };
  void prepare_transfer(const TransferSetup& setup);
  // Task reset during option learning: fresh master and value heads, posteriors copied from the priors.
  void reset_task(int task);
  // The per-task heads' window (TaskHeadsImpl::set_task_window) for one rank of a run across processes.
  void set_task_window(int first, int count) {
    for (auto* heads : {&master_, &termination_, &option_policy_, &value_}) (*heads)->set_task_window(first, count);
  }

  int num_encoders() const { return int(encoders_.size()); }
  int encoder_of(Role r) const { return role_encoder_[size_t(r)]; }
  bool tied() const { return tie_posteriors_; }
  Encoder& encoder(int i) { return encoders_[size_t(i)]; }

  // Parameters the optimiser updates (excludes frozen priors).
  std::vector<torch::Tensor> trainable_parameters();

  TaskHeads master_{nullptr}, termination_{nullptr}, option_policy_{nullptr}, value_{nullptr};
  torch::nn::Linear prior_policy_{nullptr}, prior_termination_{nullptr};

 private:
  void rebuild_encoders(int count, std::array<int, 3> roles);
  friend class PolicyPass;
  PolicyConfig config_;
  std::vector<Encoder> encoders_;
  std::array<int, 3> role_encoder_{0, 0, 0};
  bool tie_posteriors_ = false;
};
TORCH_MODULE(HierarchicalPolicy);

// One forward evaluation of the policy on a batch of observations laid out task-major (rows of task t are
// t*R .. t*R+R-1). Each encoder runs once; each (encoder, option) feature map is computed once and reused.
// All log-probabilities are log-softmax outputs over the last dimension.
//
// With primitives (config().num_primitives = P > 0), choices z in [m, m+P) are primitive actions: the master
// has m+P outputs, q^L(a|s,z) and p^L(a|s,z) are the point mass on a = z-m, and a primitive always ends after
// its one step, so V(s, z_prev) and q^T(b|s, z_prev) of a primitive z_prev are those of "no option" (index m),
// exactly as at an episode start (the decision that follows does not depend on it).
class PolicyPass {
 public:
  // With tables (from tabulate_states), obs must be [B, 1] state indices and no encoder runs.
  PolicyPass(HierarchicalPolicyImpl& policy, const torch::Tensor& obs, const StateTables* tables = nullptr);
  const PolicyConfig& config() const { return policy_.config(); }
  torch::Tensor master_logp();                                   // log q^H(z|s)          [B, m]
  torch::Tensor termination_logp(const torch::Tensor& z_prev);   // log q^T(b|s,z_{t-1})  [B, 2]
  torch::Tensor value(const torch::Tensor& z_prev);              // V(s, z_{t-1})         [B]
  torch::Tensor action_logp(const torch::Tensor& z);             // log q^L(a|s,z)        [B, A]
  torch::Tensor prior_action_logp(const torch::Tensor& z);       // log p^L(a|s,z)        [B, A]
  torch::Tensor prior_termination_logp(const torch::Tensor& z_prev);  // log p^T_theta(b|s,z_{t-1}) [B, 2]

  // For samplers that read the encodings row by row (algos/msol_act.cpp decide_rows): the encoder of `role`
  // on this batch, and for each batch row the row of state_part to read (the state index with tables;
  // undefined when state_part has one row per batch row).
  struct Rows {
    torch::Tensor state_part, option_part, row_of;
  };
  Rows encoded_rows(Role role);
  HierarchicalPolicyImpl& policy() { return policy_; }
  // The last hidden layer read by the heads of `role` for an int64 option per row (0..m; m: no option), computed
  // once per (encoder, option tensor) and pass; what the heads above apply their linear maps to.
  torch::Tensor features(Role role, const torch::Tensor& option);
  torch::Tensor option_index(const torch::Tensor& z_prev);  // primitives -> m ("no option")
  const torch::Tensor& no_option() const { return no_option_; }

 private:
  torch::Tensor with_primitives(const torch::Tensor& logp, const torch::Tensor& z);  // point masses for z >= m
  torch::Tensor option_only(const torch::Tensor& z);  // primitives -> option 0 (overwritten by with_primitives)
  HierarchicalPolicyImpl& policy_;
  std::vector<std::optional<EncodedState>> encoded_;
  struct Cached {
    int encoder;
    const void* option;  // identity of the option tensor's storage
    torch::Tensor features;
  };
  std::vector<Cached> cache_;
  std::vector<torch::Tensor> keep_alive_;
  // option_index and option_only results by input tensor (so that the feature cache sees one tensor per input).
  std::vector<std::pair<torch::Tensor, torch::Tensor>> mapped_, mapped_options_;
  torch::Tensor no_option_;
  torch::Tensor obs_;
  const StateTables* tables_;
  torch::Tensor table_rows_;  // tables_->rows_of(obs_), once
  const torch::Tensor& table_rows();
};

// Whether tabulating every state is cheaper than encoding `rows` observations one by one.
bool tabulation_pays(const PolicyConfig& config, int64_t rows);
StateTables tabulate_states(HierarchicalPolicyImpl& policy);

// Samples one category per row from log-probabilities [B, k] with the given generator.

}  // namespace msol::models
