// Environments for Python: the family registry and the batched engine, whose buffers are handed out as
// read-only NumPy views (no copies), with action checks that raise TypeError/ValueError naming the problem:
// integer actions for the discrete families, float rows [num_envs, action_dim] for the MuJoCo ones.
#include <fmt/format.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstring>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "bindings.h"
#include "envs/task_family.h"
#include "envs/vec_env.h"

namespace py = pybind11;

namespace msol::python {
namespace {

envs::Phase parse_phase(const std::string& phase) {
  if (phase == "train") return envs::Phase::Train;
  if (phase == "test") return envs::Phase::Test;
  throw py::value_error(fmt::format("phase '{}' is unknown; use \"train\" or \"test\"", phase));
}

int task_index(const std::vector<std::string>& tasks, const std::string& name, const envs::TaskFamily& family,
               envs::Phase phase) {
  for (size_t k = 0; k < tasks.size(); ++k)
    if (tasks[k] == name) return int(k);
  throw py::value_error(fmt::format("unknown task '{}' for {} ({} phase); valid tasks: {}", name, family.name(),
                                    envs::phase_name(phase), fmt::join(tasks, ", ")));
}

// A read-only view of `count` elements (shape given) at `data`, keeping `owner` (the Python VecEnv) alive.
template <typename T>
py::array view(const T* data, std::vector<py::ssize_t> shape, const py::object& owner, py::dtype dtype) {
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t stride = py::ssize_t(sizeof(T));
  for (size_t d = shape.size(); d-- > 0;) {
    strides[d] = stride;
    stride *= shape[d];
  }
  py::array a(std::move(dtype), std::move(shape), std::move(strides), data, owner);
  py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return a;
}

// The engine with the dense observation buffers of one-hot families (the engine itself keeps hot indices).
class PyVecEnv {
 public:
  PyVecEnv(const std::string& family, const std::string& phase, int envs_per_task, uint64_t seed, uint64_t stream,
           const std::optional<std::vector<std::string>>& tasks, const envs::FamilySettings& settings)
      : family_(envs::make_family(family, settings)), phase_(parse_phase(phase)) {
    if (envs_per_task < 1) throw py::value_error(fmt::format("envs_per_task must be at least 1, got {}", envs_per_task));
    const std::vector<std::string> all = family_->tasks(phase_);
    if (!tasks) {
      for (size_t k = 0; k < all.size(); ++k) task_ids_.push_back(int(k));
    } else {
      if (tasks->empty()) throw py::value_error("tasks must name at least one task");
      for (const std::string& name : *tasks) task_ids_.push_back(task_index(all, name, *family_, phase_));
    }
    std::vector<std::unique_ptr<envs::Env>> made;
    for (int t : task_ids_)
      for (int e = 0; e < envs_per_task; ++e) made.push_back(family_->make_env(t, phase_));
    engine_ = std::make_unique<envs::VecEnv>(std::move(made), envs_per_task, seed, stream);
    for (int t : task_ids_) task_names_.push_back(all[size_t(t)]);
    const size_t n = size_t(engine_->num_envs()), d = size_t(engine_->spec().obs_dim);
    if (engine_->one_hot()) {
      dense_.assign(n * d, 0.0f);
      final_dense_.assign(n * d, 0.0f);
    }
  }

  const envs::TaskFamily& family() const { return *family_; }
  envs::Phase phase() const { return phase_; }
  const envs::VecEnv& engine() const { return *engine_; }
  const std::vector<std::string>& task_names() const { return task_names_; }
  const std::vector<int>& task_ids() const { return task_ids_; }
  bool started() const { return started_; }

  void reset() {
    engine_->reset();
    if (engine_->one_hot()) engine_->write_dense_obs(dense_.data());
    started_ = true;
  }

