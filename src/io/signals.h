// The one handler of SIGINT and SIGTERM of msol's processes (`msol train`'s run loop, the experiment launcher, a
// Slurm element), here in the torch-free io library so that src/exp can use it. While a StopSignals lives, the
// first signal asks the work to stop at its next step (pending()); a second one of the same origin stops the
// process at once (it dies of the signal: a hung collective does not wait out its timeout). A parent can pass
// every signal on to the child that does the work (forward_to); a signal passed on is told apart from one sent
// to the child directly, so that Slurm signalling both (the child directly, the parent forwarding) counts once.
// The actions found are saved and restored whole with sigaction (flags such as Python's SA_ONSTACK included).
#pragma once

#include <signal.h>
#include <sys/types.h>

namespace msol::io {

struct StopSignalOptions {
  // false: a second signal is only counted (a parent that forwards every signal and records how its child ended).
  bool second_stops_at_once = true;
};

class StopSignals {
 public:
  explicit StopSignals(StopSignalOptions options = {});
  ~StopSignals();  // the saved actions restored (with sigaction, whole)
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;
  int pending() const;  // the first signal's number, or 0
  // Every signal from now on is also sent (marked as passed on) to `pid`; 0: to nobody.
  void forward_to(pid_t pid);

 private:
  struct sigaction saved_int_ {}, saved_term_ {};
};

// The first stop signal of the live StopSignals, 0 if none (or no StopSignals lives).
int pending_stop_signal();
// Sends `sig` to `pid` marked as passed on by a parent (sigqueue with msol's mark).
int forward_signal(pid_t pid, int sig);

}  // namespace msol::io
