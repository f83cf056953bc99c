// The run configuration: every setting of a training run, its default, range and meaning (one schema), and
// the typed view the trainer reads. Config files are TOML; `--set section.key=value` overrides any key.
#pragma once

#include <cstdint>
#include <string>

#include "diag/option_stats.h"
#include "envs/task_family.h"
#include "io/config.h"

namespace msol::train {

// soft: MSOL fine-tuning; frozen: hard options (the priors, fixed); frozen-primitives: hard options and the
// |A| primitive actions, all chosen by the master.
enum class TransferMode { Soft, Frozen, FrozenPrimitives };

struct EnvSettings {
  std::string family = "taxi";
  envs::FamilySettings family_settings;
  int envs_per_task = 3;
};

struct ModelSettings {
  int options = 4, hidden = 512, hidden2 = 256, option_embed = 128, features = 512;
  double option_embed_gain = 1.4142135623730951;  // sqrt(2), as the encoder's other layers
  bool posteriors_from_priors = true;
  // The continuous flat actor-critic's form (models/gaussian_policy.h): the defaults are the project's first,
  // model.value_network = "separate", model.actions = "clip", model.init = "orthogonal" and
  // model.initial_log_std = 0 are Stable-Baselines3's PPO MlpPolicy.
  bool separate_value = false, squash_actions = true, orthogonal_init = false;
  double initial_log_std = -0.5;  // also the Gaussian options' (posteriors and priors)
  // Gaussian options (models/gaussian_options.h): per-option action-mean heads instead of one head shared by the
  // options (which then differ by their additive vector alone), and the termination probability per step at
  // the start (0.5: zero logits).
  bool per_option_heads = false;
  double initial_termination = 0.5;
  // Gaussian options: the prior distillation trains the shared torso (the paper's form) or the prior heads only.
  bool prior_trains_torso = true;
};

// normalize.*: running observation and reward normalisation (algos/running_norm.h; SB3's VecNormalize).
struct NormalizeRunSettings {
  bool obs = false, reward = false;
  double clip_obs = 10.0, clip_reward = 10.0;
};

// Settings shared by the phases' optimisation.
struct OptimSettings {
  int n_steps = 5;
  double gamma = 0.95;
  double rms_alpha = 0.99, rms_eps = 5e-5, max_grad_norm = 0.5;
  double value_coef = 0.5, prior_coef = 1.0;
  double termination_alpha = 0.95;  // fixed termination prior p^T(b=0) during option learning
  bool truncation_bootstrap = true;
  // Gaussian options under A2C: the policy term's advantages standardised within each task (optim.advantage_norm
  // = "task"), so that every task's gradient has one scale; the paper's form: none.
  bool task_advantage_norm = false;
  // Gaussian options: false puts the entropy bonus on the master's and terminations' choices only (DAC, PPOC),
  // not on the unbounded pre-squash Gaussian.
  bool action_entropy = true;
  // Gaussian options: the action's entropy bonus of the squashed action (bounded, it sees a saturated mean)
  // instead of the pre-squash Gaussian's (optim.action_entropy_form).
  bool squashed_entropy = false;
};

// optim.method = "ppo": PPO instead of A2C for the MSOL/Distral/flat phase loop (train/msol_ppo.h), with Adam.
struct PpoRunSettings {
  bool enabled = false;
  int epochs = 4, minibatches = 4;
  double clip = 0.2, gae_lambda = 0.95, adam_eps = 1e-5;
  bool normalize_advantages = true;
  // Where they are standardised: over the rollout, per minibatch (SB3; flat on continuous actions) or within each
  // task (Gaussian options).
  enum class AdvantageNorm { Rollout, Minibatch, Task } advantage_norm = AdvantageNorm::Rollout;
};

struct PhaseSettings {
  int64_t frames_per_task = 0;
  double lr = 1e-3;
  double beta_start = 0.0, beta_end = 0.0;
  double entropy_start = 0.0, entropy_end = 0.0;
  int64_t task_reset_interval = 0;  // updates between task resets (training only; 0 = off)
  int tasks_per_reset = 2;
};

enum class PhaseSelection { Train, Transfer, Both };

struct TransferSettings {
  TransferMode mode = TransferMode::Soft;
  bool split_encoders = true;
  bool reinit_master_encoder = true;
  bool posteriors_from_priors = true;  // transfer.posteriors: the new tasks' posteriors start as copies of the priors
};

// Flat A2C (algo = "flat"): one policy per transfer task, learnt from scratch or on the encoder of a trained
// MSOL run (the encoder as the master sees it, with no option input).
struct FlatSettings {
  bool pretrained_encoder = false;
};

// Every default here is the schema's (train/run_config.cpp binds each field to its key once): the paper's Taxi
// MSOL settings.
struct RunConfig {
  uint64_t seed = 1;
  int threads = 1;
  std::string algo = "msol";  // a name of train/registry.h
  PhaseSelection phases = PhaseSelection::Both;
  bool run_train = true, run_transfer = true;  // from phases
  EnvSettings env;
  ModelSettings model;
  OptimSettings optim;
  PpoRunSettings ppo;
  NormalizeRunSettings normalize;
  PhaseSettings train{1400000, 1e-3, 0.02, 0.1, 0.1, 0.05, 0, 2};
  PhaseSettings transfer{200000, 1e-3, 0.1, 0.1, 0.05, 0.05, 0, 2};  // beta and entropy constant
  TransferSettings transfer_setup;
  FlatSettings flat;
  int64_t eval_interval_frames = 20000;
  int eval_episodes_per_task = 10;
  bool eval_at_start = true;  // also evaluate before the first update of each phase (the curves' frame 0)
  int64_t log_interval_frames = 5000;
  int64_t checkpoint_interval_frames = 100000;
  int keep_checkpoints = 3;
  bool tensorboard = true;  // also write the metrics rows as TensorBoard scalars
  double collapse_threshold = kDefaultCollapseThreshold;  // log.collapse_threshold (diag/option_stats.h)
  double collapse_warmup = kDefaultCollapseWarmup;        // log.collapse_warmup
};

// The schema of every key (defaults are the paper's Taxi MSOL settings).
const io::ConfigSchema& run_config_schema();
// Writes the family's own values into keys whose default defers to the family (env.time_limit = 0), so that a
// run's saved config.toml says what ran and compares equal to the same run planned elsewhere. An unknown
// family is left for resolve_run_config to report.
void resolve_family_defaults(io::Config& config);
// Typed view with cross-key checks (envs and tasks, phases and budgets); throws io::ConfigError.
RunConfig resolve_run_config(const io::Config& config);

}  // namespace msol::train
