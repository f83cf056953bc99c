// Aggregation of an experiment's runs into curves, tables and a figure: see aggregate.h.
#include "exp/aggregate.h"

#include <fmt/format.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "io/fs.h"
#include "io/gzip.h"

namespace msol::exp {
namespace fs = std::filesystem;
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  bool quoted = false;
  for (char ch : line) {
    if (ch == '"') {
      quoted = !quoted;
    } else if (ch == ',' && !quoted) {
      out.push_back(cell);
      cell.clear();
    } else {
      cell += ch;
    }
  }
  out.push_back(cell);
  return out;
}

double number(const std::string& s) {
  if (s.empty() || s == "nan") return kNaN;
  return std::strtod(s.c_str(), nullptr);
}

nlohmann::json read_json(const fs::path& file) {
  std::ifstream f(file);
  if (!f) throw std::runtime_error(fmt::format("{}: cannot be read", file.string()));
  try {
    return nlohmann::json::parse(f);
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(fmt::format("{}: not valid JSON ({})", file.string(), e.what()));
  }
}

double json_number(const nlohmann::json& j) { return j.is_number() ? j.get<double>() : kNaN; }

// A number as the tables print it; one that rounds to zero prints as 0 (a score of -1e-8, a return one float
// rounding below the floor, is not "-0.000").
std::string cell(double v, int digits = 3) {
  if (!std::isfinite(v)) return "nan";
  std::string text = fmt::format("{:.{}f}", v, digits);
  if (text.front() == '-' && text.find_first_not_of("-0.") == std::string::npos) text.erase(0, 1);
  return text;
}
std::string frames_text(double v) {
  if (!std::isfinite(v)) return "-";
  if (v >= 1e6) return fmt::format("{:.2f}M", v / 1e6);
  if (v >= 1e3) return fmt::format("{:.0f}k", v / 1e3);
  return fmt::format("{:.0f}", v);
}

}  // namespace

Curve read_eval_curve(const fs::path& run_dir, const std::string& phase) {
  std::string text;
  if (fs::exists(run_dir / "metrics.csv"))
    text = io::read_file((run_dir / "metrics.csv").string(), "metrics file");
  else if (fs::exists(run_dir / "metrics.csv.gz"))
    text = io::read_gzip_file((run_dir / "metrics.csv.gz").string());
  else
    throw std::runtime_error(fmt::format("{}: no metrics.csv (nor metrics.csv.gz)", run_dir.string()));
  std::istringstream f(text);
  std::string line;
  std::getline(f, line);
  const auto names = split_csv(line);
  auto col = [&names, &run_dir](const std::string& n) {
    for (size_t i = 0; i < names.size(); ++i)
      if (names[i] == n) return i;
    throw std::runtime_error(fmt::format("{}/metrics.csv has no column '{}'", run_dir.string(), n));
  };
  const size_t c_phase = col("phase"), c_frames = col("frames_per_task"), c_eval = col("eval_return");
  Curve c;
  while (std::getline(f, line)) {
    const auto cells = split_csv(line);
    if (cells.size() != names.size() || cells[c_phase] != phase) continue;
    const double v = number(cells[c_eval]);
    if (!std::isfinite(v)) continue;
    c.frames.push_back(number(cells[c_frames]));
    c.values.push_back(v);
  }
  return c;
}

bool MethodResult::scored() const { return ScoreScale{floor, optimum}.valid(); }

std::vector<double> profile_taus() {
  std::vector<double> taus;
  for (int k = 0; k <= 50; ++k) taus.push_back(k / 50.0);
  return taus;
}

