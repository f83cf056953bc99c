// The replay of a trained run: its config and checkpoint read back, the watched task's environment (seeded as
// `msol play` seeds it), and the hierarchical policy's decisions on it. The per-task heads take one row per task,
// so every row of the batch holds the watched observation and the watched task's row is used. A continuous
// family's run replays its Gaussian options (msol, distral: algos::decide_gaussian) or actor-critic (flat).
#include "inspect/replay.h"

#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <optional>

#include "algos/gaussian_msol.h"
#include "algos/msol_act.h"
#include "envs/task_family.h"
#include "models/gaussian.h"
#include "io/checkpoint_file.h"
#include "io/config.h"
#include "methods/gaussian_flat_method.h"
#include "methods/gaussian_msol_method.h"
#include "methods/msol_method.h"
#include "train/obs.h"
#include "train/run_config.h"

namespace msol::train {
namespace fs = std::filesystem;
namespace {

constexpr uint64_t kSampleStream = 301;  // the sampler's stream, apart from the environment's (0, as `msol play`)

// The phase's final checkpoint, or its newest periodic one when the phase did not finish.
std::string phase_checkpoint(const fs::path& run, const std::string& phase) {
  const fs::path dir = run / "checkpoints";
  const std::string prefix = phase == "train" ? "train" : "transfer";
  if (fs::exists(dir / (prefix + "-final.ckpt"))) return (dir / (prefix + "-final.ckpt")).string();
  const std::vector<std::string> periodic = fs::is_directory(dir) ? io::list_checkpoints(dir.string(), prefix)
                                                                  : std::vector<std::string>{};
  return periodic.empty() ? std::string() : periodic.back();
}

// What a run's checkpoints folder holds, for a message: its files, or that there are none.
std::string what_exists(const fs::path& run) {
  const fs::path dir = run / "checkpoints";
  std::vector<std::string> names;
  if (fs::is_directory(dir))
    for (const auto& e : fs::directory_iterator(dir))
      if (e.path().extension() == ".ckpt") names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  if (names.empty()) return "it has no checkpoint at all yet (stopped before its first one?)";
  const bool other = std::any_of(names.begin(), names.end(), [](const std::string& n) { return n.rfind("train", 0) == 0; });
  return fmt::format("checkpoints/ holds {}{}", fmt::join(names, ", "),
                     other ? " (--phase train watches the training phase)" : " (--phase test watches the transfer)");
}

}  // namespace

struct Replay::Impl {
  std::string algo, family_name, task, phase, checkpoint;
  std::unique_ptr<envs::TaskFamily> family;
  std::unique_ptr<envs::Env> env;
  envs::Rng rng;
  MsolCheckpoint policy;                                      // discrete actions
  std::shared_ptr<models::GaussianOptionPolicy> gaussian_options;  // continuous: msol, distral
  std::shared_ptr<models::GaussianActorCritic> gaussian_flat;      // continuous: flat
  std::optional<models::ActionBounds> bounds;
  algos::ActOptions act;
  at::Generator gen;
  std::vector<std::string> action_names;
  int watched = 0;  // the task's index, its row in the batch
  int tasks = 1;
  int t = 0;        // steps of the current episode; 0 at its start
  double return_so_far = 0.0;
  int64_t option = 0;  // the active option after the last step
  bool ended = false;  // the last step ended the episode: the next step resets first

