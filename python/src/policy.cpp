// A trained MSOL, Distral or flat policy for Python: for a task and a batch of observations, the master's option
// distribution, every option's termination and action distributions (posterior and prior) and the values; and
// one step of the hierarchical policy (algos::decide, as the evaluation runs it), one call at a time per policy
// (threads take turns). Results are NumPy arrays that own a tensor (no copy); the msol package turns them into
// torch tensors with torch.from_numpy.
#include <fmt/format.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <torch/torch.h>

#include <mutex>
#include <optional>
#include <string>

#include "algos/msol_act.h"
#include "arrays.h"
#include "bindings.h"
#include "train/checkpoint.h"
#include "methods/msol_method.h"

namespace py = pybind11;

namespace msol::python {
namespace {

// The rows a pass runs on and how the caller's rows are read back from them. Per-task heads need rows laid out
// task-major with the same number per task; a caller's batch for one task (or a task per row) is repeated
// once per task and each row read back from its task's copy.
struct Rows {
  torch::Tensor obs;       // [T*R, k] as the policy reads it
  torch::Tensor select;    // undefined: every row, in order; else the rows to read back [B]
  int64_t repeats = 1;     // how many copies of the caller's batch `obs` holds
  torch::Tensor expand(const torch::Tensor& per_row) const { return repeats == 1 ? per_row : per_row.repeat({repeats}); }
  torch::Tensor pick(const torch::Tensor& t) const { return select.defined() ? t.index_select(0, select) : t; }
};

class PyPolicy {
 public:
  explicit PyPolicy(const std::string& path, uint64_t seed)
      : method_(train::Checkpoint::read(path).method()),
        checkpoint_(load(path, method_)),
        gen_(at::make_generator<at::CPUGeneratorImpl>(seed)) {
    checkpoint_.policy->eval();
    options_.hierarchical = method_ == "msol";
    options_.fixed_termination_prior = checkpoint_.phase == "train";
  }

  const models::PolicyConfig& config() const { return checkpoint_.policy->config(); }
  const std::string& method() const { return method_; }
  const std::string& phase() const { return checkpoint_.phase; }
  int64_t update() const { return checkpoint_.update; }
  bool hierarchical() const { return options_.hierarchical; }

  py::dict distributions(const py::array& obs, const py::object& task) {
    const Rows rows = arrange(obs, task);
    const models::PolicyConfig& c = config();
    const int m = c.num_options;
    torch::Tensor master, termination, termination_prior, action, action_prior, value;
    {
      py::gil_scoped_release release;
      const std::lock_guard<std::mutex> one_pass_at_a_time(mutex_);  // after the GIL: no lock-order inversion
      torch::NoGradGuard no_grad;
      models::PolicyPass pass(*checkpoint_.policy, rows.obs);
      const int64_t n = rows.obs.size(0);
      std::vector<torch::Tensor> t, tp, a, ap, v;
      for (int z = 0; z <= m; ++z) {
        const torch::Tensor option = torch::full({n}, z, torch::kInt64);
        v.push_back(pass.value(option));
        if (z == m) break;
        t.push_back(pass.termination_logp(option).select(1, 1).exp());
        tp.push_back(pass.prior_termination_logp(option).select(1, 1).exp());
        a.push_back(pass.action_logp(option).exp());
        ap.push_back(pass.prior_action_logp(option).exp());
      }
      master = pass.master_logp().exp();
      termination = torch::stack(t, 1);
      termination_prior = torch::stack(tp, 1);
      if (!options_.hierarchical) {  // one option, chosen anew at every step (decide's b = 1, z = 0)
        master = torch::ones_like(master);
        termination = torch::ones_like(termination);
        termination_prior = torch::ones_like(termination_prior);
      }
      action = torch::stack(a, 1);
      action_prior = torch::stack(ap, 1);
      value = torch::stack(v, 1);
    }
    py::dict out;
    out["master"] = to_numpy(rows.pick(master));
    out["termination"] = to_numpy(rows.pick(termination));
    out["termination_prior"] = to_numpy(rows.pick(termination_prior));
    out["action"] = to_numpy(rows.pick(action));
    out["action_prior"] = to_numpy(rows.pick(action_prior));
    out["value"] = to_numpy(rows.pick(value));
    return out;
  }

