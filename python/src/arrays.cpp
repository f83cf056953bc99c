// NumPy arrays that own LibTorch tensors (arrays.h).
#include "arrays.h"

#include <memory>
#include <stdexcept>
#include <vector>

namespace py = pybind11;

namespace msol::python {

py::array to_numpy(torch::Tensor t) {
  t = t.contiguous();
  py::dtype dtype = t.scalar_type() == torch::kFloat   ? py::dtype::of<float>()
                    : t.scalar_type() == torch::kInt64 ? py::dtype::of<int64_t>()
                    : t.scalar_type() == torch::kBool  ? py::dtype("bool")
                                                       : throw std::logic_error("to_numpy: unexpected dtype");
  std::vector<py::ssize_t> shape, strides;
  for (int64_t d = 0; d < t.dim(); ++d) {
    shape.push_back(t.size(d));
    strides.push_back(t.stride(d) * py::ssize_t(t.element_size()));
  }
  auto holder = std::make_unique<torch::Tensor>(t);
  void* data = holder->data_ptr();
  py::capsule owner(holder.release(), [](void* p) { delete static_cast<torch::Tensor*>(p); });
  return py::array(std::move(dtype), std::move(shape), std::move(strides), data, owner);
}

}  // namespace msol::python
