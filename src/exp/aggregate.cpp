// Aggregation of an experiment's runs into curves, tables and a figure: see aggregate.h.
#include "exp/aggregate.h"

#include <fmt/format.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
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

std::string cell(double v, int digits = 3) { return std::isfinite(v) ? fmt::format("{:.{}f}", v, digits) : "nan"; }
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

ExperimentResult aggregate_experiment(const Plan& plan, const ExperimentDef& e) {
  ExperimentResult result;
  result.def = &e;
  result.dir = plan.options.out / "results" / e.name;
  const std::vector<int> seeds = plan.seeds_of_experiment(e);
  for (const PanelDef& panel : e.panels) {
    for (const CurveDef& curve : panel.curves) {
      MethodResult m;
      m.panel = panel.title;
      m.label = curve.label;
      m.run = curve.run;
      m.phase = curve.phase;
      m.seeds_planned = int(seeds.size());
      std::vector<Curve> curves;
      std::vector<std::vector<double>> task_scores;
      std::vector<double> finals, optima, aucs, reach;
      for (int seed : seeds) {
        const int i = plan.index_of(curve.run, seed);
        if (i < 0 || plan.runs[size_t(i)].state != RunState::Finished) continue;
        const PlannedRun& r = plan.runs[size_t(i)];
        const auto& budget = curve.phase == "train" ? r.train : r.transfer;
        if (!budget) throw std::runtime_error(fmt::format("experiment {}: curve '{}' draws the {} phase, which run '{}' "
                                                          "does not have", e.name, curve.label, curve.phase, r.id));
        m.frames_per_task = budget->frames_per_task;
        const nlohmann::json summary = read_json(r.dir / "summary.json");
        const nlohmann::json& ph = summary.at("phases").at(curve.phase);
        curves.push_back(read_eval_curve(r.dir, curve.phase));
        task_scores.push_back(ph.at("eval_task_returns").get<std::vector<double>>());
        finals.push_back(ph.at("eval_return").get<double>());
        optima.push_back(json_number(ph.value("eval_optimal_return", nlohmann::json(nullptr))));
        aucs.push_back(normalised_auc(curves.back()));
        ++m.seeds_finished;
      }
      m.curve = aggregate(curves, common_grid(curves));
      m.final_median = median(finals);
      m.final_std = population_std(finals);
      m.iqm = iqm_with_interval(task_scores, 0.95, 2000, 0);
      std::vector<double> known;
      for (double o : optima)
        if (std::isfinite(o)) known.push_back(o);
      m.optimum = median(known);
      if (std::isfinite(m.optimum) && m.optimum > 0) {
        for (const Curve& c : curves)
          if (const auto f = frames_to_reach(c, 0.9 * m.optimum)) reach.push_back(*f);
        m.seeds_reaching_90 = int(reach.size());
        if (!reach.empty()) m.frames_to_90 = median(reach);
      }
      m.auc = median(aucs);
      result.methods.push_back(std::move(m));
    }
  }
  return result;
}

std::string write_results(const ExperimentResult& result) {
  fs::create_directories(result.dir);
  const ExperimentDef& e = *result.def;
  std::string curves = "panel,method,frames_per_task,median,std,runs\n";
  for (const auto& m : result.methods)
    for (size_t k = 0; k < m.curve.frames.size(); ++k)
      curves += fmt::format("\"{}\",\"{}\",{},{},{},{}\n", m.panel, m.label, m.curve.frames[k], cell(m.curve.median[k], 6),
                            cell(m.curve.std[k], 6), m.curve.runs[k]);
  io::write_file_atomic((result.dir / "curves.csv").string(), curves);

  std::string csv =
      "panel,method,phase,seeds,seeds_finished,frames_per_task,final_median,final_std,iqm,iqm_low,iqm_high,optimum,"
      "frames_to_90pct,seeds_reaching_90pct,auc\n";
  std::string md = fmt::format("### {}: {}\n\nPaper: {}\n\n", e.name, e.title, e.claim);
  std::string last_panel = "\x01";
  for (const auto& m : result.methods) {
    csv += fmt::format("\"{}\",\"{}\",{},{},{},{},{},{},{},{},{},{},{},{},{}\n", m.panel, m.label, m.phase,
                       m.seeds_planned, m.seeds_finished, m.frames_per_task, cell(m.final_median, 4),
                       cell(m.final_std, 4), cell(m.iqm.point, 4), cell(m.iqm.low, 4), cell(m.iqm.high, 4),
                       cell(m.optimum, 4), m.frames_to_90 ? cell(*m.frames_to_90, 0) : "nan", m.seeds_reaching_90,
                       cell(m.auc, 4));
    if (m.panel != last_panel) {
      last_panel = m.panel;
      md += fmt::format("**{}**\n\n| method | seeds | frames/task | final return (median ± std) | IQM [95% CI] | "
                        "frames to 90% of optimum | mean return over training (AUC) |\n|---|---|---|---|---|---|---|\n",
                        m.panel);
    }
    const std::string reach =
        std::isfinite(m.optimum) && m.optimum > 0
            ? fmt::format("{} ({}/{} seeds)", m.frames_to_90 ? frames_text(*m.frames_to_90) : "never",
                          m.seeds_reaching_90, m.seeds_finished)
            : "no optimum known";
    md += fmt::format("| {} | {}/{} | {} | {} ± {} | {} [{}, {}] | {} | {} |\n", m.label, m.seeds_finished,
                      m.seeds_planned, frames_text(double(m.frames_per_task)), cell(m.final_median), cell(m.final_std),
                      cell(m.iqm.point), cell(m.iqm.low), cell(m.iqm.high), reach, cell(m.auc));
    if (&m == &result.methods.back() || (&m + 1)->panel != m.panel)
      md += std::isfinite(m.optimum) ? fmt::format("\nOptimum (evaluation start states): {}\n\n", cell(m.optimum))
                                     : std::string("\n");
  }
  io::write_file_atomic((result.dir / "table.csv").string(), csv);
  io::write_file_atomic((result.dir / "table.md").string(), md);

  nlohmann::json meta = {{"name", e.name}, {"title", e.title}, {"claim", e.claim}};
  nlohmann::json panels = nlohmann::json::array();
  for (const auto& p : e.panels) {
    double optimum = kNaN;
    for (const auto& m : result.methods)
      if (m.panel == p.title && std::isfinite(m.optimum)) optimum = m.optimum;
    nlohmann::json labels = nlohmann::json::array();
    for (const auto& c : p.curves) labels.push_back(c.label);
    panels.push_back({{"title", p.title}, {"methods", labels},
                      {"optimum", std::isfinite(optimum) ? nlohmann::json(optimum) : nlohmann::json(nullptr)}});
  }
  meta["panels"] = panels;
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
