// Option diagnostics: window sums over rollouts, the per-env open activations, the collapse measure and the
// metrics columns and summary entries they become.
#include "diag/option_stats.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace msol::train {
namespace {

double ratio(double num, double den) { return den > 0 ? num / den : kNoValue; }
nlohmann::json nullable(double v) { return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v); }
nlohmann::json nullable(const std::vector<double>& v) {
  nlohmann::json j = nlohmann::json::array();
  for (double x : v) j.push_back(nullable(x));
  return j;
}

}  // namespace

OptionStats::OptionStats(int options, int envs)
    : options_(options), envs_(envs), sums_(size_t(options) * kSumsPerOption, 0.0), active_(size_t(envs), -1),
      open_length_(size_t(envs), 0) {}

void OptionStats::add(const OptionRollout& r) {
  for (int64_t t = 0; t < r.steps; ++t) {
    for (int i = 0; i < envs_; ++i) {
      const int64_t row = t * envs_ + i;
      const int64_t z = r.option[row];
      const bool chosen = r.chosen[row] > 0.5f;
      const bool is_option = z >= 0 && z < options_;
      int64_t& active = active_[size_t(i)];
      int64_t& length = open_length_[size_t(i)];
      // An option active before this step could have continued: it did unless the master chose now.
      if (active >= 0) {
        sum(int(active), kCanContinue) += 1.0;
        if (chosen) {
          sum(int(active), kTerminations) += 1.0;
          sum(int(active), kActivations) += 1.0;
          sum(int(active), kDurationSum) += double(length);
          active = -1;
        }
      }
      all_steps_ += 1.0;
      if (is_option) {
        if (active < 0) {
          active = z;
          length = 0;
        }
        ++length;
        sum(int(z), kSteps) += 1.0;
        if (r.kl) sum(int(z), kKlSum) += double(r.kl[row]);
      }
      if (chosen && r.master_entropy) {
        entropy_sum_ += double(r.master_entropy[row]);
        entropy_count_ += 1.0;
      }
      if (r.ended[row] > 0.5f && active >= 0) {  // the episode's end ends the activation
        sum(int(active), kActivations) += 1.0;
        sum(int(active), kDurationSum) += double(length);
        active = -1;
      }
    }
  }
}

OptionWindow OptionStats::take() {
  OptionWindow w;
  for (int k = 0; k < options_; ++k) {
    w.share.push_back(ratio(sum(k, kSteps), all_steps_));
    w.duration.push_back(ratio(sum(k, kDurationSum), sum(k, kActivations)));
    w.termination_rate.push_back(ratio(sum(k, kTerminations), sum(k, kCanContinue)));
    w.kl.push_back(ratio(sum(k, kKlSum), sum(k, kSteps)));
  }
  w.master_entropy = ratio(entropy_sum_, entropy_count_);
  std::fill(sums_.begin(), sums_.end(), 0.0);
  all_steps_ = entropy_sum_ = entropy_count_ = 0.0;
  return w;
}

std::vector<double> OptionStats::state() const {
  std::vector<double> s = sums_;
  s.insert(s.end(), {all_steps_, entropy_sum_, entropy_count_});
  for (int i = 0; i < envs_; ++i) {
    s.push_back(double(active_[size_t(i)]));
    s.push_back(double(open_length_[size_t(i)]));
  }
  return s;
}

void OptionStats::set_state(const std::vector<double>& s) {
  const size_t expected = sums_.size() + 3 + 2 * size_t(envs_);
  if (s.size() != expected)
    throw std::invalid_argument(fmt::format("option statistics: state of {} numbers where {} options and {} envs "
                                            "need {}", s.size(), options_, envs_, expected));
  std::copy(s.begin(), s.begin() + int64_t(sums_.size()), sums_.begin());
  size_t at = sums_.size();
  all_steps_ = s[at++];
  entropy_sum_ = s[at++];
  entropy_count_ = s[at++];
  for (int i = 0; i < envs_; ++i) {
    active_[size_t(i)] = int64_t(s[at++]);
    open_length_[size_t(i)] = int64_t(s[at++]);
  }
}

