// Measurements of `msol bench`: the analytic FLOP count of the training loop (convention in bench.h), the GEMM
// rate of its shapes, engine throughput, training frames/s of the paper configurations, peak memory.
#include "train/bench.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <random>
#include <stdexcept>

#include "envs/task_family.h"
#include "envs/vec_env.h"
#include "io/config.h"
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

// EncoderImpl::forward on `rows` rows.
void add_encoder(GemmList& g, const std::string& where, const models::PolicyConfig& p, int64_t rows, int64_t count,
                 Pass pass) {
  // One-hot observations: the first layer is an embedding-row look-up and sum, no matmul (0 FLOPs counted).
  if (p.obs_active == 0) g.linear(where + " encoder.first", rows, p.obs_dim, p.hidden, count, pass, false);
  if (p.hidden2 > 0) g.linear(where + " encoder.second", rows, p.hidden, p.hidden2, count, pass);
  const int64_t state_dim = p.hidden2 > 0 ? p.hidden2 : p.hidden;
  g.linear(where + " encoder.last_state", rows, state_dim, p.features, count, pass);
  g.linear(where + " encoder.option_part", p.num_options + 1, p.option_embed, p.features, count, pass);
}

// Timing loop over preallocated operands of a product list.
struct GemmOperands {
  torch::Tensor a, b, out;
  int64_t count;
};

GemmOperands make_operands(const Gemm& g) {
  auto operand = [&](int64_t rows, int64_t cols, bool transposed) {
    torch::Tensor t =
        transposed ? torch::rand({g.batch, cols, rows}).transpose(1, 2) : torch::rand({g.batch, rows, cols});
    return g.batch == 1 ? t.select(0, 0) : t;
  };
  GemmOperands o{operand(g.m, g.k, g.trans_a), operand(g.k, g.n, g.trans_b), torch::Tensor(), g.per_update};
  o.out = g.batch == 1 ? torch::empty({g.m, g.n}) : torch::empty({g.batch, g.m, g.n});
  return o;
}

