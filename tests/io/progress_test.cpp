// Progress: few plain lines in logs, a rate-limited live line on terminals, and what the line shows.
#include "io/progress.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>

namespace msol::io {
namespace {

#define EXPECT_CONTAINS(haystack, needle) \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) << "'" << (needle) << "' not in: " << (haystack)

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};
using File = std::unique_ptr<std::FILE, FileCloser>;

std::string contents(std::FILE* f) {
  std::fflush(f);
  std::rewind(f);
  std::string out;
  char buffer[4096];
  size_t n = 0;
  while ((n = std::fread(buffer, 1, sizeof buffer, f)) > 0) out.append(buffer, n);
  return out;
}

// A clock the test moves by hand.
struct FakeClock {
  double now = 1000.0;
  ProgressOptions options(ProgressMode mode) {
    ProgressOptions o;
    o.mode = mode;
    o.clock = [this] { return now; };
    o.width = 200;
    return o;
  }
};

// Simulates a job of `seconds` with an update every `step` seconds, done growing linearly to total.
std::string run_job(ProgressMode mode, double seconds, double step, double total = 1e6) {
  File out(std::tmpfile());
  FakeClock clock;
  Progress progress("train", total, out.get(), clock.options(mode));
  const double start = clock.now;
  for (double t = 0; t <= seconds; t += step) {
    clock.now = start + t;
    progress.update(total * t / seconds, {{"return", "-1.23"}});
  }
  progress.finish();
  return contents(out.get());
}

TEST(Progress, PlainModePrintsAboutTenLinesForATwentyMinuteJob) {
  const std::string text = run_job(ProgressMode::Plain, 20 * 60, 0.01);  // 120000 updates
  const auto lines = std::count(text.begin(), text.end(), '\n');
  EXPECT_GE(lines, 9);
  EXPECT_LE(lines, 11);
  EXPECT_EQ(text.find('\r'), std::string::npos);
}

TEST(Progress, PlainModeWaitsAMinuteBetweenLinesForAShortJob) {
  const std::string text = run_job(ProgressMode::Plain, 100, 0.01);
  EXPECT_LE(std::count(text.begin(), text.end(), '\n'), 2);  // one at 60 s, and the final line
}

TEST(Progress, PlainModeWithUnknownTotalPrintsEveryTwoMinutes) {
  const std::string text = run_job(ProgressMode::Plain, 20 * 60, 0.1, /*total=*/0);
  EXPECT_LE(std::count(text.begin(), text.end(), '\n'), 11);
  EXPECT_EQ(text.find('%'), std::string::npos);
}

TEST(Progress, LiveModeRedrawsAtMostFiveTimesPerSecond) {
  const std::string text = run_job(ProgressMode::Live, 10, 0.001);
  const auto redraws = std::count(text.begin(), text.end(), '\r');
  EXPECT_GE(redraws, 45);
  EXPECT_LE(redraws, 52);
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1);  // only finish() ends the line
  EXPECT_EQ(text.back(), '\n');
}

TEST(Progress, LineShowsLabelCountsPercentRateTimeLeftAndFields) {
  FakeClock clock;
  Progress progress("train", 100000, nullptr, clock.options(ProgressMode::Plain));
  for (int i = 1; i <= 50; ++i) {
    clock.now += 1.0;
    progress.update(1000.0 * i, {{"return", "-1.23"}, {"loss", "0.5"}});
  }
  const std::string line = progress.status_line();
  EXPECT_CONTAINS(line, "train 50.0k/100k  50%");
  EXPECT_CONTAINS(line, "| 1.00k/s |");
  EXPECT_CONTAINS(line, "0:50 elapsed, 0:50 left");
  EXPECT_CONTAINS(line, "| return -1.23 loss 0.5");
}

TEST(Progress, RateFollowsASlowdown) {
  FakeClock clock;
  Progress progress("train", 1e9, nullptr, clock.options(ProgressMode::Plain));
  double done = 0;
  for (int i = 0; i < 100; ++i) {
    clock.now += 1.0;
    progress.update(done += 1000);
  }
  for (int i = 0; i < 100; ++i) {
    clock.now += 1.0;
    progress.update(done += 100);
  }
  EXPECT_CONTAINS(progress.status_line(), "| 100/s |");
}

TEST(Progress, FinishEndsTheLineOnceAndLaterCallsDoNothing) {
  File out(std::tmpfile());
  FakeClock clock;
  {
    Progress progress("eval", 10, out.get(), clock.options(ProgressMode::Live));
    progress.update(5);
    clock.now += 2;
    progress.update(10);
    progress.finish();
    const std::string once = contents(out.get());
    progress.finish();
    progress.update(3);
    EXPECT_EQ(contents(out.get()), once);
  }
  const std::string text = contents(out.get());
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1);
  EXPECT_CONTAINS(text, "eval 10/10 100%");
}

TEST(Progress, LiveLineLeftUnfinishedIsEndedWhenDestroyed) {
  File out(std::tmpfile());
  FakeClock clock;
  { Progress("train", 10, out.get(), clock.options(ProgressMode::Live)).update(1); }
  EXPECT_EQ(contents(out.get()).back(), '\n');
}

TEST(Progress, LiveLineIsCutToTheWidth) {
  File out(std::tmpfile());
  FakeClock clock;
  ProgressOptions options = clock.options(ProgressMode::Live);
  options.width = 30;
  Progress progress("train", 10, out.get(), options);
  progress.update(1, {{"a-very-long-field-name", "with a long value"}});
  const std::string text = contents(out.get());
  EXPECT_EQ(text, "\r" + progress.status_line().substr(0, 29) + "\x1b[K");
}

TEST(Progress, AutoModeIsPlainForAFile) {
  File out(std::tmpfile());
  EXPECT_FALSE(Progress("x", 1, out.get()).live());
}

// A pseudo-terminal, so that isatty() is true.
struct Pty {
  int master = -1;
  File slave;
  Pty() {
    master = ::posix_openpt(O_RDWR | O_NOCTTY);
    if (master < 0 || ::grantpt(master) != 0 || ::unlockpt(master) != 0) return;
    const char* name = ::ptsname(master);
    if (name != nullptr) slave.reset(std::fopen(name, "w"));
  }
  ~Pty() {
    slave.reset();
    if (master >= 0) ::close(master);
  }
};

// Sets or unsets an environment variable for one scope.
struct ScopedEnv {
  std::string name;
  std::optional<std::string> saved;
  ScopedEnv(std::string n, const char* value) : name(std::move(n)) {
    if (const char* old = std::getenv(name.c_str())) saved = old;
    if (value != nullptr)
      ::setenv(name.c_str(), value, 1);
    else
      ::unsetenv(name.c_str());
  }
  ~ScopedEnv() {
    if (saved)
      ::setenv(name.c_str(), saved->c_str(), 1);
    else
      ::unsetenv(name.c_str());
  }
};

TEST(Progress, AutoModeIsLiveOnATerminalUnlessCIIsSet) {
  Pty pty;
  if (!pty.slave) GTEST_SKIP() << "no pseudo-terminal available";
  ScopedEnv term("TERM", "xterm");
  {
    ScopedEnv ci("CI", nullptr);
    EXPECT_TRUE(Progress("x", 1, pty.slave.get()).live());
  }
  {
    ScopedEnv ci("CI", "");
    EXPECT_TRUE(Progress("x", 1, pty.slave.get()).live());
  }
  {
    ScopedEnv ci("CI", "true");
    EXPECT_FALSE(Progress("x", 1, pty.slave.get()).live());
  }
}

}  // namespace
}  // namespace msol::io
