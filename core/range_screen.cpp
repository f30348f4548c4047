#include "core/range_screen.h"

#include <cmath>

namespace encircle {

std::uint32_t RangeScreen::screen(const Frame& f, std::vector<std::uint8_t>& usable) {
  const std::size_t n = f.ranges.size(), m = n / 2;
  if (tracks_.size() != n) tracks_.assign(n, Track{});
  usable.resize(n);  // every entry is written below
  const int frozen_after = g_.frozen_range_steps;
  const double jump_limit = g_.range_jump_limit;
  const double* ranges = f.ranges.data();
  const std::uint8_t* valid = f.range_valid.data();
  std::uint32_t flags = 0;
  for (int i = 0; i < 2; ++i) {
    // w_i(k-1) (7): how far agent i moved since the last frame. A bit-identical range is only suspicious
    // when the agent moved.
    const double moved = f.displacements[i].allFinite() ? f.displacements[i].norm() : 0.0;
    for (std::size_t j = 0; j < m; ++j) {
      const std::size_t idx = i * m + j;
      Track& t = tracks_[idx];
      const double l = ranges[idx];
      if (!(valid[idx] != 0 && l >= 0.0 && l <= kMaxMetres)) {  // Frame::range_ok
        usable[idx] = 0;
        t.travel += moved;
        ++t.steps_since;
        continue;
      }
      bool ok = true;
      if (frozen_after > 0) {
        if (l == t.last && moved > 1e-6) ++t.repeats;
        else if (l != t.last) t.repeats = 0;
        t.last = l;
        if (t.repeats >= frozen_after) {
          ok = false;
          flags |= kRangeFrozen;
        }
      }
      if (ok && jump_limit > 0.0 && t.has_accepted) {
        // |l(k) - l(k-n)| <= (agent's travel) + n * (a target's largest plausible step): triangle inequality.
        const int steps = t.steps_since + 1;
        const double allowed = t.travel + moved + steps * jump_limit;
        if (std::fabs(l - t.accepted) > allowed) {
          // A value that agrees with the rejected one before it is a real jump (a target that moved fast or a
          // re-acquired sensor), not an outlier: accept it so that the screen never locks a range out.
          const bool confirmed = t.has_candidate && std::fabs(l - t.candidate) <= moved + jump_limit;
          if (!confirmed) {
            ok = false;
            flags |= kRangeJump;
            t.candidate = l;
            t.has_candidate = true;
          }
        }
      }
      usable[idx] = ok ? 1 : 0;
      if (ok) {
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
