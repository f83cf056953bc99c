// Schema of the run configuration and its typed, cross-checked view.
#include "train/run_config.h"

#include <fmt/format.h>

#include <algorithm>
#include <utility>

#include <limits>
#include <memory>

#include "envs/task_family.h"
#include "io/bind.h"
#include "train/registry.h"

namespace msol::train {

namespace {

using B = io::Binding<RunConfig>;
template <class T>
using F = B::Field<T>;

// The run: seed, threads, method and phases.
void add_run_keys(B& b) {
  b.add("seed", &RunConfig::seed, "run seed: fixes environments, initialisation and sampling", 0);
  b.add("threads", &RunConfig::threads, "intra-op threads of this learner (OpenBLAS and OpenMP are pinned to it)", 1, 64);
  std::string methods_doc = "method:";
  for (const MethodInfo& m : methods()) methods_doc += fmt::format(" {} ({}),", m.name, m.description);
  methods_doc.pop_back();
  b.add("algo", &RunConfig::algo, methods_doc, method_names());
  b.choice<PhaseSelection>("phases", [](RunConfig& r) -> PhaseSelection& { return r.phases; }, "which phases to run",
                           {{"train", PhaseSelection::Train}, {"transfer", PhaseSelection::Transfer},
                            {"train+transfer", PhaseSelection::Both}});
}

// env.*: the family and its settings.
void add_env_keys(B& b) {
  b.add("env.family", F<std::string>([](RunConfig& r) -> std::string& { return r.env.family; }),
        "environment family (see `msol envs`)", envs::family_names());
  b.add("env.envs_per_task", F<int>([](RunConfig& r) -> int& { return r.env.envs_per_task; }),
        "parallel environments per task", 1, 1024);
  auto fs = [](auto member) {
    return [member](RunConfig& r) -> auto& { return r.env.family_settings.*member; };
  };
  b.add("env.shift", F<int>(fs(&envs::FamilySettings::shift)),
        "taxi: landmarks of the transfer tasks moved by this many cells", 0, 2);
  b.add("env.split", F<std::string>(fs(&envs::FamilySettings::split)),
        "taxi: all = train and transfer on the 12 tasks; gen = train 8, transfer 4", {"all", "gen"});
  b.add("env.plus_action", F<bool>(fs(&envs::FamilySettings::plus_action)),
        "append a one-hot of the last action to the observation (Distral(+action))");
  b.add("env.scramble", F<double>(fs(&envs::FamilySettings::scramble)),
        "directional taxi: probability an action is ignored and rot re-drawn", 0.0, 1.0, false, true);
  b.add("env.time_limit", F<int>(fs(&envs::FamilySettings::time_limit)),
        "steps before an episode is truncated; 0: the family's own (50; ant 1000)", 0, 100000);
  b.add("env.bandit_tasks", F<int>(fs(&envs::FamilySettings::bandit_tasks)),
        "moving bandits: number of tasks per phase", 1, 1000);
}

// model.* and normalize.*: the networks and what they read.
void add_model_keys(B& b) {
  auto model = [](int ModelSettings::*member) { return F<int>([member](RunConfig& r) -> int& { return r.model.*member; }); };
  b.add("model.options", model(&ModelSettings::options), "number of options m (distral uses 1)", 1, 64);
  b.add("model.hidden", model(&ModelSettings::hidden), "first state layer width", 1, 65536);
  b.add("model.hidden2", model(&ModelSettings::hidden2), "second state layer width (0: no second layer)", 0, 65536);
  b.add("model.option_embed", model(&ModelSettings::option_embed), "width of the option embedding", 1, 65536);
  b.add("model.option_embed_gain", F<double>([](RunConfig& r) -> double& { return r.model.option_embed_gain; }),
        "orthogonal-initialisation gain of the option embedding (the authors' code: 1)", 0.0, 100.0, true);
  b.choice<bool>("model.posterior_init", F<bool>([](RunConfig& r) -> bool& { return r.model.posteriors_from_priors; }),
                 "how the task posteriors q^L, q^T start: prior = copies of the priors (the KL terms start at zero); "
                 "independent = heads of their own (the authors' code); resets and transfer copy the priors either way",
                 {{"prior", true}, {"independent", false}});
  auto model_flag = [](bool ModelSettings::*member) {
    return F<bool>([member](RunConfig& r) -> bool& { return r.model.*member; });
  };
  b.choice<bool>("model.value_network", model_flag(&ModelSettings::separate_value),
                 "continuous actions (flat, Gaussian options): shared = one torso for actions and values; separate = "
                 "a torso of its own for the value (SB3's PPO)", {{"shared", false}, {"separate", true}});
  b.choice<bool>("model.actions", model_flag(&ModelSettings::squash_actions),
                 "flat on continuous actions: tanh = squashed Gaussian; clip = Gaussian draws clipped to the bounds "
                 "(SB3's PPO)", {{"tanh", true}, {"clip", false}});
  b.choice<bool>("model.init", model_flag(&ModelSettings::orthogonal_init),
                 "flat on continuous actions: uniform = fan-in uniform weights; orthogonal = orthogonal with gains "
                 "sqrt(2), 0.01 (mean), 1 (value) (SB3's PPO)", {{"uniform", false}, {"orthogonal", true}});
  b.add("model.initial_log_std", F<double>([](RunConfig& r) -> double& { return r.model.initial_log_std; }),
        "continuous actions (flat, Gaussian options): the learned log-std's initial value (SB3's PPO: 0)", -5.0, 2.0);
  b.choice<bool>("model.option_heads", model_flag(&ModelSettings::per_option_heads),
                 "Gaussian options: shared = one action-mean head for all options (the option enters the features "
                 "only); per_option = a mean head per option (DAC, PPOC)", {{"shared", false}, {"per_option", true}});
  b.choice<bool>("model.prior_gradient", model_flag(&ModelSettings::prior_trains_torso),
                 "Gaussian options: torso = the prior distillation's gradient trains the shared torso (the paper's "
                 "form); heads = it trains the prior heads only, which read the torso as the posteriors shape it",
                 {{"torso", true}, {"heads", false}});
  b.add("model.initial_termination", F<double>([](RunConfig& r) -> double& { return r.model.initial_termination; }),
        "Gaussian options: each step's termination probability at the start (0.5: zero logits)", 0.0, 1.0, true,
        true);
  auto norm = [](auto member) { return [member](RunConfig& r) -> auto& { return r.normalize.*member; }; };
  b.add("normalize.obs", F<bool>(norm(&NormalizeRunSettings::obs)),
        "continuous actions (flat, Gaussian options, MLSH): standardise observations by their running mean and std "
        "(kept in checkpoints, frozen in evaluation; for options and sub-policies learnt during option learning and "
        "frozen at transfer)");
  b.add("normalize.reward", F<bool>(norm(&NormalizeRunSettings::reward)),
        "continuous actions (flat, Gaussian options): divide the environment's rewards by the running std of the "
        "discounted return (optim.gamma), per phase; Gaussian options build the regularised reward on them");
  b.add("normalize.clip_obs", F<double>(norm(&NormalizeRunSettings::clip_obs)),
        "normalize.obs: clip standardised observations to +-this", 0.0, 1e6, true);
  b.add("normalize.clip_reward", F<double>(norm(&NormalizeRunSettings::clip_reward)),
        "normalize.reward: clip scaled rewards to +-this", 0.0, 1e6, true);
  b.add("model.features", model(&ModelSettings::features), "width of the last hidden layer on [state, option]", 1,
        65536);
}

// optim.* and ppo.*: the update.
void add_optim_keys(B& b) {
  auto optim = [](auto member) { return [member](RunConfig& r) -> auto& { return r.optim.*member; }; };
  b.add("optim.n_steps", F<int>(optim(&OptimSettings::n_steps)), "A2C rollout length (k-step returns)", 1, 10000);
  b.add("optim.gamma", F<double>(optim(&OptimSettings::gamma)), "discount factor", 0.0, 1.0);
  b.add("optim.rms_alpha", F<double>(optim(&OptimSettings::rms_alpha)), "RMSprop smoothing constant", 0.0, 1.0, true,
        true);
  b.add("optim.rms_eps", F<double>(optim(&OptimSettings::rms_eps)), "RMSprop epsilon (added outside the square root)",
        0.0, 1.0, true);
  b.add("optim.max_grad_norm", F<double>(optim(&OptimSettings::max_grad_norm)), "gradient-norm clip", 0.0, 1e9, true);
  b.add("optim.value_coef", F<double>(optim(&OptimSettings::value_coef)), "lambda_V: weight of A^2", 0.0, 1e6);
  b.add("optim.prior_coef", F<double>(optim(&OptimSettings::prior_coef)), "lambda_P: weight of the prior distillation",
        0.0, 1e6);
  b.add("optim.termination_alpha", F<double>(optim(&OptimSettings::termination_alpha)),
        "fixed termination prior p^T(b=0) during option learning", 0.0, 1.0, true, true);
  b.add("optim.truncation_bootstrap", F<bool>(optim(&OptimSettings::truncation_bootstrap)),
        "bootstrap on time-limit truncation (false: the authors' truncation-is-terminal)");

  auto ppo = [](auto member) { return [member](RunConfig& r) -> auto& { return r.ppo.*member; }; };
  b.choice<bool>("optim.method", ppo(&PpoRunSettings::enabled),
                 "a2c: n-step returns and RMSprop (the paper's runs); ppo: clipped-surrogate epochs with GAE and Adam, "
                 "the regularised reward re-computed before every epoch (msol, distral, flat)",
                 {{"a2c", false}, {"ppo", true}});
  b.add("ppo.epochs", F<int>(ppo(&PpoRunSettings::epochs)), "optim.method = ppo: epochs over each rollout", 1, 1000);
  b.add("ppo.minibatches", F<int>(ppo(&PpoRunSettings::minibatches)),
        "optim.method = ppo: minibatches per epoch (each holds every task's share)", 1, 1000000);
  b.add("ppo.clip", F<double>(ppo(&PpoRunSettings::clip)), "optim.method = ppo: epsilon of the clipped surrogate", 0.0,
        10.0, true);
  b.add("ppo.gae_lambda", F<double>(ppo(&PpoRunSettings::gae_lambda)), "optim.method = ppo: lambda of the advantage "
        "estimate", 0.0, 1.0);
  b.add("ppo.adam_eps", F<double>(ppo(&PpoRunSettings::adam_eps)), "optim.method = ppo: Adam epsilon", 0.0, 1.0, true);
  b.add("ppo.normalize_advantages", F<bool>(ppo(&PpoRunSettings::normalize_advantages)),
        "optim.method = ppo: standardise advantages over each rollout");
  b.choice<PpoRunSettings::AdvantageNorm>(
      "ppo.advantage_norm", ppo(&PpoRunSettings::advantage_norm),
      "optim.method = ppo, ppo.normalize_advantages: standardised over the rollout, per minibatch (SB3; flat on "
      "continuous actions) or within each task (Gaussian options)",
      {{"rollout", PpoRunSettings::AdvantageNorm::Rollout}, {"minibatch", PpoRunSettings::AdvantageNorm::Minibatch},
       {"task", PpoRunSettings::AdvantageNorm::Task}});
  b.choice<bool>("optim.advantage_norm", optim(&OptimSettings::task_advantage_norm),
                 "A2C with Gaussian options: none (the paper) or task = the policy term's advantages standardised "
                 "within each task", {{"none", false}, {"task", true}});
  b.add("optim.action_entropy", F<bool>(optim(&OptimSettings::action_entropy)),
        "Gaussian options: the entropy bonus includes the action Gaussian's (false: the master's and "
        "terminations' choices only, as DAC and PPOC)");
  b.choice<bool>("optim.action_entropy_form", optim(&OptimSettings::squashed_entropy),
                 "Gaussian options: gaussian = the action entropy bonus is the pre-squash Gaussian's (unbounded); "
                 "squashed = the squashed action's, a reparameterised one-sample estimate (bounded by log 2 per "
                 "dimension, it penalises saturated means, as SAC's)", {{"gaussian", false}, {"squashed", true}});
}

// train.* and transfer.*: each phase's budget, schedules and transfer set-up; then the derived flags.
void add_phase_keys(B& b) {
  auto train = [](auto member) { return [member](RunConfig& r) -> auto& { return r.train.*member; }; };
  b.add("train.frames_per_task", F<int64_t>(train(&PhaseSettings::frames_per_task)),
        "training-phase budget in frames per task", 0);
  b.add("train.lr", F<double>(train(&PhaseSettings::lr)), "learning rate", 0.0, 10.0, true);
  b.add("train.beta_start", F<double>(train(&PhaseSettings::beta_start)), "beta at the first update (linear schedule)",
        0.0, 1e3);
  b.add("train.beta_end", F<double>(train(&PhaseSettings::beta_end)), "beta at the last update", 0.0, 1e3);
  b.add("train.entropy_start", F<double>(train(&PhaseSettings::entropy_start)),
        "lambda_H at the first update (linear schedule)", 0.0, 1e3);
  b.add("train.entropy_end", F<double>(train(&PhaseSettings::entropy_end)), "lambda_H at the last update", 0.0, 1e3);
  b.add("train.task_reset_interval", F<int64_t>(train(&PhaseSettings::task_reset_interval)),
        "updates between task resets (0: never)", 0);
  b.add("train.tasks_per_reset", F<int>(train(&PhaseSettings::tasks_per_reset)), "tasks reset at a time, evenly spaced",
        1, 1000);

  auto transfer = [](auto member) { return [member](RunConfig& r) -> auto& { return r.transfer.*member; }; };
  auto setup = [](auto member) { return [member](RunConfig& r) -> auto& { return r.transfer_setup.*member; }; };
  b.add("transfer.frames_per_task", F<int64_t>(transfer(&PhaseSettings::frames_per_task)),
        "transfer-phase budget in frames per task", 0);
  b.choice<TransferMode>("transfer.mode", setup(&TransferSettings::mode),
                         "soft: fine-tune posteriors under the KL to the priors (MSOL); frozen: options are the priors, "
                         "only master and value learn (MSOL(frozen), hard options); frozen-primitives: the same, and "
                         "the master may also pick any primitive action for one step",
                         {{"soft", TransferMode::Soft}, {"frozen", TransferMode::Frozen},
                          {"frozen-primitives", TransferMode::FrozenPrimitives}});
  b.add("transfer.lr", F<double>(transfer(&PhaseSettings::lr)), "learning rate", 0.0, 10.0, true);
  b.add("transfer.beta", F<double>(transfer(&PhaseSettings::beta_start)), "beta during transfer (constant)", 0.0, 1e3);
  b.add("transfer.entropy", F<double>(transfer(&PhaseSettings::entropy_start)), "lambda_H during transfer (constant)",
        0.0, 1e3);
  b.choice<bool>("transfer.encoder", setup(&TransferSettings::split_encoders),
                 "split: frozen prior copy, fine-tuned option copy, separate master copy (the authors'); shared: one "
                 "encoder fine-tuned", {{"split", true}, {"shared", false}});
  b.add("transfer.reinit_master_encoder", F<bool>(setup(&TransferSettings::reinit_master_encoder)),
        "re-initialise the master/value encoder copy");
  b.choice<bool>("transfer.posteriors", setup(&TransferSettings::posteriors_from_priors),
                 "soft transfer (msol, distral): prior = each new task's intra-option policy and termination start "
                 "as copies of the priors (the paper); fresh = they start from fresh heads and the priors only "
                 "regularise them (an ablation)", {{"prior", true}, {"fresh", false}});
  b.choice<bool>("flat.encoder", [](RunConfig& r) -> bool& { return r.flat.pretrained_encoder; },
                 "algo = flat: scratch = a fresh network; pretrained = start from the encoder of the trained run given "
                 "with --from (as its master sees states)", {{"scratch", false}, {"pretrained", true}});

  b.add("eval.interval_frames", &RunConfig::eval_interval_frames, "frames per task between deterministic evaluations", 1);
  b.add("eval.episodes_per_task", &RunConfig::eval_episodes_per_task,
        "episodes per task of each deterministic evaluation", 1, 100000);
  b.add("eval.at_start", &RunConfig::eval_at_start,
        "also evaluate before each phase's first update: the learning curves' point at frame 0 (its metrics row "
        "has update 0 and no training numbers)");
  b.add("log.interval_frames", &RunConfig::log_interval_frames, "frames per task between metrics rows", 1);
  b.add("log.checkpoint_interval_frames", &RunConfig::checkpoint_interval_frames,
        "frames per task between periodic checkpoints", 1);
  b.add("log.keep_checkpoints", &RunConfig::keep_checkpoints, "periodic checkpoints kept per phase", 1, 1000);
  b.add("log.tensorboard", &RunConfig::tensorboard,
        "also write every metrics row as TensorBoard scalars (events.out.tfevents.* in the run directory; "
        "charts/, losses/, options/)");
  b.add("log.collapse_threshold", &RunConfig::collapse_threshold,
        "option-collapse alarm: on when two options' action distributions (MSOL priors, MLSH sub-policies, "
        "Option-Critic intra-option policies) are closer than this, by the mean total-variation distance over the "
        "states of the last rollout (0: never; 1: always once armed); only options with at least 5% of the "
        "window's steps count", 0.0, 1.0);
  b.add("log.collapse_warmup", &RunConfig::collapse_warmup,
        "option-collapse alarm: armed once the used options have separated, or at the latest after this share of "
        "a phase's frames (untrained options are alike)", 0.0, 1.0);
  b.then([](RunConfig& r) {
    r.run_train = r.phases != PhaseSelection::Transfer;
    r.run_transfer = r.phases != PhaseSelection::Train;
    r.transfer.beta_end = r.transfer.beta_start;  // constant during transfer
    r.transfer.entropy_end = r.transfer.entropy_start;
  });
}

// Every shared key, bound once to its RunConfig field (the default is the field's).
const B& binding() {
  static const B bound = [] {
    B b;
    add_run_keys(b);
    add_env_keys(b);
    add_model_keys(b);
    add_optim_keys(b);
    add_phase_keys(b);
    return b;
  }();
  return bound;
}

}  // namespace

const io::ConfigSchema& run_config_schema() {
  static const io::ConfigSchema schema = [] {
    io::ConfigSchema s;
    binding().add_to(s);
    for (const MethodInfo& m : methods())
      if (m.add_keys) m.add_keys(s);
    return s;
  }();
  return schema;
}

void resolve_family_defaults(io::Config& config) {
  if (config.get_int("env.time_limit") != 0) return;
  const std::string family = config.get_string("env.family");
  const std::vector<std::string> known = envs::family_names();
  if (std::find(known.begin(), known.end(), family) == known.end()) return;
  config.set_value("env.time_limit", int64_t(envs::default_time_limit(family)));
}

namespace {

// The keys that apply to some continuous-action methods only (the continuous flat actor-critic of
// methods/gaussian_flat_method.cpp, the Gaussian options of methods/gaussian_msol_method.cpp, MLSH): refused, in one
// line naming the key, anywhere else.
void check_continuous_keys(const RunConfig& r, const envs::TaskFamily& family) {
  const ModelSettings defaults;
  // The keys only the continuous flat actor-critic reads (methods/gaussian_flat_method.cpp).
  const bool continuous_flat = family.spec().continuous() && r.algo == "flat";
  const std::pair<const char*, bool> flat_only[] = {
      {"model.actions = \"clip\"", !r.model.squash_actions},
      {"model.init = \"orthogonal\"", r.model.orthogonal_init},
      {"ppo.advantage_norm = \"minibatch\"", r.ppo.advantage_norm == PpoRunSettings::AdvantageNorm::Minibatch}};
  for (const auto& [key, set] : flat_only)
    if (set && !continuous_flat)
      throw io::ConfigError(fmt::format("{} applies to algo = \"flat\" on a continuous family only (this run: algo = "
                                        "\"{}\", env.family = \"{}\"); remove it", key, r.algo, r.env.family));
  // The keys only the Gaussian options read (methods/gaussian_msol_method.cpp).
  const bool gaussian_options = family.spec().continuous() && (r.algo == "msol" || r.algo == "distral");
  const std::pair<const char*, bool> continuous_only[] = {
      {"normalize.reward = true", r.normalize.reward}, {"model.value_network = \"separate\"", r.model.separate_value}};
  for (const auto& [key, set] : continuous_only)
    if (set && !continuous_flat && !gaussian_options)
      throw io::ConfigError(fmt::format("{} applies to continuous families with algo = \"flat\", \"msol\" or "
                                        "\"distral\" (this run: algo = \"{}\", env.family = \"{}\"); remove it", key,
                                        r.algo, r.env.family));
  const std::pair<const char*, bool> options_only[] = {
      {"model.option_heads = \"per_option\"", r.model.per_option_heads},
      {"model.initial_termination", r.model.initial_termination != defaults.initial_termination},
      {"model.prior_gradient = \"heads\"", !r.model.prior_trains_torso},
      {"optim.advantage_norm = \"task\"", r.optim.task_advantage_norm},
      {"optim.action_entropy = false", !r.optim.action_entropy},
      {"optim.action_entropy_form = \"squashed\"", r.optim.squashed_entropy},
      {"ppo.advantage_norm = \"task\"", r.ppo.advantage_norm == PpoRunSettings::AdvantageNorm::Task}};
  const bool continuous_mlsh = family.spec().continuous() && r.algo == "mlsh";
  if (r.normalize.obs && !continuous_flat && !gaussian_options && !continuous_mlsh)
    throw io::ConfigError(fmt::format("normalize.obs = true applies to continuous families with algo = \"flat\", "
                                      "\"msol\", \"distral\" or \"mlsh\" (this run: algo = \"{}\", env.family = "
                                      "\"{}\"); remove it", r.algo, r.env.family));
  for (const auto& [key, set] : options_only)
    if (set && !gaussian_options)
      throw io::ConfigError(fmt::format("{} applies to algo = \"msol\" or \"distral\" on a continuous family only "
                                        "(this run: algo = \"{}\", env.family = \"{}\"); remove it", key, r.algo,
                                        r.env.family));
}

}  // namespace

RunConfig resolve_run_config(const io::Config& c) {
  RunConfig r = binding().read(c);
  if (r.ppo.enabled && int64_t(r.ppo.minibatches) > int64_t(r.optim.n_steps) * r.env.envs_per_task)
    throw io::ConfigError(fmt::format("ppo.minibatches = {} exceeds the {} rows per task of a rollout "
                                      "(optim.n_steps x env.envs_per_task); lower it or lengthen optim.n_steps",
                                      r.ppo.minibatches, int64_t(r.optim.n_steps) * r.env.envs_per_task));
  const int64_t frames_per_update = int64_t(r.env.envs_per_task) * r.optim.n_steps;
  for (const auto& [name, phase, on] : {std::tuple{"train", &std::as_const(r).train, r.run_train}, std::tuple{"transfer", &std::as_const(r).transfer, r.run_transfer}}) {
    if (on && phase->frames_per_task < frames_per_update)
      throw io::ConfigError(fmt::format("{}.frames_per_task = {} is less than one update ({} frames per task = "
                                        "env.envs_per_task x optim.n_steps); raise it", name, phase->frames_per_task,
                                        frames_per_update));
  }
  if (r.train.tasks_per_reset < 1) throw io::ConfigError("train.tasks_per_reset must be at least 1");
  if (!r.transfer_setup.posteriors_from_priors && r.transfer_setup.mode != TransferMode::Soft)
    throw io::ConfigError("transfer.posteriors = \"fresh\" needs transfer.mode = \"soft\": hard options keep the "
                          "priors as their posteriors");
  if (const MethodInfo& m = method_info(r.algo); m.check) m.check(c, r);  // add_keys and check may be empty
  // Family settings are validated by the family itself; report them as config errors.
  std::unique_ptr<envs::TaskFamily> family;
  try {
    family = envs::make_family(r.env.family, r.env.family_settings);
  } catch (const std::invalid_argument& e) {
    throw io::ConfigError(e.what());
  }
  r.env.family_settings.time_limit = family->spec().time_limit;  // 0 resolved to the family's own
  check_continuous_keys(r, *family);
  const ModelSettings defaults;
  if (r.model.initial_log_std != defaults.initial_log_std && !family->spec().continuous())
    throw io::ConfigError(fmt::format("model.initial_log_std applies to continuous families only (env.family = "
                                      "\"{}\" has discrete actions); remove it", r.env.family));
  if (family->spec().continuous() && !r.transfer_setup.posteriors_from_priors)
    throw io::ConfigError(fmt::format("transfer.posteriors = \"fresh\" is implemented for the discrete families only; "
                                      "env.family = \"{}\" takes float actions: remove it", r.env.family));
  // The MuJoCo families: only methods whose policies return float actions train them.
  if (family->spec().continuous() && !method_info(r.algo).continuous) {
    std::string which;
    for (const MethodInfo& m : methods())
      if (m.continuous) which += (which.empty() ? "" : ", ") + m.name;
    throw io::ConfigError(fmt::format("algo = \"{}\" picks discrete actions and env.family = \"{}\" takes {} floats "
                                      "per step; the methods that train continuous actions so far: {}",
                                      r.algo, r.env.family, family->spec().action_dim, which));
  }
  return r;
}

}  // namespace msol::train
