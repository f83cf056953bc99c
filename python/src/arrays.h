// NumPy arrays in and out of the extension: a NumPy view that owns a LibTorch tensor (no copy of the data), and
// the checked reading of per-row integer arguments.
#pragma once

#include <pybind11/numpy.h>
#include <torch/torch.h>

#include <string>

namespace msol::python {

// A NumPy array owning (a contiguous copy of the handle of) `t`, float32, int64 or bool: the data are not copied.
pybind11::array to_numpy(torch::Tensor t);

// "(3, 4)", "(5,)": an array's shape as Python prints it, for error messages.
std::string shape_text(const pybind11::array& a);

// int64 [b] from a Python int (every row) or a 1-d array of b integers; a TypeError or ValueError naming `name`.
torch::Tensor int_rows(const pybind11::object& values, int64_t b, const char* name);

}  // namespace msol::python
