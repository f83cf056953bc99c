// The uniformly random baseline (`algo = "random"`): every action equally likely, in training and in the
// evaluation, nothing learnt. It gives each family's curves the floor a method has to rise above, and it is the
// smallest method on train/rollout_method.h: this file and its registry line.
#include <torch/torch.h>

#include <memory>

#include "train/rollout_method.h"

namespace msol::train {
namespace {

class RandomPolicy : public RolloutPolicy {
 public:
  explicit RandomPolicy(int num_actions) : num_actions_(num_actions) {}
  torch::nn::Module& model() override { return none_; }
  torch::Tensor act(const torch::Tensor& obs, const torch::Tensor&, bool, at::Generator& gen) override {
    return torch::randint(num_actions_, {obs.size(0)}, gen, torch::kInt64);
  }

 private:
  int num_actions_;
  torch::nn::Module none_;  // no parameters
};

}  // namespace

std::unique_ptr<Method> make_random_method(const MethodContext& ctx) {
  return make_rollout_method(ctx, "random", [](const MethodContext&, const PolicyShape& shape, at::Generator&) {
    return std::make_unique<RandomPolicy>(shape.num_actions);
  });
}

}  // namespace msol::train
