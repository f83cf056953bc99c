// The one checkpoint payload: networks, RNG, named optimisers, named tensors and the engine state read back
// exactly; what does not fit, is missing or comes from the first layout is refused naming the file.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <filesystem>
#include <string>

#include "envs/task_family.h"
#include "envs/vec_env.h"
#include "io/checkpoint_file.h"
#include "train/checkpoint.h"
#include "test_support.h"

namespace msol {
namespace {
namespace fs = std::filesystem;

nlohmann::json meta() { return {{"method", "msol"}, {"phase", "train"}, {"update", 7}, {"structure", {{"k", 1}}}}; }

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(CheckpointPayload, NetworksRngOptimisersTensorsAndEngineReadBackExactly) {
  const fs::path dir = testing::fresh_dir("payload");
  fs::create_directories(dir);
  const std::string path = (dir / "a.ckpt").string();
  torch::manual_seed(1);
  torch::nn::Linear net(3, 2);
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(0.1));
  net->forward(torch::randn({4, 3})).sum().backward();
  opt.step();
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(5);
  torch::rand({3}, gen);
  const auto family = envs::make_family("taxi");
  envs::VecEnv engine(*family, envs::Phase::Train, 2, 3);
  engine.reset();
  std::vector<int64_t> actions(size_t(engine.num_envs()), 1);
  for (int t = 0; t < 7; ++t) engine.step(actions.data());
  const torch::Tensor window = torch::tensor({1.5, std::nan("")}, torch::kFloat64);

  train::CheckpointWriter w(meta());
  w.model(*net);
  w.rng(gen);
  w.optimizer("adam", opt);
  w.tensor("window", window);
  w.engine(engine);
  w.write(path);

