// One run across processes: 2 ranks of the built `msol` on loopback equal one process (metrics, networks,
// evaluations), a killed rank makes the other exit with a message within the timeout, ranks that do not start
// alike stop naming the difference, rank 0's own failure is printed by every rank, a second Ctrl-C ends a rank
// waiting in a collective at once, a run interrupted on both ranks resumes to the uninterrupted result, and bad
// input is refused before any rendezvous.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <iterator>
#include <map>
#include <numeric>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#include <vector>

#include "../common/shell.h"
#include "../common/tiny_networks.h"
#include "../io/temp_dir.h"
#include "dist/distributed.h"
#include "test_support.h"

extern char** environ;

namespace msol {
namespace {

namespace fs = std::filesystem;
using io::testing::TempDir;
using Clock = std::chrono::steady_clock;

// A port nobody listens on now (the kernel's choice for port 0).
int free_port() {
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  ::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a);
  socklen_t len = sizeof a;
  ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(s);
  return ntohs(a.sin_port);
}

// `msol train ARGS` as one process with extra environment variables, output to `log`.
class Process {
 public:
  Process(const std::vector<std::string>& args, const std::map<std::string, std::string>& env, const fs::path& log)
      : log_(log) {
    std::vector<std::string> argv_s = {MSOL_BINARY, "train"};
    argv_s.insert(argv_s.end(), args.begin(), args.end());
    std::vector<std::string> env_s;
    for (char** e = environ; *e; ++e) {
      const std::string kv = *e;
      if (!env.count(kv.substr(0, kv.find('=')))) env_s.push_back(kv);
    }
    for (const auto& [k, v] : env) env_s.push_back(k + "=" + v);
    std::vector<char*> argv, envp;
    for (auto& a : argv_s) argv.push_back(a.data());
    for (auto& e : env_s) envp.push_back(e.data());
    argv.push_back(nullptr);
    envp.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    if (posix_spawn(&pid_, argv[0], &fa, nullptr, argv.data(), envp.data()) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&fa);
  }
  ~Process() {
    if (pid_ > 0 && !status_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  void signal(int sig) const { ::kill(pid_, sig); }
  // The exit status (128 + signal when killed), or nullopt if still running after `seconds`.
  std::optional<int> wait(double seconds) {
    const auto end = Clock::now() + std::chrono::duration<double>(seconds);
    while (!status_) {
      int st = 0;
      if (::waitpid(pid_, &st, WNOHANG) == pid_) {
        status_ = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
        break;
      }
      if (Clock::now() > end) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return status_;
  }
  std::string output() const {
    std::ifstream f(log_);
    return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
  }

 private:
  fs::path log_;
  pid_t pid_ = -1;
  std::optional<int> status_;
};

// Tiny Taxi MSOL: 12 tasks, small networks, both phases, task resets, periodic evaluations and checkpoints. A
// rank's evaluation has more envs (4 per task) than its training rows from the first env of its tasks onwards.
fs::path write_tiny_config(const fs::path& dir, int train_frames = 600, const std::string& base = "taxi-msol") {
  const fs::path p = dir / (base + "-tiny.toml");
  std::ofstream(p) << "base = \"" << MSOL_SOURCE_DIR << "/configs/" << base << ".toml\"\n"
                   << msol::testing::kTinyNetworks << R"x(
[train]
frames_per_task = )x" << train_frames
                   << R"x(
task_reset_interval = 10

[transfer]
frames_per_task = 300

[eval]
interval_frames = 150
episodes_per_task = 4

[log]
interval_frames = 60
checkpoint_interval_frames = 150
)x";
  return p;
}

std::map<std::string, std::string> rank_env(int rank, int world, int port, int timeout = 30) {
  return {{"WORLD_SIZE", std::to_string(world)}, {"RANK", std::to_string(rank)}, {"MASTER_ADDR", "127.0.0.1"},
          {"MASTER_PORT", std::to_string(port)}, {"MSOL_DIST_TIMEOUT", std::to_string(timeout)}};
}

// Every rank of `args`, to completion (or `seconds`); a failure shows the rank's output.
void run_ranks(const std::vector<std::string>& args, const fs::path& logs, int world = 2, double seconds = 120) {
  const int port = free_port();
  std::vector<std::unique_ptr<Process>> ranks;
  for (int r = 0; r < world; ++r)
    ranks.push_back(std::make_unique<Process>(args, rank_env(r, world, port), logs / ("rank" + std::to_string(r) + ".log")));
  for (int r = 0; r < world; ++r) {
    const auto status = ranks[size_t(r)]->wait(seconds);
    if (!status || *status != 0) ADD_FAILURE() << "rank " << r << ":\n" << ranks[size_t(r)]->output();
  }
}

bool close(const std::string& a, const std::string& b, double tol) {
  if (a == b) return true;
  char* end_a = nullptr;
  char* end_b = nullptr;
  const double x = std::strtod(a.c_str(), &end_a), y = std::strtod(b.c_str(), &end_b);
  if (*end_a || *end_b || a.empty() || b.empty()) return false;
  if (std::isnan(x) || std::isnan(y)) return std::isnan(x) && std::isnan(y);
  return std::abs(x - y) <= tol * (1.0 + std::abs(y));
}

// metrics.csv of two runs row by row, every column but the timings.
void expect_same_metrics(const fs::path& a, const fs::path& b, double tol = 1e-4, size_t min_rows = 6) {
  const auto ra = testing::read_csv(a / "metrics.csv"), rb = testing::read_csv(b / "metrics.csv");
  ASSERT_EQ(ra.size(), rb.size());
  ASSERT_GE(ra.size(), min_rows);
  for (size_t i = 0; i < ra.size(); ++i)
    for (const auto& [column, value] : ra[i]) {
      if (column == "fps" || column == "elapsed_s") continue;
      EXPECT_TRUE(close(value, rb[i].at(column), tol)) << "row " << i << " " << column << ": " << value << " vs "
                                                        << rb[i].at(column);
    }
}

void expect_same_networks(const fs::path& a, const fs::path& b, double tol = 1e-4) {
  const auto na = testing::network_tensors(a), nb = testing::network_tensors(b);
  ASSERT_EQ(na.size(), nb.size());
  for (const auto& [name, t] : na) {
    ASSERT_TRUE(nb.count(name)) << name;
    EXPECT_TRUE(torch::allclose(t, nb.at(name), tol, tol)) << name << " differs by "
                                                          << (t - nb.at(name)).abs().max().item<double>();
  }
}

void expect_same_evaluations(const fs::path& a, const fs::path& b, size_t train_tasks = 12, size_t test_tasks = 12) {
  const auto ja = nlohmann::json::parse(std::ifstream(a / "summary.json"));
  const auto jb = nlohmann::json::parse(std::ifstream(b / "summary.json"));
  for (const char* phase : {"train", "transfer"}) {
    const std::vector<double> ta = ja["phases"][phase]["eval_task_returns"], tb = jb["phases"][phase]["eval_task_returns"];
    ASSERT_EQ(ta.size(), std::string(phase) == "train" ? train_tasks : test_tasks);
    ASSERT_EQ(ta.size(), tb.size());
    for (size_t k = 0; k < ta.size(); ++k) EXPECT_NEAR(ta[k], tb[k], 1e-9) << phase << " task " << k;
    EXPECT_NEAR(ja["phases"][phase]["eval_return"].get<double>(), jb["phases"][phase]["eval_return"].get<double>(), 1e-9);
  }
}

size_t metrics_rows(const fs::path& run) {
  std::ifstream f(run / "metrics.csv");
  size_t lines = 0;
  for (std::string l; std::getline(f, l);) ++lines;
  return lines > 0 ? lines - 1 : 0;
}

// Waits up to a minute for the run to have written `rows` metrics rows; the rows it has then.
size_t wait_for_rows(const fs::path& run, size_t rows, std::chrono::milliseconds poll = std::chrono::milliseconds(50)) {
  const auto deadline = Clock::now() + std::chrono::seconds(60);
  while (metrics_rows(run) < rows && Clock::now() < deadline) std::this_thread::sleep_for(poll);
  return metrics_rows(run);
}

TEST(Distributed, TwoRanksOnLoopbackEqualOneProcess) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path());
  ASSERT_EQ(testing::run_msol("train " + config.string() + " --quiet --out " + t.file("one")).status, 0);
  // A key MSOL does not read changes nothing; its warning is printed once, by rank 0.
  run_ranks({config.string(), "--quiet", "--out", t.file("two"), "--set", "mlsh.rollout_steps=7"}, t.path());
  expect_same_metrics(t.path() / "one", t.path() / "two");
  for (const char* ck : {"train-final.ckpt", "transfer-final.ckpt"})
    expect_same_networks(t.path() / "one/checkpoints" / ck, t.path() / "two/checkpoints" / ck);
  expect_same_evaluations(t.path() / "one", t.path() / "two");
  auto read = [](const fs::path& f) { return std::string(std::istreambuf_iterator<char>(std::ifstream(f).rdbuf()), {}); };
  const std::string warning = "msol: warning: --set mlsh.rollout_steps";
  EXPECT_NE(read(t.path() / "rank0.log").find(warning), std::string::npos) << read(t.path() / "rank0.log");
  EXPECT_EQ(read(t.path() / "rank1.log").find(warning), std::string::npos) << read(t.path() / "rank1.log");
}

