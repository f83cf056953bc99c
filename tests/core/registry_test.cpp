// The method registry as the rest of the project reads it: every method's configs load with its algo, the README
// names every method, `msol bench` measures every method's configs, and a --set key the method does not read
// gets a warning naming who reads it, while the run goes on.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "../common/shell.h"
#include "perf/bench.h"
#include "test_support.h"
#include "train/registry.h"
#include "train/run_config.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

TEST(Registry, EveryMethodsConfigsLoadWithItsAlgoAndPassItsChecks) {
  for (const train::MethodInfo& m : train::methods()) {
    ASSERT_FALSE(m.configs.empty()) << m.name << " names no config";
    for (const std::string& stem : m.configs) {
      const io::Config c = testing::config_from(stem + ".toml", {});
      EXPECT_EQ(c.get_string("algo"), m.name) << stem;
      EXPECT_NO_THROW(train::resolve_run_config(c)) << stem;
    }
  }
}

TEST(Registry, TheReadmeNamesEveryMethod) {
  std::ifstream f(fs::path(MSOL_SOURCE_DIR) / "README.md");
  std::stringstream s;
  s << f.rdbuf();
  for (const std::string& name : train::method_names())
    EXPECT_NE(s.str().find("`algo = \"" + name + "\"`"), std::string::npos) << "README.md does not describe " << name;
}

TEST(Registry, TheBenchMeasuresEveryConfigOfEveryMethod) {
  const std::vector<std::string> bench = train::bench_config_names();
  for (const train::MethodInfo& m : train::methods())
    for (const std::string& stem : m.configs)
      EXPECT_NE(std::find(bench.begin(), bench.end(), stem), bench.end()) << stem;
}

TEST(Registry, AKeyOfAnotherMethodsSectionIsNamedWithTheMethodThatReadsIt) {
  const auto r = train::ignored_key_reasons("msol", {"mlsh.rollout_steps", "oc.epsilon"});
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r[0], "mlsh.rollout_steps: only algo = \"mlsh\" reads it");
  EXPECT_EQ(r[1], "oc.epsilon: only algo = \"option-critic\" reads it");
  EXPECT_TRUE(train::ignored_key_reasons("mlsh", {"mlsh.rollout_steps"}).empty());
}

TEST(Registry, ASharedKeyIsIgnoredOnlyByTheMethodsThatDoNotDeclareIt) {
  EXPECT_EQ(train::ignored_key_reasons("option-critic", {"train.beta_start", "train.lr", "model.hidden"}),
            std::vector<std::string>{"train.beta_start: algo = \"option-critic\" does not read it"});
  EXPECT_EQ(train::ignored_key_reasons("random", {"model.hidden", "optim.n_steps"}),
            std::vector<std::string>{"model.hidden: algo = \"random\" does not read it"});
  // The loop's keys are every method's; "*" reads every shared key.
  EXPECT_TRUE(train::ignored_key_reasons("random", {"seed", "env.envs_per_task", "eval.episodes_per_task",
                                                    "train.frames_per_task", "log.interval_frames"})
                  .empty());
  EXPECT_TRUE(train::ignored_key_reasons("msol", {"train.beta_start", "ppo.clip", "model.option_embed"}).empty());
}

TEST(Registry, TrainWarnsOfASetKeyTheMethodIgnoresAndStillRuns) {
  const fs::path dir = testing::fresh_dir("registry_warning");
  const testing::ShellResult r = testing::run_msol(
      "train " + std::string(MSOL_SOURCE_DIR) + "/configs/taxi-random.toml --quiet --out " + dir.string() +
      " --set train.frames_per_task=30 --set transfer.frames_per_task=30 --set eval.episodes_per_task=1"
      " --set mlsh.rollout_steps=7 --set ' train.beta_start = 0.3'");
  EXPECT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("msol: warning: --set mlsh.rollout_steps: only algo = \"mlsh\" reads it; the run goes on "
                       "without it"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("msol: warning: --set train.beta_start: algo = \"random\" does not read it"), std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("train.frames_per_task: algo"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(dir / "summary.json"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace msol
