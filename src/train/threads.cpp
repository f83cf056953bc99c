// Thread pinning and allocator settings of the training process.
#include "train/threads.h"

#include <ATen/Parallel.h>
#include <dlfcn.h>
#include <malloc.h>

namespace msol::train {

void pin_threads(int threads) {
  // The training loop frees and re-allocates the same tensor sizes every step; by default glibc hands large
  // blocks back to the kernel and every re-allocation page-faults (15% of the time in the Taxi loop).
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  at::set_num_threads(threads);
  using SetThreads = void (*)(int);
  if (auto fn = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) fn(threads);
}

}  // namespace msol::train
