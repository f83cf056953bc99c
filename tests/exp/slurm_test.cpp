// `msol experiment --launcher slurm` on a real single-node Slurm cluster (tests/slurm/cluster.sh: Debian's
// slurm-wlm and munge, installed if missing, daemons with all state in a temporary folder): a tiny experiment
// submitted as job arrays ends with the same tables as the local launcher; an element cancelled mid-run
// (scancel) is reported interrupted, its dependants failed, and a re-submission resumes it from its checkpoint
// and still matches; a script submitted again by hand leaves a running run to its first element; a batch script of
// two tasks without srun trains as one process. The daemons need root; the test is skipped, saying so, without it.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <memory>
#include <regex>
#include <sstream>
#include <thread>

#include "../common/shell.h"
#include "exp/aggregate.h"
#include "exp/launcher.h"
#include "exp/status.h"
#include "exp_fixture.h"

namespace msol::exp {
namespace {
namespace fs = std::filesystem;
using io::testing::TempDir;
using msol::testing::shell;
using testing::slurp;
using testing::write_tiny_experiments;

const std::string kCluster = std::string(MSOL_SOURCE_DIR) + "/tests/slurm/cluster.sh";

class SlurmCluster : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (geteuid() != 0) return;
    dir_ = std::make_unique<TempDir>();
    const auto r = shell(kCluster + " start " + (dir_->path() / "cluster").string());
    started_ = r.status == 0;
    if (!started_) std::fprintf(stderr, "%s\n", r.out.c_str());
    setenv("SLURM_CONF", (dir_->path() / "cluster" / "slurm.conf").c_str(), 1);
  }
  static void TearDownTestSuite() {
    if (!dir_) return;
    shell(kCluster + " stop " + (dir_->path() / "cluster").string());
    dir_.reset();
  }
  void SetUp() override {
    if (geteuid() != 0) GTEST_SKIP() << "the Slurm daemons of the test cluster run as root";
    ASSERT_TRUE(started_) << "the test cluster did not start (its output is above)";
  }
  static fs::path root() { return dir_->path(); }

