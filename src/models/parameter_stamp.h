// "These tensors have not changed since": the key of every value the models cache from their parameters (the
// encoder's option vectors, a weight's transposed copy, the rollout's state tables).
//
// A tensor counts as unchanged while it is the same tensor, on the same storage at the same address, with the same
// version. Every in-place change bumps the version (optimiser steps, copy_, a checkpoint load); a load may also swap
// the storage (set_). The stamp holds each tensor and the storage it had, so that neither's address can come back
// under another one with an equal version.
#pragma once

#include <ATen/core/Tensor.h>
#include <c10/core/Storage.h>
#include <c10/util/ArrayRef.h>

#include <cstdint>
#include <vector>

namespace msol::models {

class ParameterStamp {
 public:
  // True when `tensors` are, in order, the ones last taken, none changed since. False before the first take.
  bool holds(c10::ArrayRef<at::Tensor> tensors) const;
  // Stamps `tensors` as they are now.
  void take(c10::ArrayRef<at::Tensor> tensors);

 private:
  struct Entry {
    at::Tensor tensor;
    c10::Storage storage;
    const void* data = nullptr;
    int64_t version = 0;
  };
  std::vector<Entry> entries_;
  bool taken_ = false;
};

}  // namespace msol::models
