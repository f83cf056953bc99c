// Option diagnostics of a run, computed from plain buffers so that they can be checked on hand-built rollouts:
// per option its share of steps, the mean duration of its activations, its termination rate and mean KL to its
// prior; the master's entropy; and the collapse measure between the options' action distributions. No torch.
#pragma once

#include <cstdint>
#include <limits>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

namespace msol::train {

// The steps of one rollout of `envs` envs, time-major (row t*envs + i), as the learners store them.
struct OptionRollout {
  int64_t steps = 0;
  const int64_t* option = nullptr;  // the option active at each step; values >= options are not options (primitives)
  const float* chosen = nullptr;    // 1 where the master chose at this step (an activation begins; always at a start)
  const float* ended = nullptr;     // 1 where the episode ended with this step (terminated or truncated)
  const float* kl = nullptr;        // optional: per-step estimate of KL(posterior || prior) of the active option
  const float* master_entropy = nullptr;  // optional: entropy of the master's choice, counted where chosen
};

constexpr double kNoValue = std::numeric_limits<double>::quiet_NaN();

// One window of diagnostics (NaN where there was nothing to measure).
struct OptionWindow {
  std::vector<double> share;             // steps run by the option / all steps
  std::vector<double> duration;          // mean steps of the option's activations that ended in the window
  std::vector<double> termination_rate;  // steps where the option, active before, ended / steps it could continue
  std::vector<double> kl;                // mean per-step KL estimate while the option was active
  double master_entropy = kNoValue;      // mean entropy of the master at the steps where it chose
};

// Accumulates OptionRollouts into windows. An activation runs from the step where the master chose the option
// up to the step before the next choice, or up to the end of its episode (an option cut short by the episode's
// end counts as ended there). Activations still open at the end of a window count in the window where they end;
// the termination rate counts every step where an option that was active could have continued (not the first
// step of an episode), so re-choosing the same option counts as a termination.
class OptionStats {
 public:
  OptionStats(int options, int envs);
  int options() const { return options_; }
  void add(const OptionRollout& rollout);
  // The window's diagnostics; the window then starts afresh (open activations carry on).
  OptionWindow take();
  // Window sums and each env's open activation, for checkpoints: set_state(state()) continues exactly.
  std::vector<double> state() const;
  void set_state(const std::vector<double>& state);  // throws std::invalid_argument on a wrong size

