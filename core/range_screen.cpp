#include "core/range_screen.h"

#include <cmath>

namespace encircle {

std::uint32_t RangeScreen::screen(const Frame& f, std::vector<std::uint8_t>& usable) {
  const std::size_t m = f.target_count();
  if (tracks_.size() != f.ranges.size()) tracks_.assign(f.ranges.size(), Track{});
  usable.assign(f.ranges.size(), 0);
  std::uint32_t flags = 0;
  for (int i = 0; i < 2; ++i) {
    // w_i(k-1) (7): how far agent i moved since the last frame. A bit-identical range is only suspicious
    // when the agent moved.
    const double moved = f.displacements[i].allFinite() ? f.displacements[i].norm() : 0.0;
    for (std::size_t j = 0; j < m; ++j) {
      const std::size_t idx = i * m + j;
      Track& t = tracks_[idx];
      if (!f.range_ok(i, j)) {
        t.travel += moved;
        ++t.steps_since;
        continue;
      }
      const double l = f.ranges[idx];
      bool ok = true;
      if (g_.frozen_range_steps > 0) {
        if (l == t.last && moved > 1e-6) ++t.repeats;
        else if (l != t.last) t.repeats = 0;
        t.last = l;
        if (t.repeats >= g_.frozen_range_steps) {
          ok = false;
          flags |= kRangeFrozen;
        }
      }
      if (ok && g_.range_jump_limit > 0.0 && t.has_accepted) {
        // |l(k) - l(k-n)| <= (agent's travel) + n * (a target's largest plausible step): triangle inequality.
        const int n = t.steps_since + 1;
        const double allowed = t.travel + moved + n * g_.range_jump_limit;
        if (std::fabs(l - t.accepted) > allowed) {
          // A value that agrees with the rejected one before it is a real jump (a target that moved fast or a
          // re-acquired sensor), not an outlier: accept it so that the screen never locks a range out.
          const bool confirmed = t.has_candidate && std::fabs(l - t.candidate) <= moved + g_.range_jump_limit;
          if (!confirmed) {
            ok = false;
            flags |= kRangeJump;
            t.candidate = l;
            t.has_candidate = true;
          }
        }
      }
      if (ok) {
        usable[idx] = 1;
        t.accepted = l;
        t.has_accepted = true;
        t.steps_since = 0;
        t.travel = 0.0;
        t.has_candidate = false;
      } else {
        t.travel += moved;
        ++t.steps_since;
      }
    }
  }
  return flags;
}

}  // namespace encircle
