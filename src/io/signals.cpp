// The stop-signal handler shared by the run loop, the launcher and the Slurm element; see signals.h.
#include "io/signals.h"

#include <unistd.h>

#include <atomic>
#include <cstring>

namespace msol::io {
namespace {

constexpr int kForwardMark = 0x6d736f6c;  // "msol": si_value of a signal passed on by a parent

std::atomic<int> g_first{0};           // the first signal's number
std::atomic<int> g_direct{0}, g_passed{0};  // signals sent to this process directly, and passed on by its parent
std::atomic<pid_t> g_forward{0};
std::atomic<bool> g_stop_at_once{true};
static_assert(std::atomic<int>::is_always_lock_free && std::atomic<pid_t>::is_always_lock_free,
              "the signal handler needs lock-free atomics");

void say(const char* text) {
  const ssize_t ignored = write(STDERR_FILENO, text, std::strlen(text));
  (void)ignored;
}

extern "C" void on_stop_signal(int sig, siginfo_t* info, void*) {
  const bool passed_on = info && info->si_code == SI_QUEUE && info->si_value.sival_int == kForwardMark;
  int expected = 0;
  g_first.compare_exchange_strong(expected, sig);
  const int seen = (passed_on ? g_passed : g_direct).fetch_add(1) + 1;
  if (const pid_t child = g_forward.load(); child > 0) forward_signal(child, sig);
  if (seen < 2 || !g_stop_at_once.load()) return;
  // The second: die of the signal now (it is blocked while this handler runs and arrives as it returns).
  say("msol: a second stop signal: stopping at once (the last checkpoint written is kept)\n");
  struct sigaction dfl {};
  dfl.sa_handler = SIG_DFL;
  sigemptyset(&dfl.sa_mask);
  sigaction(sig, &dfl, nullptr);
  raise(sig);
}

}  // namespace

StopSignals::StopSignals(StopSignalOptions options) {
  g_first.store(0);
  g_direct.store(0);
  g_passed.store(0);
  g_forward.store(0);
  g_stop_at_once.store(options.second_stops_at_once);
  struct sigaction sa {};
  sa.sa_sigaction = on_stop_signal;
  // SA_RESTART while msol's handler is in place, as std::signal had it: a collective's socket calls in other
  // threads are not cut short by a first signal (the work stops at its next step instead).
  sa.sa_flags = SA_SIGINFO | SA_RESTART;
  sigemptyset(&sa.sa_mask);
  sigaddset(&sa.sa_mask, SIGINT);
  sigaddset(&sa.sa_mask, SIGTERM);
  sigaction(SIGINT, &sa, &saved_int_);
  sigaction(SIGTERM, &sa, &saved_term_);
}

StopSignals::~StopSignals() {
  sigaction(SIGINT, &saved_int_, nullptr);
  sigaction(SIGTERM, &saved_term_, nullptr);
  g_forward.store(0);
  g_first.store(0);
}

int StopSignals::pending() const { return g_first.load(); }

void StopSignals::forward_to(pid_t pid) { g_forward.store(pid); }

int pending_stop_signal() { return g_first.load(); }

int forward_signal(pid_t pid, int sig) {
  union sigval value {};
  value.sival_int = kForwardMark;
  return sigqueue(pid, sig, value);
}

}  // namespace msol::io
