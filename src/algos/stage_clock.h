// Where an update's time goes (`msol bench`'s breakdown): learners and update strategies mark their stages
// with StageScope; nothing is timed unless a StageClock is installed on the thread (then each mark costs two
// clock reads). Stages nest: an inner stage's time is charged to it, not to the stage around it.
#pragma once

#include <array>
#include <chrono>
#include <cstddef>

namespace msol::algos {

enum class Stage : int { Other = 0, Env, Rollout, Forward, Backward, Optimizer };
constexpr size_t kStageCount = 6;
constexpr const char* kStageNames[kStageCount] = {"other", "env", "rollout", "forward", "backward", "optimizer"};

class StageClock {
 public:
  using Clock = std::chrono::steady_clock;
  // Times this thread's stages from now until the clock is destroyed; one clock per thread at a time.
  StageClock() : previous_(current_ref()), since_(Clock::now()) { current_ref() = this; }
  ~StageClock() { current_ref() = previous_; }
  StageClock(const StageClock&) = delete;
  StageClock& operator=(const StageClock&) = delete;

  static StageClock* current() { return current_ref(); }
  // Charges the time since the last switch to the running stage; returns it, and `s` runs from now.
  Stage enter(Stage s) {
    charge();
    const Stage before = running_;
    running_ = s;
    return before;
  }
  // Seconds per stage so far (the running stage's up to now).
  std::array<double, kStageCount> seconds() {
    charge();
    return seconds_;
  }

 private:
  void charge() {
    const Clock::time_point now = Clock::now();
    seconds_[size_t(running_)] += std::chrono::duration<double>(now - since_).count();
    since_ = now;
  }
  static StageClock*& current_ref() {
    thread_local StageClock* clock = nullptr;
    return clock;
  }
  StageClock* previous_;
  Clock::time_point since_;
  Stage running_ = Stage::Other;
  std::array<double, kStageCount> seconds_{};
};

// Marks the code in its scope as stage `s` of the thread's StageClock, if one is installed.
class StageScope {
 public:
  explicit StageScope(Stage s) : clock_(StageClock::current()) {
    if (clock_) outer_ = clock_->enter(s);
  }
  ~StageScope() {
    if (clock_) clock_->enter(outer_);
  }
  StageScope(const StageScope&) = delete;
  StageScope& operator=(const StageScope&) = delete;

 private:
  StageClock* clock_;
  Stage outer_ = Stage::Other;
};

}  // namespace msol::algos
