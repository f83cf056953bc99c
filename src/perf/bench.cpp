// Measurements of `msol bench`: per phase of each paper configuration, repeated timings with the stage
// breakdown, the counted executed FLOPs and the GEMM rate of their shapes; the analytic paper-architecture
// count (convention in bench.h), engine throughput, peak memory.
#include "perf/bench.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <limits>
#include <random>
#include <stdexcept>

#include "envs/task_family.h"
#include "envs/vec_env.h"
#include "io/config.h"
#include "models/gemm.h"
#include "perf/blas_core.h"
#include "perf/flop_counter.h"
#include "train/registry.h"
#include "train/run_loop.h"
#include "train/threads.h"

namespace msol::train {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Whether a product runs without gradients (rollout, bootstrap) or in the update (forward and backward).
enum class Pass { Inference, Trained };

// Collects the products of one update, each with the layouts LibTorch uses for it.
class GemmList {
 public:
  // y = x W^T with W stored [out, in] (nn::Linear, addmm(b, x, W.t())), on `rows` rows, `count` times per update.
  // Backward: dx = dy W (skipped when !input_grad) and dW = dy^T x.
  void linear(const std::string& what, int64_t rows, int64_t in, int64_t out, int64_t count, Pass pass,
              bool input_grad = true) {
    add({what, 1, rows, in, out, false, true, count});
    if (pass == Pass::Inference) return;
    if (input_grad) add({"backward " + what + ".input", 1, rows, out, in, false, false, count});
    add({"backward " + what + ".weight", 1, out, rows, in, true, false, count});
  }
  // Per-task heads: baddbmm of [T, rows/T, in] x [T, in, out] (weight stored [T, in, out]).
  // Backward: dx = dy W^T and dW = x^T dy, batched over tasks.
  void heads(const std::string& what, int64_t tasks, int64_t rows, int64_t in, int64_t out, int64_t count, Pass pass) {
    const int64_t r = rows / tasks;
    add({what, tasks, r, in, out, false, false, count});
    if (pass == Pass::Inference) return;
    add({"backward " + what + ".input", tasks, r, out, in, false, true, count});
    add({"backward " + what + ".weight", tasks, in, r, out, true, false, count});
  }
  std::vector<Gemm> take() { return std::move(gemms_); }

 private:
  void add(Gemm g) { gemms_.push_back(std::move(g)); }
  std::vector<Gemm> gemms_;
};

// EncoderImpl::forward on `rows` rows, `count` times; the option vectors `option_count` times (without autograd
// they are computed once per parameter version: once for a whole rollout and its bootstrap).
void add_encoder(GemmList& g, const std::string& where, const models::PolicyConfig& p, int64_t rows, int64_t count,
                 int64_t option_count, Pass pass) {
  // One-hot observations: the first layer is an embedding-row look-up and sum, no matmul (0 FLOPs counted).
  if (p.obs_active == 0) g.linear(where + " encoder.first", rows, p.obs_dim, p.hidden, count, pass, false);
  if (p.hidden2 > 0) g.linear(where + " encoder.second", rows, p.hidden, p.hidden2, count, pass);
  const int64_t state_dim = p.hidden2 > 0 ? p.hidden2 : p.hidden;
  g.linear(where + " encoder.last_state", rows, state_dim, p.features, count, pass);
  if (option_count > 0)
    g.linear(where + " encoder.option_part", p.num_options + 1, p.option_embed, p.features, option_count, pass);
}

// Timing loop over preallocated operands of a product list.
struct GemmOperands {
  torch::Tensor a, b, out;
  int64_t count;
  bool onednn;
};

GemmOperands make_operands(const Gemm& g) {
  auto operand = [&](int64_t rows, int64_t cols, bool transposed) {
    torch::Tensor t =
        transposed ? torch::rand({g.batch, cols, rows}).transpose(1, 2) : torch::rand({g.batch, rows, cols});
    return g.batch == 1 ? t.select(0, 0) : t;
  };
  GemmOperands o{operand(g.m, g.k, g.trans_a), operand(g.k, g.n, g.trans_b), torch::Tensor(), g.per_update, g.onednn};
  o.out = g.batch == 1 ? torch::empty({g.m, g.n}) : torch::empty({g.batch, g.m, g.n});
  return o;
}

void run_mix(std::vector<GemmOperands>& mix) {
  for (auto& o : mix)
    for (int64_t i = 0; i < o.count; ++i) {
      if (o.out.dim() == 2 && o.onednn)
        models::gemm::mm_out(o.out, o.a, o.b);
      else if (o.out.dim() == 2)
        at::mm_out(o.out, o.a, o.b);
      else
        at::bmm_out(o.out, o.a, o.b);
    }
}

// Random actions, pre-generated so that the timed loop measures the engine only; enough batches that the
// pattern does not repeat with any episode period.
constexpr int64_t kActionBatches = 4099;

std::vector<int64_t> random_actions(size_t count, int num_actions) {
  envs::Rng rng(0x2545f4914f6cdd1dULL);
  std::uniform_int_distribution<int64_t> pick(0, num_actions - 1);
  std::vector<int64_t> out(count);
  for (auto& a : out) a = pick(rng);
  return out;
}

// What `msol bench` measures: every configuration of every method (train/registry.h lists them), each on its own
// family, and under --only that family's engine.
constexpr int kRepeats = 5, kQuickRepeats = 2;
constexpr double kRepeatSeconds = 0.6, kQuickRepeatSeconds = 0.02;
constexpr int64_t kEnvSteps = 100000, kQuickEnvSteps = 2000;
constexpr int64_t kContinuousStepDivisor = 50;
constexpr double kGemmSeconds = 0.5, kQuickGemmSeconds = 0.01;
constexpr int64_t kMaxCountedUpdates = 20;

// Engine layout of the paper: 3 envs per task (12 Taxi tasks, 10 Moving Bandits tasks).
constexpr int kEnvsPerTask = 3;

io::Config load_bench_config(const std::string& dir, const std::string& name, int threads) {
  const std::filesystem::path file = std::filesystem::path(dir) / (name + ".toml");
  io::Config config(run_config_schema());
  config.merge_file(file.string());
  config.set_value("threads", int64_t(threads));  // the learner pins its own threads from the config
  return config;
}

// The paper-architecture count where training_gemms models the loop (A2C MSOL and Distral on discrete actions,
// training), else NaN.
double paper_flops(const RunConfig& rc, const envs::TaskFamily& family, const std::string& phase) {
  if (phase != "train" || rc.ppo.enabled || (rc.algo != "msol" && rc.algo != "distral") || family.spec().continuous())
    return std::numeric_limits<double>::quiet_NaN();
  return flops_per_frame(training_shape(rc));
}

}  // namespace

