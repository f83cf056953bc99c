// Threads of a learner: LibTorch's intra-op pool, OpenMP and OpenBLAS's own pool (at::set_num_threads does not
// reach OpenBLAS's pthreads pool); also keeps freed memory in the process (see threads.cpp).
#pragma once

namespace msol::train {

void pin_threads(int threads);

}  // namespace msol::train
