// Run records: export of finished runs' files into a folder that can be committed, and import back into an
// experiment's output, each directory written beside its place and renamed into it whole.
#include "exp/records.h"

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <optional>
#include <map>
#include <set>
#include <stdexcept>
#include <system_error>
#include <vector>

#include "exp/locks.h"
#include "io/fs.h"
#include "io/gzip.h"
#include "io/metrics.h"

namespace msol::exp {
namespace fs = std::filesystem;
namespace {

// The files every record holds; the aggregation reads the last two, the plan's checks the first. A record keeps
// metrics.csv compressed, as metrics.csv.gz; one written before that holds metrics.csv and is read as it is.
constexpr const char* kRecordFiles[] = {"config.toml", "summary.json"};
constexpr const char* kMetrics = "metrics.csv";
constexpr const char* kMetricsGz = "metrics.csv.gz";
constexpr const char* kCheckpoint = "checkpoints/train-final.ckpt";

fs::path record_dir(const fs::path& records, const PlannedRun& r) {
  return records / r.id / fmt::format("seed{}", r.seed);
}

void copy_into(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  fs::create_directories(to.parent_path(), ec);
  if (!ec) fs::copy_file(from, to, fs::copy_options::overwrite_existing, ec);
  if (ec) throw std::runtime_error(fmt::format("cannot copy {} to {}: {}", from.string(), to.string(), ec.message()));
}

// Puts the finished directory `staged` at `dest` (an absent or empty directory, or an older record).
void move_into_place(const fs::path& staged, const fs::path& dest) {
  std::error_code ec;
  fs::remove_all(dest, ec);
  if (!ec) fs::rename(staged, dest, ec);
  if (ec) {
    fs::remove_all(staged);
    throw std::runtime_error(fmt::format("cannot move {} to {}: {}", staged.string(), dest.string(), ec.message()));
  }
}

fs::path fresh_staging(const fs::path& dest, const char* what) {
  const fs::path staged = dest.parent_path() / fmt::format(".{}-{}", what, dest.filename().string());
  fs::remove_all(staged);
  fs::create_directories(staged);
  return staged;
}

std::string read_or_empty(const fs::path& f) {
  return fs::exists(f) ? io::read_file(f.string(), "summary") : std::string();
}

// Copies record `rec` into run r's directory, staged and moved into place under the run's lock: false (nothing
// written) if another launch holds the lock.
bool copy_record(const Plan& plan, const fs::path& rec, const PlannedRun& r) {
  std::optional<FileLock> lock =
      FileLock::try_take(run_lock_file(r.dir), holder_text("msol experiment: import of " + r.label()), false);
  if (!lock) return false;
  const fs::path staged = fresh_staging(r.dir, "import");
  for (const char* f : kRecordFiles) copy_into(rec / f, staged / f);
  // The run directory gets metrics.csv as msol train writes it (a resumed or aggregated run reads it there).
  if (fs::exists(rec / kMetricsGz))
    io::write_file_atomic((staged / kMetrics).string(), io::read_gzip_file((rec / kMetricsGz).string()));
  else
    copy_into(rec / kMetrics, staged / kMetrics);
  if (fs::exists(rec / kCheckpoint)) copy_into(rec / kCheckpoint, staged / kCheckpoint);
  if (r.depends_on >= 0)  // where this machine keeps the run it started from, as msol train writes it
    io::write_json_atomic((staged / "run.json").string(),
                          nlohmann::json{{"from", fs::absolute(plan.runs[size_t(r.depends_on)].dir).string()}});
  move_into_place(staged, r.dir);
  return true;
}

}  // namespace

RecordCount import_records(Plan& plan, const fs::path& records, bool dry_run) {
  RecordCount n;
  if (!fs::exists(records)) return n;  // nothing exported yet
  if (!fs::is_directory(records))
    throw std::runtime_error(fmt::format("--records {}: not a folder; give the folder of exported run records",
                                         records.string()));
  // Every record is checked before any is copied: a refused one leaves OUT as it was.
  std::vector<PlannedRun*> take;
  // A run to do here that starts from a record's pruned checkpoint: that record is not taken, its run trains again.
  auto still_needed = [&](const PlannedRun& r, size_t index) {
    if (fs::exists(record_dir(records, r) / kCheckpoint)) return false;
    for (const PlannedRun& d : plan.runs)
      if (d.depends_on == int(index) && d.state == RunState::NotStarted &&
          !fs::exists(record_dir(records, d) / "summary.json"))
        return true;
    return false;
  };
  for (size_t i = 0; i < plan.runs.size(); ++i) {
    PlannedRun& r = plan.runs[i];
    const fs::path rec = record_dir(records, r);
    if (!fs::exists(rec)) continue;
    if (r.state != RunState::NotStarted) {
      ++n.present;
      continue;
    }
    for (const char* f : kRecordFiles)
      if (!fs::exists(rec / f))
        throw std::runtime_error(fmt::format("record {} has no {}; remove the record or export it again",
                                             rec.string(), f));
    if (!fs::exists(rec / kMetricsGz) && !fs::exists(rec / kMetrics))
      throw std::runtime_error(fmt::format("record {} has no {} (nor {}); remove the record or export it again",
                                           rec.string(), kMetricsGz, kMetrics));
    run_dir_state(rec, plan, r, /*check_from=*/false);  // throws naming the record and the first differing key
    if (still_needed(r, i)) {
      ++n.rerun;
      continue;
    }
    take.push_back(&r);
  }
  // A record of a run that starts from one that runs here (its checkpoint was pruned, or it has no record) was
  // made from another run of that training, on this or another machine: it is not taken, and runs again from the
  // training here, so that every run of a figure starts from the training it is drawn with.
  auto runs_here = [&](int index) {
    const PlannedRun* s = &plan.runs[size_t(index)];
    return s->state != RunState::Finished && std::find(take.begin(), take.end(), s) == take.end();
  };
  for (bool changed = true; changed;) {
    changed = false;
    for (auto it = take.begin(); it != take.end();) {
      if ((*it)->depends_on >= 0 && runs_here((*it)->depends_on)) {
        it = take.erase(it);
        ++n.rerun_dependents;
        changed = true;
      } else {
        ++it;
      }
    }
  }
  for (PlannedRun* r : take) {
    if (!dry_run && !copy_record(plan, record_dir(records, *r), *r)) continue;  // another launch has just started it
    r->state = RunState::Finished;
    ++n.copied;
  }
  return n;
}

RecordCount export_records(const Plan& plan, const Catalogue& catalogue, const fs::path& records) {
  // Runs whose trained networks a figure draws keep their final training checkpoint; those another run starts
  // from keep it while one of those has no record.
  std::map<std::string, std::vector<std::string>> dependents;
  for (const auto& [id, def] : catalogue.runs)
    if (!def.from.empty()) dependents[def.from].push_back(id);
  std::set<std::string> drawn;
  for (const auto& e : catalogue.experiments)
    if (!e.render.empty()) drawn.insert(e.render);
  auto needs_checkpoint = [&](const std::string& id, const std::string& seed_dir) {
    if (drawn.count(id)) return true;
    const auto it = dependents.find(id);
    if (it == dependents.end()) return false;
    for (const std::string& d : it->second)
      if (!fs::exists(records / d / seed_dir / "summary.json")) return true;
    return false;
  };
  RecordCount n;
  for (const PlannedRun& r : plan.runs) {
    if (r.state != RunState::Finished) continue;
    const fs::path rec = record_dir(records, r);
    const bool wants_checkpoint = dependents.count(r.id) + drawn.count(r.id) > 0 && fs::exists(r.dir / kCheckpoint);
    if (read_or_empty(rec / "summary.json") == read_or_empty(r.dir / "summary.json") &&
        (!wants_checkpoint || fs::exists(rec / kCheckpoint))) {
      ++n.present;
      continue;
    }
    const fs::path staged = fresh_staging(rec, "export");
    for (const char* f : kRecordFiles) copy_into(r.dir / f, staged / f);
    io::write_gzip_file_atomic((staged / kMetricsGz).string(), io::read_file((r.dir / kMetrics).string(), "metrics file"));
    if (wants_checkpoint) copy_into(r.dir / kCheckpoint, staged / kCheckpoint);
    move_into_place(staged, rec);
    ++n.copied;
  }
  // Every record's checkpoint that nothing will start from again (this launch's records and earlier ones).
  if (!fs::exists(records)) return n;
  for (const auto& run : fs::directory_iterator(records)) {
    if (!run.is_directory()) continue;
    for (const auto& seed : fs::directory_iterator(run.path())) {
      if (seed.path().filename().string().rfind('.', 0) == 0) continue;  // a record being written (staging)
      const fs::path ckpt = seed.path() / kCheckpoint;
      if (!fs::exists(ckpt) || needs_checkpoint(run.path().filename().string(), seed.path().filename().string()))
        continue;
      std::error_code ec;
      fs::remove(ckpt, ec);
      if (!ec) fs::remove(ckpt.parent_path(), ec);  // the checkpoints folder, now empty
      if (!ec) ++n.pruned;
    }
  }
  return n;
}

}  // namespace msol::exp
