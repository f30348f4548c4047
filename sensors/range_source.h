#pragma once
// What the loop reads from: a Frame per step, and (for closed-loop sources) the commands it computed.
#include "core/closed_loop.h"
#include "core/types.h"

#include <nlohmann/json.hpp>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace encircle {

/// A camera's newest image, JPEG, for people to look at (the loop ranges the raw image, never this one).
struct CameraImage {
  int agent = 0;     ///< 0 or 1
  double t = 0;      ///< the step's time [s]
  std::string jpeg;
};

/// frame(): measurements (and truth, if known) at the current step. apply(): advances one step; closed-loop
/// sources move the agents by the commands, open-loop ones ignore them (core/closed_loop.h).
class RangeSource : public LoopPort {
 public:
  /// Live sources: false while the current step's measurements are still on their way (the session waits, up
  /// to the source's own timeout). Simulated and recorded sources are always ready.
  virtual bool ready() const { return true; }
  /// Live sources: false until there is a step 0 to compute (a pose from every body). Unlike a late step, which
  /// goes ahead with missing ranges after the source's timeout, step 0 is waited for however long it takes.
  virtual bool started() const { return true; }
  /// Steps this source can give; -1 when it has no end.
  virtual std::int64_t length() const { return -1; }
  /// Counts and warnings a person should see while it runs (received, malformed, stalled ...); null: none.
  virtual nlohmann::json status() const { return nullptr; }
  /// A one-line description for people ("simulator: scenarios/paper.json, seed 1").
  virtual std::string describe() const = 0;
  /// Camera sources: each camera's image of the current step, JPEG-encoded, unless it was given already. An
  /// encoding per image: the caller asks only while someone watches, and at most a few times a second.
  virtual void newest_images(std::vector<CameraImage>&) {}
};

}  // namespace encircle
