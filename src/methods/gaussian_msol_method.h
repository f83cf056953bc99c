// MSOL and Distral with continuous actions (methods/gaussian_msol_method.cpp): the method for the registry, and the
// Gaussian option policy of a checkpoint for inspection (msol render-options).
#pragma once

#include <memory>
#include <string>

#include "models/gaussian_options.h"
#include "train/registry.h"

namespace msol::train {

// `msol` (hierarchical) or `distral` on a continuous family.
std::unique_ptr<Method> make_gaussian_msol_method(const MethodContext& ctx, bool hierarchical);

// The policy a checkpoint of such a run holds, built for the run's config and family (split and tied as its
// transfer made it). Throws std::runtime_error naming the file when it is not one.
std::shared_ptr<models::GaussianOptionPolicy> load_gaussian_options(const RunConfig& rc, const envs::TaskFamily& family,
                                                                    const std::string& checkpoint);

}  // namespace msol::train
