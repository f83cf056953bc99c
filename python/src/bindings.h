// The parts of the _msol extension (environments, training, trained policies) and the exception types they
// raise, registered by module.cpp.
#pragma once

#include <pybind11/pybind11.h>

namespace msol::python {

// Python exception types of the module (msol.ConfigError is a ValueError, the others RuntimeErrors; Interrupted
// is a KeyboardInterrupt), created once by module.cpp.
struct Exceptions {
  pybind11::object config_error, checkpoint_error, run_stopped, interrupted;
};
const Exceptions& exceptions();

void bind_envs(pybind11::module_& m);
void bind_train(pybind11::module_& m);
void bind_policy(pybind11::module_& m);
void bind_gaussian_policy(pybind11::module_& m);

}  // namespace msol::python