TEST(Distributed, TaxiDistralAndFlatOnTwoRanksEqualOneProcess) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path());
  ASSERT_EQ(testing::run_msol("train " + config.string() + " --set algo=distral --set model.options=1 --quiet --out " + t.file("one")).status, 0);
  run_ranks({config.string(), "--set", "algo=distral", "--set", "model.options=1", "--quiet", "--out", t.file("two")},
            t.path());
  expect_same_metrics(t.path() / "one", t.path() / "two");
  expect_same_networks(t.path() / "one/checkpoints/transfer-final.ckpt", t.path() / "two/checkpoints/transfer-final.ckpt");
  const fs::path flat = write_tiny_config(t.path(), 600, "taxi-flat");
  ASSERT_EQ(testing::run_msol("train " + flat.string() + " --quiet --out " + t.file("flat1")).status, 0);
  run_ranks({flat.string(), "--quiet", "--out", t.file("flat2")}, t.path());
  expect_same_metrics(t.path() / "flat1", t.path() / "flat2", 1e-4, 3);
  expect_same_networks(t.path() / "flat1/checkpoints/transfer-final.ckpt",
                       t.path() / "flat2/checkpoints/transfer-final.ckpt");
}

// Taxi's tiny policies all time out at evaluation (-5); Moving Bandits' already differ per task.
TEST(Distributed, MovingBanditsEvaluationsOnTwoRanksEqualOneProcessTaskByTask) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path(), 600, "moving-bandits-msol");
  ASSERT_EQ(testing::run_msol("train " + config.string() + " --quiet --out " + t.file("one")).status, 0);
  run_ranks({config.string(), "--quiet", "--out", t.file("two")}, t.path());
  expect_same_metrics(t.path() / "one", t.path() / "two");
  expect_same_evaluations(t.path() / "one", t.path() / "two", 10, 10);
  const auto j = nlohmann::json::parse(std::ifstream(t.path() / "one/summary.json"));
  EXPECT_GT(j["train_return"].get<double>(), 0.0) << "every task returned 0: the comparison shows nothing";
}

