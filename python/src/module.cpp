// The _msol extension module: exception types and the translation of the library's errors (and torch's c10
// errors, message without backtrace) into them, then the environment, training and policy bindings. The msol package (python/msol) wraps it for users.
#include <c10/util/Exception.h>
#include <pybind11/pybind11.h>

#include "bindings.h"
#include "io/checkpoint_file.h"
#include "io/config.h"
#include "train/run.h"

namespace py = pybind11;

namespace msol::python {
namespace {

Exceptions* g_exceptions = nullptr;

py::object new_exception(py::module_& m, const char* name, PyObject* base, const char* doc) {
  py::object type = py::reinterpret_steal<py::object>(
      PyErr_NewExceptionWithDoc((std::string("msol.") + name).c_str(), doc, base, nullptr));
  if (!type) throw py::error_already_set();
  m.attr(name) = type;
  return type;
}

}  // namespace

const Exceptions& exceptions() { return *g_exceptions; }

}  // namespace msol::python

PYBIND11_MODULE(_msol, m) {
  using namespace msol;
  m.doc() = "msol's C++ engine, trainer and policies (use the msol package, which wraps this module)";
  // Never freed: the module is never unloaded, and Python objects must not be released after finalisation.
  auto& ex = *new python::Exceptions;
  ex.config_error = python::new_exception(m, "ConfigError", PyExc_ValueError,
                                          "A config key or value the trainer refuses; the message names the key.");
  ex.checkpoint_error = python::new_exception(m, "CheckpointError", PyExc_RuntimeError,
                                              "A checkpoint file that cannot be read or does not fit.");
  ex.run_stopped = python::new_exception(m, "RunStopped", PyExc_RuntimeError,
                                         "A run stopped before its end (divergence, a failed write); resumable.");
  ex.interrupted = python::new_exception(m, "Interrupted", PyExc_KeyboardInterrupt,
                                         "Training stopped by Ctrl-C or SIGTERM after writing a checkpoint; its "
                                         "`signal` attribute is the signal number.");
  python::g_exceptions = &ex;
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const io::ConfigError& e) {
      PyErr_SetString(python::exceptions().config_error.ptr(), e.what());
    } catch (const io::CheckpointError& e) {
      PyErr_SetString(python::exceptions().checkpoint_error.ptr(), e.what());
    } catch (const train::RunStopped& e) {
      PyErr_SetString(python::exceptions().run_stopped.ptr(), e.what());
    } catch (const c10::IndexError& e) {  // torch's own errors: their message, not the C++ backtrace after it
      PyErr_SetString(PyExc_IndexError, e.what_without_backtrace());
    } catch (const c10::ValueError& e) {
      PyErr_SetString(PyExc_ValueError, e.what_without_backtrace());
    } catch (const c10::TypeError& e) {
      PyErr_SetString(PyExc_TypeError, e.what_without_backtrace());
    } catch (const c10::Error& e) {
      PyErr_SetString(PyExc_RuntimeError, e.what_without_backtrace());
    }
  });
  // For the tests of the translation above: raises a c10::Error as torch does (TORCH_CHECK), backtrace and all.
  m.def("_raise_torch_error", [](const std::string& message) { TORCH_CHECK(false, message); });
  python::bind_envs(m);
  python::bind_train(m);
  python::bind_policy(m);
  python::bind_gaussian_policy(m);
}