namespace {
// The mean over rows of pair(r, i, j) for every pair i < j of options, symmetric with 0 on the diagonal, and the
// closest pair.
template <class Pair>
OptionDistances mean_pair_distances(int64_t rows, int options, const Pair& pair) {
  OptionDistances d;
  d.options = options;
  d.mean_tv.assign(size_t(options) * size_t(options), 0.0);
  if (rows <= 0 || options < 2) return d;
  for (int64_t r = 0; r < rows; ++r)
    for (int i = 0; i < options; ++i)
      for (int j = i + 1; j < options; ++j) d.mean_tv[size_t(i * options + j)] += pair(r, i, j);
  for (int i = 0; i < options; ++i)
    for (int j = i + 1; j < options; ++j) {
      double& v = d.mean_tv[size_t(i * options + j)];
      v /= double(rows);
      d.mean_tv[size_t(j * options + i)] = v;
      if (d.closest.a < 0 || v < d.closest.distance) d.closest = {i, j, v};
    }
  return d;
}
}  // namespace

OptionDistances option_distances(const float* probs, int64_t rows, int options, int actions) {
  return mean_pair_distances(rows, options, [&](int64_t r, int i, int j) {
    const float* p = probs + r * options * actions;
    double tv = 0.0;
    for (int a = 0; a < actions; ++a) tv += std::fabs(double(p[i * actions + a]) - double(p[j * actions + a]));
    return 0.5 * tv;
  });
}

OptionDistances gaussian_option_distances(const float* mean, const float* log_std, int64_t rows, int options, int dim) {
  return mean_pair_distances(rows, options, [&](int64_t r, int i, int j) {
    const float* m = mean + r * options * dim;
    const float* ls = log_std + r * options * dim;
    double log_bc = 0.0;  // log of the Bhattacharyya coefficient, a sum over independent components
    for (int k = 0; k < dim; ++k) {
      const double vi = std::exp(2.0 * double(ls[i * dim + k])), vj = std::exp(2.0 * double(ls[j * dim + k]));
      const double diff = double(m[i * dim + k]) - double(m[j * dim + k]);
      log_bc += 0.5 * std::log(2.0 * std::sqrt(vi * vj) / (vi + vj)) - diff * diff / (4.0 * (vi + vj));
    }
    return std::sqrt(std::max(0.0, 1.0 - std::exp(2.0 * log_bc)));
  });
}

std::vector<std::string> option_columns(const OptionColumnSet& set) {
  std::vector<std::string> c;
  for (const char* what : {"share", "duration", "termination_rate"})
    for (int k = 0; k < set.options; ++k) c.push_back(fmt::format("option_{}_{}", what, k));
  if (set.kl)
    for (int k = 0; k < set.options; ++k) c.push_back(fmt::format("option_kl_{}", k));
  if (set.master_entropy) c.push_back("option_master_entropy");
  for (const char* name : {"option_distance_min", "option_closest_a", "option_closest_b", "option_collapse"})
    c.push_back(name);
  return c;
}

std::vector<double> option_row(const OptionColumnSet& set, const OptionReport& r, double threshold) {
  std::vector<double> row;
  for (const auto* v : {&r.window.share, &r.window.duration, &r.window.termination_rate})
    row.insert(row.end(), v->begin(), v->end());
  if (set.kl) row.insert(row.end(), r.window.kl.begin(), r.window.kl.end());
  if (set.master_entropy) row.push_back(r.window.master_entropy);
  const bool pair = r.closest.a >= 0;
  row.push_back(pair ? r.closest.distance : kNoValue);
  row.push_back(pair ? double(r.closest.a) : kNoValue);
  row.push_back(pair ? double(r.closest.b) : kNoValue);
  row.push_back(pair ? (collapsed(r.closest, threshold) ? 1.0 : 0.0) : kNoValue);
  return row;
}