namespace {

// One finished run of a curve, as read from its directory.
struct RunResult {
  Curve curve;                        // raw returns
  ScoreScale scale;                   // its floor and its own evaluation optimum
  std::vector<double> task_scores;    // final per-task scores (each task's own optimum where recorded)
  double final_return = 0.0, frames_done = 0.0;
  std::string machine;                // the vector width and GEMM backend it ran with
};

RunResult read_run_result(const PlannedRun& r, const std::string& phase) {
  const nlohmann::json summary = read_json(r.dir / "summary.json");
  const nlohmann::json& ph = summary.at("phases").at(phase);
  if (ph.is_null())
    throw std::runtime_error(fmt::format("{}/summary.json has no {} phase", r.dir.string(), phase));
  RunResult out;
  out.curve = read_eval_curve(r.dir, phase);
  out.machine = fmt::format("vector width {}, GEMM {}", summary.value("simd", std::string("unrecorded")),
                            summary.value("gemm", std::string("unrecorded")));
  out.final_return = ph.at("eval_return").get<double>();
  out.frames_done = json_number(ph.value("frames_per_task", nlohmann::json(nullptr)));
  out.scale = {json_number(ph.value("eval_floor_return", nlohmann::json(nullptr))),
               json_number(ph.value("eval_optimal_return", nlohmann::json(nullptr)))};
  const auto returns = ph.at("eval_task_returns").get<std::vector<double>>();
  std::vector<double> optima;
  if (const auto o = ph.find("eval_task_optimal_returns"); o != ph.end() && o->is_array())
    for (const auto& v : *o) optima.push_back(json_number(v));
  for (size_t t = 0; t < returns.size(); ++t) {
    const ScoreScale task{out.scale.floor, t < optima.size() ? optima[t] : out.scale.optimum};
    out.task_scores.push_back(task.score(returns[t]));
  }
  return out;
}

bool all_finite(const std::vector<std::vector<double>>& rows) {
  for (const auto& r : rows)
    for (double v : r)
      if (!std::isfinite(v)) return false;
  return !rows.empty();
}

}  // namespace

