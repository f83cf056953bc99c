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
  std::ifstream f(run_dir / "metrics.csv");
  if (!f) throw std::runtime_error(fmt::format("{}: no metrics.csv", run_dir.string()));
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
        if (counted.insert(r.dir.string()).second) ++result.machines[runs.back().machine];
      }
      m.seeds_finished = int(runs.size());
      std::vector<Curve> curves;
      std::vector<std::vector<double>> task_scores;
      std::vector<double> finals, optima, floors, done;
      std::vector<std::optional<double>> reach;
      int final_90 = 0;
      for (const RunResult& run : runs) {
        if (run.scale.valid() && run.scale.score(run.final_return) >= 0.9) ++final_90;
        curves.push_back(run.curve);
        task_scores.push_back(run.task_scores);
        finals.push_back(run.final_return);
        done.push_back(run.frames_done);
        if (std::isfinite(run.scale.optimum)) optima.push_back(run.scale.optimum);
        if (std::isfinite(run.scale.floor)) floors.push_back(run.scale.floor);
        reach.push_back(run.scale.valid() ? frames_to_reach(normalised(run.curve, run.scale), 0.9) : std::nullopt);
      }
      m.curve = aggregate(curves, common_grid(curves));
      m.final_median = median(finals);
      m.final_std = population_std(finals);
      m.frames_done = median(done);
      m.optimum = median(optima);
      m.floor = median(floors);
      m.iqm = all_finite(task_scores) ? iqm_with_interval(task_scores) : IntervalEstimate{kNaN, kNaN, kNaN};
      if (m.scored()) m.to_90 = summarise_reach(reach);
      m.to_90.seeds = m.seeds_finished;
      m.final_90 = m.scored() ? wilson_interval(final_90, m.seeds_finished) : Proportion{0, m.seeds_finished, kNaN, kNaN};
      result.methods.push_back(std::move(m));
      panel_runs.push_back(std::move(runs));
    }
    // The panel's common span: from frame 0 to the shortest finished curve of its methods (limits left out).
    double span = std::numeric_limits<double>::infinity();
    for (size_t k = 0; k < panel_runs.size(); ++k)
      if (!result.methods[first + k].limit)
        for (const RunResult& run : panel_runs[k])
          if (!run.curve.frames.empty()) span = std::min(span, run.curve.frames.back());
    for (size_t k = 0; k < panel_runs.size(); ++k) {
      MethodResult& m = result.methods[first + k];
      m.auc_span = std::isfinite(span) ? span : kNaN;
      std::vector<double> aucs;
      for (const RunResult& run : panel_runs[k])
        aucs.push_back(run.scale.valid() && std::isfinite(span) ? mean_over_span(normalised(run.curve, run.scale), 0.0, span)
                                                                : kNaN);
      m.auc = kNaN;
      bool finite = !aucs.empty();
      for (double a : aucs) finite = finite && std::isfinite(a);
      if (finite) m.auc = median(aucs);
    }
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
  return fmt::format("{} ({}/{} seeds)", m.to_90.median ? frames_text(*m.to_90.median) : "never", m.to_90.reached,
                     m.seeds_finished);
}

std::string interval_text(const IntervalEstimate& e) {
  if (!std::isfinite(e.point)) return "n/a";
  if (!std::isfinite(e.low)) return fmt::format("{} [n/a]", cell(e.point));
  return fmt::format("{} [{}, {}]", cell(e.point), cell(e.low), cell(e.high));
}

nlohmann::json number_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

}  // namespace