Spread spread_of(std::vector<double> v) {
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  const double median = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
  return {median, v.front(), v.back()};
}

PhaseBench bench_phase(const io::Config& config, const std::string& name, const std::string& phase, int repeats,
                       double repeat_seconds, double gemm_seconds) {
  MeasuredPhase m(config, phase);
  PhaseBench b;
  b.config = name;
  b.phase = phase;
  b.frames_per_update = m.frames_per_update();
  int64_t u = 0;
  // Warm-up: at least two updates and about two repetitions' time, which also sizes a repetition.
  const double warmup_seconds = std::max(2.0 * repeat_seconds, 0.0);
  const auto t0 = Clock::now();
  do m.learner->update(u++);
  while (u < 2 || seconds_since(t0) < warmup_seconds);
  b.warmup_updates = u;
  const double per_update = seconds_since(t0) / double(u);
  b.updates_per_repeat = std::max<int64_t>(1, int64_t(repeat_seconds / std::max(per_update, 1e-9)));
  // Whole cycles of the phase's work (MLSH: warm-up and joint rollouts), whatever the update they start at.
  const int64_t cycle = std::max<int64_t>(1, m.learner->speed_cycle());
  b.updates_per_repeat = (b.updates_per_repeat + cycle - 1) / cycle * cycle;
  b.repeats = repeats;
  std::vector<double> fps;
  std::array<std::vector<double>, algos::kStageCount> stage_ms;
  for (int r = 0; r < repeats; ++r) {
    std::array<double, algos::kStageCount> seconds{};
    const auto t1 = Clock::now();
    {
      algos::StageClock clock;
      for (int64_t i = 0; i < b.updates_per_repeat; ++i) m.learner->update(u++);
      seconds = clock.seconds();
    }
    fps.push_back(m.fps(b.updates_per_repeat, seconds_since(t1)));
    for (size_t s = 0; s < algos::kStageCount; ++s)
      stage_ms[s].push_back(1e3 * seconds[s] / double(b.updates_per_repeat));
  }
  b.fps = spread_of(fps);
  for (size_t s = 0; s < algos::kStageCount; ++s) b.stage_ms[s] = spread_of(stage_ms[s]).median;

  b.counted_updates = std::min(b.updates_per_repeat, kMaxCountedUpdates);
  std::vector<Gemm> executed;
  double counted_flops = 0.0;
  {
    FlopCounter counter;
    for (int64_t i = 0; i < b.counted_updates; ++i) m.learner->update(u++);
    counted_flops = counter.flops();
    for (const auto& [shape, count] : counter.shapes())
      executed.push_back({"", shape.batch, shape.m, shape.k, shape.n, shape.trans_a, shape.trans_b, count, shape.onednn});
  }
  b.executed_flops_per_frame = counted_flops / double(b.counted_updates * b.frames_per_update);
  b.paper_flops_per_frame = paper_flops(m.rc, *m.family, phase);
  if (!executed.empty()) b.gemm = measure_gemm_rate(executed, gemm_seconds);
  b.flop_efficiency = b.executed_flops_per_frame * b.fps.median / std::max(b.gemm.gflops() * 1e9, 1e-9);
  return b;
}