namespace {

// One curve's statistics from its finished runs (one per seed): curves, final returns and scores, their
// intervals over whole seeds, frames to a score of 0.9, and k/n seeds at 0.9.
void summarise_runs(MethodResult& m, const std::vector<RunResult>& runs) {
  std::vector<Curve> curves;
  std::vector<std::vector<double>> task_scores;
  std::vector<double> finals, optima, floors, done;
  std::vector<std::optional<double>> reach;
  int final_90 = 0;
  std::vector<double> intervals;
  for (const RunResult& run : runs) {
    if (run.scale.valid() && run.scale.score(run.final_return) >= 0.9) ++final_90;
    curves.push_back(run.curve);
    task_scores.push_back(run.task_scores);
    finals.push_back(run.final_return);
    m.seed_scores.push_back(mean(run.task_scores));
    intervals.push_back(evaluation_interval(run.curve));
    done.push_back(run.frames_done);
    if (std::isfinite(run.scale.optimum)) optima.push_back(run.scale.optimum);
    if (std::isfinite(run.scale.floor)) floors.push_back(run.scale.floor);
    reach.push_back(run.scale.valid() ? frames_to_reach(normalised(run.curve, run.scale), 0.9) : std::nullopt);
  }
  m.curve = aggregate(curves, common_grid(curves));
  m.seed_curves = curves;
  bool all_scored = !runs.empty();
  for (const RunResult& run : runs) all_scored = all_scored && run.scale.valid();
  if (all_scored) {
    for (const RunResult& run : runs) m.seed_score_curves.push_back(normalised(run.curve, run.scale));
    m.score_curve = aggregate(m.seed_score_curves, common_grid(m.seed_score_curves));
  }
  m.final_returns = finals;
  m.reach_per_seed = reach;
  m.final_median = median(finals);
  m.final_mean = mean(finals);
  m.final_std = sample_std(finals);
  m.frames_done = median(done);
  m.optimum = median(optima);
  m.floor = median(floors);
  if (all_finite(task_scores)) {
    const ScoreAggregates a = score_aggregates(task_scores);
    m.median_score = a.median;
    m.iqm = a.iqm;
    m.mean_score = a.mean;
    m.optimality_gap = a.optimality_gap;
    m.profile = performance_profile(task_scores, profile_taus());
    m.task_scores = task_scores;
  } else {
    m.median_score = m.iqm = m.mean_score = m.optimality_gap = IntervalEstimate{kNaN, kNaN, kNaN};
  }
  if (m.scored()) m.to_90 = summarise_reach(reach);
  m.to_90.seeds = m.seeds_finished;
  m.to_90.eval_interval = median(intervals);
  m.final_90 = m.scored() ? wilson_interval(final_90, m.seeds_finished) : Proportion{0, m.seeds_finished, kNaN, kNaN};
}

// What compares a panel's methods (rows first.. of `methods`, their runs in panel_runs): the mean score over the
// panel's common span, MSOL's probability of improvement over each other method, and ties in frames to 0.9.
void compare_panel(std::vector<MethodResult>& methods, size_t first, const std::vector<std::vector<RunResult>>& panel_runs) {
  // The panel's common span: from frame 0 to the shortest finished curve of its methods (limits left out).
  double span = std::numeric_limits<double>::infinity();
  for (size_t k = 0; k < panel_runs.size(); ++k)
    if (!methods[first + k].limit)
      for (const RunResult& run : panel_runs[k])
        if (!run.curve.frames.empty()) span = std::min(span, run.curve.frames.back());
  for (size_t k = 0; k < panel_runs.size(); ++k) {
    MethodResult& m = methods[first + k];
    m.auc_span = std::isfinite(span) ? span : kNaN;
    std::vector<double> aucs;
    for (const RunResult& run : panel_runs[k])
      aucs.push_back(run.scale.valid() && std::isfinite(span) ? mean_over_span(normalised(run.curve, run.scale), 0.0, span)
                                                              : kNaN);
    m.auc = kNaN;
    bool finite = !aucs.empty();
    for (double a : aucs) finite = finite && std::isfinite(a);
    if (finite) m.auc = mean(aucs);
  }
  // Probability of improvement of the panel's MSOL curve (the first label starting with "MSOL") over each other.
  size_t msol = panel_runs.size();
  for (size_t k = 0; k < panel_runs.size() && msol == panel_runs.size(); ++k)
    if (methods[first + k].label.rfind("MSOL", 0) == 0) msol = k;
  if (msol < panel_runs.size()) {
    const MethodResult& x = methods[first + msol];
    for (size_t k = 0; k < panel_runs.size(); ++k) {
      MethodResult& y = methods[first + k];
      if (k == msol || x.task_scores.empty() || y.task_scores.empty() ||
          x.task_scores.front().size() != y.task_scores.front().size())
        continue;
      y.poi_of = x.label;
      y.poi = probability_of_improvement(x.task_scores, y.task_scores);
    }
  }
  // Equal frames to 0.9 are ties (the crossings lie within the evaluation interval before them).
  for (size_t k = 0; k < panel_runs.size(); ++k) {
    MethodResult& a = methods[first + k];
    if (!a.to_90.median) continue;
    for (size_t l = 0; l < panel_runs.size(); ++l) {
      const MethodResult& b = methods[first + l];
      if (l != k && b.to_90.median && *b.to_90.median == *a.to_90.median)
        a.to_90_ties.push_back(b.label + (b.limit ? " (limit)" : ""));
    }
  }
}

}  // namespace