std::string write_results(const ExperimentResult& result) {
  fs::create_directories(result.dir);
  const ExperimentDef& e = *result.def;
  std::string curves = "panel,method,frames_per_task,median,std,runs\n";
  for (const auto& m : result.methods)
    for (size_t k = 0; k < m.curve.frames.size(); ++k)
      curves += fmt::format("\"{}\",\"{}{}\",{},{},{},{}\n", m.panel, m.label, m.limit ? " (limit)" : "",
                            m.curve.frames[k], cell(m.curve.median[k], 6), cell(m.curve.std[k], 6), m.curve.runs[k]);
  io::write_file_atomic((result.dir / "curves.csv").string(), curves);

  std::string csv =
      "panel,method,phase,limit,seeds,seeds_finished,frames_per_task_planned,frames_per_task_done,final_median,"
      "final_std,floor,optimum,iqm_score,iqm_score_low,iqm_score_high,frames_to_90pct,seeds_reaching_90pct,"
      "auc_score,auc_span,seeds_final_90pct,final_90pct_low,final_90pct_high\n";
  std::string md = fmt::format("### {}: {}\n\nPaper: {}\n\n", e.name, e.title, e.claim);
  std::string last_panel = "\x01";
  for (const auto& m : result.methods) {
    csv += fmt::format("\"{}\",\"{}\",{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n", m.panel, m.label, m.phase,
                       m.limit ? "true" : "false", m.seeds_planned, m.seeds_finished, m.frames_per_task,
                       cell(m.frames_done, 0), cell(m.final_median, 4), cell(m.final_std, 4), cell(m.floor, 4),
                       cell(m.optimum, 4), cell(m.iqm.point, 4), cell(m.iqm.low, 4), cell(m.iqm.high, 4),
                       reach_csv(m), m.to_90.reached, cell(m.auc, 4), cell(m.auc_span, 0),
                       m.scored() ? std::to_string(m.final_90.k) : "nan", cell(m.final_90.low, 3),
                       cell(m.final_90.high, 3));
    if (m.panel != last_panel) {
      last_panel = m.panel;
      md += fmt::format("**{}**\n\n| method | seeds | frames/task | final return (median ± std) | score IQM [95% CI] | "
                        "final score ≥ 0.9 [95% CI] | frames to a score of 0.9 | mean score, 0-{} frames |\n"
                        "|---|---|---|---|---|---|---|---|\n",
                        m.panel, frames_text(m.auc_span));
    }
    const std::string frames = std::isfinite(m.frames_done) && int64_t(m.frames_done) != m.frames_per_task
                                   ? fmt::format("{} of {}", frames_text(m.frames_done), frames_text(double(m.frames_per_task)))
                                   : frames_text(double(m.frames_per_task));
    const std::string final_90 =
        m.scored() && m.seeds_finished > 0
            ? fmt::format("{}/{} [{:.2f}, {:.2f}]", m.final_90.k, m.final_90.n, m.final_90.low, m.final_90.high)
            : "n/a";
    md += fmt::format("| {}{} | {}/{} | {} | {} ± {} | {} | {} | {} | {} |\n", m.label, m.limit ? " (limit)" : "",
                      m.seeds_finished, m.seeds_planned, frames, cell(m.final_median), cell(m.final_std),
                      interval_text(m.iqm), final_90, reach_text(m), std::isfinite(m.auc) ? cell(m.auc) : "n/a");
    if (&m == &result.methods.back() || (&m + 1)->panel != m.panel)
      md += m.scored() ? fmt::format("\nScore: 0 at the floor return {} (never succeeding), 1 at the optimum of each run's "
                                     "evaluation starts (median {}).\n\n", cell(m.floor), cell(m.optimum))
                       : std::string("\n");
  }
  if (!result.machines.empty()) {
    md += "Ran with:";
    for (const auto& [machine, count] : result.machines) md += fmt::format(" {} ({} runs);", machine, count);
    md.back() = '\n';
  }
  io::write_file_atomic((result.dir / "table.csv").string(), csv);
  io::write_file_atomic((result.dir / "table.md").string(), md);

  nlohmann::json meta = {{"name", e.name}, {"title", e.title}, {"claim", e.claim}};
  nlohmann::json panels = nlohmann::json::array();
  for (const auto& p : e.panels) {
    double optimum = kNaN;
    nlohmann::json methods = nlohmann::json::array();
    for (const auto& m : result.methods) {
      if (m.panel != p.title) continue;
      if (std::isfinite(m.optimum) && !m.limit) optimum = m.optimum;
      methods.push_back({{"label", m.label}, {"run", m.run}, {"phase", m.phase}, {"limit", m.limit},
                         {"seeds_finished", m.seeds_finished}, {"optimum", number_or_null(m.optimum)},
                         {"floor", number_or_null(m.floor)}, {"frames_per_task_planned", m.frames_per_task},
                         {"frames_per_task_done", number_or_null(m.frames_done)},
                         {"final_median", number_or_null(m.final_median)}});
    }
    panels.push_back({{"title", p.title}, {"methods", methods}, {"optimum", number_or_null(optimum)}});
  }
  meta["panels"] = panels;
  meta["machines"] = result.machines;
  io::write_file_atomic((result.dir / "results.json").string(), meta.dump(2) + "\n");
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
