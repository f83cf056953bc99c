// Schema of the run configuration and its typed, cross-checked view.
#include "train/run_config.h"

#include <fmt/format.h>

#include <limits>

#include "train/registry.h"

namespace msol::train {

const io::ConfigSchema& run_config_schema() {
  static const io::ConfigSchema schema = [] {
    io::ConfigSchema s;
    s.add_int("seed", 1, "run seed: fixes environments, initialisation and sampling", 0);
    s.add_int("threads", 1, "intra-op threads of this learner (OpenBLAS and OpenMP are pinned to it)", 1, 64);
    std::string methods_doc = "method:";
    for (const MethodInfo& m : methods()) methods_doc += fmt::format(" {} ({}),", m.name, m.description);
    methods_doc.pop_back();
    s.add_string("algo", "msol", methods_doc, method_names());
    s.add_string("phases", "train+transfer", "which phases to run", {"train", "transfer", "train+transfer"});

    s.add_string("env.family", "taxi", "environment family (see `msol envs`)",
                 {"taxi", "taxi-directional", "taxi-large", "moving-bandits"});
    s.add_int("env.envs_per_task", 3, "parallel environments per task", 1, 1024);
    s.add_int("env.shift", 0, "taxi: landmarks of the transfer tasks moved by this many cells", 0, 2);
    s.add_string("env.split", "all", "taxi: all = train and transfer on the 12 tasks; gen = train 8, transfer 4",
                 {"all", "gen"});
    s.add_bool("env.plus_action", false, "append a one-hot of the last action to the observation (Distral(+action))");
    s.add_float("env.scramble", 0.0, "directional taxi: probability an action is ignored and rot re-drawn", 0.0, 1.0,
                false, true);
    s.add_int("env.time_limit", 50, "steps before an episode is truncated", 1, 100000);
    s.add_int("env.bandit_tasks", 10, "moving bandits: number of tasks per phase", 1, 1000);

    s.add_int("model.options", 4, "number of options m (distral uses 1)", 1, 64);
    s.add_int("model.hidden", 512, "first state layer width", 1, 65536);
    s.add_int("model.hidden2", 256, "second state layer width (0: no second layer)", 0, 65536);
    s.add_int("model.option_embed", 128, "width of the option embedding", 1, 65536);
    s.add_int("model.features", 512, "width of the last hidden layer on [state, option]", 1, 65536);

    s.add_int("optim.n_steps", 5, "A2C rollout length (k-step returns)", 1, 10000);
    s.add_float("optim.gamma", 0.95, "discount factor", 0.0, 1.0);
    s.add_float("optim.rms_alpha", 0.99, "RMSprop smoothing constant", 0.0, 1.0, true, true);
    s.add_float("optim.rms_eps", 5e-5, "RMSprop epsilon (added outside the square root)", 0.0, 1.0, true);
    s.add_float("optim.max_grad_norm", 0.5, "gradient-norm clip", 0.0, 1e9, true);
    s.add_float("optim.value_coef", 0.5, "lambda_V: weight of A^2", 0.0, 1e6);
    s.add_float("optim.prior_coef", 1.0, "lambda_P: weight of the prior distillation", 0.0, 1e6);
    s.add_float("optim.termination_alpha", 0.95, "fixed termination prior p^T(b=0) during option learning", 0.0, 1.0,
                true, true);
    s.add_bool("optim.truncation_bootstrap", true,
               "bootstrap on time-limit truncation (false: the authors' truncation-is-terminal)");

    s.add_string("optim.method", "a2c", "a2c: n-step returns and RMSprop (the paper's runs); ppo: clipped-surrogate epochs "
                 "with GAE and Adam, the regularised reward re-computed before every epoch (msol, distral, flat)",
                 {"a2c", "ppo"});
    s.add_int("ppo.epochs", 4, "optim.method = ppo: epochs over each rollout", 1, 1000);
    s.add_int("ppo.minibatches", 4, "optim.method = ppo: minibatches per epoch (each holds every task's share)", 1,
              1000000);
    s.add_float("ppo.clip", 0.2, "optim.method = ppo: epsilon of the clipped surrogate", 0.0, 10.0, true);
    s.add_float("ppo.gae_lambda", 0.95, "optim.method = ppo: lambda of the advantage estimate", 0.0, 1.0);
    s.add_float("ppo.adam_eps", 1e-5, "optim.method = ppo: Adam epsilon", 0.0, 1.0, true);
    s.add_bool("ppo.normalize_advantages", true, "optim.method = ppo: standardise advantages over each rollout");

    s.add_int("train.frames_per_task", 1400000, "training-phase budget in frames per task", 0);
    s.add_float("train.lr", 1e-3, "learning rate", 0.0, 10.0, true);
    s.add_float("train.beta_start", 0.02, "beta at the first update (linear schedule)", 0.0, 1e3);
    s.add_float("train.beta_end", 0.1, "beta at the last update", 0.0, 1e3);
    s.add_float("train.entropy_start", 0.1, "lambda_H at the first update (linear schedule)", 0.0, 1e3);
    s.add_float("train.entropy_end", 0.05, "lambda_H at the last update", 0.0, 1e3);
    s.add_int("train.task_reset_interval", 0, "updates between task resets (0: never)", 0);
    s.add_int("train.tasks_per_reset", 2, "tasks reset at a time, evenly spaced", 1, 1000);

    s.add_int("transfer.frames_per_task", 200000, "transfer-phase budget in frames per task", 0);
    s.add_string("transfer.mode", "soft", "soft: fine-tune posteriors under the KL to the priors (MSOL); "
                 "frozen: options are the priors, only master and value learn (MSOL(frozen), hard options); "
                 "frozen-primitives: the same, and the master may also pick any primitive action for one step",
                 {"soft", "frozen", "frozen-primitives"});
    s.add_float("transfer.lr", 1e-3, "learning rate", 0.0, 10.0, true);
    s.add_float("transfer.beta", 0.1, "beta during transfer (constant)", 0.0, 1e3);
    s.add_float("transfer.entropy", 0.05, "lambda_H during transfer (constant)", 0.0, 1e3);
    s.add_string("transfer.encoder", "split", "split: frozen prior copy, fine-tuned option copy, separate master "
                 "copy (the authors'); shared: one encoder fine-tuned", {"split", "shared"});
    s.add_bool("transfer.reinit_master_encoder", true, "re-initialise the master/value encoder copy");
    s.add_string("flat.encoder", "scratch", "algo = flat: scratch = a fresh network; pretrained = start from the "
                 "encoder of the trained run given with --from (as its master sees states)", {"scratch", "pretrained"});

    s.add_int("eval.interval_frames", 20000, "frames per task between deterministic evaluations", 1);
    s.add_int("eval.episodes_per_task", 10, "episodes per task of each deterministic evaluation", 1, 100000);
    s.add_int("log.interval_frames", 5000, "frames per task between metrics rows", 1);
    s.add_int("log.checkpoint_interval_frames", 100000, "frames per task between periodic checkpoints", 1);
    s.add_int("log.keep_checkpoints", 3, "periodic checkpoints kept per phase", 1, 1000);
    for (const MethodInfo& m : methods())
      if (m.add_keys) m.add_keys(s);
    return s;
  }();
  return schema;
}

namespace {
int as_int(int64_t v) { return static_cast<int>(v); }
}  // namespace

RunConfig resolve_run_config(const io::Config& c) {
  RunConfig r;
  r.seed = static_cast<uint64_t>(c.get_int("seed"));
  r.threads = as_int(c.get_int("threads"));
  r.algo = c.get_string("algo");
  const std::string& phases = c.get_string("phases");
  r.run_train = phases != "transfer";
  r.run_transfer = phases != "train";

  r.env.family = c.get_string("env.family");
  r.env.envs_per_task = as_int(c.get_int("env.envs_per_task"));
  r.env.family_settings.shift = as_int(c.get_int("env.shift"));
  r.env.family_settings.split = c.get_string("env.split");
  r.env.family_settings.plus_action = c.get_bool("env.plus_action");
  r.env.family_settings.scramble = c.get_float("env.scramble");
  r.env.family_settings.time_limit = as_int(c.get_int("env.time_limit"));
  r.env.family_settings.bandit_tasks = as_int(c.get_int("env.bandit_tasks"));

  r.model.options = as_int(c.get_int("model.options"));
  r.model.hidden = as_int(c.get_int("model.hidden"));
  r.model.hidden2 = as_int(c.get_int("model.hidden2"));
  r.model.option_embed = as_int(c.get_int("model.option_embed"));
  r.model.features = as_int(c.get_int("model.features"));

  r.optim.n_steps = as_int(c.get_int("optim.n_steps"));
  r.optim.gamma = c.get_float("optim.gamma");
  r.optim.rms_alpha = c.get_float("optim.rms_alpha");
  r.optim.rms_eps = c.get_float("optim.rms_eps");
  r.optim.max_grad_norm = c.get_float("optim.max_grad_norm");
  r.optim.value_coef = c.get_float("optim.value_coef");
  r.optim.prior_coef = c.get_float("optim.prior_coef");
  r.optim.termination_alpha = c.get_float("optim.termination_alpha");
  r.optim.truncation_bootstrap = c.get_bool("optim.truncation_bootstrap");

  r.ppo.enabled = c.get_string("optim.method") == "ppo";
  r.ppo.epochs = as_int(c.get_int("ppo.epochs"));
  r.ppo.minibatches = as_int(c.get_int("ppo.minibatches"));
  r.ppo.clip = c.get_float("ppo.clip");
  r.ppo.gae_lambda = c.get_float("ppo.gae_lambda");
  r.ppo.adam_eps = c.get_float("ppo.adam_eps");
  r.ppo.normalize_advantages = c.get_bool("ppo.normalize_advantages");
  if (r.ppo.enabled && int64_t(r.ppo.minibatches) > int64_t(r.optim.n_steps) * r.env.envs_per_task)
    throw io::ConfigError(fmt::format("ppo.minibatches = {} exceeds the {} rows per task of a rollout "
                                      "(optim.n_steps x env.envs_per_task); lower it or lengthen optim.n_steps",
                                      r.ppo.minibatches, int64_t(r.optim.n_steps) * r.env.envs_per_task));

  r.train.frames_per_task = c.get_int("train.frames_per_task");
  r.train.lr = c.get_float("train.lr");
  r.train.beta_start = c.get_float("train.beta_start");
  r.train.beta_end = c.get_float("train.beta_end");
  r.train.entropy_start = c.get_float("train.entropy_start");
  r.train.entropy_end = c.get_float("train.entropy_end");
  r.train.task_reset_interval = c.get_int("train.task_reset_interval");
  r.train.tasks_per_reset = as_int(c.get_int("train.tasks_per_reset"));

  r.transfer.frames_per_task = c.get_int("transfer.frames_per_task");
  r.transfer.lr = c.get_float("transfer.lr");
  r.transfer.beta_start = r.transfer.beta_end = c.get_float("transfer.beta");
  r.transfer.entropy_start = r.transfer.entropy_end = c.get_float("transfer.entropy");
  const std::string& mode = c.get_string("transfer.mode");
  r.transfer_setup.mode = mode == "frozen"              ? TransferMode::Frozen
                          : mode == "frozen-primitives" ? TransferMode::FrozenPrimitives
                                                        : TransferMode::Soft;
  r.flat.pretrained_encoder = c.get_string("flat.encoder") == "pretrained";
  r.transfer_setup.split_encoders = c.get_string("transfer.encoder") == "split";
  r.transfer_setup.reinit_master_encoder = c.get_bool("transfer.reinit_master_encoder");

  r.eval_interval_frames = c.get_int("eval.interval_frames");
  r.eval_episodes_per_task = as_int(c.get_int("eval.episodes_per_task"));
  r.log_interval_frames = c.get_int("log.interval_frames");
  r.checkpoint_interval_frames = c.get_int("log.checkpoint_interval_frames");
  r.keep_checkpoints = as_int(c.get_int("log.keep_checkpoints"));

  const int64_t frames_per_update = int64_t(r.env.envs_per_task) * r.optim.n_steps;
  for (const auto& [name, phase, on] : {std::tuple{"train", &r.train, r.run_train}, std::tuple{"transfer", &r.transfer, r.run_transfer}}) {
    if (on && phase->frames_per_task < frames_per_update)
      throw io::ConfigError(fmt::format("{}.frames_per_task = {} is less than one update ({} frames per task = "
                                        "env.envs_per_task x optim.n_steps); raise it", name, phase->frames_per_task,
                                        frames_per_update));
  }
  if (r.train.tasks_per_reset < 1) throw io::ConfigError("train.tasks_per_reset must be at least 1");
  method_info(r.algo).check(c, r);
  // Family settings are validated by the family itself; report them as config errors.
  try {
    envs::make_family(r.env.family, r.env.family_settings);
  } catch (const std::invalid_argument& e) {
    throw io::ConfigError(e.what());
  }
  return r;
}

}  // namespace msol::train