ExperimentResult aggregate_experiment(const Plan& plan, const ExperimentDef& e) {
  ExperimentResult result;
  result.def = &e;
  result.dir = plan.options.out / "results" / e.name;
  const std::vector<int> seeds = plan.seeds_of_experiment(e);
  std::set<std::string> counted;  // run directories already counted in `machines` (a run may draw two curves)
  for (const PanelDef& panel : e.panels) {
    std::vector<std::vector<RunResult>> panel_runs;
    const size_t first = result.methods.size();
    for (const CurveDef& curve : panel.curves) {
      MethodResult m;
      m.panel = panel.title;
      m.label = curve.label;
      m.run = curve.run;
      m.phase = curve.phase;
      m.limit = curve.limit;
      m.seeds_planned = int(seeds.size());
      std::vector<RunResult> runs;
      for (int seed : seeds) {
        const int i = plan.index_of(curve.run, seed);
        if (i < 0) continue;
        const PlannedRun& r = plan.runs[size_t(i)];
        const auto& budget = curve.phase == "train" ? r.train : r.transfer;
        if (!budget) throw std::runtime_error(fmt::format("experiment {}: curve '{}' draws the {} phase, which run '{}' "
                                                          "does not have", e.name, curve.label, curve.phase, r.id));
        m.frames_per_task = budget->frames_per_task;
        if (r.state != RunState::Finished) continue;
        runs.push_back(read_run_result(r, curve.phase));
        m.seeds.push_back(seed);
        if (counted.insert(r.dir.string()).second) ++result.machines[runs.back().machine];
      }
      m.seeds_finished = int(runs.size());
      summarise_runs(m, runs);
      result.methods.push_back(std::move(m));
      panel_runs.push_back(std::move(runs));
    }
    compare_panel(result.methods, first, panel_runs);
  }
  return result;
}

namespace {

std::string reach_csv(const MethodResult& m) {
  if (!m.scored()) return "nan";
  return m.to_90.median ? cell(*m.to_90.median, 0) : "never";
}

std::string reach_text(const MethodResult& m) {
  if (!m.scored()) return "no optimum known";
  std::string text = fmt::format("{} ({}/{} seeds", m.to_90.median ? frames_text(*m.to_90.median) : "never",
                                 m.to_90.reached, m.seeds_finished);
  if (std::isfinite(m.to_90.eval_interval)) text += fmt::format("; evaluated every {}", frames_text(m.to_90.eval_interval));
  text += ")";
  if (!m.to_90_ties.empty()) {
    text += ", tie with ";
    for (size_t i = 0; i < m.to_90_ties.size(); ++i) text += (i ? ", " : "") + m.to_90_ties[i];
  }
  return text;
}

std::string interval_text(const IntervalEstimate& e) {
  if (!std::isfinite(e.point)) return "n/a";
  if (!std::isfinite(e.low)) return fmt::format("{} [n/a]", cell(e.point));
  return fmt::format("{} [{}, {}]", cell(e.point), cell(e.low), cell(e.high));
}

// Each seed's final score; without a score scale (a family with no known optimum) each seed's final return.
std::string seed_scores_text(const MethodResult& m) {
  if (m.seed_scores.empty()) return "-";
  std::string text;
  if (!m.scored()) {
    text = "returns";
    for (double r : m.final_returns) text += " " + cell(r, 2);
    return text;
  }
  for (size_t i = 0; i < m.seed_scores.size(); ++i) text += (i ? " " : "") + cell(m.seed_scores[i], 2);
  return text;
}

// What a whole-seed interval of n seeds resamples, in words.
std::string draws_text(size_t n) {
  if (n == 0) return "none (no scores: no optimum is known)";
  if (n < 2) return fmt::format("no interval ({} seed)", n);
  if (seed_draws_exact(n)) return fmt::format("exact over all {}^{} = {} draws of {} seeds", n, n, seed_draw_count(n), n);
  return fmt::format("{} random draws of {} seeds (mt19937_64, seed 0)", kBootstrapResamples, n);
}
std::string joint_draws_text(size_t nx, size_t ny) {
  if (nx < 2 || ny < 2) return "no interval (one seed)";
  const uint64_t cx = seed_draw_count(nx), cy = seed_draw_count(ny);
  if (cx <= kExactDraws && cy <= kExactDraws / cx)
    return fmt::format("exact over all {} joint draws", cx * cy);
  return fmt::format("{} random joint draws", kBootstrapResamples);
}

nlohmann::json number_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }
nlohmann::json interval_json(const IntervalEstimate& e) {
  return {{"point", number_or_null(e.point)}, {"low", number_or_null(e.low)}, {"high", number_or_null(e.high)}};
}
nlohmann::json numbers_json(const std::vector<double>& v) {
  nlohmann::json out = nlohmann::json::array();
  for (double x : v) out.push_back(number_or_null(x));
  return out;
}

