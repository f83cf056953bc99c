// The phases' plans and the resume point of a run directory.
#include "train/run_phases.h"

#include <fmt/format.h>

#include "io/checkpoint_file.h"

namespace msol::train::loop {
namespace fs = std::filesystem;

// The option-learning phase: training tasks, engine stream 0, evaluation stream 100, run steps from 0.
PhasePlan train_plan(const RunConfig& rc) {
  return {"train", envs::Phase::Train, false, rc.train.frames_per_task, 0, 100, 0};
}

// The transfer phase: test tasks, engine stream 1, evaluation stream 101 (its step offset is the run's).
PhasePlan transfer_plan(const RunConfig& rc) {
  return {"transfer", envs::Phase::Test, true, rc.transfer.frames_per_task, 1, 101, 0};
}

ResumePoint find_resume_point(const fs::path& dir, const RunConfig& rc) {
  const fs::path ck = dir / "checkpoints";
  if (!fs::exists(dir / "config.toml"))
    throw std::runtime_error(fmt::format("--resume {}: not a run directory (no config.toml)", dir.string()));
  ResumePoint r;
  const fs::path last_final = ck / (rc.run_transfer ? "transfer-final.ckpt" : "train-final.ckpt");
  if (fs::exists(last_final) && fs::exists(dir / "summary.json"))
    throw std::runtime_error(fmt::format("run '{}' has already finished; nothing to resume", dir.string()));
  if (fs::exists(last_final)) {  // killed after its last checkpoint, before summary.json
    r.checkpoint = Checkpoint::read(last_final.string());
    r.finished = true;
    return r;
  }
  const auto transfer = io::list_checkpoints(ck.string(), "transfer");
  const auto train = io::list_checkpoints(ck.string(), "train");
  if (!transfer.empty()) {
    r.checkpoint = Checkpoint::read(transfer.back());
  } else if (rc.run_train && fs::exists(ck / "train-final.ckpt")) {
    r.checkpoint = Checkpoint::read((ck / "train-final.ckpt").string());
    r.trained = true;
  } else if (rc.run_train && !train.empty()) {
    r.checkpoint = Checkpoint::read(train.back());
  }
  if (r.checkpoint && (!r.checkpoint->has_rng() || !r.checkpoint->meta().value("has_engine", false)))
    throw std::runtime_error(fmt::format("--resume {}: checkpoint '{}' holds no RNG or engine state; start a new run "
                                         "directory", dir.string(), r.checkpoint->path()));
  return r;
}

}  // namespace msol::train::loop
