// A trained policy with continuous actions for Python (the MuJoCo families): MSOL's and Distral's Gaussian options
// (models/gaussian_options.h) or the flat Gaussian actor-critic. For a batch of observations and their tasks, the
// master's option distribution, every option's termination, the pre-tanh Gaussian of its actions (posterior and
// prior: mean and log-std) and the values; and one step as the evaluation takes it (algos::decide_gaussian), the
// action mapped onto the family's bounds. One call at a time per policy (threads take turns).
#include <fmt/format.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <torch/torch.h>

#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "algos/gaussian_msol.h"
#include "arrays.h"
#include "bindings.h"
#include "envs/task_family.h"
#include "io/config.h"
#include "models/gaussian.h"
#include "train/checkpoint.h"
#include "methods/gaussian_flat_method.h"
#include "methods/gaussian_msol_method.h"
#include "train/run_config.h"

namespace py = pybind11;

namespace msol::python {
namespace {
namespace fs = std::filesystem;

class PyGaussianPolicy {
 public:
  // checkpoint: a checkpoint of the run whose resolved config is `config` (its config.toml).
  PyGaussianPolicy(const std::string& checkpoint, const std::string& config_path, uint64_t seed)
      : gen_(at::make_generator<at::CPUGeneratorImpl>(seed)) {
    const train::Checkpoint c = train::Checkpoint::read(checkpoint);
    method_ = c.method();
    phase_ = c.phase();
    update_ = c.update();
    if (method_ != "msol" && method_ != "distral" && method_ != "flat")
      throw py::value_error(fmt::format("checkpoint '{}' is of method '{}'; policies with continuous actions can be "
                                        "inspected for msol, distral and flat runs", checkpoint, method_));
    if (!fs::exists(config_path))
      throw py::value_error(fmt::format("checkpoint '{}' has no run config next to it ({} is missing)", checkpoint,
                                        config_path));
    io::Config config(train::run_config_schema());
    config.merge_file(config_path);
    const train::RunConfig rc = train::resolve_run_config(config);
    const auto family = envs::make_family(rc.env.family, rc.env.family_settings);
    const envs::EnvSpec& es = family->spec();
    if (!es.continuous())
      throw py::value_error(fmt::format("'{}' is a run on {}, whose actions are discrete: use msol.Policy", checkpoint,
                                        rc.env.family));
    bounds_.emplace(es.action_low, es.action_high);
    obs_dim_ = es.obs_dim;
    action_dim_ = es.action_dim;
    if (method_ == "flat") {
      flat_ = train::load_gaussian_flat(rc, *family, checkpoint);
      tasks_ = flat_->shape().tasks;
    } else {
      options_net_ = train::load_gaussian_options(rc, *family, checkpoint);
      tasks_ = options_net_->shape().tasks;
      act_.hierarchical = method_ == "msol";
      act_.fixed_termination_prior = phase_ == "train";
      act_.termination_alpha = rc.optim.termination_alpha;
    }
  }

  const std::string& method() const { return method_; }
  const std::string& phase() const { return phase_; }
  int64_t update() const { return update_; }
  bool hierarchical() const { return act_.hierarchical; }
  int num_tasks() const { return tasks_; }
  int num_options() const { return options_net_ ? options_net_->shape().options : 1; }
  int obs_dim() const { return obs_dim_; }
  int action_dim() const { return action_dim_; }

  py::dict distributions(const py::array& obs, const py::object& task) {
    const torch::Tensor x = dense(obs), tasks = task_of_rows(x.size(0), task);
    std::vector<std::pair<const char*, torch::Tensor>> named;
    {
      py::gil_scoped_release release;
      const std::lock_guard<std::mutex> one_pass_at_a_time(mutex_);  // after the GIL: no lock-order inversion
      torch::NoGradGuard no_grad;
      named = flat_ ? flat_distributions(x, tasks) : option_distributions(x, tasks);
    }
    py::dict out;
    for (const auto& [name, t] : named) out[name] = to_numpy(t);
    return out;
  }