TrainingShape training_shape(const RunConfig& rc) {
  if (rc.algo != "msol" && rc.algo != "distral")
    throw std::invalid_argument("bench: the FLOP count models the msol and distral training loops only");
  const auto family = envs::make_family(rc.env.family, rc.env.family_settings);
  const envs::EnvSpec& es = family->spec();
  const int tasks = int(family->tasks(envs::Phase::Train).size());
  TrainingShape s;
  s.policy = models::PolicyConfig{es.obs_dim,       es.obs_active,    es.num_actions,         rc.model.options, tasks,
                                  rc.model.hidden,  rc.model.hidden2, rc.model.option_embed, rc.model.features};
  s.hierarchical = rc.algo == "msol";
  s.envs = tasks * rc.env.envs_per_task;
  s.n_steps = rc.optim.n_steps;
  return s;
}

std::vector<Gemm> training_gemms(const TrainingShape& s) {
  const models::PolicyConfig& p = s.policy;
  const int64_t tasks = p.num_tasks, envs = s.envs, steps = s.n_steps, rows = envs * steps, f = p.features;
  GemmList g;

  // Rollout: one PolicyPass per step, no gradients (msol_method.cpp rollout, algos/msol_act.cpp decide).
  add_encoder(g, "rollout", p, envs, steps, 1, Pass::Inference);
  if (s.hierarchical) {
    g.heads("rollout termination", tasks, envs, f, 2, steps, Pass::Inference);
    g.heads("rollout master", tasks, envs, f, p.num_options, steps, Pass::Inference);
  }
  g.heads("rollout intra_option", tasks, envs, f, p.num_actions, steps, Pass::Inference);
  g.linear("rollout prior_action", envs, f, p.num_actions, steps, Pass::Inference);

  // Bootstrap V(s_{t+k}, z_{t+k-1}), once per update.
  add_encoder(g, "bootstrap", p, envs, 1, 0, Pass::Inference);  // the rollout's option vectors
  g.heads("bootstrap value", tasks, envs, f, 1, 1, Pass::Inference);

  // The loss over the whole rollout, forward and backward (algos/msol.cpp msol_loss with learn_priors).
  add_encoder(g, "update", p, rows, 1, 1, Pass::Trained);
  g.heads("update value", tasks, rows, f, 1, 1, Pass::Trained);
  g.heads("update intra_option", tasks, rows, f, p.num_actions, 1, Pass::Trained);
  g.linear("update prior_action", rows, f, p.num_actions, 1, Pass::Trained);
  if (s.hierarchical) {
    g.heads("update master", tasks, rows, f, p.num_options, 1, Pass::Trained);
    g.heads("update termination", tasks, rows, f, 2, 1, Pass::Trained);
    g.linear("update prior_termination", rows, f, 2, 1, Pass::Trained);
  }
  return g.take();
}

double flops_per_frame(const TrainingShape& s) {
  double total = 0.0;
  for (const Gemm& g : training_gemms(s)) total += g.flops() * double(g.per_update);
  return total / (double(s.envs) * double(s.n_steps));
}

GemmRate measure_gemm_rate(const std::vector<Gemm>& gemms, double min_seconds) {
  torch::NoGradGuard no_grad;
  std::vector<GemmOperands> mix;
  double mix_flops = 0.0;
  for (const Gemm& g : gemms) {
    mix.push_back(make_operands(g));
    mix_flops += g.flops() * double(g.per_update);
  }
  run_mix(mix);  // warm-up: first-touch of outputs, BLAS buffers
  int64_t passes = 0;
  const auto t0 = Clock::now();
  double seconds = 0.0;
  do {
    run_mix(mix);
    ++passes;
    seconds = seconds_since(t0);
  } while (seconds < min_seconds || passes < 3);
  return GemmRate{mix_flops * double(passes), seconds};
}

// Continuous families: uniform within each component's bounds, fewer batches (each is n x action_dim floats).
constexpr int64_t kContinuousActionBatches = 257;

std::vector<float> random_continuous_actions(size_t rows, const envs::EnvSpec& spec) {
  envs::Rng rng(0x2545f4914f6cdd1dULL);
  const size_t d = size_t(spec.action_dim);
  std::vector<float> out(rows * d);
  for (size_t i = 0; i < out.size(); ++i)
    out[i] = std::uniform_real_distribution<float>(spec.action_low[i % d], spec.action_high[i % d])(rng);
  return out;
}