std::string method_name(const MethodResult& m) { return m.label + (m.limit ? " (limit)" : ""); }

}  // namespace

namespace {

// curves.csv (median and IQM curves of the returns with their intervals), score_curves.csv (the same of the
// normalised scores), seed_curves.csv (every seed), profiles.csv (score profiles).
void write_curve_files(const ExperimentResult& result) {
  auto curve_rows = [](const MethodResult& m, const AggregateCurve& c) {
    std::string rows;
    for (size_t k = 0; k < c.frames.size(); ++k)
      rows += fmt::format("\"{}\",\"{}\",{},{},{},{},{},{},{},{},{}\n", m.panel, method_name(m), c.frames[k],
                          cell(c.median[k], 6), cell(c.std[k], 6), c.runs[k], cell(c.low[k], 6), cell(c.high[k], 6),
                          cell(c.iqm[k], 6), cell(c.iqm_low[k], 6), cell(c.iqm_high[k], 6));
    return rows;
  };
  const std::string header =
      "panel,method,frames_per_task,median,std,runs,median_low,median_high,iqm,iqm_low,iqm_high\n";
  std::string curves = header, scores = header;
  for (const auto& m : result.methods) {
    curves += curve_rows(m, m.curve);
    scores += curve_rows(m, m.score_curve);
  }
  io::write_file_atomic((result.dir / "curves.csv").string(), curves);
  io::write_file_atomic((result.dir / "score_curves.csv").string(), scores);

  std::string seed_curves = "panel,method,seed,frames_per_task,return,score\n";
  for (const auto& m : result.methods)
    for (size_t i = 0; i < m.seed_curves.size(); ++i)
      for (size_t k = 0; k < m.seed_curves[i].frames.size(); ++k)
        seed_curves += fmt::format("\"{}\",\"{}\",{},{},{},{}\n", m.panel, method_name(m), m.seeds[i],
                                   m.seed_curves[i].frames[k], cell(m.seed_curves[i].values[k], 6),
                                   cell(m.seed_score_curves.empty() ? kNaN : m.seed_score_curves[i].values[k], 6));
  io::write_file_atomic((result.dir / "seed_curves.csv").string(), seed_curves);

  std::string profiles = "panel,method,tau,fraction_above,low,high\n";
  const std::vector<double> taus = profile_taus();
  for (const auto& m : result.methods)
    for (size_t k = 0; k < m.profile.size(); ++k)
      profiles += fmt::format("\"{}\",\"{}\",{},{},{},{}\n", m.panel, method_name(m), cell(taus[k], 2),
                              cell(m.profile[k].point, 6), cell(m.profile[k].low, 6), cell(m.profile[k].high, 6));
  io::write_file_atomic((result.dir / "profiles.csv").string(), profiles);
}

// table.csv's columns, and one method's row.
constexpr const char* kTableCsvHeader =
    "panel,method,phase,limit,seeds,seeds_finished,frames_per_task_planned,frames_per_task_done,final_median,"
    "final_std,floor,optimum,iqm_score,iqm_score_low,iqm_score_high,frames_to_90pct,seeds_reaching_90pct,"
    "auc_score,auc_span,seeds_final_90pct,final_90pct_low,final_90pct_high,final_mean,seed_final_scores,"
    "median_score,median_score_low,median_score_high,mean_score,mean_score_low,mean_score_high,optimality_gap,"
    "optimality_gap_low,optimality_gap_high,poi_of,poi,poi_low,poi_high,eval_interval,frames_to_90pct_ties,"
    "interval_resamples\n";

std::string table_csv_row(const MethodResult& m) {
  std::string csv;
  std::string ties;
  for (size_t i = 0; i < m.to_90_ties.size(); ++i) ties += (i ? ";" : "") + m.to_90_ties[i];
  std::string per_seed;
  for (size_t i = 0; i < m.seed_scores.size(); ++i) per_seed += (i ? ";" : "") + cell(m.seed_scores[i], 4);
  csv += fmt::format("\"{}\",\"{}\",{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}", m.panel, m.label, m.phase,
                     m.limit ? "true" : "false", m.seeds_planned, m.seeds_finished, m.frames_per_task,
                     cell(m.frames_done, 0), cell(m.final_median, 4), cell(m.final_std, 4), cell(m.floor, 4),
                     cell(m.optimum, 4), cell(m.iqm.point, 4), cell(m.iqm.low, 4), cell(m.iqm.high, 4),
                     reach_csv(m), m.to_90.reached, cell(m.auc, 4), cell(m.auc_span, 0),
                     m.scored() ? std::to_string(m.final_90.k) : "nan", cell(m.final_90.low, 3),
                     cell(m.final_90.high, 3));
  csv += fmt::format(",{},\"{}\",{},{},{},{},{},{},{},{},{},\"{}\",{},{},{},{},\"{}\",\"{}\"\n", cell(m.final_mean, 4),
                     per_seed, cell(m.median_score.point, 4), cell(m.median_score.low, 4),
                     cell(m.median_score.high, 4), cell(m.mean_score.point, 4), cell(m.mean_score.low, 4),
                     cell(m.mean_score.high, 4), cell(m.optimality_gap.point, 4), cell(m.optimality_gap.low, 4),
                     cell(m.optimality_gap.high, 4), m.poi_of, cell(m.poi.point, 4), cell(m.poi.low, 4),
                     cell(m.poi.high, 4), cell(m.to_90.eval_interval, 0), ties, draws_text(m.task_scores.size()));
  return csv;
}

// table.md: the header of a panel's table (its MSOL names the P(MSOL > method) column).
std::string panel_header_md(const ExperimentResult& result, const MethodResult& m) {
  std::string md;
  std::string msol;
  for (const auto& o : result.methods)
    if (o.panel == m.panel && !o.poi_of.empty()) msol = o.poi_of;
  md += fmt::format("**{}**\n\n| method | seeds | frames/task | final score per seed | final score ≥ 0.9 [95% CI] | "
                    "score median [95% CI] | score IQM [95% CI] | score mean [95% CI] | optimality gap [95% CI] | "
                    "P({} > method) [95% CI] | frames to a score of 0.9 (first evaluation at or above) | "
                    "mean score over seeds, 0-{} frames | final return: median; mean ± sample std |\n"
                    "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
                    m.panel, msol.empty() ? "MSOL" : msol, frames_text(m.auc_span));
  return md;
}

// table.md: one method's row.
std::string method_row_md(const MethodResult& m) {
  std::string md;
  const std::string frames = std::isfinite(m.frames_done) && int64_t(m.frames_done) != m.frames_per_task
                                 ? fmt::format("{} of {}", frames_text(m.frames_done), frames_text(double(m.frames_per_task)))
                                 : frames_text(double(m.frames_per_task));
  const std::string final_90 =
      m.scored() && m.seeds_finished > 0
          ? fmt::format("{}/{} [{:.2f}, {:.2f}]", m.final_90.k, m.final_90.n, m.final_90.low, m.final_90.high)
          : "n/a";
  const std::string returns = fmt::format("{}; {} ± {}", cell(m.final_median), cell(m.final_mean),
                                          std::isfinite(m.final_std) ? cell(m.final_std) : "n/a");
  md += fmt::format("| {} | {}/{} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n", method_name(m),
                    m.seeds_finished, m.seeds_planned, frames, seed_scores_text(m), final_90,
                    interval_text(m.median_score), interval_text(m.iqm), interval_text(m.mean_score),
                    interval_text(m.optimality_gap), m.poi_of.empty() ? "-" : interval_text(m.poi), reach_text(m),
                    std::isfinite(m.auc) ? cell(m.auc) : "n/a", returns);
  return md;
}

// table.md: what a panel's intervals resample and how its columns are read, after its last row.
std::string panel_notes_md(const ExperimentResult& result, const MethodResult& m) {
  std::string md;
    std::set<size_t> counts;
    std::string msol;
    size_t msol_n = 0;
    std::set<std::string> joint;
    for (const auto& o : result.methods)
      if (o.panel == m.panel) {
        counts.insert(o.task_scores.size());
        if (o.poi_of.empty() && o.label.rfind("MSOL", 0) == 0 && msol.empty()) {
          msol = o.label;
          msol_n = o.task_scores.size();
        }
      }
    for (const auto& o : result.methods)
      if (o.panel == m.panel && !o.poi_of.empty()) joint.insert(joint_draws_text(msol_n, o.task_scores.size()));
    md += "\nIntervals: 95% percentile intervals of a bootstrap over whole seeds (a drawn seed brings every task of "
          "its run along): ";
    for (auto it = counts.begin(); it != counts.end(); ++it)
      md += (it == counts.begin() ? "" : "; ") + draws_text(*it);
    md += ". Final score per seed: the mean over its tasks of its final evaluation's scores.";
    bool unscored = false;
    for (const auto& o : result.methods) unscored |= o.panel == m.panel && !o.seed_scores.empty() && !o.scored();
    if (unscored) md += " \"returns\": no optimum is known, so each seed's final evaluation return instead.";
    if (!joint.empty()) {
      md += fmt::format(" P({} > method): the chance that a run of {} scores above a run of the method on a task "
                        "(Mann-Whitney, ties counting 1/2), averaged over tasks; its interval resamples the seeds "
                        "of both independently (",
                        msol, msol);
      for (auto it = joint.begin(); it != joint.end(); ++it) md += (it == joint.begin() ? "" : "; ") + *it;
      md += ").";
    }
    md += " Frames to 0.9: each seed's first evaluation at or above a score of 0.9 (its crossing lies up to one "
          "evaluation interval before it), the median over every seed, a seed that never reaches it counting as "
          "never; equal values are ties.";
    md += " Mean score: the mean over seeds of each seed's mean score over the span.";
    md += m.scored() ? fmt::format(" Score: 0 at the floor return {} (never succeeding), 1 at the optimum of each "
                                   "run's evaluation starts (median {}).\n\n", cell(m.floor), cell(m.optimum))
                     : std::string("\n\n");
  return md;
}

// results.json: one method.
nlohmann::json method_json(const MethodResult& m) {
  nlohmann::json reach = nlohmann::json::array();
  for (const auto& r : m.reach_per_seed) reach.push_back(r ? nlohmann::json(*r) : nlohmann::json(nullptr));
  nlohmann::json j = {{"label", m.label}, {"run", m.run}, {"phase", m.phase}, {"limit", m.limit},
                      {"seeds_finished", m.seeds_finished}, {"optimum", number_or_null(m.optimum)},
                      {"floor", number_or_null(m.floor)}, {"frames_per_task_planned", m.frames_per_task},
                      {"frames_per_task_done", number_or_null(m.frames_done)},
                      {"final_median", number_or_null(m.final_median)},
                      {"final_mean", number_or_null(m.final_mean)},
                      {"final_std_ddof1", number_or_null(m.final_std)},
                      {"seeds", m.seeds},
                      {"final_returns", numbers_json(m.final_returns)},
                      {"seed_final_scores", numbers_json(m.seed_scores)},
                      {"scores", {{"median", interval_json(m.median_score)}, {"iqm", interval_json(m.iqm)},
                                  {"mean", interval_json(m.mean_score)},
                                  {"optimality_gap", interval_json(m.optimality_gap)},
                                  {"interval", draws_text(m.task_scores.size())}}},
                      {"frames_to_90pct", {{"median", m.to_90.median ? nlohmann::json(*m.to_90.median) : nlohmann::json(nullptr)},
                                           {"reached", m.to_90.reached}, {"seeds", m.seeds_finished},
                                           {"per_seed", reach},
                                           {"evaluation_interval", number_or_null(m.to_90.eval_interval)},
                                           {"ties", m.to_90_ties}}},
                      {"mean_score_over_span", number_or_null(m.auc)}};
  if (!m.poi_of.empty()) {
    j["probability_of_improvement"] = {{"of", m.poi_of}, {"over", method_name(m)}, {"point", number_or_null(m.poi.point)},
                                       {"low", number_or_null(m.poi.low)}, {"high", number_or_null(m.poi.high)}};
  }
  return j;
}

// results.json: the experiment, its panels and their methods.
void write_results_json(const ExperimentResult& result) {
  const ExperimentDef& e = *result.def;
  nlohmann::json meta = {{"name", e.name}, {"title", e.title}, {"claim", e.claim}};
  nlohmann::json panels = nlohmann::json::array();
  for (const auto& p : e.panels) {
    double optimum = kNaN;
    nlohmann::json methods = nlohmann::json::array();
    nlohmann::json improvement = nlohmann::json::array();
    for (const auto& m : result.methods) {
      if (m.panel != p.title) continue;
      if (std::isfinite(m.optimum) && !m.limit) optimum = m.optimum;
      nlohmann::json j = method_json(m);
      if (j.contains("probability_of_improvement")) improvement.push_back(j["probability_of_improvement"]);
      methods.push_back(std::move(j));
    }
    panels.push_back({{"title", p.title}, {"methods", methods}, {"optimum", number_or_null(optimum)},
                      {"probability_of_improvement", improvement}});
  }
  meta["panels"] = panels;
  meta["machines"] = result.machines;
  io::write_file_atomic((result.dir / "results.json").string(), meta.dump(2) + "\n");
}

}  // namespace