// The generalisation split has 8 training and 4 test tasks: 3 ranks hold 3, 3, 2 and then 2, 1, 1.
TEST(Distributed, ThreeRanksWithUnevenShareOfTheTasksEqualOneProcess) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path(), 600, "taxi-gen-msol");
  ASSERT_EQ(testing::run_msol("train " + config.string() + " --quiet --out " + t.file("one")).status, 0);
  run_ranks({config.string(), "--quiet", "--out", t.file("three")}, t.path(), 3);
  expect_same_metrics(t.path() / "one", t.path() / "three");
  expect_same_networks(t.path() / "one/checkpoints/transfer-final.ckpt", t.path() / "three/checkpoints/transfer-final.ckpt");
  expect_same_evaluations(t.path() / "one", t.path() / "three", 8, 4);
}

TEST(Distributed, AKilledRankMakesTheOtherExitNonZeroWithAMessageWithinTheTimeout) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path(), 3000000);
  const int port = free_port();
  const std::vector<std::string> args = {config.string(), "--quiet", "--out", t.file("run")};
  Process r0(args, rank_env(0, 2, port, 20), t.path() / "rank0.log"), r1(args, rank_env(1, 2, port, 20), t.path() / "rank1.log");
  ASSERT_GE(wait_for_rows(t.path() / "run", 2), 2u) << r0.output() << r1.output();
  r1.signal(SIGKILL);
  const auto t0 = Clock::now();
  const auto status = r0.wait(40);
  const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  ASSERT_TRUE(status.has_value()) << "rank 0 still runs 40 s after rank 1 was killed";
  EXPECT_NE(*status, 0);
  const std::string out = r0.output();
  EXPECT_NE(out.find("rank 0 of 2"), std::string::npos) << out;
  EXPECT_NE(out.find("another rank has stopped, died or hung"), std::string::npos) << out;
  EXPECT_NE(out.find("--resume"), std::string::npos) << out;
  std::printf("rank 0 exited %d, %.2f s after rank 1 was killed: %s", *status, seconds, out.c_str());
}

// Ranks started with different configs (a per-rank --set) stop at once, every one naming the first key that
// differs, before anything is written.
TEST(Distributed, RanksStartedWithDifferentConfigsStopAtOnceNamingTheKey) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path());
  const int port = free_port();
  std::vector<std::unique_ptr<Process>> ranks;
  for (int r = 0; r < 2; ++r)
    ranks.push_back(std::make_unique<Process>(
        std::vector<std::string>{config.string(), "--quiet", "--out", t.file("run"), "--set", "seed=" + std::to_string(r)},
        rank_env(r, 2, port), t.path() / ("rank" + std::to_string(r) + ".log")));
  for (int r = 0; r < 2; ++r) {
    const auto status = ranks[size_t(r)]->wait(60);
    ASSERT_TRUE(status.has_value()) << "rank " << r << " still runs: the ranks' configs were not compared";
    EXPECT_EQ(*status, 1) << ranks[size_t(r)]->output();
    EXPECT_NE(ranks[size_t(r)]->output().find("the ranks do not start alike: rank 1 has seed = 1, rank 0 seed = 0"),
              std::string::npos) << ranks[size_t(r)]->output();
  }
  EXPECT_FALSE(fs::exists(t.path() / "run/metrics.csv"));
}

