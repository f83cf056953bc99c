// ParameterStamp::holds and take: the identity, storage, data pointer and version counter of each tensor.
#include "models/parameter_stamp.h"

namespace msol::models {

bool ParameterStamp::holds(c10::ArrayRef<at::Tensor> tensors) const {
  if (!taken_ || tensors.size() != entries_.size()) return false;
  for (size_t i = 0; i < tensors.size(); ++i) {
    const Entry& e = entries_[i];
    const at::Tensor& t = tensors[i];
    if (!t.defined() || !e.tensor.is_same(t) || !e.storage.is_alias_of(t.storage()) || e.data != t.data_ptr() ||
        e.version != t._version())
      return false;
  }
  return true;
}

void ParameterStamp::take(c10::ArrayRef<at::Tensor> tensors) {
  entries_.clear();
  for (const at::Tensor& t : tensors) {
    if (t.defined())
      entries_.push_back({t, t.storage(), t.data_ptr(), int64_t(t._version())});
    else
      entries_.push_back({});
  }
  taken_ = true;
}

}  // namespace msol::models
