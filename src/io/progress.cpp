// Progress line formatting, rate smoothing and the live/plain output policies.
#include "io/progress.h"

#include <fmt/format.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>

namespace msol::io {
namespace {

constexpr double kLiveInterval = 0.2;         // at most 5 redraws per second
constexpr double kPlainInterval = 60.0;       // at least this long between plain lines...
constexpr double kPlainUnknownTotal = 120.0;  // ...or this, when the total is unknown
constexpr double kRateWindow = 0.5;           // shorter windows give a noisy rate
constexpr double kRateTimeConstant = 10.0;    // the smoothed rate follows changes over about this long

bool env_set(const char* name) {
  const char* v = std::getenv(name);
  return v != nullptr && v[0] != '\0';
}

bool auto_live(std::FILE* out) {
  if (out == nullptr || ::isatty(::fileno(out)) == 0 || env_set("CI")) return false;
  const char* term = std::getenv("TERM");
  return term == nullptr || std::strcmp(term, "dumb") != 0;
}

// Three significant digits with an SI suffix: "950", "12.3k", "1.20M". Fixed decimals keep the width steady.
std::string format_count(double x) {
  if (!std::isfinite(x)) return "?";
  const double a = std::fabs(x);
  if (a < 1000.0) {
    if (x == std::floor(x)) return fmt::format("{:.0f}", x);
    return fmt::format("{:.{}f}", x, a < 9.995 ? 2 : a < 99.95 ? 1 : 0);
  }
  static constexpr const char* kSuffix[] = {"k", "M", "G", "T", "P"};
  double scaled = x / 1000.0;
  size_t s = 0;
  while (std::fabs(scaled) >= 999.5 && s + 1 < std::size(kSuffix)) {
    scaled /= 1000.0;
    ++s;
  }
  const double sa = std::fabs(scaled);
  return fmt::format("{:.{}f}{}", scaled, sa < 9.995 ? 2 : sa < 99.95 ? 1 : 0, kSuffix[s]);
}

// "4:05" or "1:02:03"; "?" when not known.
std::string format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0 || seconds > 1e8) return "?";
  const auto total = static_cast<long long>(std::llround(seconds));
  const long long h = total / 3600, m = (total / 60) % 60, s = total % 60;
  if (h > 0) return fmt::format("{}:{:02}:{:02}", h, m, s);
  return fmt::format("{}:{:02}", m, s);
}

int terminal_width(std::FILE* out) {
  winsize ws{};
  if (::ioctl(::fileno(out), TIOCGWINSZ, &ws) == 0 && ws.ws_col > 0) return int(ws.ws_col);
  return 0;
}

// Cuts to at most width bytes without splitting a UTF-8 character.
std::string cut_to(std::string s, int width) {
  if (width <= 0 || s.size() <= size_t(width)) return s;
  size_t n = size_t(width);
  while (n > 0 && (static_cast<unsigned char>(s[n]) & 0xC0) == 0x80) --n;
  s.resize(n);
  return s;
}

}  // namespace

Progress::Progress(std::string label, double total, std::FILE* out, ProgressOptions options)
    : label_(std::move(label)), total_(total), out_(out), options_(std::move(options)) {
  switch (options_.mode) {
    case ProgressMode::Live: live_ = true; break;
    case ProgressMode::Plain: live_ = false; break;
    case ProgressMode::Auto: live_ = auto_live(out_); break;
  }
  start_ = now();
  last_line_ = start_;
  last_draw_ = -std::numeric_limits<double>::infinity();
  window_start_ = start_;
}

Progress::~Progress() {
  if (drawn_ && out_ != nullptr) {
    std::fputc('\n', out_);
    std::fflush(out_);
  }
}

double Progress::now() const {
  if (options_.clock) return options_.clock();
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void Progress::update(double done, const ProgressFields& fields) {
  if (finished_) return;
  const double t = now();
  done_ = done;
  fields_ = fields;

  if (t - window_start_ >= kRateWindow) {
    const double window_rate = (done - window_done_) / (t - window_start_);
    if (!has_rate_) {
      rate_ = window_rate;
      has_rate_ = true;
    } else {
      const double weight = 1.0 - std::exp(-(t - window_start_) / kRateTimeConstant);
      rate_ += weight * (window_rate - rate_);
    }
    window_start_ = t;
    window_done_ = done;
  }

  if (out_ == nullptr) return;
  if (live_) {
    if (t - last_draw_ >= kLiveInterval) {
      last_draw_ = t;
      draw_live();
    }
    return;
  }
  if (total_ > 0) {
    const auto tenth = static_cast<long>(std::floor(std::min(done / total_, 1.0) * 10.0));
    if (tenth > last_tenth_ && t - last_line_ >= kPlainInterval) {
      last_tenth_ = tenth;
      last_line_ = t;
      emit_plain();
    }
  } else if (t - last_line_ >= kPlainUnknownTotal) {
    last_line_ = t;
    emit_plain();
  }
}

void Progress::finish() {
  if (finished_) return;
  finished_ = true;
  if (out_ == nullptr) return;
  if (live_) {
    draw_live();
    std::fputc('\n', out_);
    std::fflush(out_);
    drawn_ = false;
  } else {
    emit_plain();
  }
}

std::string Progress::status_line() const {
  const double elapsed = now() - start_;
  // Before the first rate window closes the rate is not known yet; at the end the average is what counts.
  const double average = elapsed >= kRateWindow ? done_ / elapsed : std::nan("");
  const double rate = finished_ || !has_rate_ ? average : rate_;
  std::string line = label_;
  if (total_ > 0) {
    line += fmt::format(" {}/{} {:3.0f}%", format_count(done_), format_count(total_), 100.0 * done_ / total_);
  } else {
    line += " " + format_count(done_);
  }
  line += fmt::format(" | {}/s | {} elapsed", format_count(rate), format_duration(elapsed));
  if (total_ > 0 && !finished_) {
    const double left = rate > 0 ? (total_ - done_) / rate : std::nan("");
    line += fmt::format(", {} left", format_duration(std::max(left, 0.0)));
  }
  if (!fields_.empty()) {
    line += " |";
    for (const auto& [name, value] : fields_) line += fmt::format(" {} {}", name, value);
  }
  return line;
}

void Progress::emit_plain() {
  const std::string line = status_line() + "\n";
  std::fputs(line.c_str(), out_);
  std::fflush(out_);
}

void Progress::draw_live() {
  const int width = options_.width > 0 ? options_.width : terminal_width(out_);
  // Leaves the last column free: writing into it makes some terminals wrap before the '\r'.
  const std::string line = "\r" + cut_to(status_line(), width > 1 ? width - 1 : 0) + "\x1b[K";
  std::fputs(line.c_str(), out_);
  std::fflush(out_);
  drawn_ = true;
}

}  // namespace msol::io