// Rank 0 alone fails (its --out is not empty): the other rank prints that cause, not a lost peer with advice to
// resume (which would resume an unrelated run), and both end at once.
TEST(Distributed, AFailureOfRankZeroAloneIsPrintedByEveryRankWithItsCause) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path());
  std::ofstream(t.path() / "someone-elses-run.txt") << "not a run\n";
  const int port = free_port();
  const std::vector<std::string> args = {config.string(), "--quiet", "--out", t.path().string()};
  Process r0(args, rank_env(0, 2, port), t.path() / "rank0.log"), r1(args, rank_env(1, 2, port), t.path() / "rank1.log");
  const auto s0 = r0.wait(60), s1 = r1.wait(60);
  ASSERT_TRUE(s0.has_value() && s1.has_value()) << r0.output() << r1.output();
  EXPECT_NE(*s0, 0);
  EXPECT_NE(*s1, 0);
  for (const std::string& out : {r0.output(), r1.output()}) {
    EXPECT_NE(out.find("already exists and is not empty"), std::string::npos) << out;
    EXPECT_EQ(out.find("--resume " + t.path().string()), std::string::npos) << out;
  }
  EXPECT_NE(r1.output().find("rank 0 stopped"), std::string::npos) << r1.output();
}

// The two-sided p-value of an exact permutation test of equal means: the share of the ways to split a and b's
// values into groups of their sizes whose difference of means is at least the observed one.
double permutation_p_value(const std::vector<double>& a, const std::vector<double>& b) {
  std::vector<double> all = a;
  all.insert(all.end(), b.begin(), b.end());
  const size_t n = all.size(), k = a.size();
  const double total = std::accumulate(all.begin(), all.end(), 0.0);
  auto gap = [&](double sum_a) { return std::abs(sum_a / double(k) - (total - sum_a) / double(n - k)); };
  const double observed = gap(std::accumulate(a.begin(), a.end(), 0.0));
  int extreme = 0, splits = 0;
  for (uint32_t mask = 0; mask < (1u << n); ++mask) {
    if (size_t(__builtin_popcount(mask)) != k) continue;
    double sum = 0.0;
    for (size_t i = 0; i < n; ++i)
      if (mask & (1u << i)) sum += all[i];
    ++splits;
    extreme += gap(sum) >= observed - 1e-12;
  }
  return double(extreme) / double(splits);
}

TEST(DistributedStatistics, APermutationTestSeparatesShiftedSamplesAndNotEqualOnes) {
  EXPECT_NEAR(permutation_p_value({1, 2, 3, 4, 5}, {1, 2, 3, 4, 5}), 1.0, 1e-12);
  EXPECT_NEAR(permutation_p_value({1, 2, 3, 4, 5}, {6, 7, 8, 9, 10}), 2.0 / 252.0, 1e-12);  // the two extreme splits
  EXPECT_GT(permutation_p_value({0.1, 0.5, 0.3, 0.9, 0.2}, {0.4, 0.2, 0.8, 0.1, 0.6}), 0.5);
}

