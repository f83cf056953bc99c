// The Gloo process group, its TCPStore rendezvous from the environment, and the learner's collectives.
#include "dist/distributed.h"

#include <fmt/format.h>
#include <torch/csrc/distributed/c10d/PrefixStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <thread>
#include <nlohmann/json.hpp>

namespace msol::train {
namespace {

int parse_int(const char* name, const char* value, int lo, int hi) {
  char* end = nullptr;
  const long v = std::strtol(value, &end, 10);
  if (!*value || *end || v < lo || v > hi)
    throw std::invalid_argument(fmt::format("{}={}: not an integer in {}..{}; set it to one", name, value, lo, hi));
  return int(v);
}

// The one line of an exception: c10's carry a backtrace after the first line.
std::string first_line(const std::exception& e) {
  std::string s = e.what();
  if (const auto* c = dynamic_cast<const c10::Error*>(&e)) s = c->what_without_backtrace();
  const size_t nl = s.find('\n');
  return nl == std::string::npos ? s : s.substr(0, nl);
}

std::chrono::milliseconds millis(double seconds) { return std::chrono::milliseconds(int64_t(seconds * 1000.0)); }

}  // namespace

std::string first_slurm_host(const std::string& nodelist) {
  // The first entry ends at a comma outside brackets; a bracket holds ranges of which the first start counts.
  const size_t bracket = nodelist.find('[');
  const size_t comma = nodelist.find(',');
  if (bracket == std::string::npos || (comma != std::string::npos && comma < bracket))
    return nodelist.substr(0, comma);
  const std::string prefix = nodelist.substr(0, bracket);
  const size_t end = nodelist.find_first_of("-,]", bracket + 1);
  return prefix + nodelist.substr(bracket + 1, end == std::string::npos ? std::string::npos : end - bracket - 1);
}

std::optional<DistributedSetup> distributed_setup_from_env(const std::function<const char*(const char*)>& env_fn) {
  const auto env = [&env_fn](const char* name) -> const char* {
    const char* v = env_fn ? env_fn(name) : std::getenv(name);
    return v && *v ? v : nullptr;
  };
  DistributedSetup s;
  if (const char* t = env("MSOL_DIST_TIMEOUT")) s.timeout_seconds = parse_int("MSOL_DIST_TIMEOUT", t, 1, 86400);
  const char* world = env("WORLD_SIZE");
  // Only a step counts its tasks: a batch script of --ntasks=4 has SLURM_NTASKS=4 too, but runs one process.
  const char* slurm_tasks = env("SLURM_STEP_NUM_TASKS");
  if (world) {
    s.world = parse_int("WORLD_SIZE", world, 1, 4096);
    const char* rank = env("RANK");
    if (!rank) throw std::invalid_argument(fmt::format("WORLD_SIZE={} but RANK is not set; set RANK=0..{} in each process",
                                                       s.world, s.world - 1));
    s.rank = parse_int("RANK", rank, 0, 4095);
    if (s.rank >= s.world)
      throw std::invalid_argument(fmt::format("RANK={} is not below WORLD_SIZE={}; ranks are 0..{}", s.rank, s.world,
                                              s.world - 1));
    if (s.world == 1) return std::nullopt;
    const char* addr = env("MASTER_ADDR");
    const char* port = env("MASTER_PORT");
    if (!addr || !port)
      throw std::invalid_argument(fmt::format("WORLD_SIZE={}: {} is not set; set MASTER_ADDR and MASTER_PORT to the host "
                                              "and a free port of rank 0 (e.g. MASTER_ADDR=127.0.0.1 MASTER_PORT=29500)",
                                              s.world, addr ? "MASTER_PORT" : "MASTER_ADDR"));
    s.master_addr = addr;
    s.master_port = parse_int("MASTER_PORT", port, 1, 65535);
    return s;
  }
  if (!slurm_tasks || !env("SLURM_PROCID")) return std::nullopt;
  s.world = parse_int("SLURM_STEP_NUM_TASKS", slurm_tasks, 1, 4096);
  if (s.world == 1) return std::nullopt;
  s.rank = parse_int("SLURM_PROCID", env("SLURM_PROCID"), 0, s.world - 1);
  const char* nodes = env("SLURM_STEP_NODELIST") ? env("SLURM_STEP_NODELIST") : env("SLURM_NODELIST");
  if (env("MASTER_ADDR")) s.master_addr = env("MASTER_ADDR");
  else if (nodes) s.master_addr = first_slurm_host(nodes);
  else throw std::invalid_argument("a Slurm step of several tasks without SLURM_NODELIST: set MASTER_ADDR to the host of rank 0");
  if (env("MASTER_PORT")) {
    s.master_port = parse_int("MASTER_PORT", env("MASTER_PORT"), 1, 65535);
  } else {
    const char* job = env("SLURM_JOB_ID");
    if (!job) throw std::invalid_argument("a Slurm step of several tasks without SLURM_JOB_ID: set MASTER_PORT to a free port");
    // One port per job and step, above the usual ones: two steps of one allocation at once do not collide.
    const char* step = env("SLURM_STEP_ID");
    const unsigned long step_id = step ? std::strtoul(step, nullptr, 10) : 0;
    s.master_port = 20000 + int((std::strtoul(job, nullptr, 10) + 7919 * step_id) % 40000);
  }
  return s;
}

TaskRange split_tasks(int tasks, int rank, int world) {
  const int base = tasks / world, extra = tasks % world;
  return {rank * base + std::min(rank, extra), base + (rank < extra ? 1 : 0), tasks};
}

struct ProcessGroup::Impl {
  c10::intrusive_ptr<c10d::Store> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
};

ProcessGroup::ProcessGroup(const DistributedSetup& setup) : setup_(setup), impl_(std::make_unique<Impl>()) {
  const auto t0 = std::chrono::steady_clock::now();
  try {
    c10d::TCPStoreOptions o;
    o.port = uint16_t(setup.master_port);
    // Under torchrun its agent already serves the store on MASTER_PORT: every rank is then a client.
    const char* agent = std::getenv("TORCHELASTIC_USE_AGENT_STORE");
    const bool agent_store = agent && std::string(agent) == "True";
    o.isServer = setup.rank == 0 && !agent_store;
    if (!agent_store) o.numWorkers = size_t(setup.world);
    o.waitWorkers = !agent_store;
    o.timeout = millis(setup.timeout_seconds);
    impl_->store = c10::make_intrusive<c10d::TCPStore>(setup.master_addr, o);
    // torchrun's agent serves one store for every restart of its workers: this attempt's keys go apart from an
    // earlier attempt's, which it must not read as its own.
    if (agent_store) {
      const char* attempt = std::getenv("TORCHELASTIC_RESTART_COUNT");
      impl_->store = c10::make_intrusive<c10d::PrefixStore>(fmt::format("msol/attempt{}", attempt ? attempt : "0"),
                                                            impl_->store);
    }
    auto options = c10d::ProcessGroupGloo::Options::create(millis(setup.timeout_seconds));
    const char* iface = std::getenv("GLOO_SOCKET_IFNAME");
    const bool loopback = setup.master_addr.rfind("127.", 0) == 0 || setup.master_addr == "localhost";
    options->devices.push_back(iface && *iface ? c10d::ProcessGroupGloo::createDeviceForInterface(iface)
                               : loopback      ? c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1")
                                               : c10d::ProcessGroupGloo::createDefaultDevice());
    options->threads = 1;
    impl_->group = c10::make_intrusive<c10d::ProcessGroupGloo>(impl_->store, setup.rank, setup.world, options);
  } catch (const std::exception& e) {
    const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    throw DistributedError(fmt::format(
        "rank {} of {}: no rendezvous at {}:{} after {:.0f} s: {}; start all {} ranks with the same MASTER_ADDR and a "
        "free MASTER_PORT (MSOL_DIST_TIMEOUT = {:.0f} s sets the wait)",
        setup.rank, setup.world, setup.master_addr, setup.master_port, waited, first_line(e), setup.world,
        setup.timeout_seconds));
  }
}

ProcessGroup::~ProcessGroup() = default;

namespace {
constexpr const char* kFailureKey = "msol/abandoned/why";
constexpr const char* kReadKey = "msol/abandoned/read";      // ranks that have read why
constexpr const char* kStoppedKey = "msol/abandoned/ranks";  // ranks that abandoned themselves
}  // namespace

std::string ProcessGroup::peer_failure() const {
  try {
    if (!impl_->store || !impl_->store->check({kFailureKey})) return {};
    const std::vector<uint8_t> v = impl_->store->get(kFailureKey);
    impl_->store->add(kReadKey, 1);
    return std::string(v.begin(), v.end());
  } catch (const std::exception&) {
    return {};  // the store is gone with its rank: a lost peer
  }
}

void ProcessGroup::abandon(const std::string& why) noexcept {
  try {
    const std::string line = fmt::format("rank {} stopped: {}", setup_.rank, why);
    impl_->store->set(kFailureKey, std::vector<uint8_t>(line.begin(), line.end()));
    const int64_t stopped = impl_->store->add(kStoppedKey, 1);
    impl_->group.reset();  // closes the pairs: the others' collectives fail now instead of at their timeout
    const auto end = std::chrono::steady_clock::now() + millis(setup_.timeout_seconds);
    while (stopped > 0 && impl_->store->add(kReadKey, 0) + impl_->store->add(kStoppedKey, 0) < setup_.world &&
           std::chrono::steady_clock::now() < end)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
  } catch (const std::exception&) {  // the store's rank is gone too: nothing to tell
  }
}

void ProcessGroup::fail(const std::string& what, const std::exception& e) const {
  if (const std::string why = peer_failure(); !why.empty())
    throw DistributedError(fmt::format("rank {} of {}: {} failed because {}", setup_.rank, setup_.world, what, why));
  throw DistributedError(fmt::format(
      "rank {} of {}: {} failed: {}; another rank has stopped, died or hung (see its output, timeout {:.0f} s); stop "
      "every rank and continue the run with: msol train --resume RUN_DIR",
      setup_.rank, setup_.world, what, first_line(e), setup_.timeout_seconds));
}

void ProcessGroup::all_reduce(torch::Tensor& t, const char* what) const {
  std::vector<at::Tensor> tensors = {t};
  try {
    impl_->group->allreduce(tensors)->wait();
  } catch (const std::exception& e) {
    fail(fmt::format("the sum of {} over the ranks", what), e);
  }
}

std::vector<std::string> ProcessGroup::all_gather(const std::string& key, const std::string& mine) const {
  std::vector<std::string> all;
  const int64_t seq = gathers_++;
  try {
    impl_->store->set(fmt::format("{}/{}/{}", key, seq, setup_.rank), std::vector<uint8_t>(mine.begin(), mine.end()));
    for (int r = 0; r < setup_.world; ++r) {
      const std::vector<uint8_t> v = impl_->store->get(fmt::format("{}/{}/{}", key, seq, r));
      all.emplace_back(v.begin(), v.end());
    }
    // Rank 0 serves the store: it returns once every rank has read, so that it may exit on what it read.
    const std::string read = fmt::format("{}/{}/read", key, seq);
    impl_->store->add(read, 1);
    const auto end = std::chrono::steady_clock::now() + millis(setup_.timeout_seconds);
    while (setup_.rank == 0 && impl_->store->add(read, 0) < setup_.world && std::chrono::steady_clock::now() < end)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
  } catch (const std::exception& e) {
    fail(fmt::format("gathering {}", key), e);
  }
  return all;
}

std::vector<std::string> ProcessGroup::gather(const std::string& key, const std::string& mine) const {
  std::vector<std::string> all;
  const int64_t seq = gathers_++;
  try {
    if (setup_.rank != 0) {
      impl_->store->set(fmt::format("{}/{}/{}", key, seq, setup_.rank), std::vector<uint8_t>(mine.begin(), mine.end()));
      return all;
    }
    all.push_back(mine);
    for (int r = 1; r < setup_.world; ++r) {
      const std::string k = fmt::format("{}/{}/{}", key, seq, r);
      const std::vector<uint8_t> v = impl_->store->get(k);
      all.emplace_back(v.begin(), v.end());
      impl_->store->deleteKey(k);
    }
  } catch (const std::exception& e) {
    fail(fmt::format("gathering {}", key), e);
  }
  return all;
}

namespace {

// A 6-bit fold of every parameter's bits (order-free: an XOR of 64-bit words), equal on ranks with equal parameters.
int parameter_fold(const std::vector<torch::Tensor>& params) {
  uint64_t x = 0;
  for (const auto& p : params) {
    const torch::Tensor c = p.detach().contiguous();
    const auto* bytes = static_cast<const uint8_t*>(c.data_ptr());
    const size_t n = size_t(c.numel()) * c.element_size();
    size_t i = 0;
    for (; i + 8 <= n; i += 8) {
      uint64_t w;
      std::memcpy(&w, bytes + i, 8);
      x ^= w;
    }
    for (; i < n; ++i) x ^= uint64_t(bytes[i]) << (8 * (i % 8));
  }
  x ^= x >> 33;
  x *= 0xff51afd7ed558ccdULL;
  x ^= x >> 33;
  return int(x & 63);
}

}  // namespace

void all_reduce_gradients(const ProcessGroup& group, const std::vector<torch::Tensor>& params, double share) {
  torch::NoGradGuard no_grad;
  // Gradients are released, not zeroed, before each backward pass: a parameter this rank's rows did not reach
  // has none. Every rank must send the same layout, and one process would have had the other ranks' gradient;
  // a parameter that no rank's rows reached gets none back (one process would have had none to step with).
  std::vector<torch::Tensor> grads;
  std::vector<float> produced;  // per parameter sent: 1 where this rank's rows reached it
  for (const auto& p : params) {
    const bool mine = p.grad().defined();
    if (!mine && !p.requires_grad()) continue;
    if (!mine) p.mutable_grad() = torch::zeros_like(p);
    grads.push_back(p.grad().reshape({-1}));
    produced.push_back(mine ? 1.0f : 0.0f);
  }
  if (grads.empty()) return;
  const float check = float(parameter_fold(params));
  const int64_t extra = int64_t(produced.size()) + 2;
  grads.push_back(torch::tensor(produced));
  grads.push_back(torch::tensor({check, check * check}));
  torch::Tensor flat = torch::cat(grads);
  flat.narrow(0, 0, flat.numel() - extra).mul_(share);
  group.all_reduce(flat, "the gradients");
  const float* sums = flat.data_ptr<float>() + flat.numel() - 2;
  // Equal values, and only equal ones, have world x (sum of squares) = (sum)^2; exact in float32 (< 2^24).
  if (double(group.world()) * double(sums[1]) != double(sums[0]) * double(sums[0]))
    throw DistributedError(fmt::format("rank {} of {}: the ranks' parameters differ (checked with each gradient sum): "
                                       "they have diverged (different machines' arithmetic, or a rank resumed from "
                                       "another checkpoint); continue the run in one process, or from a checkpoint "
                                       "on identical machines", group.rank(), group.world()));
  const float* reached = flat.data_ptr<float>() + flat.numel() - extra;
  int64_t at = 0;
  size_t k = 0;
  for (const auto& p : params) {
    if (!p.grad().defined()) continue;
    const int64_t n = p.grad().numel();
    if (reached[k++] > 0.0f) p.mutable_grad().copy_(flat.narrow(0, at, n).view_as(p.grad()));
    else p.mutable_grad().reset();
    at += n;
  }
}

std::vector<envs::TaskEpisodeStats> reduce_task_stats(const ProcessGroup& group,
                                                      const std::vector<envs::TaskEpisodeStats>& mine,
                                                      const TaskRange& tasks) {
  torch::Tensor buf = torch::zeros({tasks.total, 3}, torch::kFloat64);
  auto* v = buf.data_ptr<double>();
  for (int k = 0; k < tasks.count; ++k) {
    const envs::TaskEpisodeStats& s = mine[size_t(k)];
    double* row = v + 3 * (tasks.first + k);
    row[0] = double(s.episodes);
    row[1] = s.return_sum;
    row[2] = s.length_sum;
  }
  group.all_reduce(buf, "the episode statistics");
  std::vector<envs::TaskEpisodeStats> all(size_t(tasks.total));
  for (int t = 0; t < tasks.total; ++t) all[size_t(t)] = {int64_t(v[3 * t]), v[3 * t + 1], v[3 * t + 2]};
  return all;
}

namespace {

nlohmann::json engine_json(const envs::VecEnv::State& s, const std::vector<int64_t>& per_env) {
  nlohmann::json stats = nlohmann::json::array();
  for (const auto& t : s.stats) stats.push_back({t.episodes, t.return_sum, t.length_sum});
  return {{"env_states", s.env_states}, {"rngs", s.rngs},           {"running_return", s.running_return},
          {"last_return", s.last_return}, {"stats", stats},         {"episode_start", s.episode_start},
          {"per_env", per_env}};
}

// Appends one rank's part. NaN survives CBOR (JSON text would not carry it).
void append_engine(GatheredEngine& all, const nlohmann::json& j) {
  auto append = [](auto& to, const nlohmann::json& from) {
    for (const auto& x : from) to.push_back(x.get<typename std::decay_t<decltype(to)>::value_type>());
  };
  envs::VecEnv::State& s = all.state;
  append(s.env_states, j.at("env_states"));
  append(s.rngs, j.at("rngs"));
  append(s.running_return, j.at("running_return"));
  append(s.last_return, j.at("last_return"));
  for (const auto& t : j.at("stats")) s.stats.push_back({t.at(0).get<int64_t>(), t.at(1).get<double>(), t.at(2).get<double>()});
  append(s.episode_start, j.at("episode_start"));
  append(all.per_env, j.at("per_env"));
}

}  // namespace

GatheredEngine gather_engine(const ProcessGroup& group, const envs::VecEnv::State& mine,
                             const std::vector<int64_t>& per_env) {
  const std::vector<uint8_t> bytes = nlohmann::json::to_cbor(engine_json(mine, per_env));
  GatheredEngine all;
  for (const std::string& part : group.gather("the engine states", std::string(bytes.begin(), bytes.end())))
    append_engine(all, nlohmann::json::from_cbor(part));
  return all;
}

envs::VecEnv::State slice_engine(const envs::VecEnv::State& all, const TaskRange& tasks, int envs_per_task) {
  const size_t first = size_t(tasks.first) * size_t(envs_per_task), n = size_t(tasks.count) * size_t(envs_per_task);
  if (all.env_states.size() != size_t(tasks.total) * size_t(envs_per_task) || all.stats.size() != size_t(tasks.total))
    throw std::invalid_argument(fmt::format("engine state is for {} envs of {} tasks, this run has {} tasks of {} envs",
                                            all.env_states.size(), all.stats.size(), tasks.total, envs_per_task));
  auto part = [first, n](const auto& v) { return std::decay_t<decltype(v)>(v.begin() + int64_t(first), v.begin() + int64_t(first + n)); };
  envs::VecEnv::State s;
  s.env_states = part(all.env_states);
  s.rngs = part(all.rngs);
  s.running_return = part(all.running_return);
  s.last_return = part(all.last_return);
  s.episode_start = part(all.episode_start);
  s.stats.assign(all.stats.begin() + tasks.first, all.stats.begin() + tasks.first + tasks.count);
  return s;
}

}  // namespace msol::train