  py::dict act(const py::array& obs, const py::object& task, const py::object& prev_option,
               const py::object& episode_start, bool deterministic) {
    const torch::Tensor x = dense(obs), tasks = task_of_rows(x.size(0), task);
    const int64_t b = x.size(0), m = num_options();
    torch::Tensor z_prev = torch::full({b}, m, torch::kInt64), start = torch::ones({b});
    if (!prev_option.is_none()) {
      z_prev = int_rows(prev_option, b, "prev_option");
      if (b && (z_prev.min().item<int64_t>() < 0 || z_prev.max().item<int64_t>() >= m))
        throw py::value_error(fmt::format("prev_option values must be options 0..{}", m - 1));
      start = torch::zeros({b});
    }
    if (!episode_start.is_none()) start = int_rows(episode_start, b, "episode_start").to(torch::kFloat);
    torch::Tensor action, option, chose, could_continue;
    {
      py::gil_scoped_release release;
      const std::lock_guard<std::mutex> one_pass_at_a_time(mutex_);
      torch::NoGradGuard no_grad;
      if (flat_) {
        const models::GaussianActorCritic::Out o = flat_->forward(flat_->normalize(x), tasks, false);
        action = flat_->act(o.dist, deterministic, gen_).action;
        option = torch::zeros({b}, torch::kInt64);
        chose = torch::ones({b}, torch::kBool);
        could_continue = start < 0.5;
      } else {
        algos::ActOptions o = act_;
        o.greedy = deterministic;
        const torch::Tensor zp = torch::where(start > 0.5, torch::full_like(z_prev, m), z_prev);
        models::GaussianOptionPass pass(*options_net_, x, tasks);
        const algos::GaussianDecision d = algos::decide_gaussian(pass, zp, start, o, gen_);
        action = d.action;
        option = d.z;
        chose = d.b > 0.5;
        could_continue = d.mask > 0.5;
      }
      action = bounds_->to_bounds(action);
    }
    py::dict out;
    out["action"] = to_numpy(action);
    out["option"] = to_numpy(option);
    out["new_option"] = to_numpy(chose);
    out["could_continue"] = to_numpy(could_continue);
    return out;
  }

 private:
  using Named = std::vector<std::pair<const char*, torch::Tensor>>;

  // Flat: one option, chosen anew at every step (master and termination 1), no prior.
  Named flat_distributions(const torch::Tensor& x, const torch::Tensor& tasks) {
    const int64_t b = x.size(0);
    const models::GaussianActorCritic::Out o = flat_->forward(flat_->normalize(x), tasks);
    return {{"master", torch::ones({b, 1})},
            {"termination", torch::ones({b, 1})},
            {"mean", o.dist.mean.unsqueeze(1)},
            {"log_std", o.dist.log_std.expand_as(o.dist.mean).unsqueeze(1)},
            {"value", o.value.unsqueeze(1).expand({b, 2})}};
  }

  Named option_distributions(const torch::Tensor& x, const torch::Tensor& tasks) {
    const int64_t b = x.size(0), m = num_options();
    models::GaussianOptionPass pass(*options_net_, x, tasks);
    std::vector<torch::Tensor> t, tp, mean, log_std, prior_mean, prior_log_std, v;
    for (int64_t z = 0; z <= m; ++z) {
      const torch::Tensor option = torch::full({b}, z, torch::kInt64);
      v.push_back(pass.value(option));
      if (z == m) break;
      t.push_back(pass.termination_logp(option).select(1, 1).exp());
      tp.push_back(pass.prior_termination_logp(option).select(1, 1).exp());
      const models::SquashedGaussian q = pass.option(option), p = pass.prior_option(option);
      mean.push_back(q.mean);
      log_std.push_back(q.log_std.expand_as(q.mean));
      prior_mean.push_back(p.mean);
      prior_log_std.push_back(p.log_std.expand_as(p.mean));
    }
    torch::Tensor master = pass.master_logp().exp(), termination = torch::stack(t, 1),
                  termination_prior = torch::stack(tp, 1);
    if (!act_.hierarchical) {  // Distral: one option, chosen anew at every step
      master = torch::ones_like(master);
      termination = torch::ones_like(termination);
      termination_prior = torch::ones_like(termination_prior);
    }
    return {{"master", master},
            {"termination", termination},
            {"termination_prior", termination_prior},
            {"mean", torch::stack(mean, 1)},
            {"log_std", torch::stack(log_std, 1)},
            {"prior_mean", torch::stack(prior_mean, 1)},
            {"prior_log_std", torch::stack(prior_log_std, 1)},
            {"value", torch::stack(v, 1)}};
  }

