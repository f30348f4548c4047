#pragma once
// The log format (JSON Lines), in one place: writing and reading. Documented in docs/log-format.md; bump
// kVersion on any change that an older reader could misread.
#include "core/encirclement_loop.h"
#include "core/gains.h"
#include "core/types.h"
#include "sensors/rig.h"
#include "sensors/scenario.h"

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace encircle::log_format {

constexpr const char* kFormat = "encircle-log";
constexpr int kVersion = 1;

/// Lines are written with "type" first and, on frames and events, "k" second, so that an index can be built
/// from each line's first bytes without parsing it.
using Line = nlohmann::ordered_json;

struct Header {
  std::string program;        ///< "encircle 0.1.0"
  std::string created;        ///< UTC, ISO 8601
  nlohmann::json source;      ///< {"kind": "simulator", "scenario": "scenarios/paper.json", "seed": 1}
  nlohmann::json scenario;    ///< the scenario document as read (null when the source was not a scenario)
  Gains gains;
  std::size_t targets = 0;
  double dt = 0.1;
  LoopSetup setup;            ///< C_hat(0) and gamma: what a loop needs to recompute the run
};

/// One recorded step.
struct Record {
  Frame frame;
  StepResult result;
  std::vector<std::string> gains_outside_proof;
};

Line header(const Header& h);
/// The header of a simulated run of `s` with `seed`; `scenario_path` is how the person named the file.
Header simulation_header(const Scenario& s, std::uint64_t seed, const std::string& scenario_path);
/// The header of a run on a rig (sensors/rig.h): gamma_j = 1/M, the rig document in place of a scenario.
Header rig_header(const Rig& rig, const std::string& rig_path);
/// The header of a recomputation on the measurements of a log with header `recorded` (read from `log_path`): the
/// recorded targets, dt and setup; the gains are the caller's.
Header recorded_input_header(const Header& recorded, const std::string& log_path);
/// One step: the frame's measurements (and truth when known) beside everything the loop computed.
Line frame(const Frame& f, const StepResult& r, const std::vector<std::string>& gains_outside_proof);
/// Something that happened between steps: a gain change, a source switch, a note. `detail` is merged in.
Line event(std::int64_t k, const std::string& kind, const nlohmann::json& detail);

/// Reading; both throw json_read::Error with the JSON path of the problem. `targets` is the header's M.
Header parse_header(const nlohmann::json& j);
void parse_frame(const nlohmann::json& j, std::size_t targets, Record& out);

std::vector<std::string> flag_names(std::uint32_t flags);
std::uint32_t flag_bits(const std::vector<std::string>& names);  ///< unknown names are ignored
nlohmann::json vec(const Vec3& v);

std::string utc_now_iso8601();

}  // namespace encircle::log_format
