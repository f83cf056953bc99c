// The OpenBLAS core name, read through dlsym so that a BLAS without openblas_get_corename links too.
#include "perf/blas_core.h"

#include <dlfcn.h>

namespace msol::train {

const char* blas_core() {
  using CoreName = char* (*)();
  const auto core_name = reinterpret_cast<CoreName>(dlsym(RTLD_DEFAULT, "openblas_get_corename"));
  const char* name = core_name != nullptr ? core_name() : nullptr;
  return name != nullptr ? name : "none";
}

}  // namespace msol::train