// Over a whole run the ranks part from one process (a rounding difference changes a sampled action), so what
// holds is statistical: on configs/quick.toml at half its budget, 5 seeds each, the final evaluation returns of
// one process and of 2 ranks are not distinguishable in either phase: an exact permutation test of their means
// fails only where the two groups separate completely (p = 2/252 < 0.01; by chance in 0.8% of launches). Long
// suite: about 6 minutes on 2 cores.
TEST(Distributed, OverFiveSeedsTwoRanksAndOneProcessEndAtStatisticallyEqualReturns) {
  TempDir t;
  const std::string config = std::string(MSOL_SOURCE_DIR) + "/configs/quick.toml";
  const std::string sets = " --set train.frames_per_task=30000 --set transfer.frames_per_task=10000 --set threads=1";
  std::map<std::string, std::vector<double>> one, two;
  int parted = 0;
  for (int seed = 1; seed <= 5; ++seed) {
    const std::string a = t.file("one" + std::to_string(seed)), b = t.file("two" + std::to_string(seed));
    const std::string seed_set = " --set seed=" + std::to_string(seed);
    const auto single = testing::run_msol("train " + config + sets + seed_set + " --quiet --out " + a);
    ASSERT_EQ(single.status, 0) << single.out;
    std::vector<std::string> args = {config, "--quiet", "--out", b, "--set", "seed=" + std::to_string(seed)};
    for (const char* s : {"train.frames_per_task=30000", "transfer.frames_per_task=10000", "threads=1"}) {
      args.push_back("--set");
      args.push_back(s);
    }
    const fs::path logs = t.path() / ("logs" + std::to_string(seed));
    fs::create_directories(logs);
    run_ranks(args, logs, 2, 600);
    ASSERT_TRUE(fs::exists(fs::path(b) / "summary.json")) << "seed " << seed << ": the 2 ranks wrote no summary";
    const auto ja = nlohmann::json::parse(std::ifstream(fs::path(a) / "summary.json"));
    const auto jb = nlohmann::json::parse(std::ifstream(fs::path(b) / "summary.json"));
    for (const char* phase : {"train", "transfer"}) {
      one[phase].push_back(ja["phases"][phase]["eval_return"].get<double>());
      two[phase].push_back(jb["phases"][phase]["eval_return"].get<double>());
    }
    parted += testing::metrics_without_timing(fs::path(a) / "metrics.csv") !=
              testing::metrics_without_timing(fs::path(b) / "metrics.csv");
  }
  for (const char* phase : {"train", "transfer"}) {
    const double p = permutation_p_value(one[phase], two[phase]);
    const double mean_one = std::accumulate(one[phase].begin(), one[phase].end(), 0.0) / 5.0;
    const double mean_two = std::accumulate(two[phase].begin(), two[phase].end(), 0.0) / 5.0;
    std::printf("%s: one process mean %.4f, 2 ranks mean %.4f, permutation p = %.3f; runs parted in %d of 5 seeds\n",
                phase, mean_one, mean_two, p, parted);
    EXPECT_GE(p, 0.01) << phase << ": one process and 2 ranks end apart";
  }
}

// Rank 0 alone fails to write a checkpoint mid-run (a full disk): every rank prints that write and its path, the
// other rank says rank 0 stopped, both end at once, and the run resumes on one process from what was written.
TEST(Distributed, AFailedWriteOnRankZeroAloneIsPrintedByEveryRankWithItsPath) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path());
  const fs::path run = t.path() / "run";
  const int port = free_port();
  const std::vector<std::string> args = {config.string(), "--quiet", "--out", run.string()};
  auto env0 = rank_env(0, 2, port);
  env0["MSOL_INJECT_WRITE_FAILURE"] = "train-0000000020.ckpt";  // the second periodic checkpoint
  Process r0(args, env0, t.path() / "rank0.log"), r1(args, rank_env(1, 2, port), t.path() / "rank1.log");
  const auto s0 = r0.wait(60), s1 = r1.wait(60);
  ASSERT_TRUE(s0.has_value() && s1.has_value()) << r0.output() << r1.output();
  EXPECT_NE(*s0, 0);
  EXPECT_NE(*s1, 0);
  for (const std::string& out : {r0.output(), r1.output()})
    EXPECT_NE(out.find("train-0000000020.ckpt"), std::string::npos) << out;
  EXPECT_NE(r1.output().find("rank 0 stopped"), std::string::npos) << r1.output();
  EXPECT_TRUE(fs::exists(run / "checkpoints" / "train-0000000010.ckpt"));
  EXPECT_FALSE(fs::exists(run / "checkpoints" / "train-0000000020.ckpt"));
  const auto resumed = msol::testing::run_msol("train --resume " + run.string() + " --quiet");
  EXPECT_EQ(resumed.status, 0) << resumed.out;
  EXPECT_TRUE(fs::exists(run / "summary.json"));
}

// Under torchrun every rank is a client of its agent's store, which outlives a restart of the workers: a run's
// keys carry the restart attempt (TORCHELASTIC_RESTART_COUNT), so that an attempt never reads an earlier one's.
TEST(Distributed, UnderTorchrunsAgentStoreTheKeysOfARunCarryItsRestartAttempt) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path());
  const int port = free_port();
  c10d::TCPStoreOptions o;
  o.port = uint16_t(port);
  o.isServer = true;
  o.waitWorkers = false;
  o.timeout = std::chrono::seconds(30);
  c10d::TCPStore agent("127.0.0.1", o);  // what torchrun's agent serves on MASTER_PORT
  std::vector<std::unique_ptr<Process>> ranks;
  for (int r = 0; r < 2; ++r) {
    auto env = rank_env(r, 2, port);
    env["TORCHELASTIC_USE_AGENT_STORE"] = "True";
    env["TORCHELASTIC_RESTART_COUNT"] = "3";
    ranks.push_back(std::make_unique<Process>(std::vector<std::string>{config.string(), "--quiet", "--out", t.file("run")},
                                              env, t.path() / ("rank" + std::to_string(r) + ".log")));
  }
  for (int r = 0; r < 2; ++r) EXPECT_EQ(ranks[size_t(r)]->wait(120), std::optional<int>(0)) << ranks[size_t(r)]->output();
  EXPECT_TRUE(agent.check({"msol/attempt3/msol/start/0/0"}));
  EXPECT_FALSE(agent.check({"msol/start/0/0"}));
}