  bool continuous() const { return bounds.has_value(); }
  // The step's outcome, the episode's counters and what the env shows after it.
  ReplayStep finish(ReplayStep s, const envs::StepOutcome& out) {
    s.t = ++t;
    s.reward = double(out.reward);
    return_so_far += s.reward;
    s.return_so_far = return_so_far;
    s.terminated = out.terminated;
    s.truncated = out.truncated;
    ended = out.terminated || out.truncated;
    s.frame = env->render();
    s.state = env->readable_state();
    return s;
  }
  // The continuous policy's action for the watched row, and the option decision (flat: option 0, chosen at the
  // episode's first step).
  ReplayStep continuous_decision(bool first) {
    const envs::EnvSpec& es = env->spec();
    torch::Tensor x = torch::zeros({es.obs_dim});
    env->write_obs(x.data_ptr<float>());
    const torch::Tensor obs = x.unsqueeze(0).expand({tasks, es.obs_dim}).contiguous();
    const torch::Tensor task_ids = torch::arange(tasks, torch::kInt64);
    ReplayStep s;
    torch::Tensor action;
    if (gaussian_flat) {
      const models::GaussianActorCritic::Out out = gaussian_flat->forward(gaussian_flat->normalize(obs), task_ids, false);
      action = gaussian_flat->act(out.dist, act.greedy, gen).action;
      s.master_chose = first;
    } else {
      const int m = gaussian_options->shape().options;
      const torch::Tensor start = torch::full({tasks}, first ? 1.0f : 0.0f);
      const torch::Tensor z_prev = torch::full({tasks}, first ? int64_t(m) : option, torch::kInt64);
      models::GaussianOptionPass pass(*gaussian_options, obs, task_ids);
      const algos::GaussianDecision d = algos::decide_gaussian(pass, z_prev, start, act, gen);
      action = d.action;
      option = d.z[watched].item<int64_t>();
      s.master_chose = act.hierarchical ? d.b[watched].item<float>() > 0.5f : first;
    }
    s.option = int(option);
    const torch::Tensor a = bounds->to_bounds(action[watched]).contiguous();
    s.force.assign(a.data_ptr<float>(), a.data_ptr<float>() + a.numel());
    return s;
  }

