// gzip files through zlib: a run record's metrics.csv is kept as metrics.csv.gz (about 40% of its size on the
// committed records), written deterministically (no name, no time in the header: the same text gives the same
// bytes) and read back whole, also when it holds several gzip members one after another (as `cat a.gz b.gz`
// makes).
#pragma once

#include <string>

namespace msol::io {

// The gzip form of `data` (zlib's default level).
std::string gzip_compress(const std::string& data);
// The text of gzip data; throws std::runtime_error naming `what` if it is not valid gzip.
std::string gzip_decompress(const std::string& gz, const std::string& what = "gzip data");
// Writes gzip_compress(data) to `path` atomically (a temporary file beside it, renamed).
void write_gzip_file_atomic(const std::string& path, const std::string& data);
// The decompressed text of the gzip file at `path`; throws naming the file if it cannot be read or is not gzip.
std::string read_gzip_file(const std::string& path);

}  // namespace msol::io