// Rank r of 2 on this machine's loopback, with a 20 s timeout: a process group of threads of one test.
train::DistributedSetup loopback_rank(int r, int port) {
  train::DistributedSetup s;
  s.rank = r;
  s.world = 2;
  s.master_addr = "127.0.0.1";
  s.master_port = port;
  s.timeout_seconds = 20;
  return s;
}

// A parameter that no rank's rows reached gets no gradient back (not zeros that an optimiser would step with, as
// one process would not); one that some rank's rows reached gets the sum.
TEST(Distributed, AParameterNoRankReachedIsLeftWithoutAGradient) {
  const int port = free_port();
  bool reached_sum[2] = {false, false}, unreached_released[2] = {false, false};
  const auto rank = [&](int r) {
    const train::ProcessGroup group(loopback_rank(r, port));
    torch::Tensor reached = torch::zeros({4}).set_requires_grad(true), unreached = torch::zeros({3}).set_requires_grad(true);
    if (r == 0) reached.mutable_grad() = torch::full({4}, 2.0);
    train::all_reduce_gradients(group, {reached, unreached}, 0.5);
    reached_sum[r] = reached.grad().defined() && torch::equal(reached.grad(), torch::full({4}, 1.0));
    unreached_released[r] = !unreached.grad().defined();
  };
  std::thread other(rank, 1);
  rank(0);
  other.join();
  for (int r = 0; r < 2; ++r) {
    EXPECT_TRUE(reached_sum[r]) << "rank " << r;
    EXPECT_TRUE(unreached_released[r]) << "rank " << r;
  }
}

// Ranks whose parameters have parted (here: one number changed on rank 1) stop at the next gradient sum, both
// with one line, through the fold of the parameters that rides along with the sum.
TEST(Distributed, RanksWhoseParametersHavePartedStopAtTheNextGradientSum) {
  const int port = free_port();
  std::string errors[2];
  const auto rank = [&](int r) {
    const train::ProcessGroup group(loopback_rank(r, port));
    torch::Tensor p = torch::linspace(-1.0, 1.0, 1000).set_requires_grad(true);
    p.mutable_grad() = torch::ones({1000});
    train::all_reduce_gradients(group, {p}, 0.5);  // equal parameters: the sum goes through
    if (r == 1) {
      torch::NoGradGuard no_grad;
      p.narrow(0, 7, 1).add_(0.25);
    }
    try {
      train::all_reduce_gradients(group, {p}, 0.5);
    } catch (const train::DistributedError& e) {
      errors[r] = e.what();
    }
  };
  std::thread other(rank, 1);
  rank(0);
  other.join();
  for (const std::string& e : errors) EXPECT_NE(e.find("the ranks' parameters differ"), std::string::npos) << e;
}

// A rank waiting in a collective for a peer that does not come (stopped here with SIGSTOP) ends at a second
// Ctrl-C at once, dying of the signal, instead of waiting out the collective's timeout.
TEST(Distributed, ASecondCtrlCEndsARankWaitingInACollectiveAtOnce) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path(), 3000000);
  const int port = free_port();
  const std::vector<std::string> args = {config.string(), "--quiet", "--out", t.file("run")};
  Process r0(args, rank_env(0, 2, port, 60), t.path() / "rank0.log"), r1(args, rank_env(1, 2, port, 60), t.path() / "rank1.log");
  ASSERT_GE(wait_for_rows(t.path() / "run", 2), 2u) << r0.output() << r1.output();
  r1.signal(SIGSTOP);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // rank 0 is now in a collective, waiting for rank 1
  r0.signal(SIGINT);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto t0 = Clock::now();
  r0.signal(SIGINT);
  const auto status = r0.wait(20);
  const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  r1.signal(SIGCONT);
  ASSERT_TRUE(status.has_value()) << "rank 0 still waits 20 s after a second Ctrl-C (the timeout is 60 s)";
  EXPECT_EQ(*status, 128 + SIGINT) << r0.output();
  EXPECT_LT(seconds, 5.0);
  EXPECT_NE(r0.output().find("a second stop signal"), std::string::npos) << r0.output();
  std::printf("rank 0 ended %.2f s after the second Ctrl-C\n", seconds);
}

