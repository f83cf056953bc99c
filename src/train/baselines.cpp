// Placeholder until MLSH and Option-Critic land: no keys, and the algorithms refuse to run.
#include "train/baselines.h"

#include <stdexcept>

namespace msol::train {

void add_baseline_keys(io::ConfigSchema& /*schema*/) {}

RunSummary run_mlsh(const io::Config&, const RunOptions&) {
  throw io::ConfigError("algo = \"mlsh\" is not available in this build yet");
}

RunSummary run_option_critic(const io::Config&, const RunOptions&) {
  throw io::ConfigError("algo = \"option-critic\" is not available in this build yet");
}

}  // namespace msol::train
