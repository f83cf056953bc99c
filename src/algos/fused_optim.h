// RMSprop and Adam with PyTorch's semantics and state (torch::optim::RMSprop and Adam: the same options,
// per-parameter state and checkpoint layout), stepping each parameter in one pass over its elements instead of
// five to eight tensor operations and two state look-ups: the same arithmetic per element, in the same order
// (tests/core/fused_optim_test.cpp checks it bit for bit against torch's optimisers). Settings they do not fuse
// (momentum, centered, weight decay, amsgrad, non-contiguous or non-float parameters) step through torch's
// optimisers themselves.
#pragma once

#include <torch/torch.h>

#include <vector>

namespace msol::algos {

class FusedRmsprop : public torch::optim::RMSprop {
 public:
  FusedRmsprop(std::vector<torch::Tensor> params, torch::optim::RMSpropOptions options)
      : torch::optim::RMSprop(std::move(params), std::move(options)) {}
  torch::Tensor step(LossClosure closure = nullptr) override;
  // torch::nn::utils::clip_grad_norm_(params, max_norm) and then step(), with the clipping folded into the
  // step's pass (the gradients are left unscaled); returns the total gradient norm before clipping. `params`
  // must be the optimiser's parameters.
  double clip_and_step(const std::vector<torch::Tensor>& params, double max_norm);

 private:
  bool fusable_now();
  void step_fused(float clip);
};

class FusedAdam : public torch::optim::Adam {
 public:
  FusedAdam(std::vector<torch::Tensor> params, torch::optim::AdamOptions options)
      : torch::optim::Adam(std::move(params), std::move(options)) {}
  torch::Tensor step(LossClosure closure = nullptr) override;
  // As FusedRmsprop::clip_and_step: clip_grad_norm_ folded into the step's pass; returns the norm before clipping.
  double clip_and_step(const std::vector<torch::Tensor>& params, double max_norm);

 private:
  bool fusable_now();
  void step_fused(float clip);
};

// Drops the parameters' gradients (PyTorch's zero_grad(set_to_none=True)): the next backward pass writes them
// afresh instead of adding to zeroed buffers, which gives the same values without zeroing and adding.
void release_grads(const std::vector<torch::Tensor>& params);

// Zeroes the optimiser's statistics (RMSprop's or Adam's, torch's or fused) of row `row` of each of `params`
// (per-task parameters): a reset task starts afresh.
void reset_optimizer_rows(torch::optim::Optimizer& opt, const std::vector<torch::Tensor>& params, int row);

}  // namespace msol::algos