TEST(Distributed, ARunInterruptedOnBothRanksResumesOnTwoRanksToTheUninterruptedResult) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path(), 6000);
  ASSERT_EQ(testing::run_msol("train " + config.string() + " --quiet --out " + t.file("one")).status, 0);
  const int port = free_port();
  const std::vector<std::string> args = {config.string(), "--quiet", "--out", t.file("two")};
  {
    Process r0(args, rank_env(0, 2, port), t.path() / "rank0.log"), r1(args, rank_env(1, 2, port), t.path() / "rank1.log");
    wait_for_rows(t.path() / "two", 12, std::chrono::milliseconds(20));
    r0.signal(SIGTERM);
    r1.signal(SIGTERM);
    EXPECT_EQ(r0.wait(60), std::optional<int>(128 + SIGTERM)) << r0.output();
    EXPECT_EQ(r1.wait(60), std::optional<int>(128 + SIGTERM)) << r1.output();
    ASSERT_NE(r0.output().find("continue with: msol train --resume"), std::string::npos) << r0.output();
  }
  ASSERT_FALSE(fs::exists(t.path() / "two/summary.json")) << "the run ended before the signals arrived";
  run_ranks({"--resume", t.file("two"), "--quiet"}, t.path());
  expect_same_metrics(t.path() / "one", t.path() / "two");
  expect_same_networks(t.path() / "one/checkpoints/transfer-final.ckpt", t.path() / "two/checkpoints/transfer-final.ckpt");
  expect_same_evaluations(t.path() / "one", t.path() / "two");
}

// A checkpoint holds every rank's tasks, so a run of 2 ranks also continues in one process.
TEST(Distributed, OneRankStoppingStopsEveryRankAfterTheSameUpdateAndOneProcessContinuesTheRun) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path());
  ASSERT_EQ(testing::run_msol("train " + config.string() + " --quiet --out " + t.file("one")).status, 0);
  const int port = free_port();
  Process r0({config.string(), "--quiet", "--out", t.file("run")}, rank_env(0, 2, port), t.path() / "rank0.log");
  Process r1({config.string(), "--quiet", "--out", t.file("run"), "--stop-after-updates", "17"}, rank_env(1, 2, port),
             t.path() / "rank1.log");
  EXPECT_EQ(r0.wait(60), std::optional<int>(128 + SIGTERM)) << r0.output();
  EXPECT_EQ(r1.wait(60), std::optional<int>(128 + SIGTERM)) << r1.output();
  EXPECT_NE(r0.output().find("after update 17"), std::string::npos) << r0.output();
  EXPECT_TRUE(fs::exists(t.path() / "run/checkpoints" / io::checkpoint_file_name("train", 17)));
  ASSERT_EQ(testing::run_msol("train --resume " + t.file("run") + " --quiet").status, 0);
  expect_same_metrics(t.path() / "one", t.path() / "run");
  expect_same_networks(t.path() / "one/checkpoints/transfer-final.ckpt", t.path() / "run/checkpoints/transfer-final.ckpt");
}

TEST(Distributed, BadEnvironmentAndUnsupportedRunsAreRefusedBeforeAnyRendezvous) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path());
  const std::string cmd = std::string(MSOL_BINARY) + " train " + config.string() + " --quiet --out " + t.file("run");
  const auto r = [&cmd](const std::string& env, const std::string& extra = "") {
    return testing::shell("env " + env + " " + cmd + extra);
  };
  auto res = r("WORLD_SIZE=2 RANK=2 MASTER_ADDR=127.0.0.1 MASTER_PORT=1");
  EXPECT_EQ(res.status, 2);
  EXPECT_NE(res.out.find("RANK=2 is not below WORLD_SIZE=2"), std::string::npos) << res.out;
  res = r("WORLD_SIZE=2 RANK=0 MASTER_PORT=1");
  EXPECT_EQ(res.status, 2);
  EXPECT_NE(res.out.find("MASTER_ADDR is not set"), std::string::npos) << res.out;
  res = r("WORLD_SIZE=2 MASTER_ADDR=127.0.0.1 MASTER_PORT=1");
  EXPECT_EQ(res.status, 2);
  EXPECT_NE(res.out.find("RANK is not set"), std::string::npos) << res.out;
  res = r("WORLD_SIZE=13 RANK=0 MASTER_ADDR=127.0.0.1 MASTER_PORT=1");
  EXPECT_EQ(res.status, 2);
  EXPECT_NE(res.out.find("WORLD_SIZE=13 is more ranks than the 12 train tasks"), std::string::npos) << res.out;
  for (const std::string algo : {"mlsh", "option-critic"}) {
    res = r("WORLD_SIZE=2 RANK=0 MASTER_ADDR=127.0.0.1 MASTER_PORT=1", " --set algo=" + algo);
    EXPECT_EQ(res.status, 2);
    EXPECT_NE(res.out.find("algo = \"" + algo + "\" cannot run across processes"), std::string::npos) << res.out;
    EXPECT_NE(res.out.find("without WORLD_SIZE"), std::string::npos) << res.out;
  }
  res = r("WORLD_SIZE=2 RANK=0 MASTER_ADDR=127.0.0.1 MASTER_PORT=1", " --set optim.method=ppo");
  EXPECT_EQ(res.status, 2);
  EXPECT_NE(res.out.find("optim.method = \"ppo\" cannot run across processes"), std::string::npos) << res.out;
  EXPECT_FALSE(fs::exists(t.path() / "run"));
}

