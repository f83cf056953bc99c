// The method registry's table: one line per method (name, description, keys, checks, factory, configs). Its
// interface and lookups are train/registry.h, so the loop below reads the table without including the methods.
#include "train/registry.h"

#include "methods/gaussian_flat_method.h"
#include "methods/gaussian_msol_method.h"
#include "methods/mlsh_method.h"
#include "methods/msol_method.h"
#include "methods/option_critic_method.h"
#include "train/run_loop.h"

namespace msol::train {

// Methods written on methods/rollout_method.h: the factory in their one file.
std::unique_ptr<Method> make_random_method(const MethodContext& ctx);

// `flat`: the MSOL network with one option, or on a continuous family the Gaussian actor-critic.
std::unique_ptr<Method> make_flat_method(const MethodContext& ctx) {
  static const auto discrete = make_msol_method(MsolVariant::Flat);
  return ctx.family.spec().continuous() ? make_gaussian_flat_method(ctx) : discrete(ctx);
}

namespace {
// MSOL and Distral: the hierarchical policy of models/, or on a continuous family the Gaussian options.
std::function<std::unique_ptr<Method>(const MethodContext&)> options_method(MsolVariant variant) {
  const auto discrete = make_msol_method(variant);
  return [discrete, variant](const MethodContext& ctx) {
    return ctx.family.spec().continuous() ? make_gaussian_msol_method(ctx, variant == MsolVariant::Msol) : discrete(ctx);
  };
}

const std::vector<std::string> kOptionCriticReads = {
    "model.options",     "model.hidden",  "model.hidden2",    "optim.n_steps",     "optim.gamma",
    "optim.rms_alpha",   "optim.rms_eps", "optim.max_grad_norm", "optim.value_coef", "optim.truncation_bootstrap",
    "train.lr",          "transfer.lr"};
}  // namespace

const std::vector<MethodInfo>& methods() {
  static const std::vector<MethodInfo> table = {
      {"msol", "MSOL: hierarchical soft options", add_msol_keys, check_msol, options_method(MsolVariant::Msol),
       true, {"taxi-msol", "taxi-msol-ppo", "taxi-directional-msol", "moving-bandits-msol", "point-bandits-msol",
        "point-bandits-msol-ppo", "ant-movement-msol", "ant-directions-msol-ppo"},
       {"*"}, true},
      {"distral", "Distral: one option, no hierarchy", nullptr, check_msol, options_method(MsolVariant::Distral),
       true, {"taxi-distral", "moving-bandits-distral-action", "point-bandits-distral"}, {"*"}, true},
      {"mlsh", "MLSH: shared hard sub-policies of a fixed duration", add_mlsh_keys, check_mlsh, make_mlsh_method,
       false, {"taxi-mlsh", "moving-bandits-mlsh", "point-bandits-mlsh", "ant-movement-mlsh"},
       {"model.options", "optim.truncation_bootstrap"}, true},
      {"option-critic", "Option-Critic with the task id as input", add_option_critic_keys, check_option_critic,
       make_option_critic_method, false, {"taxi-option-critic"}, kOptionCriticReads},
      {"flat", "A2C on the transfer tasks alone", nullptr, check_msol, make_flat_method, true,
       {"taxi-flat", "point-bandits-flat", "point-bandits-flat-ppo", "ant-movement-flat", "ant-flat-ppo",
        "ant-directions-flat-ppo"},
       {"*"}, true},
      {"random", "uniformly random actions, nothing learnt: the floor of every curve", nullptr, nullptr,
       make_random_method, false, {"taxi-random", "moving-bandits-random", "point-bandits-random"}, {"optim.n_steps"},
       true},
  };
  return table;
}

}  // namespace msol::train
