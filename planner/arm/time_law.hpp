#pragma once
// The arm's time law is the shared 1-D trapezoid (planner/common/trapezoid.hpp, thesis
// 4.57-4.61 with the triangle case and synchronized segments); kept as a name for old callers.

#include "planner/common/trapezoid.hpp"

namespace fiore::planner {

using TrapezoidLaw = Trapezoid;

}  // namespace fiore::planner
