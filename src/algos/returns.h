// Returns shared by the A2C-style learners (MSOL, Distral, flat, Option-Critic): the truncation bootstrap and
// k-step returns.
#pragma once

#include <torch/torch.h>

namespace msol::algos {

// Time-limit truncation is not termination: fold gamma * V(s_T, z_{T-1}) of the truncated state into the last
// reward, so that the return that then stops at the episode end still bootstraps (truncated: float 0/1).
torch::Tensor bootstrap_truncated(const torch::Tensor& reward, const torch::Tensor& final_value,
                                  const torch::Tensor& truncated, double gamma);

// k-step returns (appendix B, eq. for A): G_t = R_t + gamma * G_{t+1} * (1 - done_t), G_S = bootstrap.
// rewards, dones: [S, N]; bootstrap: [N]. Returns [S, N].
torch::Tensor n_step_returns(const torch::Tensor& rewards, const torch::Tensor& dones, const torch::Tensor& bootstrap,
                             double gamma);

}  // namespace msol::algos