  const train::Checkpoint c = train::Checkpoint::read(path);
  EXPECT_EQ(c.method(), "msol");
  EXPECT_EQ(c.phase(), "train");
  EXPECT_EQ(c.update(), 7);
  torch::nn::Linear net2(3, 2);
  c.load_model(*net2);
  EXPECT_TRUE(torch::equal(net->weight, net2->weight));
  torch::optim::Adam opt2(net2->parameters(), torch::optim::AdamOptions(0.1));
  c.load_optimizer("adam", opt2);
  opt.zero_grad();
  net2->forward(torch::ones({1, 3})).sum().backward();
  net->forward(torch::ones({1, 3})).sum().backward();
  opt.step();
  opt2.step();
  EXPECT_TRUE(torch::equal(net->weight, net2->weight)) << "the Adam moments did not come back";
  at::Generator gen2 = at::make_generator<at::CPUGeneratorImpl>(99);
  c.load_rng(gen2);
  EXPECT_TRUE(torch::equal(torch::rand({4}, gen), torch::rand({4}, gen2)));
  torch::Tensor window2 = torch::zeros({2}, torch::kFloat64);
  c.load_tensor("window", window2);
  EXPECT_EQ(window2[0].item<double>(), 1.5);
  EXPECT_TRUE(std::isnan(window2[1].item<double>()));
  envs::VecEnv engine2(*family, envs::Phase::Train, 2, 3);
  engine2.reset();
  c.load_engine(engine2);
  for (int t = 0; t < 20; ++t) {
    engine.step(actions.data());
    engine2.step(actions.data());
    for (int i = 0; i < engine.num_envs(); ++i) ASSERT_EQ(engine.obs_index()[i], engine2.obs_index()[i]) << t;
  }
  fs::remove_all(dir);
}

TEST(CheckpointPayload, AMujocoEngineMidEpisodeReadsBackAndContinuesBitwise) {
  // The engine state of the continuous families (physics, solver warm start, goals) through the checkpoint file.
  const fs::path dir = testing::fresh_dir("payload_mujoco");
  fs::create_directories(dir);
  const std::string path = (dir / "c.ckpt").string();
  const auto family = envs::make_family("ant-bandits");
  envs::VecEnv engine(*family, envs::Phase::Train, 1, 3);
  engine.reset();
  const size_t n = size_t(engine.num_envs()), d = size_t(engine.spec().action_dim);
  std::vector<float> actions(n * d);
  auto next_actions = [&, k = 0]() mutable {
    for (size_t i = 0; i < actions.size(); ++i) actions[i] = float(((k * 7 + int(i) * 13) % 21) - 10) / 10.0f;
    ++k;
  };
  for (int t = 0; t < 23; ++t) {
    next_actions();
    engine.step(actions.data());
  }
  train::CheckpointWriter w(meta());
  w.engine(engine);
  w.write(path);
  envs::VecEnv engine2(*family, envs::Phase::Train, 1, 77);
  engine2.reset();
  train::Checkpoint::read(path).load_engine(engine2);
  for (int t = 0; t < 40; ++t) {  // through the truncation at 50 and the autoreset's draws
    next_actions();
    engine.step(actions.data());
    engine2.step(actions.data());
    for (size_t j = 0; j < n * size_t(engine.spec().obs_dim); ++j) ASSERT_EQ(engine.obs()[j], engine2.obs()[j]) << t;
    for (size_t i = 0; i < n; ++i) ASSERT_EQ(engine.rewards()[i], engine2.rewards()[i]) << t;
  }
  fs::remove_all(dir);
}

TEST(CheckpointPayload, WhatDoesNotFitOrIsMissingIsRefusedNamingTheFileAndTheEntry) {
  const fs::path dir = testing::fresh_dir("payload_bad");
  fs::create_directories(dir);
  const std::string path = (dir / "b.ckpt").string();
  train::CheckpointWriter w(meta());
  w.tensor("window", torch::zeros({3}, torch::kFloat64));
  w.write(path);
  const train::Checkpoint c = train::Checkpoint::read(path);
  torch::Tensor other = torch::zeros({4}, torch::kFloat64);
  const std::string shape = error_of([&] { c.load_tensor("window", other); });
  EXPECT_NE(shape.find(path), std::string::npos) << shape;
  EXPECT_NE(shape.find("'window' is Double [3] where this run has Double [4]"), std::string::npos) << shape;
  EXPECT_NE(error_of([&] { c.load_tensor("other", other); }).find("holds no tensor 'other'"), std::string::npos);
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(1);
  EXPECT_NE(error_of([&] { c.load_rng(gen); }).find("holds no sampling RNG"), std::string::npos);
  const auto family = envs::make_family("moving-bandits");
  envs::VecEnv engine(*family, envs::Phase::Train, 1, 1);
  EXPECT_NE(error_of([&] { c.load_engine(engine); }).find("holds no engine state"), std::string::npos);
  fs::remove_all(dir);
}

TEST(CheckpointPayload, TheFirstLayoutAndOtherKindsAreRefusedByName) {
  const fs::path dir = testing::fresh_dir("payload_kind");
  fs::create_directories(dir);
  const std::string path = (dir / "c.ckpt").string();
  for (const char* kind : {"msol-run", "msol-mlsh", "msol-option-critic"}) {
    io::write_checkpoint_atomic(path, io::CheckpointBlob{kind, meta(), "x"});
    const std::string e = error_of([&] { train::Checkpoint::read(path); });
    EXPECT_NE(e.find("has layout 1"), std::string::npos) << e;
    EXPECT_NE(e.find(kind), std::string::npos) << e;
  }
  io::write_checkpoint_atomic(path, io::CheckpointBlob{"something-else", meta(), "x"});
  EXPECT_NE(error_of([&] { train::Checkpoint::read(path); }).find("not a msol run checkpoint"), std::string::npos);
  nlohmann::json m = meta();
  m["layout"] = train::kCheckpointLayout;
  io::write_checkpoint_atomic(path, io::CheckpointBlob{train::kCheckpointKind, m, "not a torch archive"});
  EXPECT_NE(error_of([&] { train::Checkpoint::read(path); }).find("unreadable"), std::string::npos);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace msol
