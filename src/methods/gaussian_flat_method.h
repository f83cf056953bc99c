// Flat A2C/PPO with continuous actions (methods/gaussian_flat_method.cpp): the method for the registry, and the
// Gaussian actor-critic of a checkpoint for inspection (msol watch).
#pragma once

#include <memory>
#include <string>

#include "models/gaussian_policy.h"
#include "train/registry.h"

namespace msol::train {

// The actor-critic's form for a run's model.* and normalize.* keys.
models::GaussianActorCriticShape gaussian_flat_shape(const RunConfig& rc, int obs_dim, int action_dim, int tasks);

// `flat` on a continuous family.
std::unique_ptr<Method> make_gaussian_flat_method(const MethodContext& ctx);

// The actor-critic a checkpoint of such a run holds, built for the run's config and family (with the test tasks'
// heads if its transfer began). Throws std::runtime_error naming the file when it is not one.
std::shared_ptr<models::GaussianActorCritic> load_gaussian_flat(const RunConfig& rc, const envs::TaskFamily& family,
                                                                const std::string& checkpoint);

}  // namespace msol::train
