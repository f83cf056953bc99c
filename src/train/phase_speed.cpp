// Speed measurement of one phase outside any run directory: a fresh method's learner timed over whole update
// cycles, alone or as several copies side by side on threads (`msol bench`, `msol experiment --plan`).
#include <atomic>
#include <chrono>
#include <exception>
#include <thread>
#include <vector>

#include "train/registry.h"
#include "train/run_loop.h"
#include "train/run_phases.h"
#include "train/threads.h"

namespace msol::train {

MeasuredPhase::MeasuredPhase(const io::Config& config, const std::string& phase)
    : rc(resolve_run_config(config)), family(envs::make_family(rc.env.family, rc.env.family_settings)) {
  pin_threads(rc.threads);
  torch::manual_seed(rc.seed);
  method = method_info(config.get_string("algo")).make(MethodContext{config, rc, *family});
  method->init(Start::Fresh, nullptr, "");
  plan = loop::train_plan(rc);
  if (phase == "transfer") {
    plan = loop::transfer_plan(rc);
    method->before_transfer();
  }
  learner = method->learner(plan);
}

int64_t MeasuredPhase::frames_per_update() const {
  return method->frames_per_update(plan) * learner->engine().num_tasks();
}

double MeasuredPhase::fps(int64_t updates, double seconds) const {
  return double(updates) * double(frames_per_update()) / std::max(seconds, 1e-9);
}

PhaseSpeed measure_phase_speed(const io::Config& config, const std::string& phase, double min_seconds, int copies) {
  copies = std::max(1, copies);
  std::vector<std::unique_ptr<MeasuredPhase>> runs;
  for (int i = 0; i < copies; ++i) runs.push_back(std::make_unique<MeasuredPhase>(config, phase));
  std::vector<PhaseSpeed> speeds(static_cast<size_t>(copies));
  std::vector<std::exception_ptr> errors(static_cast<size_t>(copies));
  std::atomic<int> warm{0};
  using Clock = std::chrono::steady_clock;
  const auto seconds_since = [](Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); };
  auto measure = [&](size_t i) {
    try {
      MeasuredPhase& m = *runs[i];
      m.learner->update(0);
      // The timed updates of every copy start together.
      for (++warm; warm.load() < copies;) std::this_thread::yield();
      int64_t updates = 0;
      const int64_t cycle = std::max<int64_t>(1, m.learner->speed_cycle());
      const auto t0 = Clock::now();
      do m.learner->update(1 + updates++);
      while (seconds_since(t0) < min_seconds || updates % cycle != 0);
      speeds[i].fps = m.fps(updates, seconds_since(t0));
      const auto t1 = Clock::now();
      m.learner->evaluate();
      speeds[i].eval_seconds = seconds_since(t1);
    } catch (...) {
      errors[i] = std::current_exception();
      ++warm;  // never leave the others waiting
    }
  };
  if (copies == 1) {
    measure(0);
  } else {
    std::vector<std::thread> threads;
    for (size_t i = 0; i < size_t(copies); ++i) threads.emplace_back(measure, i);
    for (std::thread& t : threads) t.join();
  }
  for (const std::exception_ptr& e : errors)
    if (e) std::rethrow_exception(e);
  PhaseSpeed out;
  for (const PhaseSpeed& s : speeds) {
    out.fps += s.fps / double(copies);
    out.eval_seconds = std::max(out.eval_seconds, s.eval_seconds);
  }
  return out;
}

}  // namespace msol::train
