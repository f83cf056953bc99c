// Hard options (+ primitive actions) and the flat A2C baseline: what the policy exposes, how decisions treat
// primitives, that hard options never change, the flat policy on a trained encoder, the configs' checks, and
// short learning runs.
#include <gtest/gtest.h>

#include <filesystem>
#include <map>

#include "io/config.h"
#include "io/checkpoint_file.h"
#include "models/hierarchical_policy.h"
#include "test_support.h"
#include "update_rows.h"
#include "algos/msol_act.h"
#include "methods/msol_method.h"
#include "train/run_config.h"
#include "train/run_loop.h"

namespace msol {
namespace {
namespace fs = std::filesystem;
using testing::config_from;
using testing::fresh_dir;
using testing::read_csv;

models::PolicyConfig tiny(int options = 2) { return testing::tiny_policy_config(1, 2, options); }
using testing::random_policy;

torch::Tensor states(int64_t rows) { return torch::randint(0, 7, {rows, 1}, torch::kInt64); }

TEST(Primitives, MasterChoosesAmongOptionsAndPrimitiveActions) {
  models::HierarchicalPolicy p = random_policy(tiny(2), 1);
  p->prepare_transfer({2, true, true, true, true});
  EXPECT_EQ(p->config().num_primitives, 3);
  models::PolicyPass pass(*p, states(6));
  EXPECT_EQ(pass.master_logp().sizes(), (std::vector<int64_t>{6, 2 + 3}));
  EXPECT_TRUE(torch::allclose(pass.master_logp().exp().sum(-1), torch::ones({6})));
}

TEST(Primitives, APrimitiveIsThePointMassOnItsActionAndEndsLikeAnEpisodeStart) {
  models::HierarchicalPolicy p = random_policy(tiny(2), 2);
  p->prepare_transfer({2, true, true, true, true});
  models::PolicyPass pass(*p, states(6));
  const int m = 2;
  // Choices per row: option 0, option 1, primitive 0, 1, 2, option 1.
  const torch::Tensor z = torch::tensor({0, 1, m + 0, m + 1, m + 2, 1}, torch::kInt64);
  const torch::Tensor logq = pass.action_logp(z);
  const torch::Tensor options = pass.prior_action_logp(torch::tensor({0, 1, 0, 0, 0, 1}, torch::kInt64));
  for (int64_t r : {0, 1, 5}) EXPECT_TRUE(torch::allclose(logq[r], options[r])) << "row " << r;
  for (int64_t j = 0; j < 3; ++j) {
    const torch::Tensor probs = logq[2 + j].exp();
    EXPECT_FLOAT_EQ(probs[j].item<float>(), 1.0f);
    EXPECT_FLOAT_EQ(probs.sum().item<float>(), 1.0f);
    EXPECT_FLOAT_EQ((-(probs * logq[2 + j]).sum()).item<float>(), 0.0f);  // entropy 0, not NaN
  }
  // V(s, primitive) and q^T(b|s, primitive) are those of "no option" (index m).
  const torch::Tensor none = torch::full({6}, m, torch::kInt64);
  const torch::Tensor v = pass.value(z), v_none = pass.value(none);
  for (int64_t r : {2, 3, 4}) EXPECT_FLOAT_EQ(v[r].item<float>(), v_none[r].item<float>());
  EXPECT_NE(v[0].item<float>(), v_none[0].item<float>());
}

TEST(Primitives, DecideTakesThePrimitivesActionAndForcesTheNextTermination) {
  models::HierarchicalPolicy p = random_policy(tiny(2), 3);
  p->prepare_transfer({2, true, true, true, true});
  {
    // A master that always picks primitive 1 (choice m + 1 = 3).
    torch::NoGradGuard g;
    p->master_->weight_.zero_();
    p->master_->bias_.zero_();
    p->master_->bias_.select(1, 3).fill_(50.0);
  }
  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(7);
  algos::ActOptions o;
  o.fixed_termination_prior = false;
  const int64_t n = 8;
  models::PolicyPass pass(*p, states(n));
  // Rows 0-3 continue option 0 (b sampled), rows 4-7 follow a primitive (b forced, no termination decision).
  const torch::Tensor z_prev = torch::tensor({0, 0, 0, 0, 2, 3, 4, 3}, torch::kInt64);
  const algos::Decision d = algos::decide(pass, z_prev, torch::zeros({n}), o, gen);
  for (int64_t r = 4; r < n; ++r) {
    EXPECT_EQ(d.b[r].item<float>(), 1.0f) << "row " << r;
    EXPECT_EQ(d.mask[r].item<float>(), 0.0f) << "row " << r;
    EXPECT_EQ(d.z[r].item<int64_t>(), 3);
    EXPECT_EQ(d.a[r].item<int64_t>(), 1);
    EXPECT_EQ(d.action_log_ratio[r].item<float>(), 0.0f);
  }
  for (int64_t r = 0; r < 4; ++r) {
    EXPECT_EQ(d.mask[r].item<float>(), 1.0f);
    if (d.b[r].item<float>() < 0.5f) {
      EXPECT_EQ(d.z[r].item<int64_t>(), 0);
    }
  }
  o.greedy = true;
  const algos::Decision g = algos::decide(pass, z_prev, torch::ones({n}), o, gen);
  EXPECT_TRUE(torch::equal(g.a, torch::ones({n}, torch::kInt64)));
}

TEST(Primitives, AreOfferedBesideHardOptionsOnly) {
  models::HierarchicalPolicy p(tiny(2));
  EXPECT_THROW(p->prepare_transfer({2, true, true, false, true}), std::logic_error);
}

// Train briefly, then transfer with hard options (with and without primitives): the option policies,
// terminations and their encoder must be bit-identical to the trained priors, while the master learns.
class HardOptions : public ::testing::TestWithParam<std::string> {};

TEST_P(HardOptions, NeverChangeTheOptionPoliciesWhileTheMasterLearns) {
  const fs::path dir = fresh_dir("hard_" + GetParam());
  const std::vector<std::string> small = {"model.hidden=32", "model.hidden2=16", "model.features=32",
                                          "model.option_embed=8", "eval.episodes_per_task=1",
                                          "train.frames_per_task=600", "transfer.mode=" + GetParam()};
  auto with = [&](std::vector<std::string> sets) {
    sets.insert(sets.begin(), small.begin(), small.end());
    return config_from("taxi-msol.toml", sets);
  };
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = (dir / "trained").string();
  train::run(with({"phases=train"}), o);
  // Two transfers from the same start: one update, and 40 updates.
  o.from_checkpoint = o.out_dir;
  for (const std::string frames : {"15", "600"}) {
    o.out_dir = (dir / frames).string();
    train::run(with({"phases=transfer", "transfer.frames_per_task=" + frames}), o);
  }
  auto final_of = [&](const std::string& run, const std::string& phase) {
    return train::load_msol_checkpoint((dir / run / "checkpoints" / (phase + "-final.ckpt")).string());
  };
  train::MsolCheckpoint trained = final_of("trained", "train");
  train::MsolCheckpoint early = final_of("15", "transfer"), late = final_of("600", "transfer");
  auto before = trained.policy->named_parameters(true);
  auto after = late.policy->named_parameters(true);
  for (const std::string key : {"prior_policy.weight", "prior_policy.bias", "prior_termination.weight",
                                "prior_termination.bias"})
    EXPECT_TRUE(torch::equal(before[key], after[key])) << key;
  // The options read the frozen prior copy of the encoder (encoder0), equal to the trained shared encoder.
  EXPECT_EQ(late.policy->encoder_of(models::Role::Option), late.policy->encoder_of(models::Role::Prior));
  for (const auto& item : trained.policy->encoder(0)->named_parameters(true))
    EXPECT_TRUE(torch::equal(item.value(), after["encoder0." + item.key()])) << item.key();
  // ... while the master and value learnt.
  EXPECT_FALSE(torch::equal(early.policy->master_->weight_, late.policy->master_->weight_));
  EXPECT_FALSE(torch::equal(early.policy->value_->weight_, late.policy->value_->weight_));
  const int choices = GetParam() == "frozen-primitives" ? 4 + 6 : 4;
  EXPECT_EQ(late.policy->master_->weight_.size(2), choices);
  EXPECT_EQ(late.policy->config().num_primitives, GetParam() == "frozen-primitives" ? 6 : 0);
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Modes, HardOptions, ::testing::Values("frozen", "frozen-primitives"),
                         [](const ::testing::TestParamInfo<std::string>& p) {
                           return p.param == "frozen" ? std::string("Frozen") : std::string("FrozenPrimitives");
                         });

TEST(Flat, EncoderOnATrainedRunSeesStatesAsItsMasterDoes) {
  models::HierarchicalPolicy trained = random_policy(tiny(4), 5);
  models::PolicyConfig fc = tiny(1);
  models::HierarchicalPolicy flat(fc);
  flat->encoder(0)->copy_master_view(*trained->encoder(0));
  const torch::Tensor obs = states(9);
  const models::EncodedState a = trained->encoder(0)->forward(obs);
  const models::EncodedState b = flat->encoder(0)->forward(obs);
  EXPECT_TRUE(torch::allclose(models::EncoderImpl::features(b, torch::zeros({9}, torch::kInt64)),
                              models::EncoderImpl::features(a, torch::full({9}, 4, torch::kInt64)), 1e-6, 1e-6));
  models::PolicyConfig wider = fc;
  wider.hidden = 8;
  models::HierarchicalPolicy other(wider);
  EXPECT_THROW(other->encoder(0)->copy_master_view(*trained->encoder(0)), std::invalid_argument);
}

TEST(Flat, ConfigChecksNameTheKeyToChange) {
  auto message = [](const std::vector<std::string>& sets, const std::string& file = "taxi-flat.toml") {
    try {
      train::resolve_run_config(config_from(file, sets));
    } catch (const io::ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({"phases=train+transfer"}).find("set phases = \"transfer\""), std::string::npos);
  EXPECT_NE(message({"transfer.beta=0.1"}).find("set transfer.beta = 0"), std::string::npos);
  EXPECT_NE(message({"model.options=4"}).find("set model.options = 1"), std::string::npos);
  EXPECT_NE(message({"transfer.mode=frozen"}).find("has none"), std::string::npos);
  EXPECT_NE(message({"flat.encoder=pretrained"}, "taxi-msol.toml").find("applies to algo = \"flat\""), std::string::npos);
  EXPECT_NE(message({"transfer.mode=frozen-primitives"}, "taxi-distral.toml").find("needs algo = \"msol\""),
            std::string::npos);
  EXPECT_NE(message({"transfer.posteriors=fresh"}, "taxi-msol-frozen.toml").find("needs transfer.mode = \"soft\""),
            std::string::npos);
  EXPECT_NE(message({"transfer.posteriors=fresh"}, "point-bandits-msol.toml").find("discrete families only"),
            std::string::npos);
  EXPECT_EQ(message({"transfer.posteriors=fresh"}, "taxi-distral-action.toml"), "no error");
  // The Gaussian options' keys: refused elsewhere, naming the key; accepted by MSOL and Distral on point-bandits.
  for (const std::string set : {"optim.action_entropy_form=squashed", "model.prior_gradient=heads"}) {
    const std::string key = set.substr(0, set.find('='));
    EXPECT_NE(message({set}, "taxi-msol.toml").find(key), std::string::npos) << set;
    EXPECT_NE(message({set}, "point-bandits-flat.toml").find("on a continuous family only"), std::string::npos) << set;
    EXPECT_EQ(message({set}, "point-bandits-msol.toml"), "no error") << set;
    EXPECT_EQ(message({set}, "point-bandits-distral.toml"), "no error") << set;
  }
  // Reward scaling and a separate value torso: the continuous flat method and the Gaussian options, nothing else;
  // observation statistics: those and MLSH's Gaussian sub-policies.
  for (const std::string set : {"normalize.reward=true", "model.value_network=separate"}) {
    const std::string key = set.substr(0, set.find('='));
    EXPECT_NE(message({set}, "taxi-msol.toml").find(key), std::string::npos) << set;
    EXPECT_NE(message({set}, "point-bandits-mlsh.toml").find("applies to continuous families"), std::string::npos) << set;
    for (const char* ok : {"point-bandits-msol.toml", "point-bandits-distral.toml", "point-bandits-flat.toml"})
      EXPECT_EQ(message({set}, ok), "no error") << set << " " << ok;
  }
  EXPECT_EQ(message({"normalize.obs=true"}, "point-bandits-mlsh.toml"), "no error");
  EXPECT_NE(message({"normalize.obs=true"}, "moving-bandits-mlsh.toml").find("normalize.obs"), std::string::npos);
  EXPECT_NE(message({"optim.action_entropy_form=bounded"}, "point-bandits-msol.toml").find("squashed"), std::string::npos);
  EXPECT_EQ(message({}), "no error");
  EXPECT_EQ(message({}, "taxi-msol-frozen-primitives.toml"), "no error");
}

TEST(Flat, RunsOnTheTransferTasksAloneFromScratchOrATrainedEncoder) {
  const fs::path trained = fresh_dir("flat_trained"), scratch = fresh_dir("flat_scratch"),
                 pretrained = fresh_dir("flat_pretrained");
  const std::vector<std::string> small = {"model.hidden=32", "model.hidden2=16", "model.features=32",
                                          "model.option_embed=8", "eval.episodes_per_task=1", "env.split=gen"};
  auto with = [&](std::vector<std::string> sets) {
    sets.insert(sets.begin(), small.begin(), small.end());
    return sets;
  };
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = trained.string();
  train::run(config_from("taxi-msol.toml", with({"phases=train", "train.frames_per_task=300"})), o);

  o.out_dir = scratch.string();
  const train::RunSummary s = train::run(config_from("taxi-flat.toml", with({"transfer.frames_per_task=300"})), o);
  ASSERT_TRUE(s.transfer && !s.train);
  EXPECT_EQ(s.transfer->final_eval_task_returns.size(), 4u);  // the 4 held-out tasks
  EXPECT_TRUE(fs::exists(scratch / "checkpoints" / "transfer-final.ckpt"));

  // A pretrained encoder needs --from; --from needs flat.encoder = "pretrained".
  o.out_dir = pretrained.string();
  EXPECT_THROW(train::run(config_from("taxi-flat-encoder.toml", with({"transfer.frames_per_task=300"})), o),
               io::ConfigError);
  o.from_checkpoint = trained.string();
  EXPECT_THROW(train::run(config_from("taxi-flat.toml", with({"transfer.frames_per_task=300"})), o), io::ConfigError);
  EXPECT_FALSE(fs::exists(pretrained));
  const train::RunSummary p = train::run(config_from("taxi-flat-encoder.toml", with({"transfer.frames_per_task=15"})), o);
  ASSERT_TRUE(p.transfer);
  // After one update the state layers are still within a small step of the trained encoder's.
  train::MsolCheckpoint t = train::load_msol_checkpoint((trained / "checkpoints" / "train-final.ckpt").string());
  train::MsolCheckpoint f = train::load_msol_checkpoint((pretrained / "checkpoints" / "transfer-final.ckpt").string());
  const torch::Tensor w0 = t.policy->encoder(0)->named_parameters(true)["first_weight"];
  const torch::Tensor w1 = f.policy->encoder(0)->named_parameters(true)["first_weight"];
  EXPECT_LT((w1 - w0).abs().max().item<float>(), 0.01f);
  EXPECT_GT((w1 - w0).abs().max().item<float>(), 0.0f);
  // A wider config does not fit the trained encoder.
  o.out_dir = (pretrained / "wider").string();
  EXPECT_THROW(train::run(config_from("taxi-flat-encoder.toml", with({"transfer.frames_per_task=15", "model.hidden=64"})), o),
               std::runtime_error);
  for (const auto& d : {trained, scratch, pretrained}) fs::remove_all(d);
}

// CI-sized learning tests (fixed seed, about 10 s each) on Moving Bandits' fresh transfer tasks, where the
// random policy earns about 2 per episode and the best about 45.
//
// Flat A2C's budget: at 30k frames per task it learned on 8 of 20 seeds only (evaluation above 5; the rest near
// the random policy's 2), so any change in the order of float sums could flip the fixed seed. At 60k every one
// of seeds 1-8 reached 19-43 (2026-12-17).
TEST(Learning, FlatA2cOnMovingBanditsLearnsFromScratch) {
  const fs::path dir = fresh_dir("learn_flat");
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = dir.string();
  const train::RunSummary s =
      train::run(config_from("moving-bandits-flat.toml", {"transfer.frames_per_task=60000"}), o);
  const auto rows = testing::update_rows(read_csv(dir / "metrics.csv"));
  EXPECT_LT(std::stod(rows.front().at("train_return")), 3.0);
  EXPECT_GT(s.transfer->final_eval_return, 10.0);
  fs::remove_all(dir);
}

// With options that have barely been trained, hard options alone cannot solve the new tasks; given the
// primitive actions too, the master learns to use those instead. 60k frames per task: with the paper's 128-wide
// option layer (docs/FIDELITY.md) the master needs more than the 30k that sufficed with 64 (seed 1: 5.4 at 30k,
// 23.4 at 60k; the hard options alone stay at 0.45).
TEST(Learning, HardOptionsWithPrimitivesLearnWhereUntrainedHardOptionsCannot) {
  const fs::path dir = fresh_dir("learn_primitives");
  train::RunOptions o;
  o.quiet = true;
  o.out_dir = (dir / "options").string();
  train::run(config_from("moving-bandits-msol.toml", {"phases=train", "train.frames_per_task=300"}), o);
  o.from_checkpoint = o.out_dir;
  std::map<std::string, double> eval;
  for (const std::string mode : {"frozen", "frozen-primitives"}) {
    o.out_dir = (dir / mode).string();
    eval[mode] = train::run(config_from("moving-bandits-msol.toml", {"phases=transfer", "transfer.mode=" + mode,
                                                                    "transfer.frames_per_task=60000"}),
                            o)
                     .transfer->final_eval_return;
  }
  EXPECT_LT(eval["frozen"], 5.0);
  EXPECT_GT(eval["frozen-primitives"], 10.0);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace msol
