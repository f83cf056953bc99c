// The per-task heads of the hierarchical policy ([T, in, out] weights, rows task-major) as one autograd node on the
// row kernels: out-major dot products forward, blocked FMA kernels backward (TaskHeadsImpl::apply, backward).
#include "models/hierarchical_policy.h"

#include "models/policy_init.h"
#include "models/row_kernels.h"

namespace msol::models {
using namespace init;  // orthogonal
using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

TaskHeadsImpl::TaskHeadsImpl(int tasks, int in, int out, double gain) : gain_(gain) {
  weight_ = register_parameter("weight", torch::empty({tasks, in, out}));
  bias_ = register_parameter("bias", torch::zeros({tasks, out}));
  for (int t = 0; t < tasks; ++t) reset_task(t);
}

void TaskHeadsImpl::reset_task(int task) {
  torch::NoGradGuard g;
  weight_[task].copy_(orthogonal(weight_.size(2), weight_.size(1), gain_).t());
  bias_[task].zero_();
}

void TaskHeadsImpl::copy_task_from(int task, const torch::nn::Linear& shared) {
  torch::NoGradGuard g;
  weight_[task].copy_(shared->weight.t());
  bias_[task].copy_(shared->bias);
}

std::pair<torch::Tensor, torch::Tensor> TaskHeadsImpl::window_parameters() const {
  if (window_count_ < 0) return {weight_, bias_};
  return {weight_.narrow(0, window_first_, window_count_), bias_.narrow(0, window_first_, window_count_)};
}

namespace {

// The weights out-major ([T', out, in]), so that each output is one dot product and the inputs' gradient
// one rows::rows_times.
torch::Tensor out_major(const torch::Tensor& w) { return w.transpose(1, 2).contiguous(); }

// y[r] = b[t] + x[r] W[t] for the rows r of task t, row by row.
torch::Tensor task_heads_forward(const torch::Tensor& x_in, const torch::Tensor& w, const torch::Tensor& b_in) {
  const int64_t tasks = w.size(0), k = w.size(1), n = w.size(2), batch = x_in.size(0);
  if (tasks <= 0 || batch % tasks != 0 || x_in.size(1) != k)
    throw std::invalid_argument("task heads: " + std::to_string(batch) + " rows of width " + std::to_string(x_in.size(1)) +
                                " do not split into " + std::to_string(tasks) + " tasks' blocks of width " + std::to_string(k));
  const torch::Tensor x = x_in.contiguous(), wt = out_major(w), b = b_in.contiguous();
  torch::Tensor y = torch::empty({batch, n});
  const int64_t per_task = batch / tasks;
  const float *xs = x.data_ptr<float>(), *ws = wt.data_ptr<float>(), *bs = b.data_ptr<float>();
  float* ys = y.data_ptr<float>();
  for (int64_t r = 0; r < batch; ++r) {
    const int64_t t = r / per_task;
    rows::affine_out_major(xs + r * k, ws + t * n * k, bs + t * n, k, n, ys + r * n);
  }
  rows::tally(batch, k, n);
  return y;
}

class TaskHeadsProduct : public torch::autograd::Function<TaskHeadsProduct> {
 public:
  static torch::Tensor forward(AutogradContext* ctx, const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b) {
    ctx->save_for_backward({x, w});
    return task_heads_forward(x, w, b);
  }
  static variable_list backward(AutogradContext* ctx, variable_list grad_out) {
    const variable_list saved = ctx->get_saved_variables();
    const TaskHeadsImpl::Grads g =
        TaskHeadsImpl::backward(saved[0], saved[1], grad_out[0], ctx->needs_input_grad(1), ctx->needs_input_grad(0));
    return {g.x, g.weight, g.bias};
  }
};

}  // namespace

torch::Tensor TaskHeadsImpl::apply(const torch::Tensor& x, const torch::Tensor& w, const torch::Tensor& b) {
  return TaskHeadsProduct::apply(x, w, b);
}

TaskHeadsImpl::Grads TaskHeadsImpl::backward(const torch::Tensor& x_in, const torch::Tensor& w, const torch::Tensor& dy_in,
                                             bool weight, bool x_grad) {
  const int64_t tasks = w.size(0), k = w.size(1), n = w.size(2), batch = x_in.size(0), per_task = batch / tasks;
  const torch::Tensor dy = dy_in.contiguous();
  Grads g;
  g.bias = dy.view({tasks, per_task, n}).sum(1);
  const float* d = dy.data_ptr<float>();
  if (weight) {
    const torch::Tensor x = x_in.contiguous();
    const float* xs = x.data_ptr<float>();
    torch::Tensor dwt = torch::zeros({tasks, n, k});
    float* dw = dwt.data_ptr<float>();
    for (int64_t t = 0; t < tasks; ++t)
      rows::rank_update(d + t * per_task * n, xs + t * per_task * k, per_task, k, n, dw + t * n * k);
    g.weight = dwt.transpose(1, 2).contiguous();
    rows::tally(batch, k, n);
  }
  if (x_grad) {
    const torch::Tensor wt = out_major(w);
    const float* ws = wt.data_ptr<float>();
    g.x = torch::zeros({batch, k});
    float* dx = g.x.data_ptr<float>();
    for (int64_t t = 0; t < tasks; ++t)
      rows::rows_times(d + t * per_task * n, ws + t * n * k, per_task, k, n, dx + t * per_task * k);
    rows::tally(batch, k, n);
  }
  return g;
}

torch::Tensor TaskHeadsImpl::forward(const torch::Tensor& x) {
  const auto [w, b] = window_parameters();
  return apply(x, w, b);
}

}  // namespace msol::models
