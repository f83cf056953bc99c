// Which OpenBLAS kernels the process runs, for the bench's report. OPENBLAS_CORETYPE chooses them when the
// library loads; on some processors the machine sets it (Haswell), because older OpenBLAS builds such as Debian 12's
// 0.3.21 compute wrong results or crash there with the kernels they would pick themselves. msol never overrides it.
#pragma once

namespace msol::train {

// "Haswell", "SkylakeX", ...; "none" without OpenBLAS.
const char* blas_core();

}  // namespace msol::train
