// Run metrics on disk: CSV logs (one row per logging step, flushed as written) that survive a resume from
// a checkpoint, and atomically written JSON summaries.
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <variant>
#include <vector>

#include "io/fs.h"

namespace msol::io {

// A float is written with the shortest digits that read back as the same float, so a torch scalar logged
// as float stays short ("0.1", not "0.10000000149011612"); a double likewise as a double. NaN is "nan".
using CsvCell = std::variant<int64_t, float, double, std::string>;

// Errors are IoError (a file problem, one line naming the file) or std::invalid_argument (a caller bug:
// duplicate columns, a row of the wrong width, a key column that is not a column).
class CsvWriter {
 public:
  // Creates or truncates path and writes the header.
  CsvWriter(std::string path, std::vector<std::string> columns);

  // Continues the log of a run resumed at key max_key (e.g. the checkpoint's step). If path exists, its
  // header must equal columns (IoError otherwise); rows whose key_column value is greater than max_key,
  // written after the checkpoint, are dropped by rewriting the file atomically, as is a last row cut short
  // by a crash. New rows are appended. A missing or empty file is created as by the constructor.
  static CsvWriter open_for_resume(std::string path, std::vector<std::string> columns, const std::string& key_column,
                                   double max_key);
  // The same, also dropping the rows whose `drop_column` holds `drop_value` (a phase that starts again from its
  // beginning: its rows at the resume key, such as an evaluation before its first update, are written again).
  struct ResumeCut {
    std::string key_column;
    double max_key = 0.0;
    std::string drop_column, drop_value;  // drop_column "" drops nothing more
  };
  static CsvWriter open_for_resume(std::string path, std::vector<std::string> columns, const ResumeCut& cut);

  CsvWriter(CsvWriter&&) noexcept = default;
  CsvWriter& operator=(CsvWriter&&) noexcept = default;
  CsvWriter(const CsvWriter&) = delete;
  CsvWriter& operator=(const CsvWriter&) = delete;

  // One cell per column, in column order; flushed to the OS before returning.
  void write_row(const std::vector<CsvCell>& row);

  const std::string& path() const { return path_; }
  const std::vector<std::string>& columns() const { return columns_; }

 private:
  struct FileCloser {
    void operator()(std::FILE* f) const { std::fclose(f); }
  };
  enum class OpenMode { Truncate, Append };
  CsvWriter(std::string path, std::vector<std::string> columns, OpenMode mode);
  void write_line(const std::string& line);

  std::string path_;
  std::vector<std::string> columns_;
  std::unique_ptr<std::FILE, FileCloser> file_;
};

// Formats one cell as it appears in the CSV (quoted if it holds a comma, quote or line break).
std::string format_csv_cell(const CsvCell& cell);

// Writes j pretty-printed (2-space indent, trailing newline) so that readers never see a partial file.
void write_json_atomic(const std::string& path, const nlohmann::json& j);
// Reads a JSON file; IoError naming the file if it cannot be read or is not JSON.
nlohmann::json read_json_file(const std::string& path);

}  // namespace msol::io
