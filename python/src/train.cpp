// Training from Python: the CLI's config path (TOML file or text, then `--set` overrides, then the cross-key
// checks) and the one run loop, run with the GIL released; a progress callback; Ctrl-C stops as on the CLI.
#include <fmt/format.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <csignal>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "bindings.h"
#include "io/config.h"
#include "train/run.h"
#include "train/run_config.h"

namespace py = pybind11;

namespace msol::python {
namespace {

// Where a config comes from: an optional run directory's config.toml (resume), a file, TOML text (a dict
// converted by the msol package), and `--set` overrides, in that order, as `msol train` merges them.
struct ConfigSource {
  std::optional<std::string> path, toml;
  std::string toml_name = "config dict";
  std::vector<std::string> sets;
};

io::Config load_config(const ConfigSource& src, const std::string& resume_dir) {
  io::Config config(train::run_config_schema());
  if (!resume_dir.empty()) config.merge_file((std::filesystem::path(resume_dir) / "config.toml").string());
  if (src.path) config.merge_file(*src.path);
  if (src.toml) config.merge_string(*src.toml, src.toml_name);
  for (const auto& s : src.sets) config.set(s);
  train::resolve_family_defaults(config);  // as `msol train`: config.toml says the episode length that ran
  train::resolve_run_config(config);       // cross-key checks before anything is written
  return config;
}

// The Python progress callback, called with the GIL taken; an exception it raises is kept and stops the run.
struct Callback {
  py::object function;
  std::optional<py::error_already_set> error;

  bool operator()(const train::ProgressReport& r) {
    py::gil_scoped_acquire gil;
    try {
      py::dict d;
      d["phase"] = r.phase;
      d["update"] = r.update;
      d["updates"] = r.updates;
      d["frames_per_task"] = r.frames_per_task;
      d["total_frames_per_task"] = r.total_frames_per_task;
      d["recent_return"] = r.recent_return;
      d["eval_return"] = r.eval_return;
      d["fps"] = r.fps;
      const py::object result = function(d);
      return !(py::isinstance<py::bool_>(result) && !result.cast<bool>());
    } catch (py::error_already_set& e) {
      error = std::move(e);
      return false;
    }
  }
};

void raise_interrupted(const train::Interrupted& e, const std::string& run_dir) {
  py::object exc = exceptions().interrupted(e.what());
  exc.attr("signal") = e.signal;
  exc.attr("add_note")(fmt::format("from Python: continue with msol.train(resume='{}')", run_dir));
  PyErr_SetObject(exceptions().interrupted.ptr(), exc.ptr());
  throw py::error_already_set();
}

// Runs the loop; returns nothing (the msol package reads summary.json). The exceptions are the CLI's errors.
void train_run(const ConfigSource& src, const std::string& out, const std::string& from, const std::string& resume,
               bool quiet, const py::object& progress) {
  const io::Config config = load_config(src, resume);
  train::RunOptions options;
  options.out_dir = resume.empty() ? out : resume;
  options.resume = !resume.empty();
  options.from_checkpoint = from;
  options.quiet = quiet;
  Callback callback{progress, std::nullopt};
  // The loop copies its options: the copy holds a plain pointer, so no Python object is touched without the GIL.
  Callback* cb = &callback;
  if (!progress.is_none()) options.on_progress = [cb](const train::ProgressReport& r) { return (*cb)(r); };
  std::optional<train::Interrupted> interrupted;
  {
    py::gil_scoped_release release;
    try {
      train::run(config, options);
    } catch (const train::Interrupted& e) {
      interrupted = e;
    }
  }
  if (callback.error) {
    if (interrupted && py::hasattr(callback.error->value(), "add_note"))
      callback.error->value().attr("add_note")(fmt::format("msol: {}", interrupted->what()));
    throw std::move(*callback.error);
  }
  if (interrupted) raise_interrupted(*interrupted, options.out_dir);
}

}  // namespace

void bind_train(py::module_& m) {
  py::class_<ConfigSource>(m, "ConfigSource", "Where a config comes from (built by msol.train).")
      .def(py::init<>())
      .def_readwrite("path", &ConfigSource::path)
      .def_readwrite("toml", &ConfigSource::toml)
      .def_readwrite("toml_name", &ConfigSource::toml_name)
      .def_readwrite("sets", &ConfigSource::sets);
  m.def(
      "resolve_config",
      [](const ConfigSource& src) {
        const io::Config c = load_config(src, "");
        return c.to_toml();
      },
      py::arg("source"), "The fully resolved config as TOML (what a run writes as config.toml); raises ConfigError.");
  m.def("train", &train_run, py::arg("source"), py::arg("out"), py::arg("from_checkpoint") = "",
        py::arg("resume") = "", py::arg("quiet") = true, py::arg("progress") = py::none(),
        "Runs the config's phases into `out` (see msol.train).");
}

}  // namespace msol::python
