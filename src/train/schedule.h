// Linear schedules over a phase's updates (paper appendix B.2: beta rises, lambda_H falls).
#pragma once

#include <algorithm>
#include <cstdint>

namespace msol::train {

struct LinearSchedule {
  double start = 0.0, end = 0.0;
  int64_t updates = 1;  // the value reaches `end` at update updates-1
  double at(int64_t update) const {
    if (updates <= 1) return end;
    const double f = std::clamp(double(update) / double(updates - 1), 0.0, 1.0);
    return start + (end - start) * f;
  }
};

}  // namespace msol::train
