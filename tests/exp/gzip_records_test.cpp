// gzip through zlib as the records use it: the round trip, the same bytes for the same text (no time or name in
// the header), several members read one after another, a file that is not gzip refused naming it, and an
// evaluation curve read from a run directory that holds only metrics.csv.gz.
#include "io/gzip.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "exp/aggregate.h"
#include "io/fs.h"
#include "../io/temp_dir.h"

namespace msol::exp {
namespace {
namespace fs = std::filesystem;

TEST(GzipRecords, RoundTripIsExactAndTheBytesDependOnTheTextAlone) {
  std::string text = "step,phase,update,frames_per_task,eval_return\n";
  for (int i = 0; i < 2000; ++i) text += std::to_string(i) + ",train," + std::to_string(i) + ",1000,-5.000000\n";
  const std::string gz = io::gzip_compress(text);
  EXPECT_LT(gz.size() * 5, text.size());                 // repetitive CSV shrinks a lot
  EXPECT_EQ(static_cast<unsigned char>(gz[0]), 0x1fu);  // the gzip magic
  EXPECT_EQ(static_cast<unsigned char>(gz[1]), 0x8bu);
  EXPECT_EQ(gz.substr(4, 4), std::string(4, '\0'));     // mtime 0: deterministic
  EXPECT_EQ(io::gzip_decompress(gz), text);
  EXPECT_EQ(io::gzip_compress(text), gz);
  EXPECT_EQ(io::gzip_decompress(io::gzip_compress("")), "");
  // `cat a.gz b.gz` is one gzip file holding both texts.
  EXPECT_EQ(io::gzip_decompress(io::gzip_compress("a,b\n") + io::gzip_compress("1,2\n")), "a,b\n1,2\n");
}

TEST(GzipRecords, DataThatIsNotGzipIsRefusedNamingIt) {
  io::testing::TempDir tmp;
  const std::string path = (tmp.path() / "metrics.csv.gz").string();
  io::write_file_atomic(path, "step,phase\n1,train\n");
  try {
    io::read_gzip_file(path);
    FAIL() << "read plain text as gzip";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ": not valid gzip"), std::string::npos) << e.what();
  }
  const std::string gz = io::gzip_compress("0123456789abcdef0123456789");
  EXPECT_THROW(io::gzip_decompress(gz.substr(0, gz.size() - 6)), std::runtime_error);  // truncated
}

TEST(GzipRecords, AnEvaluationCurveIsReadFromMetricsCsvGzWhereThereIsNoMetricsCsv) {
  io::testing::TempDir tmp;
  const std::string csv =
      "step,phase,update,frames_per_task,train_return,eval_return,fps,elapsed_s\n"
      "0,transfer,0,0,nan,-5,1,1\n1,transfer,1,100,nan,nan,1,1\n2,transfer,2,200,nan,0.5,1,1\n";
  io::write_gzip_file_atomic((tmp.path() / "metrics.csv.gz").string(), csv);
  const Curve c = read_eval_curve(tmp.path(), "transfer");
  EXPECT_EQ(c.frames, (std::vector<double>{0, 200}));
  EXPECT_EQ(c.values, (std::vector<double>{-5, 0.5}));
  // A plain metrics.csv beside it is the run's own and is read first.
  io::write_file_atomic((tmp.path() / "metrics.csv").string(),
                        "step,phase,update,frames_per_task,train_return,eval_return,fps,elapsed_s\n0,transfer,0,0,nan,1,1,1\n");
  EXPECT_EQ(read_eval_curve(tmp.path(), "transfer").values, (std::vector<double>{1}));
  fs::remove(tmp.path() / "metrics.csv");
  fs::remove(tmp.path() / "metrics.csv.gz");
  EXPECT_THROW(read_eval_curve(tmp.path(), "transfer"), std::runtime_error);
}

}  // namespace
}  // namespace msol::exp