  py::dict act(const py::array& obs, const py::object& task, const py::object& prev_option,
               const py::object& episode_start, bool deterministic) {
    const Rows rows = arrange(obs, task);
    const int64_t b = obs.shape(0);
    const int m = config().num_options, choices = m + config().num_primitives;
    torch::Tensor z_prev = torch::full({b}, m, torch::kInt64), start = torch::ones({b});
    if (!prev_option.is_none()) {
      z_prev = int_rows(prev_option, b, "prev_option").clone();
      if (z_prev.numel() && (z_prev.min().item<int64_t>() < 0 || z_prev.max().item<int64_t>() >= choices))
        throw py::value_error(fmt::format("prev_option values must be options 0..{}", choices - 1));
      start = torch::zeros({b});
    }
    if (!episode_start.is_none()) start = int_rows(episode_start, b, "episode_start").to(torch::kFloat);
    algos::ActOptions o = options_;
    o.greedy = deterministic;
    algos::Decision d;
    {
      py::gil_scoped_release release;
      const std::lock_guard<std::mutex> one_pass_at_a_time(mutex_);  // the policy's caches and the generator
      torch::NoGradGuard no_grad;
      const torch::Tensor s = rows.expand(start);
      const torch::Tensor zp = torch::where(s > 0.5, torch::full_like(s, m, torch::kInt64), rows.expand(z_prev));
      models::PolicyPass pass(*checkpoint_.policy, rows.obs);
      d = algos::decide(pass, zp, s, o, gen_);
    }
    py::dict out;
    out["action"] = to_numpy(rows.pick(d.a));
    out["option"] = to_numpy(rows.pick(d.z));
    out["new_option"] = to_numpy(rows.pick(d.b) > 0.5);
    out["could_continue"] = to_numpy(rows.pick(d.mask) > 0.5);
    return out;
  }

 private:
  static train::MsolCheckpoint load(const std::string& path, const std::string& method) {
    if (method != "msol" && method != "distral" && method != "flat")
      throw py::value_error(fmt::format("checkpoint '{}' is of method '{}'; policies can be inspected for msol, "
                                        "distral and flat runs", path, method));
    return train::load_msol_checkpoint(path);
  }

  // The observations as the policy reads them: hot indices [B, obs_active] for one-hot policies (given as such,
  // int, or as dense 0/1 rows, float), dense floats [B, obs_dim] otherwise.
  torch::Tensor policy_obs(const py::array& obs) const {
    const models::PolicyConfig& c = config();
    const char kind = obs.dtype().kind();
    if (obs.ndim() != 2)
      throw py::value_error(fmt::format("obs must be a 2-d batch [rows, features], got shape {}", shape_text(obs)));
    const int64_t b = obs.shape(0);
    using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;
    using Int64Array = py::array_t<int64_t, py::array::c_style | py::array::forcecast>;
    if (kind != 'f' && kind != 'i' && kind != 'u')
      throw py::type_error(fmt::format("obs must be numbers, got dtype {}", std::string(py::str(obs.dtype()))));
    if (c.obs_active > 0 && kind != 'f') {
      if (obs.shape(1) != c.obs_active)
        throw py::value_error(fmt::format("integer obs are hot indices and must have shape (rows, {}), got {}",
                                          c.obs_active, shape_text(obs)));
      const Int64Array v = Int64Array::ensure(obs);
      torch::Tensor t = torch::from_blob(const_cast<int64_t*>(v.data()), {b, c.obs_active}, torch::kInt64).clone();
      if (b && (t.min().item<int64_t>() < 0 || t.max().item<int64_t>() >= c.obs_dim))
        throw py::value_error(fmt::format("hot indices must lie in 0..{}", c.obs_dim - 1));
      return t;
    }
    if (obs.shape(1) != c.obs_dim)
      throw py::value_error(fmt::format("obs must have shape (rows, {}), got {}", c.obs_dim, shape_text(obs)));
    const FloatArray v = FloatArray::ensure(obs);
    torch::Tensor dense = torch::from_blob(const_cast<float*>(v.data()), {b, c.obs_dim}, torch::kFloat).clone();
    if (c.obs_active == 0) return dense;
    torch::Tensor index = torch::empty({b, c.obs_active}, torch::kInt64);
    const float* x = dense.data_ptr<float>();
    int64_t* out = index.data_ptr<int64_t>();
    for (int64_t r = 0; r < b; ++r) {
      int hot = 0;
      for (int64_t k = 0; k < c.obs_dim; ++k) {
        const float value = x[r * c.obs_dim + k];
        if (value == 0.0f) continue;
        if (value != 1.0f || hot == c.obs_active)
          throw py::value_error(fmt::format("obs row {} is not a one-hot observation with {} hot entries", r, c.obs_active));
        out[r * c.obs_active + hot++] = k;
      }
      if (hot != c.obs_active)
        throw py::value_error(fmt::format("obs row {} is not a one-hot observation with {} hot entries", r, c.obs_active));
    }
    return index;
  }

