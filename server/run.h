#pragma once
// One run of the live session, whatever feeds it: a simulation or a rig (live_run.h), a recomputation on a log's
// measurements (recorded_input_run.h), or a replay of a log (replay_run.h). The session asks the same of each,
// and each answers for its kind. Session thread only.
#include "core/types.h"
#include "replay/log_format.h"
#include "sensors/range_source.h"
#include "server/protocol.h"
#include "server/step_history.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace encircle {

/// How the person wants the session to move: play or pause, and how fast. Kept by the session across runs.
struct Pace {
  bool playing = true;
  double speed = 1.0;  ///< times real time; 0 = as fast as possible
};

class Run {
 public:
  using Clock = std::chrono::steady_clock;
  /// Told of every step a run computes, before its commands go out (the recording, the session's count).
  using StepObserver = std::function<void(const Frame&, const StepResult&)>;

  virtual ~Run() = default;
  Run(const Run&) = delete;
  Run& operator=(const Run&) = delete;

  /// "live", "recorded_input" or "replay".
  virtual const char* mode() const = 0;
  /// The source's file name (a scenario or rig without .json, a log with it).
  const std::string& name() const { return name_; }
  /// hello's and events' "source" object.
  const nlohmann::json& source() const { return source_json_; }
  double dt() const { return dt_; }
  /// Steps (live, recorded input) or frames (replay); -1: no end.
  std::int64_t length() const { return length_; }
  const Gains& gains() const { return gains_; }
  const std::vector<std::string>& gains_outside_proof() const { return outside_proof_; }
  bool finished() const { return finished_; }

  /// The step on screen; has_step() is false until there is one (a live rig waiting for its step 0).
  virtual bool has_step() const { return true; }
  const Frame& frame() const { return frame_; }
  const StepResult& result() const { return result_; }

  /// Shows the first step: computes step 0 (a live rig once every body has been heard from), or the first frame.
  virtual void begin(Pace& pace) = 0;

  /// One turn of the session loop at `now`: the steps that are due, or the recorded frame of this moment. Returns
  /// whether what is on screen changed (a state is due). Whatever its source throws goes up: the session then stops
  /// this run and goes on.
  virtual bool advance(Clock::time_point now, Pace& pace) = 0;
  /// When the next turn is due at the latest; `display` is when the next state goes out.
  virtual Clock::time_point wake_at(Clock::time_point now, const Pace& pace, Clock::time_point display) const = 0;

  struct Control {
    std::string refusal;                  ///< why the action was not carried out; empty when it was
    bool restart = false;                 ///< reset: the session replaces this run with restart()
    std::optional<std::size_t> position;  ///< replay: the frame on screen, for the ack
    std::optional<double> speed;          ///< computed runs, speed: the new speed, for the ack
  };
  static Control refuse(std::string reason) {
    Control c;
    c.refusal = std::move(reason);
    return c;
  }
  /// play, pause, step, reset, speed, seek, loop (record is the session's).
  virtual Control control(const protocol::Command& c, Pace& pace) = 0;
  /// Why this run takes no new gains (a replay shows the recorded ones); empty when it does.
  virtual std::string gains_refusal() const { return ""; }
  /// New gains from the next step on (validated by the caller).
  virtual void set_gains(const Gains& gains);
  /// A new run of the same source from step 0 with `gains` (a reset); a rig keeps its sockets and cameras. Throws
  /// what opening the source throws.
  virtual std::unique_ptr<Run> restart(const Gains& gains, StepObserver observer) = 0;
  /// Whether `serve --repeat` starts this run again when it ends (simulations only).
  virtual bool repeats() const { return false; }
  /// The run reached its end and is not repeated: a computed run pauses the session (its clock has nothing left
  /// to show); a replay's clock has stopped by itself.
  virtual void end(Pace&) {}

  /// The plotted series of steps `from` to `to` (inclusive), appended to `out` in order: at most `max_rows` rows,
  /// and no longer than until `deadline` (a replay reads them from its log). Returns the step to go on from, or
  /// nothing when the range is done.
  virtual std::optional<std::int64_t> history(std::int64_t from, std::int64_t to, std::size_t max_rows, Clock::time_point deadline,
                               std::vector<StepRow>& out) const = 0;
  /// For a state: the rows of the steps after `after_k` up to the one on screen, at most the newest `max_rows`. A
  /// replay gives the frame on screen only (its page has the whole log from history).
  virtual void rows_since(std::int64_t after_k, std::size_t max_rows, std::vector<StepRow>& out) const = 0;

  /// The header of a recording of this run; none for a replay, which is a recording already.
  virtual std::optional<log_format::Header> recording_header() const = 0;
  /// The play state as clients see it.
  virtual protocol::PlayView play(const Pace& pace, bool recording) const = 0;
  /// Fills what only this kind has of a state (the replay bar, a rig's counts, faults, the recorded values).
  virtual void describe(protocol::StateView& v) const = 0;
  /// A warning about the source to tell people as the run begins (a log cut off mid-line); empty: none.
  virtual std::string warning() const { return ""; }
  /// A camera rig's newest images (sensors/range_source.h); others have none.
  virtual void newest_images(std::vector<CameraImage>&) {}
  /// What came up since the last call that people should hear of, by step (a recorded frame that does not decode).
  std::vector<std::pair<std::int64_t, std::string>> take_warnings() { return std::exchange(warnings_, {}); }

 protected:
  Run() = default;
  void set_outside_proof(const Gains& g);

  std::string name_;
  nlohmann::json source_json_;
  double dt_ = 0.1;
  std::int64_t length_ = -1;
  Gains gains_;
  std::vector<std::string> outside_proof_;
  bool finished_ = false;
  Frame frame_;
  StepResult result_;
  std::vector<std::pair<std::int64_t, std::string>> warnings_;
};

}  // namespace encircle