  void step(const py::handle& actions_in) {
    if (!started_) throw std::runtime_error("VecEnv.step() before reset(): call reset() first");
    const int n = engine_->num_envs();
    if (!py::isinstance<py::array>(actions_in))
      throw py::type_error(fmt::format("actions must be a NumPy array of {}, got {}",
                                       engine_->continuous() ? "floats" : "integers",
                                       std::string(py::str(actions_in.get_type().attr("__name__")))));
    const auto actions = py::reinterpret_borrow<py::array>(actions_in);
    if (engine_->continuous()) {
      step_continuous(actions);
      return;
    }
    const char kind = actions.dtype().kind();
    if (kind != 'i' && kind != 'u')
      throw py::type_error(fmt::format("actions must be integers, got dtype {}",
                                       std::string(py::str(actions.dtype()))));
    if (actions.ndim() != 1 || actions.shape(0) != n) {
      std::vector<std::string> dims;
      for (py::ssize_t k = 0; k < actions.ndim(); ++k) dims.push_back(std::to_string(actions.shape(k)));
      throw py::value_error(fmt::format("actions must have shape ({},) (one per env), got ({}{})", n,
                                        fmt::join(dims, ", "), dims.size() == 1 ? "," : ""));
    }
    using Int64Array = py::array_t<int64_t, py::array::c_style | py::array::forcecast>;
    const Int64Array as_int64 = Int64Array::ensure(actions);
    if (!as_int64) throw py::error_already_set();
    const int64_t* a = as_int64.data();
    const int64_t num_actions = engine_->spec().num_actions;
    for (int i = 0; i < n; ++i)
      if (a[i] < 0 || a[i] >= num_actions)
        throw py::value_error(fmt::format("action {} of env {} is out of range; {} has actions 0..{}", a[i], i,
                                          family_->name(), num_actions - 1));
    engine_->step(a);
    if (!engine_->one_hot()) return;
    engine_->write_dense_obs(dense_.data());
    const uint8_t* ended = engine_->episode_start();
    const size_t d = size_t(engine_->spec().obs_dim);
    for (int i = 0; i < n; ++i)
      if (ended[i]) engine_->write_dense_final_obs(i, &final_dense_[size_t(i) * d]);
  }

  // Float actions [num_envs, action_dim] (any real or integer dtype, converted to float32); the engine checks
  // every value (finite, within the bounds) before any env moves and raises ValueError naming the first bad one.
  void step_continuous(const py::array& actions) {
    const int n = engine_->num_envs(), d = engine_->spec().action_dim;
    const char kind = actions.dtype().kind();
    if (kind != 'f' && kind != 'i' && kind != 'u')
      throw py::type_error(fmt::format("actions must be real numbers, got dtype {}", std::string(py::str(actions.dtype()))));
    if (actions.ndim() != 2 || actions.shape(0) != n || actions.shape(1) != d) {
      std::vector<std::string> dims;
      for (py::ssize_t k = 0; k < actions.ndim(); ++k) dims.push_back(std::to_string(actions.shape(k)));
      throw py::value_error(fmt::format("actions must have shape ({}, {}) (one row of {} floats per env), got ({}{})", n,
                                        d, d, fmt::join(dims, ", "), dims.size() == 1 ? "," : ""));
    }
    using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;
    const FloatArray as_float = FloatArray::ensure(actions);
    if (!as_float) throw py::error_already_set();
    engine_->step(as_float.data());  // std::invalid_argument -> ValueError
  }

  const float* dense_obs() const { return engine_->one_hot() ? dense_.data() : engine_->obs(); }
  const float* dense_final_obs() const { return engine_->one_hot() ? final_dense_.data() : engine_->final_obs(); }

  py::dict readable_state(int i) const {
    check_env(i);
    py::dict out;
    for (const auto& [name, value] : engine_->env(i).readable_state()) out[name.c_str()] = value;
    return out;
  }
  std::string render(int i) const {
    check_env(i);
    return engine_->env(i).render();
  }
  std::vector<double> get_state(int i) const {
    check_env(i);
    return engine_->env(i).save_state();
  }
  // Through the engine's own state load, so that its observation buffers follow; a new episode begins there.
  void set_state(int i, const std::vector<double>& state) {
    if (!started_) throw std::runtime_error("VecEnv.set_state() before reset(): call reset() first");
    check_env(i);
    envs::VecEnv::State s = engine_->save_state();
    s.env_states[size_t(i)] = state;
    s.episode_start[size_t(i)] = 1;
    s.running_return[size_t(i)] = 0.0;
    engine_->load_state(s);
    if (engine_->one_hot()) engine_->write_dense_obs(dense_.data());
  }

