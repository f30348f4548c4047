#pragma once
// The log format (JSON Lines), in one place. Documented in docs/log-format.md; bump kVersion on any change that
// an older reader could misread.
#include "core/gains.h"
#include "core/types.h"

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace encircle::log_format {

constexpr const char* kFormat = "encircle-log";
constexpr int kVersion = 1;

struct Header {
  std::string program;        ///< "encircle 0.1.0"
  std::string created;        ///< UTC, ISO 8601
  nlohmann::json source;      ///< {"kind": "simulator", "scenario": "scenarios/paper.json", "seed": 1}
  nlohmann::json scenario;    ///< the scenario document as read
  Gains gains;
  std::string estimator;
  std::size_t targets = 0;
  double dt = 0.1;
};

nlohmann::json header(const Header& h);
/// One step: the frame's measurements (and truth when known) beside everything the loop computed.
nlohmann::json frame(const Frame& f, const StepResult& r, const std::vector<std::string>& gains_outside_proof);
/// Something that happened between steps: a gain change, a source switch, a note. `detail` is merged in.
nlohmann::json event(std::int64_t k, const std::string& kind, const nlohmann::json& detail);

std::vector<std::string> flag_names(std::uint32_t flags);
nlohmann::json vec(const Vec3& v);

std::string utc_now_iso8601();

}  // namespace encircle::log_format