  // Waits (at most `seconds`) until `done` holds; false if it never did.
  template <class F>
  static bool wait_for(F done, int seconds) {
    for (int i = 0; i < seconds * 10; ++i) {
      if (done()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
  }
  static bool queue_empty() {
    const auto r = shell("squeue -h");
    return r.status == 0 && r.out.empty();
  }

  static inline std::unique_ptr<TempDir> dir_;
  static inline bool started_ = false;
};

std::string msol(const std::string& args) { return std::string(MSOL_BINARY) + " " + args; }

TEST_F(SlurmCluster, AnExperimentSubmittedCancelledAndResubmittedEndsWithTheLocalLaunchersTables) {
  const fs::path experiments = write_tiny_experiments(root() / "tiny");
  // A budget 60 times the tiny one (several seconds per run, also with the faster rollout of issue 12 and on a
  // loaded machine): the cancelled run is still training when it is cancelled.
  const std::string common = "tiny --experiments " + experiments.string() + " --budget-scale 60";
  const fs::path local = root() / "local", cluster = root() / "cluster-out";
  const auto l = shell(msol("experiment " + common + " --out " + local.string() + " --jobs 2 --quiet"));
  ASSERT_EQ(l.status, 0) << l.out;

  const std::string submit = msol("experiment " + common + " --out " + cluster.string() + " --launcher slurm");
  const auto s = shell(submit);
  ASSERT_EQ(s.status, 0) << s.out;
  std::printf("$ msol experiment %s --launcher slurm\n%s", common.c_str(), s.out.c_str());  // for the CI log
  EXPECT_NE(s.out.find("4 run(s)"), std::string::npos) << s.out;  // train and flat, 2 seeds: level 0
  EXPECT_NE(s.out.find("submitted job"), std::string::npos) << s.out;
  // Cancel the first seed's option learning once it has made progress.
  const fs::path train1 = cluster / "runs" / "train" / "seed1";
  const fs::path status1 = cluster / "status" / "train-seed1.json";
  ASSERT_TRUE(wait_for([&] { return read_progress(train1).frames_per_task > 0; }, 120))
      << shell(msol("experiment status tiny --out " + cluster.string())).out;
  ASSERT_FALSE(fs::exists(train1 / "summary.json"))
      << "the run finished before it could be cancelled; metrics:\n" << slurp(train1 / "metrics.csv").substr(0, 2000);
  const std::string element = read_status(status1)->job;
  ASSERT_FALSE(element.empty());
  ASSERT_EQ(shell("scancel " + element).status, 0);
  std::printf("$ scancel %s   (train/seed1 at %lld frames per task)\n", element.c_str(),
              static_cast<long long>(read_progress(train1).frames_per_task));
  // A second submission while the first is queued or running (the transfers wait for their training runs) is
  // refused, and changes nothing. (After the cancel: a loaded machine can take longer to plan than the run takes.)
  const auto twice = shell(submit);
  EXPECT_NE(twice.status, 0) << twice.out;
  EXPECT_NE(twice.out.find("still queued or running"), std::string::npos) << twice.out;
  ASSERT_TRUE(wait_for(queue_empty, 300)) << shell("squeue").out;

  auto status = shell(msol("experiment status tiny --out " + cluster.string()));
  ASSERT_EQ(status.status, 0) << status.out;
  std::printf("$ msol experiment status tiny\n%s", status.out.c_str());
  EXPECT_TRUE(std::regex_search(status.out, std::regex(R"(\ntrain +1 interrupted )"))) << status.out;
  EXPECT_TRUE(std::regex_search(status.out, std::regex(R"(\nsoft +1 failed +its dependency train/seed1 did not)")))
      << status.out;
  EXPECT_TRUE(std::regex_search(status.out, std::regex(R"(\nsoft +2 finished)"))) << status.out;
  EXPECT_NE(status.out.find("8 runs: 5 finished, 1 interrupted, 2 failed"), std::string::npos) << status.out;

  // Submitting again resumes the cancelled run and runs its two transfers after it.
  const auto again = shell(submit);
  ASSERT_EQ(again.status, 0) << again.out;
  std::printf("$ msol experiment %s --launcher slurm   (again)\n%s", common.c_str(), again.out.c_str());
  EXPECT_NE(again.out.find("1 run(s)\n"), std::string::npos) << again.out;
  EXPECT_NE(again.out.find("2 run(s), after job"), std::string::npos) << again.out;
  EXPECT_NE(again.out.find("3 run(s) submitted, 5 already finished"), std::string::npos) << again.out;
  ASSERT_TRUE(wait_for(queue_empty, 300)) << shell("squeue").out;
  std::string element_logs;  // the array elements' own output (the runs' output is in logs/<run>.log)
  for (const auto& f : fs::directory_iterator(cluster / "logs" / "slurm")) element_logs += slurp(f.path());
  EXPECT_NE(element_logs.find("train/seed1 (resuming)"), std::string::npos) << element_logs;
  status = shell(msol("experiment status tiny --out " + cluster.string()));
  EXPECT_NE(status.out.find("8 runs: 8 finished"), std::string::npos) << status.out;

  // The aggregation job wrote the same tables and curves as the local launcher.
  for (const char* f : {"table.csv", "curves.csv"}) {
    const std::string mine = slurp(cluster / "results" / "tiny" / f);
    ASSERT_FALSE(mine.empty()) << f << "\n" << status.out;
    EXPECT_EQ(mine, slurp(local / "results" / "tiny" / f)) << f;
  }
  std::printf("%s", status.out.c_str());
}

// `srun -n 2 msol train`: Slurm's variables (SLURM_PROCID, SLURM_STEP_NUM_TASKS, the step's node list, a port
// from the job id) make the two tasks the two ranks of one run, which evaluates as one process does.
TEST_F(SlurmCluster, SrunOfTwoTasksTrainsOneRunOnTwoRanksThatEvaluatesAsOneProcess) {
  write_tiny_experiments(root() / "srun");
  const std::string train = " train " + (root() / "srun" / "configs" / "tiny.toml").string() +
                            " --set phases=train --quiet --out ";
  const fs::path one = root() / "srun" / "one", two = root() / "srun" / "two";
  const auto a = shell(msol(train + one.string()));
  ASSERT_EQ(a.status, 0) << a.out;
  const auto b = shell("srun --ntasks=2 --cpus-per-task=1 --kill-on-bad-exit=1 " + msol(train + two.string()));
  ASSERT_EQ(b.status, 0) << b.out;
  std::printf("$ srun --ntasks=2 msol train tiny.toml ...\n%s", b.out.c_str());
  EXPECT_TRUE(fs::exists(two / "summary.json"));
  // Every metric but the timings, row by row (the ranks' gradient sums differ from one process in rounding).
  const auto rows = [](const fs::path& dir) {
    std::vector<std::vector<std::string>> table;
    std::istringstream lines(slurp(dir / "metrics.csv"));
    for (std::string line; std::getline(lines, line);) {
      std::vector<std::string> cells;
      std::istringstream cs(line);
      for (std::string c; std::getline(cs, c, ',');) cells.push_back(c);
      table.push_back(cells);
    }
    return table;
  };
  const auto m1 = rows(one), m2 = rows(two);
  ASSERT_GE(m1.size(), 6u);
  ASSERT_EQ(m1.size(), m2.size());
  ASSERT_EQ(m1[0], m2[0]);
  for (size_t i = 1; i < m1.size(); ++i)
    for (size_t c = 0; c < m1[0].size(); ++c) {
      if (m1[0][c] == "fps" || m1[0][c] == "elapsed_s" || m1[i][c] == m2[i][c]) continue;
      const double x = std::atof(m1[i][c].c_str()), y = std::atof(m2[i][c].c_str());
      EXPECT_NEAR(x, y, 1e-4 * (1 + std::abs(x))) << "row " << i << " " << m1[0][c];
    }
}

// The sbatch script of a submission, submitted again by hand while its element still runs the run (the script
// says that is safe): the second element finds the run's lock held, says so and leaves the directory to the
// first, which finishes it alone (one writer: metrics.csv's steps strictly increase).
TEST_F(SlurmCluster, AScriptSubmittedAgainByHandWhileItsRunRunsLeavesTheRunToTheFirstElement) {
  const fs::path experiments = write_tiny_experiments(root() / "byhand");
  const fs::path out = root() / "byhand-out";
  const auto s = shell(msol("experiment tiny-train --seeds 1 --experiments " + experiments.string() +
                            " --budget-scale 60 --launcher slurm --out " + out.string()));
  ASSERT_EQ(s.status, 0) << s.out;
  const fs::path run = out / "runs" / "train" / "seed1";
  ASSERT_TRUE(wait_for([&] { return read_progress(run).frames_per_task > 0; }, 120)) << shell("squeue").out;
  const auto again = shell("sbatch --parsable " + (out / "slurm" / "1" / "level0.sbatch").string());
  ASSERT_EQ(again.status, 0) << again.out;
  ASSERT_TRUE(wait_for(queue_empty, 300)) << shell("squeue").out;
  std::string element_logs;
  for (const auto& f : fs::directory_iterator(out / "logs" / "slurm")) element_logs += slurp(f.path());
  EXPECT_NE(element_logs.find("train/seed1 is being run by another process"), std::string::npos) << element_logs;
  EXPECT_TRUE(fs::exists(run / "summary.json"));
  EXPECT_EQ(read_status(out / "status" / "train-seed1.json")->state, "finished");
  std::istringstream rows(slurp(run / "metrics.csv"));
  std::string line;
  std::getline(rows, line);
  long previous = -1;
  while (std::getline(rows, line)) {
    const long step = std::atol(line.substr(0, line.find(',')).c_str());
    EXPECT_GT(step, previous) << line;
    previous = step;
  }
}

// An sbatch script of --ntasks=2 that runs `msol train` itself (no srun): one process, not rank 0 of 2 waiting
// for a rank that never comes (SLURM_NTASKS is the allocation's; only a step's SLURM_STEP_NUM_TASKS counts).
TEST_F(SlurmCluster, ABatchScriptOfTwoTasksWithoutSrunTrainsAsOneProcess) {
  write_tiny_experiments(root() / "batch");
  const fs::path out = root() / "batch" / "run", script = root() / "batch" / "train.sbatch";
  testing::write(script, "#!/bin/bash\n#SBATCH --ntasks=2\n#SBATCH --cpus-per-task=1\n#SBATCH --output=" +
                             (root() / "batch" / "job-%j.out").string() + "\nexport MSOL_DIST_TIMEOUT=20\nexec " +
                             msol("train " + (root() / "batch" / "configs" / "tiny.toml").string() +
                                  " --set phases=train --quiet --out " + out.string()) + "\n");
  const auto r = shell("sbatch --parsable --wait " + script.string());
  std::string job_out;
  for (const auto& f : fs::directory_iterator(root() / "batch"))
    if (f.path().filename().string().rfind("job-", 0) == 0) job_out += slurp(f.path());
  EXPECT_EQ(r.status, 0) << r.out << job_out;
  EXPECT_TRUE(fs::exists(out / "summary.json")) << job_out;
}

}  // namespace
}  // namespace msol::exp
