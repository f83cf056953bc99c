// The shape of the hierarchical policy (models/hierarchical_policy.h) as plain numbers, without torch: what the
// trainer builds for a family and what `msol bench` counts FLOPs of.
#pragma once

namespace msol::models {

struct PolicyConfig {
  int obs_dim = 0;
  int obs_active = 0;   // > 0: observations are one-hot index lists [B, obs_active] (embedding look-up)
  int num_actions = 0;
  int num_options = 4;
  int num_tasks = 1;
  int hidden = 512;     // first state layer
  int hidden2 = 256;    // second state layer (0: none)
  int option_embed = 128;
  int features = 512;   // last hidden layer, on [state embedding, option embedding]
  // Hard options + primitive actions (set by prepare_transfer): the master chooses among the m options and
  // these primitive "options" m .. m+P-1; primitive j takes action j for one step (see PolicyPass).
  int num_primitives = 0;
};

}  // namespace msol::models
