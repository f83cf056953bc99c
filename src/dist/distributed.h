// One run across processes (c10d Gloo): where this process stands (rank, world, rendezvous) from the
// environment, the split of the tasks over the ranks, and the few collectives the run loop and the MSOL
// learner need (sums of flat buffers, a gather of byte blobs to rank 0). The c10d headers stay in
// distributed.cpp: this header is all the rest of the code sees.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "envs/vec_env.h"

namespace msol::train {

// A collective that failed: a rank died, was killed, or did not answer within the timeout. One line; the
// caller puts the run directory in place of RUN_DIR.
struct DistributedError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// This process's place in a run across processes, as torchrun (WORLD_SIZE, RANK, MASTER_ADDR, MASTER_PORT)
// or Slurm's srun (SLURM_PROCID, SLURM_STEP_NUM_TASKS, the first host of SLURM_STEP_NODELIST or SLURM_NODELIST,
// a port from SLURM_JOB_ID and SLURM_STEP_ID unless MASTER_PORT is set) describe it; a batch script's process is one.
struct DistributedSetup {
  int rank = 0, world = 1;
  std::string master_addr;
  int master_port = 0;
  double timeout_seconds = 60.0;  // MSOL_DIST_TIMEOUT: rendezvous, each collective, each gather
};

// Reads the variables of `env` (getenv by default). nullopt: one process (no WORLD_SIZE, and not a Slurm step
// of several tasks). Throws std::invalid_argument with one line naming the variable and the fix.
std::optional<DistributedSetup> distributed_setup_from_env(
    const std::function<const char*(const char*)>& env = nullptr);

// The first host of a Slurm node list: "node[03-05,9],login1" -> "node03".
std::string first_slurm_host(const std::string& nodelist);

// A contiguous share of a phase's tasks: the first (tasks % world) ranks hold one more.
struct TaskRange {
  int first = 0, count = 0, total = 0;
};
TaskRange split_tasks(int tasks, int rank, int world);

// A Gloo process group over a TCPStore rendezvous. Every call is a collective: all ranks make it in order.
class ProcessGroup {
 public:
  // Waits for every rank (up to the timeout); throws DistributedError naming the address and the fix.
  explicit ProcessGroup(const DistributedSetup& setup);
  ~ProcessGroup();
  ProcessGroup(const ProcessGroup&) = delete;
  ProcessGroup& operator=(const ProcessGroup&) = delete;

  int rank() const { return setup_.rank; }
  int world() const { return setup_.world; }
  bool writes() const { return setup_.rank == 0; }  // rank 0 writes the run directory

  // In place: the sum over the ranks of a contiguous float32, float64 or int64 tensor. `what` names it in errors.
  void all_reduce(torch::Tensor& t, const char* what) const;
  // Rank 0 gets every rank's bytes in rank order (its own first), through the store; the others get an empty
  // vector. `key` names the gather in errors.
  std::vector<std::string> gather(const std::string& key, const std::string& mine) const;
  // Every rank gets every rank's bytes in rank order, through the store.
  std::vector<std::string> all_gather(const std::string& key, const std::string& mine) const;
  // This rank stops on an error of its own (`why`, one line; a non-empty --out or a failed write on rank 0): the
  // other ranks learn why through the store, and the collectives are closed so that they stop waiting now and
  // print it (not a lost-peer message). Waits, up to the timeout, until every other rank has read it or stopped.
  void abandon(const std::string& why) noexcept;

 private:
  [[noreturn]] void fail(const std::string& what, const std::exception& e) const;
  std::string peer_failure() const;  // why another rank abandoned the run, "" if none did
  struct Impl;
  DistributedSetup setup_;
  std::unique_ptr<Impl> impl_;
  mutable int64_t gathers_ = 0;  // makes each gather's store keys new
};

// The MSOL learner's collectives, in terms of what it holds.
// Sums every parameter's gradient over the ranks as one flat buffer, after scaling this rank's by `share` (its
// rows / all rows, so that the sum is the gradient of the mean over all rows); a parameter no rank's rows reached
// is left without a gradient, as in one process. The same sum checks that the ranks' parameters agree bitwise (a
// 6-bit fold of them, with its square, rides along): ranks that have diverged stop with a DistributedError.
void all_reduce_gradients(const ProcessGroup& group, const std::vector<torch::Tensor>& params, double share);
// Every task's episode statistics from each rank's own tasks'.
std::vector<envs::TaskEpisodeStats> reduce_task_stats(const ProcessGroup& group,
                                                      const std::vector<envs::TaskEpisodeStats>& mine,
                                                      const TaskRange& tasks);
// The engine state of all ranks' envs on rank 0 (in task order; empty elsewhere), with each rank's extra
// int64 values per env (e.g. its current options), for a checkpoint.
struct GatheredEngine {
  envs::VecEnv::State state;
  std::vector<int64_t> per_env;
};
GatheredEngine gather_engine(const ProcessGroup& group, const envs::VecEnv::State& mine,
                             const std::vector<int64_t>& per_env);
// A rank's part of a whole run's engine state: envs first_env .. first_env+envs-1 of tasks `tasks`.
envs::VecEnv::State slice_engine(const envs::VecEnv::State& all, const TaskRange& tasks, int envs_per_task);

}  // namespace msol::train