  torch::Tensor dense(const py::array& obs) const {
    if (obs.ndim() != 2 || obs.shape(1) != obs_dim_)
      throw py::value_error(fmt::format("obs must have shape (rows, {})", obs_dim_));
    if (obs.dtype().kind() != 'f' && obs.dtype().kind() != 'i' && obs.dtype().kind() != 'u')
      throw py::type_error(fmt::format("obs must be numbers, got dtype {}", std::string(py::str(obs.dtype()))));
    using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;
    const FloatArray v = FloatArray::ensure(obs);
    return torch::from_blob(const_cast<float*>(v.data()), {obs.shape(0), obs_dim_}, torch::kFloat).clone();
  }

  // Each row's task: the given index (or one per row), or, without one, rows task-major for all tasks.
  torch::Tensor task_of_rows(int64_t b, const py::object& task) const {
    if (task.is_none()) {
      if (b % tasks_ != 0)
        throw py::value_error(fmt::format("without a task, obs rows are task-major for all {} tasks (as a VecEnv "
                                          "lays them out), so their number must be a multiple of {}; got {}",
                                          tasks_, tasks_, b));
      return torch::arange(b, torch::kInt64).div(std::max<int64_t>(b / tasks_, 1), "floor");
    }
    const torch::Tensor t = int_rows(task, b, "task");
    if (b && (t.min().item<int64_t>() < 0 || t.max().item<int64_t>() >= tasks_))
      throw py::value_error(fmt::format("task must be a task index 0..{} of this policy's {} phase", tasks_ - 1, phase_));
    return t;
  }

  std::string method_, phase_;
  int64_t update_ = 0;
  int tasks_ = 0, obs_dim_ = 0, action_dim_ = 0;
  std::shared_ptr<models::GaussianOptionPolicy> options_net_;
  std::shared_ptr<models::GaussianActorCritic> flat_;
  std::optional<models::ActionBounds> bounds_;
  algos::ActOptions act_;
  at::Generator gen_;
  std::mutex mutex_;
};

}  // namespace

void bind_gaussian_policy(py::module_& m) {
  py::class_<PyGaussianPolicy>(m, "GaussianPolicy",
                               "A trained policy with continuous actions; see msol.Policy for the documented wrapper.")
      .def(py::init<const std::string&, const std::string&, uint64_t>(), py::arg("checkpoint"), py::arg("config"),
           py::arg("seed") = 0)
      .def("distributions", &PyGaussianPolicy::distributions, py::arg("obs"), py::arg("task") = py::none())
      .def("act", &PyGaussianPolicy::act, py::arg("obs"), py::arg("task") = py::none(),
           py::arg("prev_option") = py::none(), py::arg("episode_start") = py::none(), py::arg("deterministic") = true)
      .def_property_readonly("method", &PyGaussianPolicy::method)
      .def_property_readonly("phase", &PyGaussianPolicy::phase)
      .def_property_readonly("update", &PyGaussianPolicy::update)
      .def_property_readonly("hierarchical", &PyGaussianPolicy::hierarchical)
      .def_property_readonly("num_tasks", &PyGaussianPolicy::num_tasks)
      .def_property_readonly("num_options", &PyGaussianPolicy::num_options)
      .def_property_readonly("obs_dim", &PyGaussianPolicy::obs_dim)
      .def_property_readonly("action_dim", &PyGaussianPolicy::action_dim);
  // Whether a checkpoint holds a policy with continuous actions (its networks' structure names an action_dim).
  m.def("checkpoint_is_continuous", [](const std::string& path) {
    return train::Checkpoint::read(path).structure().contains("action_dim");
  });
}

}  // namespace msol::python
