#pragma once
// The scenarios, rigs and logs a client can pick (hello's "sources", the list command), read once and again only
// for what changed: each look is a directory listing and a stat per file, a file is parsed again only when its
// size or time changed, and the serialised list is kept. So `list` floods and hellos cost stats, not parses.
#include "sensors/rig.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <functional>
#include <map>
#include <string>

namespace encircle {

class SourceCatalog {
 public:
  struct Folders {
    std::filesystem::path scenarios, rigs, logs;
  };
  /// Adds what only the session knows to a rig's entry (whether a client may start it).
  using RigNote = std::function<void(const Rig& rig, const std::filesystem::path& file, nlohmann::json& entry)>;

  SourceCatalog(Folders folders, RigNote rig_note);

  /// The entries: [{"kind": "scenario"|"rig"|"log", "name": ..., ...}], scenarios, rigs, then logs, each by name.
  /// Looks at the folders again when the last look is older than `kFreshFor`.
  const nlohmann::json& entries();
  /// The same, serialised once per change.
  const std::string& entries_text();
  /// The next call looks at the folders whatever the time (the session just wrote a recording).
  void changed() { looked_at_ = {}; }

  /// The file `name` of `kind` names in its folder, or why a client may not pick it: not a plain name, missing, or a
  /// link that leads out of the folder. `file` is set when `error` is empty.
  struct Pick { std::filesystem::path file; std::string error; };
  Pick resolve(const std::string& kind, const std::string& name) const;

  static constexpr std::chrono::milliseconds kFreshFor{250};

 private:
  struct Cached {
    std::filesystem::file_time_type time;
    std::uintmax_t size = 0;
    nlohmann::json entry;
  };
  void look();
  nlohmann::json read_entry(const std::string& kind, const std::filesystem::path& file) const;

  Folders folders_;
  RigNote rig_note_;
  std::map<std::filesystem::path, Cached> cache_;
  nlohmann::json entries_ = nlohmann::json::array();
  std::string entries_text_ = "[]";
  std::chrono::steady_clock::time_point looked_at_{};
};

/// Whether `file` (after links) lies inside `folder` (after links).
bool inside_folder(const std::filesystem::path& folder, const std::filesystem::path& file);

}  // namespace encircle
