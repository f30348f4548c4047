#pragma once
// Screening of ranges before they reach the estimator (beyond the paper, docs/decisions.md): a sensor that
// freezes (repeats one value bit for bit while its agent moves) or jumps (changes by more than the agent's own
// motion and a target's plausible motion allow) is flagged, and its range counts as missing for that step.
#include "core/gains.h"
#include "core/types.h"

#include <cstdint>
#include <vector>

namespace encircle {

class RangeScreen {
 public:
  explicit RangeScreen(const Gains& g) : g_(g) {}
  void set_gains(const Gains& g) { g_ = g; }

  /// Marks in `usable` (resized to the frame's ranges) the ranges that passed; returns kRangeFrozen and
  /// kRangeJump bits for what was caught. Ranges that are not range_ok() are neither usable nor judged.
  std::uint32_t screen(const Frame& f, std::vector<std::uint8_t>& usable);

 private:
  struct Track {
    double last = 0.0;        ///< last value seen (frozen test)
    int repeats = 0;          ///< consecutive steps with exactly `last` while the agent moved
    double accepted = 0.0;    ///< last value that passed (jump test)
    bool has_accepted = false;
    int steps_since = 0;      ///< steps since `accepted`
    double travel = 0.0;      ///< the agent's displacement length summed since `accepted`
    double candidate = 0.0;   ///< a rejected jump: if the next value agrees with it, the jump was real
    bool has_candidate = false;
  };
  Gains g_;
  std::vector<Track> tracks_;
};

}  // namespace encircle
