// ParameterStamp, the key of the models' caches: it holds exactly while the tensors are the same ones, unchanged.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "models/parameter_stamp.h"

namespace msol {
namespace {

TEST(ParameterStamp, HoldsUntilAnInPlaceChangeAStorageSwapOrAnotherTensor) {
  torch::Tensor a = torch::randn({4, 3}), b = torch::randn({5});
  models::ParameterStamp stamp;
  EXPECT_FALSE(stamp.holds({a, b}));  // nothing taken yet
  stamp.take({a, b});
  EXPECT_TRUE(stamp.holds({a, b}));
  EXPECT_FALSE(stamp.holds({a}));      // another list
  EXPECT_FALSE(stamp.holds({b, a}));   // another order
  EXPECT_FALSE(stamp.holds({a.clone(), b}));  // equal values, another tensor
  {
    torch::NoGradGuard g;
    b.add_(1.0);  // an optimiser step's kind of change
  }
  EXPECT_FALSE(stamp.holds({a, b}));
  stamp.take({a, b});
  EXPECT_TRUE(stamp.holds({a, b}));
  a.set_(torch::randn({4, 3}));  // a checkpoint load may swap the storage
  EXPECT_FALSE(stamp.holds({a, b}));
  stamp.take({a, b});
  EXPECT_TRUE(stamp.holds({a, b}));
  const torch::Tensor undefined;
  EXPECT_FALSE(stamp.holds({a, undefined}));
}

}  // namespace
}  // namespace msol
