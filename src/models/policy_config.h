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
  // Initialisation only (a checkpoint's parameters replace it): the option embedding's orthogonal gain (the
  // encoder's sqrt(2) by default; the authors' code uses 1), and whether the task posteriors q^L, q^T start as
  // copies of the priors (true: the KL terms start at zero) or with heads of their own (the authors' code).
  double option_embed_gain = 1.4142135623730951;
  bool posteriors_from_priors = true;
};

}  // namespace msol::models
