// CSV writing with RFC 4180 quoting, the resume rewrite that drops rows logged after the checkpoint, and
// atomic JSON files.
#include "io/metrics.h"

#include <fmt/format.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>
#include <system_error>

namespace msol::io {
namespace {

std::string errno_message(int err) { return std::error_code(err, std::generic_category()).message(); }

template <typename T>
std::string format_number(T x) {
  if (std::isnan(x)) return "nan";  // not "-nan": one spelling for every NaN
  return fmt::format("{}", x);
}

std::string quote_if_needed(const std::string& s) {
  if (s.find_first_of(",\"\r\n") == std::string::npos) return s;
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  out += '"';
  return out;
}

std::string join_cells(const std::vector<std::string>& cells) {
  std::string line;
  for (size_t i = 0; i < cells.size(); ++i) {
    if (i > 0) line += ',';
    line += quote_if_needed(cells[i]);
  }
  return line + "\n";
}

void check_columns(const std::vector<std::string>& columns) {
  if (columns.empty()) throw std::invalid_argument("CsvWriter: no columns");
  const std::set<std::string> unique(columns.begin(), columns.end());
  if (unique.size() != columns.size()) throw std::invalid_argument("CsvWriter: duplicate column names");
}

std::string bracketed(const std::vector<std::string>& columns) {
  std::string out = "[";
  for (size_t i = 0; i < columns.size(); ++i) out += (i > 0 ? ", " : "") + columns[i];
  return out + "]";
}

// One CSV record as read back: its cells, where its text is, and whether a line break ended it.
struct CsvRecord {
  std::vector<std::string> cells;
  size_t begin = 0, end = 0;  // byte range in the file, including the line break
  size_t line = 0;            // 1-based line the record starts on
  bool complete = false;
};

std::vector<CsvRecord> parse_csv(const std::string& text) {
  std::vector<CsvRecord> records;
  size_t i = 0, line = 1;
  while (i < text.size()) {
    CsvRecord r;
    r.begin = i;
    r.line = line;
    std::string cell;
    bool quoted = false;
    while (i < text.size()) {
      const char c = text[i++];
      if (quoted) {
        if (c == '"' && i < text.size() && text[i] == '"') {
          cell += '"';
          ++i;
        } else if (c == '"') {
          quoted = false;
        } else {
          if (c == '\n') ++line;
          cell += c;
        }
      } else if (c == '"') {
        quoted = true;
      } else if (c == ',') {
        r.cells.push_back(std::move(cell));
        cell.clear();
      } else if (c == '\n') {
        ++line;
        r.complete = true;
        break;
      } else if (c != '\r') {
        cell += c;
      }
    }
    r.cells.push_back(std::move(cell));
    r.end = i;
    records.push_back(std::move(r));
  }
  return records;
}

bool parse_number(const std::string& s, double& out) {
  if (s.empty()) return false;
  char* end = nullptr;
  out = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

}  // namespace

std::string format_csv_cell(const CsvCell& cell) {
  if (const auto* i = std::get_if<int64_t>(&cell)) return std::to_string(*i);
  if (const auto* f = std::get_if<float>(&cell)) return format_number(*f);
  if (const auto* d = std::get_if<double>(&cell)) return format_number(*d);
  return quote_if_needed(std::get<std::string>(cell));
}

CsvWriter::CsvWriter(std::string path, std::vector<std::string> columns)
    : CsvWriter(std::move(path), std::move(columns), OpenMode::Truncate) {}

CsvWriter::CsvWriter(std::string path, std::vector<std::string> columns, OpenMode mode)
    : path_(std::move(path)), columns_(std::move(columns)) {
  check_columns(columns_);
  file_.reset(std::fopen(path_.c_str(), mode == OpenMode::Append ? "ab" : "wb"));
  if (!file_) throw IoError(fmt::format("cannot open metrics file '{}': {}", path_, errno_message(errno)));
  if (mode == OpenMode::Truncate) write_line(join_cells(columns_));
}

CsvWriter CsvWriter::open_for_resume(std::string path, std::vector<std::string> columns, const std::string& key_column,
                                     double max_key) {
  return open_for_resume(std::move(path), std::move(columns), ResumeCut{key_column, max_key, "", ""});
}

CsvWriter CsvWriter::open_for_resume(std::string path, std::vector<std::string> columns, const ResumeCut& cut) {
  check_columns(columns);
  const std::string& key_column = cut.key_column;
  const double max_key = cut.max_key;
  const auto column_index = [&columns](const std::string& name) {
    const auto it = std::find(columns.begin(), columns.end(), name);
    if (it == columns.end())
      throw std::invalid_argument(fmt::format("CsvWriter: key column '{}' is not one of the columns", name));
    return size_t(it - columns.begin());
  };
  const size_t key_index = column_index(key_column);
  const size_t drop_index = cut.drop_column.empty() ? 0 : column_index(cut.drop_column);

  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return CsvWriter(std::move(path), std::move(columns), OpenMode::Truncate);
  const std::string text = read_file(path, "metrics file");
  const std::vector<CsvRecord> records = parse_csv(text);
  // A header cut short by a crash holds no rows: start the file afresh.
  if (records.empty() || !records.front().complete)
    return CsvWriter(std::move(path), std::move(columns), OpenMode::Truncate);
  if (records.front().cells != columns)
    throw IoError(
        fmt::format("metrics file '{}' has columns {} but this run writes {}; move the old file away or "
                    "use a new run directory",
                    path, bracketed(records.front().cells), bracketed(columns)));

  std::string kept = text.substr(records.front().begin, records.front().end - records.front().begin);
  bool dropped = false;
  for (size_t r = 1; r < records.size(); ++r) {
    const CsvRecord& rec = records[r];
    const bool blank = rec.cells.size() == 1 && rec.cells[0].empty();
    if (!rec.complete || blank) {  // the tail of a crash mid-row, or an empty line
      dropped = true;
      continue;
    }
    if (rec.cells.size() != columns.size())
      throw IoError(fmt::format("metrics file '{}' line {}: {} cells where the header has {}; the file is damaged",
                                path, rec.line, rec.cells.size(), columns.size()));
    double key = 0.0;
    if (!parse_number(rec.cells[key_index], key))
      throw IoError(fmt::format("metrics file '{}' line {}: column '{}' holds '{}', not a number", path, rec.line,
                                key_column, rec.cells[key_index]));
    if (key > max_key || (!cut.drop_column.empty() && rec.cells[drop_index] == cut.drop_value)) {
      dropped = true;
      continue;
    }
    kept += text.substr(rec.begin, rec.end - rec.begin);
  }
  if (dropped) write_file_atomic(path, kept);
  return CsvWriter(std::move(path), std::move(columns), OpenMode::Append);
}

void CsvWriter::write_row(const std::vector<CsvCell>& row) {
  if (row.size() != columns_.size())
    throw std::invalid_argument(
        fmt::format("CsvWriter '{}': row has {} cells, the header has {}", path_, row.size(), columns_.size()));
  std::string line;
  for (size_t i = 0; i < row.size(); ++i) {
    if (i > 0) line += ',';
    line += format_csv_cell(row[i]);
  }
  write_line(line + "\n");
}

void CsvWriter::write_line(const std::string& line) {
  if (!file_) throw std::logic_error("CsvWriter: used after move");
  if (write_failure_injected(path_)) {  // as a full disk: half the row reaches the file
    std::fwrite(line.data(), 1, line.size() / 2, file_.get());
    std::fflush(file_.get());
    throw IoError(fmt::format("cannot write metrics file '{}': {} (injected for testing)", path_, errno_message(ENOSPC)));
  }
  if (std::fwrite(line.data(), 1, line.size(), file_.get()) != line.size() || std::fflush(file_.get()) != 0)
    throw IoError(fmt::format("cannot write metrics file '{}': {}", path_, errno_message(errno)));
}

void write_json_atomic(const std::string& path, const nlohmann::json& j) {
  std::string text;
  try {
    text = j.dump(2) + "\n";
  } catch (const nlohmann::json::exception& e) {
    throw IoError(fmt::format("cannot write '{}': {}", path, e.what()));
  }
  write_file_atomic(path, text);
}

nlohmann::json read_json_file(const std::string& path) {
  const std::string text = read_file(path, "JSON file");
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw IoError(fmt::format("'{}' is not valid JSON ({}); the file is damaged", path, e.what()));
  }
}

}  // namespace msol::io
