// NumPy arrays that own LibTorch tensors (arrays.h).
#include "arrays.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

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

std::string shape_text(const py::array& a) {
  std::vector<std::string> dims;
  for (py::ssize_t k = 0; k < a.ndim(); ++k) dims.push_back(std::to_string(a.shape(k)));
  return fmt::format("({}{})", fmt::join(dims, ", "), dims.size() == 1 ? "," : "");
}

torch::Tensor int_rows(const py::object& values, int64_t b, const char* name) {
  if (py::isinstance<py::int_>(values)) return torch::full({b}, values.cast<int64_t>(), torch::kInt64);
  const py::array a = py::array::ensure(values);
  if (!a) throw py::type_error(fmt::format("{} must be an integer or an array of integers", name));
  const char kind = a.dtype().kind();
  if (kind != 'i' && kind != 'u' && kind != 'b')
    throw py::type_error(fmt::format("{} must be integers, got dtype {}", name, std::string(py::str(a.dtype()))));
  if (a.ndim() != 1 || a.shape(0) != b)
    throw py::value_error(fmt::format("{} must have shape ({},) (one per observation), got {}", name, b, shape_text(a)));
  using Int64Array = py::array_t<int64_t, py::array::c_style | py::array::forcecast>;
  const Int64Array v = Int64Array::ensure(a);
  return torch::from_blob(const_cast<int64_t*>(v.data()), {b}, torch::kInt64).clone();
}

}  // namespace msol::python
