#pragma once
#include <string>
#include <vector>

namespace encircle {

/// `encircle stand-in`: a simulated world on the far side of UDP, standing in for a motion-capture system and
/// the drones' flight stack, so that a pose-stream rig can be run closed loop without hardware.
int stand_in_command(const std::vector<std::string>& args);

}  // namespace encircle
