// Placeholder core test until the model lands.
#include <gtest/gtest.h>
TEST(Core, Builds) { SUCCEED(); }