  Rows arrange(const py::array& obs, const py::object& task) const {
    Rows rows;
    const torch::Tensor x = policy_obs(obs);
    const int64_t b = x.size(0), tasks = config().num_tasks;
    if (task.is_none()) {
      if (b % tasks != 0)
        throw py::value_error(fmt::format("without a task, obs rows are task-major for all {} tasks (as a VecEnv "
                                          "lays them out), so their number must be a multiple of {}; got {}",
                                          tasks, tasks, b));
      rows.obs = x;
      return rows;
    }
    torch::Tensor task_of_row;
    if (py::isinstance<py::int_>(task)) {
      task_of_row = torch::full({b}, task.cast<int64_t>(), torch::kInt64);
    } else {
      task_of_row = int_rows(task, b, "task");
    }
    if (b && (task_of_row.min().item<int64_t>() < 0 || task_of_row.max().item<int64_t>() >= tasks))
      throw py::value_error(fmt::format("task must be a task index 0..{} of this policy's {} phase", tasks - 1, phase()));
    rows.obs = x.repeat({tasks, 1});
    rows.repeats = tasks;
    rows.select = task_of_row * b + torch::arange(b, torch::kInt64);
    return rows;
  }

  std::string method_;
  train::MsolCheckpoint checkpoint_;
  at::Generator gen_;
  algos::ActOptions options_;
  // The passes run with the GIL released and share the policy's caches (state tables) and the generator: two
  // Python threads take turns here.
  std::mutex mutex_;
};

}  // namespace

void bind_policy(py::module_& m) {
  py::class_<PyPolicy>(m, "Policy", "A trained hierarchical policy; see msol.Policy for the documented wrapper.")
      .def(py::init<const std::string&, uint64_t>(), py::arg("checkpoint"), py::arg("seed") = 0)
      .def("distributions", &PyPolicy::distributions, py::arg("obs"), py::arg("task") = py::none())
      .def("act", &PyPolicy::act, py::arg("obs"), py::arg("task") = py::none(), py::arg("prev_option") = py::none(),
           py::arg("episode_start") = py::none(), py::arg("deterministic") = true)
      .def_property_readonly("method", &PyPolicy::method)
      .def_property_readonly("phase", &PyPolicy::phase)
      .def_property_readonly("update", &PyPolicy::update)
      .def_property_readonly("hierarchical", &PyPolicy::hierarchical)
      .def_property_readonly("num_tasks", [](const PyPolicy& p) { return p.config().num_tasks; })
      .def_property_readonly("num_options", [](const PyPolicy& p) { return p.config().num_options; })
      .def_property_readonly("num_primitives", [](const PyPolicy& p) { return p.config().num_primitives; })
      .def_property_readonly("num_actions", [](const PyPolicy& p) { return p.config().num_actions; })
      .def_property_readonly("obs_dim", [](const PyPolicy& p) { return p.config().obs_dim; })
      .def_property_readonly("obs_active", [](const PyPolicy& p) { return p.config().obs_active; });
}

}  // namespace msol::python