double measure_env_steps_per_s(const std::string& family_name, int envs_per_task, int64_t warmup_steps, int64_t steps) {
  const auto family = envs::make_family(family_name);
  envs::VecEnv engine(*family, envs::Phase::Train, envs_per_task, 1);
  engine.reset();
  const size_t n = size_t(engine.num_envs());
  const bool continuous = engine.continuous();
  const int64_t batches = continuous ? kContinuousActionBatches : kActionBatches;
  const std::vector<int64_t> actions =
      continuous ? std::vector<int64_t>() : random_actions(n * size_t(batches), engine.spec().num_actions);
  const std::vector<float> floats =
      continuous ? random_continuous_actions(n * size_t(batches), engine.spec()) : std::vector<float>();
  const size_t d = size_t(engine.spec().action_dim);
  int64_t batch = 0;
  double reward_sum = 0.0;  // read the results, so that nothing is skipped
  auto step = [&] {
    if (continuous)
      engine.step(floats.data() + size_t(batch) * n * d);
    else
      engine.step(actions.data() + size_t(batch) * n);
    reward_sum += double(engine.rewards()[0]);
    if (++batch == batches) batch = 0;
  };
  for (int64_t i = 0; i < warmup_steps; ++i) step();
  const auto t0 = Clock::now();
  for (int64_t i = 0; i < steps; ++i) step();
  const double seconds = seconds_since(t0);
  if (reward_sum != reward_sum) throw std::logic_error("bench: non-finite reward from the engine");
  return double(steps) * double(n) / std::max(seconds, 1e-9);
}

double peak_rss_mb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return double(usage.ru_maxrss) / 1024.0;  // Linux reports KiB
}

std::vector<std::string> bench_config_names() {
  std::vector<std::string> out;
  for (const MethodInfo& m : methods()) out.insert(out.end(), m.configs.begin(), m.configs.end());
  return out;
}

std::vector<std::string> bench_family_names() { return envs::family_names(); }

BenchReport run_bench(const BenchOptions& options) {
  std::vector<std::string> configs;
  for (const std::string& c : bench_config_names())
    if (options.only.empty() || options.only == c) configs.push_back(c);
  if (configs.empty())
    throw std::invalid_argument(fmt::format("bench: unknown configuration '{}'; known: {}", options.only,
                                            fmt::join(bench_config_names(), ", ")));
  if (!options.phase.empty() && options.phase != "train" && options.phase != "transfer")
    throw std::invalid_argument(fmt::format("bench: unknown phase '{}'; known: train, transfer", options.phase));
  pin_threads(options.threads);

  BenchReport report;
  report.threads = options.threads;
  report.blas_core = blas_core();
  report.gemm = models::gemm::backend();
  report.quick = options.quick;
  const std::vector<std::string> families =
      options.only.empty()
          ? bench_family_names()
          : std::vector<std::string>{load_bench_config(options.configs_dir, configs.front(), options.threads)
                                         .get_string("env.family")};
  const int64_t env_steps = options.quick ? kQuickEnvSteps : kEnvSteps;
  for (const std::string& family : families) {
    // A MuJoCo step is a few physics steps of microseconds each: a fiftieth of the steps keeps the time alike.
    const bool continuous = envs::make_family(family)->spec().continuous();
    const int64_t steps = continuous ? std::max<int64_t>(env_steps / kContinuousStepDivisor, 20) : env_steps;
    if (options.on_progress) options.on_progress(fmt::format("{}: engine ({} steps)", family, steps));
    EnvBench e;
    e.family = family;
    e.envs = kEnvsPerTask * int(envs::make_family(family)->tasks(envs::Phase::Train).size());
    e.steps = steps;
    e.steps_per_s = measure_env_steps_per_s(family, kEnvsPerTask, steps / 10, steps);
    report.envs.push_back(e);
  }
  const int repeats = options.repeats > 0 ? options.repeats : options.quick ? kQuickRepeats : kRepeats;
  const double repeat_seconds =
      options.repeat_seconds > 0 ? options.repeat_seconds : options.quick ? kQuickRepeatSeconds : kRepeatSeconds;
  const double gemm_seconds = options.quick ? kQuickGemmSeconds : kGemmSeconds;
  for (const std::string& name : configs) {
    const io::Config config = load_bench_config(options.configs_dir, name, options.threads);
    const RunConfig rc = resolve_run_config(config);
    for (const std::string phase : {"train", "transfer"}) {
      if (!options.phase.empty() && options.phase != phase) continue;
      if (!(phase == "train" ? rc.run_train : rc.run_transfer)) continue;
      if (options.on_progress) options.on_progress(fmt::format("{} {}", name, phase));
      report.phases.push_back(bench_phase(config, name, phase, repeats, repeat_seconds, gemm_seconds));
    }
  }
  report.peak_rss_mb = peak_rss_mb();
  return report;
}

}  // namespace msol::train
