#pragma once
// Gains as JSON, in one place for scenario files, rig files, logs and the wire protocol: {name: value} by the
// names of core/gains.h, every gain read strictly (unknown names, wrong types and non-integers are errors naming
// the JSON path) and written whole.
#include "core/gains.h"

#include <nlohmann/json.hpp>

#include <string>

namespace encircle {

/// Gains from a JSON object of {name: value} on top of `base`; throws json_read::Error with the path.
Gains parse_gains(const nlohmann::json& j, const std::string& path, Gains base);
/// Every gain, by name; choices as their names.
nlohmann::json gains_to_json(const Gains& g);

}  // namespace encircle