TEST(Distributed, RankZeroAloneGivesUpAfterTheTimeoutNamingTheAddress) {
  TempDir t;
  const fs::path config = write_tiny_config(t.path());
  const auto t0 = Clock::now();
  const auto res = testing::shell("env WORLD_SIZE=2 RANK=0 MASTER_ADDR=127.0.0.1 MASTER_PORT=" +
                                  std::to_string(free_port()) + " MSOL_DIST_TIMEOUT=2 " + MSOL_BINARY + " train " +
                                  config.string() + " --quiet --out " + t.file("run"));
  EXPECT_EQ(res.status, 1);
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 30.0);
  EXPECT_NE(res.out.find("no rendezvous at 127.0.0.1"), std::string::npos) << res.out;
  EXPECT_FALSE(fs::exists(t.path() / "run")) << "nothing is written before every rank has joined";
}

TEST(Distributed, SlurmStepsAndTorchrunVariablesGiveTheRankWorldAndRendezvous) {
  const auto from = [](std::map<std::string, std::string> vars) {
    return train::distributed_setup_from_env([vars](const char* k) -> const char* {
      const auto it = vars.find(k);
      return it == vars.end() ? nullptr : it->second.c_str();
    });
  };
  EXPECT_FALSE(from({}).has_value());
  EXPECT_FALSE(from({{"SLURM_STEP_NUM_TASKS", "1"}, {"SLURM_PROCID", "0"}}).has_value());
  // A batch script of --ntasks=4 without srun: one process, not rank 0 of 4 waiting for ranks that never come.
  EXPECT_FALSE(from({{"SLURM_NTASKS", "4"}, {"SLURM_PROCID", "0"}, {"SLURM_NODELIST", "node07"},
                     {"SLURM_JOB_ID", "123"}}).has_value());
  const auto s = from({{"SLURM_NTASKS", "4"}, {"SLURM_STEP_NUM_TASKS", "4"}, {"SLURM_PROCID", "3"},
                       {"SLURM_NODELIST", "node[07-09],gpu1"}, {"SLURM_JOB_ID", "123"}});
  ASSERT_TRUE(s.has_value());
  EXPECT_EQ(s->rank, 3);
  EXPECT_EQ(s->world, 4);
  EXPECT_EQ(s->master_addr, "node07");
  EXPECT_EQ(s->master_port, 20123);
  // Two steps of one allocation at once: a port each.
  const auto step1 = from({{"SLURM_STEP_NUM_TASKS", "2"}, {"SLURM_PROCID", "0"}, {"SLURM_NODELIST", "node07"},
                           {"SLURM_JOB_ID", "123"}, {"SLURM_STEP_ID", "1"}});
  ASSERT_TRUE(step1.has_value());
  EXPECT_NE(step1->master_port, s->master_port);
  const auto tr = from({{"WORLD_SIZE", "2"}, {"RANK", "1"}, {"MASTER_ADDR", "h"}, {"MASTER_PORT", "29501"},
                        {"SLURM_NTASKS", "4"}, {"SLURM_PROCID", "3"}});
  ASSERT_TRUE(tr.has_value());
  EXPECT_EQ(tr->rank, 1);
  EXPECT_EQ(tr->master_port, 29501);
  EXPECT_EQ(train::first_slurm_host("a1,b2"), "a1");
  EXPECT_EQ(train::first_slurm_host("n[3,5-6]"), "n3");
  EXPECT_EQ(train::first_slurm_host("solo"), "solo");
  EXPECT_THROW(from({{"WORLD_SIZE", "two"}}), std::invalid_argument);
}

TEST(Distributed, TasksSplitContiguouslyWithTheFirstRanksHoldingTheRemainder) {
  const auto r = [](int tasks, int rank, int world) {
    const train::TaskRange x = train::split_tasks(tasks, rank, world);
    return std::pair{x.first, x.count};
  };
  EXPECT_EQ(r(12, 0, 2), (std::pair{0, 6}));
  EXPECT_EQ(r(12, 1, 2), (std::pair{6, 6}));
  EXPECT_EQ(r(12, 0, 5), (std::pair{0, 3}));
  EXPECT_EQ(r(12, 1, 5), (std::pair{3, 3}));
  EXPECT_EQ(r(12, 2, 5), (std::pair{6, 2}));
  EXPECT_EQ(r(12, 4, 5), (std::pair{10, 2}));
}

}  // namespace
}  // namespace msol