std::vector<std::string> option_alarm_lines(const nlohmann::json& summary) {
  std::vector<std::string> lines;
  if (const auto phases = summary.find("phases"); phases != summary.end() && phases->is_object())
    for (const auto& [phase, p] : phases->items()) {
      if (!p.is_object() || !p.contains("options") || !p.at("options").is_object()) continue;
      const nlohmann::json& dead = p.at("options").value("dead_features", nlohmann::json(nullptr));
      if (dead.is_object() && dead.value("fired", false))
        lines.push_back(fmt::format("{}: the last hidden layer is dead ({:.0f}% of its units are zero on every state "
                                    "and option of the last rollout): every head sees only its bias", phase,
                                    100.0 * dead.at("share").get<double>()));
      const nlohmann::json& c = p.at("options").value("collapse", nlohmann::json::object());
      if (!c.value("fired", false) || !c.contains("closest_used") || c.at("closest_used").is_null()) continue;
      const nlohmann::json& pair = c.at("closest_used");
      lines.push_back(fmt::format("{}: options {} and {} act alike (distance {:.3f} < {})", phase,
                                  pair.at("options").at(0).get<int>(), pair.at("options").at(1).get<int>(),
                                  pair.at("distance").get<double>(), c.value("threshold", 0.0)));
    }
  const auto verdict = summary.find("option_goal_verdict");
  if (verdict != summary.end() && verdict->value("alarm", false))
    lines.push_back("options: " + verdict->value("text", std::string()));
  // Options that reach their own goals, but transfer masters that never choose one of them: the tasks that need
  // it cannot be solved by choosing, only by fine-tuning another option far from its prior.
  const nlohmann::json& transfer = summary.value("phases", nlohmann::json::object()).value("transfer", nlohmann::json());
  if (verdict != summary.end() && !verdict->value("alarm", true) && transfer.is_object() &&
      transfer.contains("options") && transfer.at("options").is_object()) {
    const nlohmann::json& share = transfer.at("options").value("share", nlohmann::json::array());
    for (size_t k = 0; k < share.size(); ++k)
      if (share[k].is_number() && share[k].get<double>() < kUnusedOptionShare)
        lines.push_back(fmt::format("transfer: the masters choose option {} in {:.2f}% of the steps although it reaches "
                                    "a goal of its own: the tasks that need it are left to another option",
                                    k, 100.0 * share[k].get<double>()));
  }
  return lines;
}

OptionPair closest_used_pair(const OptionReport& report, double min_share) {
  OptionPair best;
  const size_t n = report.window.share.size();
  if (report.mean_tv.size() != n * n) return best;
  const auto used = [&](size_t k) { return report.window.share[k] >= min_share; };
  for (size_t i = 0; i < n; ++i)
    for (size_t j = i + 1; j < n; ++j) {
      if (!used(i) || !used(j)) continue;
      const double d = report.mean_tv[i * n + j];
      if (best.a < 0 || d < best.distance) best = {int(i), int(j), d};
    }
  return best;
}

void CollapseAlarm::observe(const OptionReport& report, double threshold, int64_t frames, int64_t warmup_frames) {
  const OptionPair used = closest_used_pair(report);
  if (used.a < 0) return;  // fewer than two used options: nothing to compare
  ++rows_measured;
  if (!armed && (used.distance >= threshold || frames >= warmup_frames)) armed = true;
  last = used;
  on = armed && collapsed(used, threshold);
  if (on) ++rows_fired;
}

nlohmann::json option_report_json(const OptionReport& r, double threshold, const CollapseAlarm& alarm) {
  const auto pair_json = [](const OptionPair& p) -> nlohmann::json {
    if (p.a < 0) return nullptr;
    return {{"options", {p.a, p.b}}, {"distance", p.distance}};
  };
  const nlohmann::json closest = pair_json(r.closest);
  nlohmann::json dead = nullptr;
  if (!std::isnan(r.dead_features))
    dead = {{"share", r.dead_features}, {"alarm_at", kDeadFeaturesAlarm}, {"fired", r.dead_features >= kDeadFeaturesAlarm}};
  return {{"dead_features", dead},
          {"share", nullable(r.window.share)},
          {"duration", nullable(r.window.duration)},
          {"termination_rate", nullable(r.window.termination_rate)},
          {"kl", nullable(r.window.kl)},
          {"master_entropy", nullable(r.window.master_entropy)},
          {"collapse",
           {{"measure", "mean over the last rollout's states of the total-variation distance between two options' "
                        "action distributions"},
            {"threshold", threshold},
            {"closest", closest},
            {"used_share", kUsedOptionShare},
            {"closest_used", pair_json(alarm.last)},
            {"armed", alarm.armed},
            {"fired", alarm.on},
            {"rows_fired", alarm.rows_fired},
            {"rows_measured", alarm.rows_measured}}}};
}

std::string option_progress_text(const OptionPair& closest, bool alarm_on) {
  if (closest.a < 0) return "-";
  return fmt::format("{}-{} {:.2f}{}", closest.a, closest.b, closest.distance, alarm_on ? " COLLAPSE" : "");
}

}  // namespace msol::train
