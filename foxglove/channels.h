#pragma once
// What encircle publishes to the robotics tools (Foxglove, Lichtblick, PlotJuggler): the topics, their JSON
// schemas and the JSON of each message, built from the loop's plain structs. One place for both a recorded MCAP
// file (mcap/, `encircle export --mcap`) and, later, the live Foxglove WebSocket channels. docs/foxglove.md lists
// every field.
#include "core/types.h"

#include <nlohmann/json.hpp>

#include <string>
#include <string_view>
#include <vector>

namespace encircle::foxglove {

/// One topic: its name, the schema's name and its JSON Schema text (encoding "jsonschema"; messages "json").
struct Topic {
  const char* name;
  const char* schema_name;
  std::string schema;
};

/// `/state` (encircle.State), `/scene` (foxglove.SceneUpdate), `/agents` and `/targets` (foxglove.PosesInFrame),
/// `/events` (encircle.Event), and each agent's camera, `/agent1/image` and `/agent2/image`
/// (foxglove.CompressedImage, camera rigs only), in that order.
const std::vector<Topic>& topics();
enum TopicIndex { kState = 0, kScene = 1, kAgents = 2, kTargets = 3, kEvents = 4, kImage1 = 5, kImage2 = 6 };
/// The topics a recorded run has (MCAP logs): all but the camera images.
constexpr std::size_t kRecordedTopics = kEvents + 1;

/// What a scene needs beyond one step: the clearance b the targets' discs are drawn with.
struct SceneStyle {
  double b = 0.8;
  std::size_t circle_points = 64;  ///< points of the closed line r(k) around C_hat(k)
};

/// The numbers of one step, for plots (`/state.as_error_norm` against the run's time). Each message is its
/// JSON text.
std::string state(const Frame& f, const StepResult& r, const std::vector<std::string>& flag_names);
/// The 3-D scene of one step: agents, targets (truth when known) with their discs of radius b, the true and the
/// estimated centre, the circle of radius r(k), each agent's point on it. Entities in frame "world".
std::string scene(const Frame& f, const StepResult& r, const SceneStyle& style);
/// The agents' positions (truth when known), and the targets' (truth only; an empty list without).
std::string agent_poses(const Frame& f);
std::string target_poses(const Frame& f);
/// A camera's image (JPEG bytes) of agent `agent` (0 or 1) at time t, frame "agent1_camera" or "agent2_camera".
std::string compressed_image(double t, int agent, std::string_view jpeg);
/// Something that happened between steps (a log's event line): its kind, step and detail.
nlohmann::json event(std::int64_t k, double t, const std::string& kind, const nlohmann::json& detail);

/// Seconds as the tools' time in nanoseconds (MCAP log time, Foxglove stamps; negative times and NaN clamp to 0).
std::uint64_t nanoseconds(double seconds);

}  // namespace encircle::foxglove
