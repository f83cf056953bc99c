// Run records: the few files of a finished run that its figures need, in a folder that can be committed, so that
// an experiment can be split over sessions and machines whose run directories are not kept.
//
// A record is RECORDS/<run id>/seed<S>/ with the run's config.toml, summary.json and metrics.csv.gz (its
// metrics.csv compressed with gzip through zlib, about 40% of the size; a record written before holds the plain
// metrics.csv, read as it is; the import writes metrics.csv into the run directory either way), plus
// checkpoints/train-final.ckpt when a figure draws its options, or while a run of the catalogue that starts from
// it has no record of its own (once all have one, the checkpoint is pruned: a training checkpoint is about 4 MB,
// the rest of a record tens of kB). The import writes run.json, the `from` of this machine. A record without its
// checkpoint is not taken while a run that starts from it still has to run here: the training runs again, and so
// do the recorded runs that start from it (their records came from the training run elsewhere).
// `msol experiment ... --records DIR` imports the records of runs that OUT does not have before it plans, and
// exports every finished run after the launch (also when a signal stopped it) or the aggregation.
#pragma once

#include <filesystem>
#include <optional>

#include "exp/experiment.h"

namespace msol::exp {

struct RecordCount {
  int copied = 0;   // records written (export) or run directories created from records (import)
  int present = 0;  // already there and the same run (export: same summary; import: OUT has the run)
  int pruned = 0;   // export: checkpoints removed from records that no run needs any more
  int rerun = 0;    // import: records left untaken because a run to do here starts from their pruned checkpoint
  int rerun_dependents = 0;  // import: records left untaken because the run they start from runs here
};

// Copies the record of every run of the plan that OUT lacks (state NotStarted) into its run directory, after
// make_plan's checks against the record (its config must equal the planned one: a record of another budget or
// config is refused with one line naming it and the key), and marks it finished. A run whose per-run lock is held
// is left alone. Each directory appears whole (written beside it, then renamed).
// `dry_run`: only checks the records and marks their runs finished in `plan` (for --plan), writing nothing.
RecordCount import_records(Plan& plan, const std::filesystem::path& records, bool dry_run = false);

// Writes the record of every finished run of the plan that RECORDS lacks or holds with another summary, then
// prunes the checkpoints of every record in RECORDS whose dependents all have records.
RecordCount export_records(const Plan& plan, const Catalogue& catalogue, const std::filesystem::path& records);

}  // namespace msol::exp
