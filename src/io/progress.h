// Progress reporting for long runs: a live status line on a terminal, and a few plain lines in logs and CI
// (a 20-minute job prints about ten), each with done/total, percentage, rate, time left and chosen fields.
#pragma once

#include <cstdio>
#include <functional>
#include <string>
#include <utility>
#include <vector>

namespace msol::io {

enum class ProgressMode {
  Auto,   // Live if the output is a terminal and the CI environment variable is unset or empty, else Plain
  Live,   // one line rewritten in place with '\r', at most 5 times per second
  Plain,  // whole lines, only when a further 10% is done and 60 s have passed since the last line
};

struct ProgressOptions {
  ProgressMode mode = ProgressMode::Auto;
  // Monotonic seconds; empty means std::chrono::steady_clock. Tests pass a fake clock.
  std::function<double()> clock;
  // Live mode: the line is cut to this many columns; 0 means the terminal's width when it can be read.
  int width = 0;
};

// Named values shown after the counters, e.g. {{"return", "-1.23"}, {"loss", "0.51"}}.
using ProgressFields = std::vector<std::pair<std::string, std::string>>;

class Progress {
 public:
  // total <= 0 means unknown: no percentage or time left, and plain lines every 120 s.
  Progress(std::string label, double total, std::FILE* out = stderr, ProgressOptions options = {});
  // Ends a live line that finish() did not, so that later output starts on a line of its own.
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void update(double done, const ProgressFields& fields = {});
  // Shows the final state on a line of its own; later calls do nothing.
  void finish();

  bool live() const { return live_; }
  // The status as it would be shown now, without '\r' or a line break.
  std::string status_line() const;

 private:
  double now() const;
  void emit_plain();
  void draw_live();

  std::string label_;
  double total_ = 0.0;
  std::FILE* out_ = nullptr;
  ProgressOptions options_;
  bool live_ = false;
  bool finished_ = false;
  bool drawn_ = false;  // a live line is on screen and not yet ended

  double start_ = 0.0;
  double done_ = 0.0;
  ProgressFields fields_;
  double last_draw_ = 0.0;
  double last_line_ = 0.0;
  long last_tenth_ = 0;  // plain mode: tenths of the total reached at the last line

  // Rate smoothed over windows of at least kRateWindow seconds, weighted by their duration.
  double rate_ = 0.0;
  bool has_rate_ = false;
  double window_start_ = 0.0;
  double window_done_ = 0.0;
};

}  // namespace msol::io