 private:
  void check_env(int i) const {
    if (i < 0 || i >= engine_->num_envs())
      throw py::index_error(fmt::format("env {} is out of range; this VecEnv has envs 0..{}", i, engine_->num_envs() - 1));
  }

  std::unique_ptr<envs::TaskFamily> family_;
  envs::Phase phase_;
  std::unique_ptr<envs::VecEnv> engine_;
  std::vector<int> task_ids_;
  std::vector<std::string> task_names_;
  std::vector<float> dense_, final_dense_;
  bool started_ = false;
};

py::dict family_info(const envs::TaskFamily& f) {
  const envs::EnvSpec& s = f.spec();
  py::dict d;
  d["name"] = f.name();
  d["description"] = f.description();
  d["obs_dim"] = s.obs_dim;
  d["obs_active"] = s.obs_active;
  d["num_actions"] = s.num_actions;
  d["action_space"] = s.continuous() ? "continuous" : "discrete";
  d["action_dim"] = s.action_dim;
  d["action_low"] = s.action_low;
  d["action_high"] = s.action_high;
  d["time_limit"] = s.time_limit;
  d["action_names"] = f.action_names();
  d["tasks"] = f.tasks(envs::Phase::Train);
  d["test_tasks"] = f.tasks(envs::Phase::Test);
  return d;
}

}  // namespace

void bind_envs(py::module_& m) {
  m.def("family_names", &envs::family_names, "The registered environment families, in the registry's order.");
  m.def(
      "family_info",
      [](const std::string& name, int shift, const std::string& split, bool plus_action, double scramble,
         int time_limit, int bandit_tasks) {
        return family_info(*envs::make_family(name, {shift, split, plus_action, scramble, time_limit, bandit_tasks}));
      },
      py::arg("name"), py::arg("shift") = 0, py::arg("split") = "all", py::arg("plus_action") = false,
      py::arg("scramble") = 0.0, py::arg("time_limit") = 0, py::arg("bandit_tasks") = 10,
      "A family's spec, action names and task lists.");

  const envs::FamilySettings defaults;
  py::class_<PyVecEnv>(m, "VecEnv", "The batched engine; see msol.VecEnv for the documented wrapper.")
      .def(py::init([](const std::string& family, const std::string& phase, int envs_per_task, uint64_t seed,
                       uint64_t stream, const std::optional<std::vector<std::string>>& tasks, int shift,
                       const std::string& split, bool plus_action, double scramble, int time_limit, int bandit_tasks) {
             return std::make_unique<PyVecEnv>(family, phase, envs_per_task, seed, stream, tasks,
                                               envs::FamilySettings{shift, split, plus_action, scramble, time_limit,
                                                                    bandit_tasks});
           }),
           py::arg("family"), py::arg("phase") = "train", py::arg("envs_per_task") = 3, py::arg("seed") = 1,
           py::arg("stream") = 0, py::arg("tasks") = py::none(), py::arg("shift") = defaults.shift,
           py::arg("split") = defaults.split, py::arg("plus_action") = defaults.plus_action,
           py::arg("scramble") = defaults.scramble, py::arg("time_limit") = defaults.time_limit,
           py::arg("bandit_tasks") = defaults.bandit_tasks)
      .def("reset", &PyVecEnv::reset)
      .def("step", &PyVecEnv::step, py::arg("actions"))
      .def("readable_state", &PyVecEnv::readable_state, py::arg("env"))
      .def("render", &PyVecEnv::render, py::arg("env"))
      .def("get_state", &PyVecEnv::get_state, py::arg("env"))
      .def("set_state", &PyVecEnv::set_state, py::arg("env"), py::arg("state"))
      .def_property_readonly("started", &PyVecEnv::started)
      .def_property_readonly("family", [](const PyVecEnv& e) { return e.family().name(); })
      .def_property_readonly("phase", [](const PyVecEnv& e) { return std::string(envs::phase_name(e.phase())); })
      .def_property_readonly("num_envs", [](const PyVecEnv& e) { return e.engine().num_envs(); })
      .def_property_readonly("num_tasks", [](const PyVecEnv& e) { return e.engine().num_tasks(); })
      .def_property_readonly("envs_per_task", [](const PyVecEnv& e) { return e.engine().envs_per_task(); })
      .def_property_readonly("obs_dim", [](const PyVecEnv& e) { return e.engine().spec().obs_dim; })
      .def_property_readonly("obs_active", [](const PyVecEnv& e) { return e.engine().spec().obs_active; })
      .def_property_readonly("num_actions", [](const PyVecEnv& e) { return e.engine().spec().num_actions; })
      .def_property_readonly("time_limit", [](const PyVecEnv& e) { return e.engine().spec().time_limit; })
      .def_property_readonly("continuous", [](const PyVecEnv& e) { return e.engine().continuous(); })
      .def_property_readonly("action_dim", [](const PyVecEnv& e) { return e.engine().spec().action_dim; })
      .def_property_readonly("action_low", [](const PyVecEnv& e) { return e.engine().spec().action_low; })
      .def_property_readonly("action_high", [](const PyVecEnv& e) { return e.engine().spec().action_high; })
      .def_property_readonly("task_names", &PyVecEnv::task_names)
      .def_property_readonly("task_ids", &PyVecEnv::task_ids)
      .def_property_readonly("action_names", [](const PyVecEnv& e) { return e.family().action_names(); })
      .def_property_readonly("last_returns", [](const PyVecEnv& e) { return e.engine().last_returns(); })
      .def_property_readonly("optimal_start_return",
                             [](const PyVecEnv& e) { return e.family().optimal_start_return(e.engine()); })
      // Views of the engine's buffers: valid for as long as they are referenced, overwritten by every step().
      .def_property_readonly("obs_view",
                             [](py::object self) {
                               const auto& e = self.cast<const PyVecEnv&>();
                               const auto& s = e.engine().spec();
                               return view(e.dense_obs(), {e.engine().num_envs(), s.obs_dim}, self,
                                           py::dtype::of<float>());
                             })
      .def_property_readonly("final_obs_view",
                             [](py::object self) {
                               const auto& e = self.cast<const PyVecEnv&>();
                               const auto& s = e.engine().spec();
                               return view(e.dense_final_obs(), {e.engine().num_envs(), s.obs_dim}, self,
                                           py::dtype::of<float>());
                             })
      .def_property_readonly("obs_index_view",
                             [](py::object self) -> py::object {
                               const auto& e = self.cast<const PyVecEnv&>();
                               if (!e.engine().one_hot()) return py::none();
                               return view(e.engine().obs_index(),
                                           {e.engine().num_envs(), e.engine().spec().obs_active}, self,
                                           py::dtype::of<int64_t>());
                             })
      .def_property_readonly("final_obs_index_view",
                             [](py::object self) -> py::object {
                               const auto& e = self.cast<const PyVecEnv&>();
                               if (!e.engine().one_hot()) return py::none();
                               return view(e.engine().final_obs_index(),
                                           {e.engine().num_envs(), e.engine().spec().obs_active}, self,
                                           py::dtype::of<int64_t>());
                             })
      .def_property_readonly("rewards_view",
                             [](py::object self) {
                               const auto& e = self.cast<const PyVecEnv&>();
                               return view(e.engine().rewards(), {e.engine().num_envs()}, self, py::dtype::of<float>());
                             })
      // The engine's flags are bytes that are exactly 0 or 1: a valid NumPy bool buffer.
      .def_property_readonly("terminated_view",
                             [](py::object self) {
                               const auto& e = self.cast<const PyVecEnv&>();
                               return view(e.engine().terminated(), {e.engine().num_envs()}, self, py::dtype("bool"));
                             })
      .def_property_readonly("truncated_view",
                             [](py::object self) {
                               const auto& e = self.cast<const PyVecEnv&>();
                               return view(e.engine().truncated(), {e.engine().num_envs()}, self, py::dtype("bool"));
                             })
      .def_property_readonly("episode_start_view", [](py::object self) {
        const auto& e = self.cast<const PyVecEnv&>();
        return view(e.engine().episode_start(), {e.engine().num_envs()}, self, py::dtype("bool"));
      });
}

}  // namespace msol::python
