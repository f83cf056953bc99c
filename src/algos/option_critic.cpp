// Option-Critic: option values, decisions and the A2C-style loss.
#include "algos/option_critic.h"

#include "models/categorical.h"

namespace msol::algos {
namespace {

torch::Tensor pick(const torch::Tensor& x, const torch::Tensor& index) { return x.gather(1, index.unsqueeze(1)).squeeze(1); }

}  // namespace

torch::Tensor option_value(const torch::Tensor& q, double epsilon) {
  return (1.0 - epsilon) * std::get<0>(q.max(-1)) + epsilon * q.mean(-1);
}

torch::Tensor arrival_value(const models::OptionCriticOutput& out, const torch::Tensor& option, double epsilon) {
  const torch::Tensor beta = pick(out.termination, option);
  return (1.0 - beta) * pick(out.q, option) + beta * option_value(out.q, epsilon);
}

OptionCriticDecision option_critic_decide(const models::OptionCriticOutput& out, const torch::Tensor& z_prev,
                                          const torch::Tensor& start, double epsilon, bool greedy, at::Generator& gen) {
  const int64_t n = z_prev.size(0), m = out.q.size(1);
  const torch::Tensor previous = z_prev.clamp_max(m - 1);  // any option at episode starts; b is forced there
  const torch::Tensor beta = pick(out.termination, previous);
  OptionCriticDecision d;
  const torch::Tensor terminate = greedy ? (beta > 0.5) : (torch::rand({n}, gen) < beta);
  d.b = torch::maximum(terminate.to(torch::kFloat), start);
  torch::Tensor chosen = out.q.argmax(-1);
  if (!greedy && epsilon > 0.0)
    chosen = torch::where(torch::rand({n}, gen) < epsilon, torch::randint(m, {n}, gen, torch::kInt64), chosen);
  d.z = torch::where(d.b > 0.5, chosen, previous);
  const torch::Tensor logp = out.action_logp.gather(1, d.z.view({n, 1, 1}).expand({n, 1, out.action_logp.size(2)})).squeeze(1);
  d.a = greedy ? logp.argmax(-1) : models::sample_categorical(logp, gen);
  return d;
}

OptionCriticLoss option_critic_loss(const models::OptionCriticOutput& out, const OptionCriticBatch& b,
                                    const OptionCriticSettings& s) {
  const int64_t n = b.z.size(0), m = out.q.size(1), actions = out.action_logp.size(2);
  const torch::Tensor q_sz = pick(out.q, b.z);
  const torch::Tensor logp = out.action_logp.gather(1, b.z.view({n, 1, 1}).expand({n, 1, actions})).squeeze(1);
  OptionCriticLoss l;
  // Critic: regress Q(s_t, o_t) on the n-step return.
  const torch::Tensor td = b.returns - q_sz;
  l.critic = td.square().mean();
  // Intra-option policy gradient with baseline Q(s_t, o_t).
  const torch::Tensor entropy = -(logp.exp() * logp).sum(-1);
  l.entropy = entropy.mean();
  l.policy = -(td.detach() * pick(logp, b.a)).mean();
  // Termination gradient at the state where o_{t-1} may end: terminate when Q(s, o) < V(s) - xi.
  const torch::Tensor previous = b.z_prev.clamp_max(m - 1);
  const torch::Tensor advantage = (pick(out.q, previous) - option_value(out.q, s.epsilon) + s.xi).detach();
  l.termination = (pick(out.termination, previous) * advantage * b.mask).mean();
  l.total = s.value_coef * l.critic + l.policy - s.entropy * l.entropy + l.termination;
  return l;
}

}  // namespace msol::algos