std::string write_results(const ExperimentResult& result) {
  fs::create_directories(result.dir);
  const ExperimentDef& e = *result.def;
  write_curve_files(result);
  std::string csv = kTableCsvHeader;
  std::string md = fmt::format("### {}: {}\n\nPaper: {}\n\n", e.name, e.title, e.claim);
  std::string last_panel = "\x01";
  for (const auto& m : result.methods) {
    csv += table_csv_row(m);
    if (m.panel != last_panel) {
      last_panel = m.panel;
      md += panel_header_md(result, m);
    }
    md += method_row_md(m);
    if (&m == &result.methods.back() || (&m + 1)->panel != m.panel) md += panel_notes_md(result, m);
  }
  if (!result.machines.empty()) {
    md += "Ran with:";
    for (const auto& [machine, count] : result.machines) md += fmt::format(" {} ({} runs);", machine, count);
    md.back() = '\n';
  }
  io::write_file_atomic((result.dir / "table.csv").string(), csv);
  io::write_file_atomic((result.dir / "table.md").string(), md);
  write_results_json(result);
  return md;
}

std::string plot_results(const ExperimentResult& result, const std::string& python, const fs::path& script) {
  if (result.def->panels.empty()) return {};
  if (!fs::exists(script)) return fmt::format("plot skipped: {} not found", script.string());
  const std::string check = fmt::format("'{}' -c 'import matplotlib' >/dev/null 2>&1", python);
  if (std::system(check.c_str()) != 0)
    return "plot skipped: python3-matplotlib is not installed (apt-get install python3-matplotlib; scripts/setup.sh "
           "installs it)";
  const std::string cmd = fmt::format("'{}' '{}' '{}' >/dev/null", python, script.string(), result.dir.string());
  if (std::system(cmd.c_str()) != 0) return fmt::format("plot failed: {}", cmd);
  return {};
}

}  // namespace msol::exp
