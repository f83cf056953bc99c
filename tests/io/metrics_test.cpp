// Metrics files: CSV cells that read back exactly, resume that drops rows logged after the checkpoint and
// refuses a different header, and atomic JSON.
#include "io/metrics.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cmath>
#include <cstdlib>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>

#include "temp_dir.h"

namespace msol::io {
namespace {

using testing::read_text;
using testing::TempDir;
using testing::write_text;

#define EXPECT_CONTAINS(haystack, needle) \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) << "'" << (needle) << "' not in: " << (haystack)

const std::vector<std::string> kColumns = {"step", "return", "loss"};

std::string log_with_steps(const TempDir& dir, const std::vector<int64_t>& steps) {
  const std::string path = dir.file("progress.csv");
  CsvWriter csv(path, kColumns);
  for (const int64_t s : steps) csv.write_row({s, double(s) / 10.0, 0.5f});
  return path;
}

ino_t inode_of(const std::string& path) {
  struct stat st {};
  stat(path.c_str(), &st);
  return st.st_ino;
}

TEST(CsvWriter, WritesTheHeaderAndOneLinePerRowFlushedAsWritten) {
  TempDir dir;
  CsvWriter csv(dir.file("m.csv"), {"step", "return", "name"});
  csv.write_row({int64_t{1}, 0.1f, std::string("plain")});
  EXPECT_EQ(read_text(dir.file("m.csv")), "step,return,name\n1,0.1,plain\n");  // visible before close
  csv.write_row({int64_t{2}, -2.5, std::string("with, comma and \"quotes\"")});
  EXPECT_EQ(read_text(dir.file("m.csv")), "step,return,name\n1,0.1,plain\n2,-2.5,\"with, comma and \"\"quotes\"\"\"\n");
}

TEST(CsvWriter, FloatsAndDoublesAreWrittenShortAndReadBackExactly) {
  EXPECT_EQ(format_csv_cell(0.1f), "0.1");
  EXPECT_EQ(format_csv_cell(0.1), "0.1");
  EXPECT_EQ(format_csv_cell(1e-7), "1e-07");
  EXPECT_EQ(format_csv_cell(int64_t{10000000000}), "10000000000");
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1e6, 1e6);
  for (int i = 0; i < 1000; ++i) {
    const double d = u(rng) * std::pow(10.0, double(i % 40 - 20));
    EXPECT_EQ(std::strtod(format_csv_cell(d).c_str(), nullptr), d);
    const auto f = float(d);
    EXPECT_EQ(std::strtof(format_csv_cell(f).c_str(), nullptr), f);
  }
}

TEST(CsvWriter, NanIsAlwaysWrittenAsNan) {
  EXPECT_EQ(format_csv_cell(std::numeric_limits<double>::quiet_NaN()), "nan");
  EXPECT_EQ(format_csv_cell(-std::numeric_limits<double>::quiet_NaN()), "nan");
  EXPECT_EQ(format_csv_cell(std::numeric_limits<float>::quiet_NaN()), "nan");
  EXPECT_EQ(format_csv_cell(-std::numeric_limits<double>::infinity()), "-inf");
}

TEST(CsvWriter, RowOfTheWrongWidthIsAProgrammingError) {
  TempDir dir;
  CsvWriter csv(dir.file("m.csv"), kColumns);
  EXPECT_THROW(csv.write_row({int64_t{1}}), std::invalid_argument);
  EXPECT_THROW(CsvWriter(dir.file("d.csv"), {"a", "a"}), std::invalid_argument);
}

TEST(CsvWriter, UnwritablePathIsAnIoErrorNamingIt) {
  try {
    CsvWriter csv("/nonexistent/dir/m.csv", kColumns);
    FAIL();
  } catch (const IoError& e) {
    EXPECT_CONTAINS(e.what(), "cannot open metrics file '/nonexistent/dir/m.csv'");
  }
}

TEST(CsvWriter, ResumeDropsRowsAfterMaxKeyAndAppends) {
  TempDir dir;
  const std::string path = log_with_steps(dir, {100, 200, 300, 400, 500});
  {
    CsvWriter csv = CsvWriter::open_for_resume(path, kColumns, "step", 300);
    csv.write_row({int64_t{400}, 99.0, 0.25f});
  }
  EXPECT_EQ(read_text(path), "step,return,loss\n100,10,0.5\n200,20,0.5\n300,30,0.5\n400,99,0.25\n");
}

TEST(CsvWriter, ResumeRefusesAFileWithADifferentHeader) {
  TempDir dir;
  const std::string path = log_with_steps(dir, {100});
  const std::string before = read_text(path);
  try {
    CsvWriter::open_for_resume(path, {"step", "return", "entropy"}, "step", 100);
    FAIL();
  } catch (const IoError& e) {
    EXPECT_CONTAINS(e.what(), path);
    EXPECT_CONTAINS(e.what(), "has columns [step, return, loss] but this run writes [step, return, entropy]");
  }
  EXPECT_EQ(read_text(path), before);
}

TEST(CsvWriter, ResumeDropsALastRowCutShortByACrash) {
  TempDir dir;
  const std::string path = log_with_steps(dir, {100, 200});
  write_text(path, read_text(path) + "300,3");
  CsvWriter::open_for_resume(path, kColumns, "step", 1000).write_row({int64_t{300}, 30.0, 0.5f});
  EXPECT_EQ(read_text(path), "step,return,loss\n100,10,0.5\n200,20,0.5\n300,30,0.5\n");
}

TEST(CsvWriter, ResumeWithNothingToDropAppendsToTheSameFile) {
  TempDir dir;
  const std::string path = log_with_steps(dir, {100, 200});
  const ino_t before = inode_of(path);
  CsvWriter::open_for_resume(path, kColumns, "step", 200).write_row({int64_t{300}, 30.0, 0.5f});
  EXPECT_EQ(inode_of(path), before);
  EXPECT_EQ(read_text(path), "step,return,loss\n100,10,0.5\n200,20,0.5\n300,30,0.5\n");
}

TEST(CsvWriter, ResumeOfAMissingFileCreatesItWithTheHeader) {
  TempDir dir;
  CsvWriter::open_for_resume(dir.file("new.csv"), kColumns, "step", 0).write_row({int64_t{1}, 1.0, 1.0f});
  EXPECT_EQ(read_text(dir.file("new.csv")), "step,return,loss\n1,1,1\n");
}

TEST(CsvWriter, ResumeKeepsQuotedCellsWithLineBreaksIntact) {
  TempDir dir;
  const std::string path = dir.file("notes.csv");
  {
    CsvWriter csv(path, {"step", "note"});
    csv.write_row({int64_t{1}, std::string("two\nlines, \"quoted\"")});
    csv.write_row({int64_t{2}, std::string("dropped")});
  }
  CsvWriter::open_for_resume(path, {"step", "note"}, "step", 1);
  EXPECT_EQ(read_text(path), "step,note\n1,\"two\nlines, \"\"quoted\"\"\"\n");
}

TEST(CsvWriter, ResumeRefusesADamagedRowInsteadOfDroppingIt) {
  TempDir dir;
  const std::string path = dir.file("bad.csv");
  write_text(path, "step,return,loss\n100,1,2\n200,1\n300,1,2\n");
  try {
    CsvWriter::open_for_resume(path, kColumns, "step", 1000);
    FAIL();
  } catch (const IoError& e) {
    EXPECT_CONTAINS(e.what(), "line 3: 2 cells where the header has 3");
  }
  write_text(path, "step,return,loss\nabc,1,2\n");
  EXPECT_THROW(CsvWriter::open_for_resume(path, kColumns, "step", 1000), IoError);
  EXPECT_THROW(CsvWriter::open_for_resume(path, kColumns, "nope", 1000), std::invalid_argument);
}

TEST(WriteJsonAtomic, WritesPrettyJsonAndReplacesTheOldFile) {
  TempDir dir;
  const std::string path = dir.file("summary.json");
  write_json_atomic(path, {{"return", 1.5}});
  write_json_atomic(path, {{"return", 2.5}, {"seed", 3}});
  EXPECT_EQ(read_text(path), "{\n  \"return\": 2.5,\n  \"seed\": 3\n}\n");
  EXPECT_THROW(write_json_atomic(dir.file("no/dir/x.json"), {{"a", 1}}), IoError);
  EXPECT_THROW(write_json_atomic(path, {{"bad", std::string("\xff")}}), IoError);
  EXPECT_EQ(nlohmann::json::parse(read_text(path))["seed"], 3);
}

}  // namespace
}  // namespace msol::io
