// An experiment's table from run directories written by hand: normalised scores with each run's own optimum and
// the family's floor, frames to a score of 0.9 over every seed, the area over the panel's common span, limits
// left out of that span, the planned and done budgets and the machine each run recorded.
#include "exp/aggregate.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "exp_fixture.h"

namespace msol::exp {
namespace {
namespace fs = std::filesystem;
using testing::slurp;
using testing::write;

// A finished run: metrics.csv with the transfer evaluations and summary.json with the final evaluation.
void fake_run(PlannedRun& r, const std::vector<double>& frames, const std::vector<double>& returns,
              const std::vector<double>& task_returns, double optimum, const nlohmann::json& task_optima,
              int64_t frames_done) {
  std::string csv = "step,phase,update,frames_per_task,train_return,eval_return,fps,elapsed_s\n";
  for (size_t k = 0; k < frames.size(); ++k)
    csv += fmt::format("{},transfer,{},{},nan,{},1,1\n", k, k, frames[k], returns[k]);
  csv += "99,transfer,99,999,nan,nan,1,1\n";  // a row without an evaluation is not a point of the curve
  write(r.dir / "metrics.csv", csv);
  nlohmann::json phase = {{"eval_return", returns.back()},   {"eval_task_returns", task_returns},
                          {"eval_optimal_return", optimum},  {"eval_floor_return", -5.0},
                          {"frames_per_task", frames_done}};
  if (!task_optima.is_null()) phase["eval_task_optimal_returns"] = task_optima;
  write(r.dir / "summary.json",
        nlohmann::json{{"phases", {{"train", nullptr}, {"transfer", phase}}}, {"simd", "avx512"}, {"gemm", "onednn"}}
            .dump());
  r.state = RunState::Finished;
}

const MethodResult& method(const ExperimentResult& r, const std::string& label) {
  for (const auto& m : r.methods)
    if (m.label == label) return m;
  throw std::runtime_error("no method " + label);
}

TEST(ExperimentAggregate, ScoresFramesToNinetyAndAreaFromHandMadeRuns) {
  testing::Planned p;
  Plan plan = p.plan({"tiny"});
  auto run = [&plan](const std::string& id, int seed) -> PlannedRun& { return plan.runs[size_t(plan.index_of(id, seed))]; };
  // soft: seed 1 reaches scores 0, 0.5, 0.9, 1 at 0, 100, 200, 300; seed 2 stays at the floor.
  fake_run(run("soft", 1), {0, 100, 200, 300}, {-5.0, -2.205, 0.031, 0.59}, {0.59, 0.031}, 0.59,
           nlohmann::json::array({0.59, 0.59}), 300);
  fake_run(run("soft", 2), {0, 100, 200, 300}, {-5, -5, -5, -5}, {-5, -5}, 0.59, nullptr, 300);
  // hard: each seed with its own optimum (1.0 and 0.0), reaching 0.9 at 100 and at 300.
  fake_run(run("hard", 1), {0, 100, 300}, {-5.0, 0.4, 1.0}, {1.0, 1.0}, 1.0, nullptr, 300);
  fake_run(run("hard", 2), {0, 100, 300}, {-5.0, -4.0, -0.5}, {-0.5, -0.5}, 0.0, nullptr, 300);
  // flat: one seed finished, stopped early at 200 of its 300 frames: the panel's span ends there.
  fake_run(run("flat", 1), {0, 200}, {-5.0, 0.59}, {0.59, 0.59}, 0.59, nullptr, 200);

  const ExperimentResult r = aggregate_experiment(plan, p.catalogue.experiment("tiny"));
  const MethodResult& soft = method(r, "soft");
  EXPECT_EQ(soft.seeds_finished, 2);
  EXPECT_DOUBLE_EQ(soft.floor, -5.0);
  EXPECT_DOUBLE_EQ(soft.optimum, 0.59);
  EXPECT_FALSE(soft.to_90.median.has_value());  // 200 and never: never
  EXPECT_EQ(soft.to_90.reached, 1);
  // Final task scores 1, 0.9 (seed 1, per-task optima) and 0, 0 (seed 2): IQM = mean of 0 and 0.9.
  EXPECT_NEAR(soft.iqm.point, 0.45, 1e-12);
  EXPECT_DOUBLE_EQ(soft.auc_span, 200.0);
  EXPECT_NEAR(soft.auc, 0.5 * ((25.0 + 70.0) / 200.0 + 0.0), 1e-12);  // seed 1: 0 -> 0.5 -> 0.9 over 0-200
  // The score curves: each seed on its own scale, then the IQM over the seeds at each evaluation (of two seeds
  // their mean: nothing is trimmed).
  ASSERT_EQ(soft.seed_score_curves.size(), 2u);
  EXPECT_NEAR(soft.seed_score_curves[0].values[1], 0.5, 1e-12);
  EXPECT_NEAR(soft.seed_score_curves[0].values[2], 0.9, 1e-12);
  ASSERT_FALSE(soft.score_curve.frames.empty());
  for (size_t k = 0; k < soft.score_curve.frames.size(); ++k) {
    const double x = soft.score_curve.frames[k];
    const auto a = value_at(soft.seed_score_curves[0], x), b = value_at(soft.seed_score_curves[1], x);
    if (a && b) {
      EXPECT_NEAR(soft.score_curve.iqm[k], 0.5 * (*a + *b), 1e-12) << "at " << x;
    }
  }
  const MethodResult& hard = method(r, "hard");
  ASSERT_TRUE(hard.to_90.median.has_value());
  // Seed 1 (optimum 1): score 0.9 is a return of 0.4 at 100. Seed 2 (optimum 0): 0.9 is -0.5, at 300.
  EXPECT_NEAR(*hard.to_90.median, 200.0, 1e-9);
  EXPECT_EQ(hard.to_90.reached, 2);
  const MethodResult& flat = method(r, "flat");
  EXPECT_EQ(flat.seeds_finished, 1);
  EXPECT_DOUBLE_EQ(flat.frames_done, 200.0);
  EXPECT_EQ(flat.frames_per_task, 300);
  EXPECT_TRUE(std::isfinite(flat.iqm.point));
  EXPECT_TRUE(std::isnan(flat.iqm.low));  // one run: no interval
  EXPECT_EQ(r.machines.at("vector width avx512, GEMM onednn"), 5);
  // A run drawn by two panels counts once.
  ExperimentDef twice = p.catalogue.experiment("tiny");
  twice.panels.push_back(twice.panels.front());
  EXPECT_EQ(aggregate_experiment(plan, twice).machines.at("vector width avx512, GEMM onednn"), 5);

  const std::string md = write_results(r);
  // Per seed first: seed 1's final scores 1 and 0.9 (mean 0.95), seed 2's 0; then 1/2 at 0.9 (seed 1 ends at 1).
  EXPECT_NE(md.find("| soft | 2/2 | 300 | 0.95 0.00 | 1/2 [0.09, 0.91] |"), std::string::npos) << md;
  // The IQM's whole-seed interval over the 4 draws: seed 1 twice 0.95, both 0.45 (twice), seed 2 twice 0.
  EXPECT_NE(md.find("| 0.450 [0.000, 0.950] |"), std::string::npos) << md;
  // Median of the final returns 0.59 and -5, their mean and sample std (ddof 1): 5.59 / sqrt(2) = 3.953.
  EXPECT_NE(md.find("| -2.205; -2.205 ± 3.953 |"), std::string::npos) << md;
  EXPECT_NE(md.find("never (1/2 seeds; evaluated every 100)"), std::string::npos) << md;
  // hard (100 and 300: 200) and flat (its one seed at its evaluation at 200) are a tie, said on both rows.
  EXPECT_NE(md.find("200 (2/2 seeds; evaluated every 150), tie with flat"), std::string::npos) << md;
  EXPECT_NE(md.find("200 (1/1 seeds; evaluated every 200), tie with hard"), std::string::npos) << md;
  EXPECT_NE(md.find("exact over all 2^2 = 4 draws of 2 seeds"), std::string::npos) << md;
  EXPECT_NE(md.find("| flat | 1/2 | 200 of 300 |"), std::string::npos) << md;
  EXPECT_NE(md.find("[n/a]"), std::string::npos) << md;
  EXPECT_NE(md.find("mean score over seeds, 0-200 frames"), std::string::npos) << md;
  EXPECT_NE(md.find("Ran with: vector width avx512, GEMM onednn (5 runs)"), std::string::npos) << md;
  const std::string csv = slurp(r.dir / "table.csv");
  EXPECT_NE(csv.find("\"soft\",transfer,false,2,2,300,300,"), std::string::npos) << csv;
  EXPECT_NE(csv.find(",never,1,"), std::string::npos) << csv;
  const nlohmann::json meta = nlohmann::json::parse(slurp(r.dir / "results.json"));
  const auto& methods = meta.at("panels").at(0).at("methods");
  EXPECT_EQ(methods.at(2).at("label"), "flat");
  EXPECT_EQ(methods.at(2).at("frames_per_task_done"), 200.0);
  EXPECT_EQ(methods.at(2).at("frames_per_task_planned"), 300);
  EXPECT_EQ(methods.at(1).at("optimum"), 0.5);  // median of the hard seeds' optima 1 and 0
  EXPECT_EQ(methods.at(0).at("seed_final_scores"), nlohmann::json::array({0.95, 0.0}));
  EXPECT_EQ(methods.at(1).at("frames_to_90pct").at("per_seed"), nlohmann::json::array({100.0, 300.0}));
  EXPECT_EQ(methods.at(0).at("scores").at("iqm").at("high"), 0.95);
  EXPECT_NEAR(soft.mean_score.point, 0.475, 1e-12);  // 1, 0.9, 0, 0
  EXPECT_NEAR(soft.optimality_gap.point, 0.525, 1e-12);  // 0, 0.1, 1, 1
  EXPECT_NEAR(soft.median_score.point, 0.45, 1e-12);
  EXPECT_TRUE(soft.poi_of.empty());  // no curve of the panel is MSOL
  const std::string profile = slurp(r.dir / "profiles.csv");
  EXPECT_NE(profile.find("\"Taxi\",\"soft\",0.50,0.500000,"), std::string::npos) << profile;  // 1 and 0.9 of 4 above 0.5
  const std::string seeds = slurp(r.dir / "seed_curves.csv");
  EXPECT_NE(seeds.find("\"Taxi\",\"soft\",2,300,-5"), std::string::npos) << seeds;
  EXPECT_NE(seeds.find("\"Taxi\",\"soft\",1,100,"), std::string::npos) << seeds;
  EXPECT_NE(seeds.find(",0.500000\n"), std::string::npos) << seeds;  // seed 1's score at 100
  const std::string scores = slurp(r.dir / "score_curves.csv");
  EXPECT_EQ(scores.rfind("panel,method,frames_per_task,median,std,runs,median_low,median_high,iqm,iqm_low,iqm_high\n", 0),
            0u) << scores;
  EXPECT_NE(scores.find("\"Taxi\",\"soft\",0,"), std::string::npos) << scores;
}

// Taxi's returns are float sums: a run that never delivers ends at -5.0000000745, a score of -1.3e-8.
TEST(ExperimentAggregate, AScoreAFloatRoundingBelowTheFloorPrintsAsZeroNotMinusZero) {
  testing::Planned p;
  Plan plan = p.plan({"tiny"});
  const double below = -5.000000074505806;
  for (int seed : {1, 2})
    fake_run(plan.runs[size_t(plan.index_of("soft", seed))], {0, 100, 200, 300}, {below, below, below, below},
             {below, below}, 0.59, nullptr, 300);
  const ExperimentResult r = aggregate_experiment(plan, p.catalogue.experiment("tiny"));
  EXPECT_LT(method(r, "soft").iqm.point, 0.0);  // the number itself is kept
  const std::string md = write_results(r);
  EXPECT_EQ(md.find("-0.000"), std::string::npos) << md;
  EXPECT_NE(md.find("| soft | 2/2 | 300 | 0.00 0.00 | 0/2 ["), std::string::npos) << md;
  EXPECT_NE(md.find("| 0.000 [0.000, 0.000] |"), std::string::npos) << md;
  EXPECT_NE(md.find("| -5.000; -5.000 ± 0.000 |"), std::string::npos) << md;
  EXPECT_EQ(slurp(r.dir / "table.csv").find("-0.0000"), std::string::npos) << slurp(r.dir / "table.csv");
}

// A one-seed experiment `name` of a "soft" curve (score 1 at 100 frames) and the flat run's limit (score 1 after
// 1000 frames), labelled `soft_label` and "flat", aggregated from hand-made runs (the result refers to the
// catalogue and plan, kept beside it).
struct SoftAndLimit {
  testing::Planned p;
  Catalogue catalogue;
  Plan plan;
  ExperimentResult r;
  SoftAndLimit(const std::string& name, const std::string& soft_label) {
    write(p.tmp.path() / ("experiments/" + name + ".toml"), "name = \"" + name + "\"\n" + R"x(
title = "A curve and a limit"
claim = "Long training catches up."
seeds = [1]

[[panel]]
title = "Taxi"
curve = [
  { label = ")x" + soft_label + R"x(", run = "soft" },
  { label = "flat", run = "flat", limit = true },
]
)x");
    catalogue = Catalogue::load(p.tmp.path() / "experiments");
    PlanOptions o;
    o.out = p.tmp.path() / "out";
    plan = make_plan(catalogue, {name}, o);
    fake_run(plan.runs[size_t(plan.index_of("soft", 1))], {0, 100}, {-5.0, 0.59}, {0.59}, 0.59, nullptr, 100);
    fake_run(plan.runs[size_t(plan.index_of("flat", 1))], {0, 50, 1000}, {-5.0, -5.0, 0.59}, {0.59}, 0.59, nullptr,
             1000);
    r = aggregate_experiment(plan, catalogue.experiment(name));
  }
};

TEST(ExperimentAggregate, ALimitIsLeftOutOfThePanelsSpan) {
  const SoftAndLimit f("limit", "soft");
  const ExperimentResult& r = f.r;
  EXPECT_DOUBLE_EQ(method(r, "soft").auc_span, 100.0);  // not 50: the limit's curve does not bound the span
  EXPECT_TRUE(method(r, "flat").limit);
  EXPECT_NE(write_results(r).find("| flat (limit) |"), std::string::npos);
  const nlohmann::json meta = nlohmann::json::parse(slurp(r.dir / "results.json"));
  EXPECT_EQ(meta.at("panels").at(0).at("methods").at(1).at("limit"), true);
  EXPECT_EQ(meta.at("panels").at(0).at("optimum"), 0.59);
}

// Fig. 2a draws Distral(+action) and its long run's limit under one label: the curves keep them apart (the
// limit's rows as "LABEL (limit)", as the table names it), so that a plot keyed by method does not join them.
TEST(ExperimentAggregate, ALimitUnderTheSameLabelAsACurveHasCurveRowsOfItsOwn) {
  const SoftAndLimit f("same", "flat");
  const ExperimentResult& r = f.r;
  write_results(r);
  const std::string curves = slurp(r.dir / "curves.csv");
  EXPECT_NE(curves.find("\"Taxi\",\"flat\",100,"), std::string::npos) << curves;
  EXPECT_EQ(curves.find("\"Taxi\",\"flat\",1000,"), std::string::npos) << curves;
  EXPECT_NE(curves.find("\"Taxi\",\"flat (limit)\",1000,"), std::string::npos) << curves;
}

// The panel's MSOL curve against every other, its limit included: one seed each scoring 1 on the one task, a tie.
TEST(ExperimentAggregate, TheProbabilityOfImprovementOfThePanelsMsolCurveOverEachOther) {
  const SoftAndLimit f("poi", "MSOL");
  const ExperimentResult& r = f.r;
  EXPECT_TRUE(method(r, "MSOL").poi_of.empty());
  EXPECT_EQ(method(r, "flat").poi_of, "MSOL");
  EXPECT_DOUBLE_EQ(method(r, "flat").poi.point, 0.5);
  EXPECT_TRUE(std::isnan(method(r, "flat").poi.low));  // one seed each: no interval
  const std::string md = write_results(r);
  EXPECT_NE(md.find("| P(MSOL > method) [95% CI] |"), std::string::npos) << md;
  EXPECT_NE(md.find("| 0.500 [n/a] |"), std::string::npos) << md;
  const nlohmann::json meta = nlohmann::json::parse(slurp(r.dir / "results.json"));
  const auto& poi = meta.at("panels").at(0).at("probability_of_improvement");
  ASSERT_EQ(poi.size(), 1u);
  EXPECT_EQ(poi.at(0).at("over"), "flat (limit)");
  EXPECT_EQ(poi.at(0).at("point"), 0.5);
  EXPECT_NE(slurp(r.dir / "table.csv").find(",\"MSOL\",0.5000,nan,nan,"), std::string::npos) << slurp(r.dir / "table.csv");
}

TEST(ExperimentAggregate, ALimitThatIsNotABooleanIsRefusedNamingTheKey) {
  testing::Planned p;
  write(p.tmp.path() / "experiments/bad.toml", R"x(
name = "bad"
title = "t"
claim = "c"
seeds = [1]

[[panel]]
title = "Taxi"
curve = [{ label = "soft", run = "soft", limit = "yes" }]
)x");
  try {
    Catalogue::load(p.tmp.path() / "experiments");
    FAIL() << "loaded";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("'panel[0].curve[0].limit' must be true or false"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace msol::exp
