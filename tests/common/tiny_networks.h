// The small networks of the tests' tiny configs (a Taxi MSOL run of 600 frames per task takes about a second).
#pragma once

namespace msol::testing {

inline constexpr const char* kTinyNetworks = R"x(
[model]
hidden = 32
hidden2 = 16
option_embed = 8
features = 32
)x";

}  // namespace msol::testing