void run_mix(std::vector<GemmOperands>& mix) {
  for (auto& o : mix)
    for (int64_t i = 0; i < o.count; ++i) {
      if (o.out.dim() == 2)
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

// What one configuration's measurement runs (updates), by name.
struct BenchConfigSpec {
  const char* name;
  const char* family;  // the engine measured for it under --only
  int64_t updates;     // measured updates at full size (per config: roughly equal wall time)
};

constexpr BenchConfigSpec kBenchConfigs[] = {
    {"taxi-msol", "taxi", 300},
    {"taxi-directional-msol", "taxi-directional", 300},
    {"moving-bandits-msol", "moving-bandits", 1000},
    {"taxi-distral", "taxi", 300},
};
constexpr int64_t kWarmupUpdates = 20, kQuickWarmupUpdates = 2, kQuickUpdates = 10;
constexpr int64_t kEnvSteps = 100000, kQuickEnvSteps = 2000;
constexpr double kGemmSeconds = 1.0, kQuickGemmSeconds = 0.02;

// Engine layout of the paper: 3 envs per task (12 Taxi tasks, 10 Moving Bandits tasks).
constexpr int kEnvsPerTask = 3;

ConfigBench bench_config(const BenchConfigSpec& spec, const BenchOptions& options) {
  const std::filesystem::path file = std::filesystem::path(options.configs_dir) / (std::string(spec.name) + ".toml");
  io::Config config(run_config_schema());
  config.merge_file(file.string());
  config.set_value("threads", int64_t(options.threads));  // the trainer pins its own threads from the config
  const RunConfig rc = resolve_run_config(config);
  const TrainingShape shape = training_shape(rc);

  ConfigBench c;
  c.name = spec.name;
  c.warmup_updates = options.quick ? kQuickWarmupUpdates : kWarmupUpdates;
  c.updates = options.updates > 0 ? options.updates : options.quick ? kQuickUpdates : spec.updates;
  c.frames_per_update = int64_t(shape.envs) * shape.n_steps;
  c.flops_per_frame = flops_per_frame(shape);
  if (options.on_progress) options.on_progress(fmt::format("{}: training loop ({} updates)", spec.name, c.updates));
  c.train_fps = measure_training_fps(config, c.warmup_updates, c.updates);
  if (options.on_progress) options.on_progress(fmt::format("{}: matrix products", spec.name));
  c.gemm = measure_gemm_rate(training_gemms(shape), options.quick ? kQuickGemmSeconds : kGemmSeconds);
  c.flop_efficiency = c.flops_per_frame * c.train_fps / std::max(c.gemm.gflops() * 1e9, 1e-9);
  return c;
}

}  // namespace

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
  add_encoder(g, "rollout", p, envs, steps, Pass::Inference);
  if (s.hierarchical) {
    g.heads("rollout termination", tasks, envs, f, 2, steps, Pass::Inference);
    g.heads("rollout master", tasks, envs, f, p.num_options, steps, Pass::Inference);
  }
  g.heads("rollout intra_option", tasks, envs, f, p.num_actions, steps, Pass::Inference);
  g.linear("rollout prior_action", envs, f, p.num_actions, steps, Pass::Inference);

  // Bootstrap V(s_{t+k}, z_{t+k-1}), once per update.
  add_encoder(g, "bootstrap", p, envs, 1, Pass::Inference);
  g.heads("bootstrap value", tasks, envs, f, 1, 1, Pass::Inference);

  // The loss over the whole rollout, forward and backward (algos/msol.cpp msol_loss with learn_priors).
  add_encoder(g, "update", p, rows, 1, Pass::Trained);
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

double measure_env_steps_per_s(const std::string& family_name, int envs_per_task, int64_t warmup_steps, int64_t steps) {
  const auto family = envs::make_family(family_name);
  envs::VecEnv engine(*family, envs::Phase::Train, envs_per_task, 1);
  engine.reset();
  const size_t n = size_t(engine.num_envs());
  const std::vector<int64_t> actions = random_actions(n * size_t(kActionBatches), engine.spec().num_actions);
  int64_t batch = 0;
  double reward_sum = 0.0;  // read the results, so that nothing is skipped
  auto step = [&] {
    engine.step(actions.data() + size_t(batch) * n);
    reward_sum += double(engine.rewards()[0]);
    if (++batch == kActionBatches) batch = 0;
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
  for (const auto& c : kBenchConfigs) out.emplace_back(c.name);
  return out;
}

std::vector<std::string> bench_family_names() { return envs::family_names(); }

BenchReport run_bench(const BenchOptions& options) {
  std::vector<const BenchConfigSpec*> configs;
  for (const auto& c : kBenchConfigs)
    if (options.only.empty() || options.only == c.name) configs.push_back(&c);
  if (configs.empty())
    throw std::invalid_argument(fmt::format("bench: unknown configuration '{}'; known: {}", options.only,
                                            fmt::join(bench_config_names(), ", ")));
  pin_threads(options.threads);

  BenchReport report;
  report.threads = options.threads;
  report.quick = options.quick;
  const std::vector<std::string> families =
      options.only.empty() ? bench_family_names() : std::vector<std::string>{configs.front()->family};
  const int64_t env_steps = options.quick ? kQuickEnvSteps : kEnvSteps;
  for (const std::string& family : families) {
    if (options.on_progress) options.on_progress(fmt::format("{}: engine ({} steps)", family, env_steps));
    EnvBench e;
    e.family = family;
    e.envs = kEnvsPerTask * int(envs::make_family(family)->tasks(envs::Phase::Train).size());
    e.steps = env_steps;
    e.steps_per_s = measure_env_steps_per_s(family, kEnvsPerTask, env_steps / 10, env_steps);
    report.envs.push_back(e);
  }
  for (const BenchConfigSpec* spec : configs) {
    report.configs.push_back(bench_config(*spec, options));
    report.gemm.flops += report.configs.back().gemm.flops;
    report.gemm.seconds += report.configs.back().gemm.seconds;
  }
  report.peak_rss_mb = peak_rss_mb();
  return report;
}

}  // namespace msol::train
