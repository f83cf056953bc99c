// gzip through zlib: see gzip.h.
#include "io/gzip.h"

#include <zlib.h>

#include <fmt/format.h>

#include <algorithm>
#include <climits>
#include <stdexcept>

#include "io/fs.h"

namespace msol::io {

std::string gzip_compress(const std::string& data) {
  z_stream s{};
  // windowBits 15 + 16: a gzip header and trailer; zlib writes mtime 0 and no name, so the bytes depend on the data.
  if (deflateInit2(&s, Z_DEFAULT_COMPRESSION, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK)
    throw std::runtime_error("gzip: deflateInit2 failed");
  std::string out;
  out.resize(deflateBound(&s, uLong(data.size())) + 32);
  s.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  s.avail_in = uInt(data.size());
  s.next_out = reinterpret_cast<Bytef*>(out.data());
  s.avail_out = uInt(out.size());
  if (data.size() > UINT_MAX || out.size() > UINT_MAX) {
    deflateEnd(&s);
    throw std::runtime_error("gzip: data too large");
  }
  const int rc = deflate(&s, Z_FINISH);
  const size_t written = size_t(s.total_out);
  deflateEnd(&s);
  if (rc != Z_STREAM_END) throw std::runtime_error("gzip: deflate did not finish");
  out.resize(written);
  return out;
}

std::string gzip_decompress(const std::string& gz, const std::string& what) {
  std::string out;
  size_t pos = 0;
  char buffer[1 << 16];
  while (pos < gz.size()) {  // one member after another
    z_stream s{};
    if (inflateInit2(&s, 15 + 16) != Z_OK) throw std::runtime_error(fmt::format("{}: inflateInit2 failed", what));
    s.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(gz.data() + pos));
    s.avail_in = uInt(std::min<size_t>(gz.size() - pos, UINT_MAX));
    int rc = Z_OK;
    while (rc != Z_STREAM_END) {
      s.next_out = reinterpret_cast<Bytef*>(buffer);
      s.avail_out = sizeof buffer;
      rc = inflate(&s, Z_NO_FLUSH);
      if (rc != Z_OK && rc != Z_STREAM_END) {
        inflateEnd(&s);
        throw std::runtime_error(fmt::format("{}: not valid gzip ({})", what, s.msg ? s.msg : "truncated"));
      }
      out.append(buffer, sizeof buffer - s.avail_out);
      if (rc == Z_OK && s.avail_in == 0 && s.avail_out != 0) {
        inflateEnd(&s);
        throw std::runtime_error(fmt::format("{}: not valid gzip (truncated)", what));
      }
    }
    pos += size_t(s.total_in);
    inflateEnd(&s);
  }
  if (gz.empty()) throw std::runtime_error(fmt::format("{}: not valid gzip (empty)", what));
  return out;
}

void write_gzip_file_atomic(const std::string& path, const std::string& data) {
  write_file_atomic(path, gzip_compress(data));
}

std::string read_gzip_file(const std::string& path) { return gzip_decompress(read_file(path, "gzip file"), path); }

}  // namespace msol::io
