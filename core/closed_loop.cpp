#include "core/closed_loop.h"

namespace encircle {

ClosedLoop::ClosedLoop(const Gains& gains, const LoopSetup& setup, std::int64_t settle_step) : loop_(gains, setup) {
  statistics_.settle_step = settle_step;
}

}  // namespace encircle