 private:
  enum Sum : size_t { kSteps, kActivations, kDurationSum, kTerminations, kCanContinue, kKlSum, kSumsPerOption };
  double& sum(int option, Sum s) { return sums_[size_t(option) * kSumsPerOption + s]; }
  int options_, envs_;
  std::vector<double> sums_;                       // [options, kSumsPerOption]
  double all_steps_ = 0.0, entropy_sum_ = 0.0, entropy_count_ = 0.0;
  std::vector<int64_t> active_;                    // each env's open activation's option, or -1 (none)
  std::vector<int64_t> open_length_;               // its steps so far
};

// The closest pair of options by the collapse measure.
struct OptionPair {
  int a = -1, b = -1;
  double distance = kNoValue;
};

// The collapse measure: for options i, j, the mean over the given states s of the total-variation distance
// 0.5 * sum_a |p(a|s,i) - p(a|s,j)| between their action distributions (MSOL: the priors p^L; MLSH: the
// sub-policies; Option-Critic: the intra-option policies). 0 = the options act identically at these states,
// 1 = they never pick the same action.
struct OptionDistances {
  int options = 0;
  std::vector<double> mean_tv;  // [options, options], symmetric, 0 on the diagonal
  OptionPair closest;           // no pair (a = -1) with fewer than two options or no states
};
// probs: [rows, options, actions] row-major probabilities.
OptionDistances option_distances(const float* probs, int64_t rows, int options, int actions);
// The same for options with diagonal Gaussian actions (tanh-squashed or not: a bijection leaves the total variation
// unchanged), mean and log_std [rows, options, dim] row-major. The total variation of two Gaussians has no closed
// form; each pair's distance is its upper bound from the Bhattacharyya coefficient, sqrt(1 - BC^2), so that the
// collapse alarm (distance < threshold) never fires for options that differ by more than the threshold.
OptionDistances gaussian_option_distances(const float* mean, const float* log_std, int64_t rows, int options, int dim);

// The default of log.collapse_threshold: options whose actions differ in less than 10% of the probability mass
// on average over the visited states act alike. Options at initialisation (near-uniform priors) are below it.
constexpr double kDefaultCollapseThreshold = 0.1;
inline bool collapsed(const OptionPair& p, double threshold) { return p.a >= 0 && p.distance < threshold; }

// What a learner with options reports for the last metrics window.
struct OptionReport {
  OptionWindow window;
  OptionPair closest;           // over every pair of options
  std::vector<double> mean_tv;  // [options, options]: the collapse measure of every pair (empty: not measured)
  // MSOL: the share of the last hidden layer's units that are zero on every state of the last rollout for every
  // option (and none): 1 = the layer is dead, every head sees only its bias and nothing can be learnt (NaN: not
  // measured).
  double dead_features = kNoValue;
};

// The alarm on a dead last hidden layer: at least this share of its units inactive everywhere.
constexpr double kDeadFeaturesAlarm = 0.9;

// The alarm looks only at options the masters use: at least this share of the window's steps.
constexpr double kUsedOptionShare = 0.05;
// The closest pair among the options whose window share is at least `min_share` (no pair: a = -1).
OptionPair closest_used_pair(const OptionReport& report, double min_share = kUsedOptionShare);

// The collapse alarm over a phase. Untrained options are alike, so it is armed only once the used options have
// separated (the closest used pair at or above the threshold) or once `warmup_frames` of the phase are done,
// whichever comes first; armed, it is on at a row where the closest used pair is below the threshold.
struct CollapseAlarm {
  bool armed = false;
  int64_t rows_fired = 0, rows_measured = 0;
  OptionPair last;    // the closest used pair at the last measured row
  bool on = false;    // the alarm at the last measured row
  // One metrics row: the report of its window, the phase's frames per task done and the warm-up.
  void observe(const OptionReport& report, double threshold, int64_t frames, int64_t warmup_frames);
};


// Which optional columns a method's diagnostics have.
struct OptionColumnSet {
  int options = 0;
  bool kl = false;              // options with a prior (MSOL)
  bool master_entropy = false;  // a stochastic master (MSOL, MLSH; not Option-Critic's epsilon-greedy one)
};
// option_share_k, option_duration_k, option_termination_rate_k, [option_kl_k], [option_master_entropy],
// option_distance_min, option_closest_a, option_closest_b, option_collapse (1 = the alarm is on).
std::vector<std::string> option_columns(const OptionColumnSet& set);
std::vector<double> option_row(const OptionColumnSet& set, const OptionReport& report, double threshold);

// summary.json's entry for a phase: the last window's diagnostics and the alarm.
nlohmann::json option_report_json(const OptionReport& report, double threshold, const CollapseAlarm& alarm);

// The progress line's field: "0-1 0.42" (the closest used pair and its distance) or "0-1 0.03 COLLAPSE" (the
// alarm is on); "-" before a pair was measured.
std::string option_progress_text(const OptionPair& closest, bool alarm_on);

// The alarms a finished run's summary.json raises, one line each: a dead last hidden layer, a phase whose
// collapse alarm is on at its end, a Moving Bandits verdict on where the options end (option_goal_verdict), and
// (Moving Bandits, options that each reach a goal of their own) an option the transfer masters leave unused
// (less than kUnusedOptionShare of the last window's steps). Empty when all is well.
constexpr double kUnusedOptionShare = 0.01;
std::vector<std::string> option_alarm_lines(const nlohmann::json& summary);

// The default of log.collapse_warmup: the alarm is armed at the latest after this share of a phase's frames.
constexpr double kDefaultCollapseWarmup = 0.1;

}  // namespace msol::train
