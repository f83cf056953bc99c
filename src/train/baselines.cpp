// The baselines' own config keys (REFERENCE.md section 4). The loops are in mlsh_trainer.cpp and
// option_critic_trainer.cpp; both also read the shared keys (seed, env.*, model.options, budgets, eval.*, log.*).
#include "train/baselines.h"

namespace msol::train {

void add_baseline_keys(io::ConfigSchema& s) {
  // MLSH (Frans et al. 2018): sub-policies are model.options; PPO per level.
  s.add_int("mlsh.duration", 10, "mlsh: N, steps between the master's sub-policy choices (fixed option duration)", 1,
            100000);
  s.add_float("mlsh.epsilon", 0.1, "mlsh: probability that a choice is a uniformly random sub-policy", 0.0, 1.0);
  s.add_int("mlsh.rollout_steps", 2000, "mlsh: T, steps per env per rollout", 1, 1000000);
  s.add_int("mlsh.warmup", 9, "mlsh: W, warm-up rollouts per task iteration (masters only)", 0, 1000000);
  s.add_int("mlsh.joint", 1, "mlsh: U, joint rollouts per task iteration (masters and sub-policies)", 1, 1000000);
  s.add_int("mlsh.hidden", 32, "mlsh: width of every network's hidden layers (tanh)", 1, 65536);
  s.add_int("mlsh.layers", 2, "mlsh: hidden layers of every network", 0, 16);
  s.add_float("mlsh.gamma", 0.99, "mlsh: discount (per step for sub-policies, per decision for masters)", 0.0, 1.0);
  s.add_float("mlsh.gae_lambda", 0.98, "mlsh: GAE lambda", 0.0, 1.0);
  s.add_float("mlsh.clip", 0.2, "mlsh: PPO clip epsilon", 0.0, 10.0, true);
  s.add_int("mlsh.epochs", 10, "mlsh: PPO epochs per update", 1, 1000);
  s.add_float("mlsh.master_lr", 1e-2, "mlsh: Adam learning rate of the masters", 0.0, 10.0, true);
  s.add_int("mlsh.master_minibatch", 64, "mlsh: master decisions per task per PPO minibatch", 1, 1000000);
  s.add_float("mlsh.subpolicy_lr", 3e-4, "mlsh: Adam learning rate of the sub-policies", 0.0, 10.0, true);
  s.add_int("mlsh.subpolicy_minibatches", 15, "mlsh: PPO minibatches per epoch of each sub-policy", 1, 100000);
  s.add_float("mlsh.value_coef", 1.0, "mlsh: weight of the value loss (V - R)^2", 0.0, 1e6);
  s.add_float("mlsh.entropy", 0.0, "mlsh: PPO entropy bonus", 0.0, 1e3);
  s.add_int("mlsh.goal_episodes", 100,
            "mlsh on moving-bandits: episodes per sub-policy of the option-goal diagnostic in summary.json", 1, 100000);

  // Option-Critic (Bacon et al. 2017), A2C style: optim.* (n_steps, gamma, RMSprop, clip, value_coef),
  // train.lr / transfer.lr, model.options, model.hidden and model.hidden2 (relu trunk) are shared keys.
  s.add_float("oc.epsilon", 0.1, "option-critic: epsilon-greedy over options (also in V = (1-eps) max Q + eps mean Q)",
              0.0, 1.0);
  s.add_float("oc.xi", 0.01, "option-critic: termination regulariser xi in beta (Q(s,o) - V(s) + xi)", 0.0, 1e3);
  s.add_float("oc.entropy", 0.01, "option-critic: entropy bonus of the intra-option policies", 0.0, 1e3);
}

}  // namespace msol::train
