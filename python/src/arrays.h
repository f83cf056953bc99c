// NumPy arrays for the extension's results: a NumPy view that owns a LibTorch tensor (no copy of the data).
#pragma once

#include <pybind11/numpy.h>
#include <torch/torch.h>

namespace msol::python {

// A NumPy array owning (a contiguous copy of the handle of) `t`, float32, int64 or bool: the data are not copied.
pybind11::array to_numpy(torch::Tensor t);

}  // namespace msol::python