  // The watched observation in every row of a batch of `tasks` rows.
  torch::Tensor batch_obs() const {
    const envs::EnvSpec& es = env->spec();
    if (es.obs_active > 0) {
      torch::Tensor idx = torch::zeros({es.obs_active}, torch::kInt64);
      env->write_obs_index(idx.data_ptr<int64_t>());
      return idx.unsqueeze(0).expand({tasks, es.obs_active}).contiguous();
    }
    torch::Tensor x = torch::zeros({es.obs_dim});
    env->write_obs(x.data_ptr<float>());
    return x.unsqueeze(0).expand({tasks, es.obs_dim}).contiguous();
  }
};

Replay::Replay(const ReplayOptions& o) : impl_(std::make_unique<Impl>()) {
  Impl& r = *impl_;
  const fs::path run(o.run_dir);
  if (!fs::is_directory(run)) throw std::invalid_argument(fmt::format("run directory '{}' does not exist", o.run_dir));
  if (!fs::exists(run / "config.toml"))
    throw std::invalid_argument(fmt::format("'{}' is not a run directory (no config.toml)", o.run_dir));
  io::Config config(run_config_schema());
  config.merge_file((run / "config.toml").string());
  const RunConfig rc = resolve_run_config(config);
  r.algo = config.get_string("algo");
  if (r.algo != "msol" && r.algo != "distral" && r.algo != "flat")
    throw std::invalid_argument(fmt::format("watch supports msol, distral and flat runs; {} is {}", o.run_dir, r.algo));

  if (!o.phase.empty() && o.phase != "train" && o.phase != "test")
    throw std::invalid_argument(fmt::format("--phase '{}' is unknown; use train or test", o.phase));
  r.phase = !o.phase.empty() ? o.phase : !phase_checkpoint(run, "train").empty() ? "train" : "test";
  r.checkpoint = phase_checkpoint(run, r.phase);
  if (r.checkpoint.empty())
    throw std::invalid_argument(fmt::format("run '{}' has no {} checkpoint (checkpoints/{}-final.ckpt, or a periodic "
                                            "one); {}", o.run_dir, r.phase == "train" ? "training" : "transfer",
                                            r.phase == "train" ? "train" : "transfer", what_exists(run)));

  r.family_name = rc.env.family;
  r.family = envs::make_family(rc.env.family, rc.env.family_settings);
  const envs::Phase phase = r.phase == "train" ? envs::Phase::Train : envs::Phase::Test;
  const std::vector<std::string> tasks = r.family->tasks(phase);
  r.task = o.task.empty() ? tasks.front() : o.task;
  const auto it = std::find(tasks.begin(), tasks.end(), r.task);
  if (it == tasks.end())
    throw std::invalid_argument(fmt::format("unknown task '{}' for {} ({} phase); valid tasks: {}", r.task,
                                            r.family_name, r.phase, fmt::join(tasks, ", ")));
  r.watched = int(it - tasks.begin());
  r.tasks = int(tasks.size());

  if (r.family->spec().continuous()) {
    const envs::EnvSpec& es = r.family->spec();
    r.bounds.emplace(es.action_low, es.action_high);
    if (r.algo == "flat") {
      r.gaussian_flat = load_gaussian_flat(rc, *r.family, r.checkpoint);
    } else {
      r.gaussian_options = load_gaussian_options(rc, *r.family, r.checkpoint);
      r.act.fixed_termination_prior = r.phase == "train";
      r.act.termination_alpha = rc.optim.termination_alpha;
    }
    // A transfer checkpoint's heads are the test tasks', a training one's the training tasks' (the phase read).
    const int heads = r.gaussian_flat ? r.gaussian_flat->shape().tasks : r.gaussian_options->shape().tasks;
    if (heads != int(tasks.size()))
      throw std::runtime_error(fmt::format("checkpoint '{}' has heads for {} tasks where the {} phase of {} has {}",
                                           r.checkpoint, heads, r.phase, r.family_name, tasks.size()));
  } else {
    r.policy = load_msol_checkpoint(r.checkpoint);
    if (r.policy.structure.config.num_tasks != int(tasks.size()))
      throw std::runtime_error(fmt::format("checkpoint '{}' has heads for {} tasks where the {} phase of {} has {}",
                                           r.checkpoint, r.policy.structure.config.num_tasks, r.phase, r.family_name,
                                           tasks.size()));
    r.policy.policy->eval();
  }
  r.act.hierarchical = r.algo == "msol";
  r.act.greedy = !o.sampled;
  r.gen = at::make_generator<at::CPUGeneratorImpl>(envs::derive_seed(o.seed, kSampleStream));
  r.action_names = r.family->action_names();
  r.env = r.family->make_env(r.watched, phase);
  r.rng = envs::Rng(envs::derive_seed(o.seed, 0));
  r.env->reset(r.rng);
}

Replay::~Replay() = default;

const std::string& Replay::algo() const { return impl_->algo; }
const std::string& Replay::family() const { return impl_->family_name; }
const std::string& Replay::task() const { return impl_->task; }
const std::string& Replay::phase() const { return impl_->phase; }
const std::string& Replay::checkpoint() const { return impl_->checkpoint; }
int Replay::options() const {
  if (impl_->gaussian_options) return impl_->gaussian_options->shape().options;
  if (impl_->gaussian_flat) return 1;
  return impl_->policy.structure.config.num_options;
}
bool Replay::hierarchical() const { return impl_->act.hierarchical; }
bool Replay::continuous() const { return impl_->continuous(); }
const std::vector<std::string>& Replay::action_names() const { return impl_->action_names; }

std::string Replay::option_label(int option) const {
  const int m = options();
  if (option >= m) return impl_->action_names.at(size_t(option - m));
  return option < 26 ? std::string(1, char('A' + option)) : fmt::format("#{}", option);
}

std::string Replay::frame() const { return impl_->env->render(); }
envs::ReadableState Replay::state() const { return impl_->env->readable_state(); }

ReplayStep Replay::step() {
  Impl& r = *impl_;
  torch::NoGradGuard no_grad;
  if (r.ended) {
    r.env->reset(r.rng);
    r.t = 0;
    r.return_so_far = 0.0;
    r.ended = false;
  }
  const int m = options();
  const bool first = r.t == 0;
  if (r.continuous()) {
    ReplayStep s = r.continuous_decision(first);
    s.terminated_option = s.master_chose && !first;
    const envs::StepOutcome out = r.env->step_continuous(s.force.data(), r.rng);
    return r.finish(s, out);
  }
  const torch::Tensor start = torch::full({r.tasks}, first ? 1.0f : 0.0f);
  const torch::Tensor z_prev = torch::full({r.tasks}, first ? int64_t(m) : r.option, torch::kInt64);
  models::PolicyPass pass(*r.policy.policy, r.batch_obs());
  const algos::Decision d = algos::decide(pass, z_prev, start, r.act, r.gen);
  ReplayStep s;
  s.action = int(d.a[r.watched].item<int64_t>());
  r.option = d.z[r.watched].item<int64_t>();
  s.option = int(r.option);
  s.primitive = s.option >= m;
  // Without hierarchy (Distral, flat) the one option runs the whole episode.
  s.master_chose = r.act.hierarchical ? d.b[r.watched].item<float>() > 0.5f : first;
  s.terminated_option = s.master_chose && !first;
  const envs::StepOutcome out = r.env->step(s.action, r.rng);
  return r.finish(s, out);
}

}  // namespace msol::train
