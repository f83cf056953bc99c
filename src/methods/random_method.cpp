// The uniformly random baseline (`algo = "random"`): every action equally likely, in training and in the
// evaluation, nothing learnt. It gives each family's curves the floor a method has to rise above, and it is the
// smallest method on methods/rollout_method.h: this file and its registry line.
#include <torch/torch.h>

#include <memory>

#include "methods/rollout_method.h"

namespace msol::train {
namespace {

class RandomPolicy : public RolloutPolicy {
 public:
  explicit RandomPolicy(const PolicyShape& shape) : num_actions_(shape.num_actions) {
    if (shape.action_dim > 0) {  // continuous: uniform within each component's bounds
      low_ = torch::tensor(shape.action_low);
      width_ = torch::tensor(shape.action_high) - low_;
    }
  }
  torch::nn::Module& model() override { return none_; }
  torch::Tensor act(const ActInput& in, at::Generator& gen) override {
    const torch::Tensor& obs = in.obs;
    if (low_.defined()) return torch::rand({obs.size(0), low_.size(0)}, gen) * width_ + low_;
    return torch::randint(num_actions_, {obs.size(0)}, gen, torch::kInt64);
  }

 private:
  int num_actions_;
  torch::Tensor low_, width_;  // continuous bounds, undefined for discrete actions
  torch::nn::Module none_;     // no parameters
};

}  // namespace

std::unique_ptr<Method> make_random_method(const MethodContext& ctx) {
  return make_rollout_method(ctx, "random", [](const MethodContext&, const PolicyShape& shape, at::Generator&) {
    return std::make_unique<RandomPolicy>(shape);
  });
}

}  // namespace msol::train
