#include "server/source_catalog.h"

#include "json/json_read.h"
#include "sensors/scenario.h"
#include "server/http_policy.h"

#include <algorithm>
#include <vector>

namespace encircle {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

const char* folder_label(const std::string& kind) {
  return kind == "scenario" ? "the scenarios folder" : kind == "rig" ? "the rigs folder" : "the logs folder";
}

}  // namespace

bool inside_folder(const fs::path& folder, const fs::path& file) {
  std::error_code ec;
  const auto root = fs::canonical(folder, ec);
  if (ec) return false;
  const auto real = fs::canonical(file, ec);
  if (ec) return false;
  const auto rel = real.lexically_relative(root);
  return !rel.empty() && *rel.begin() != ".." && rel.is_relative();
}

SourceCatalog::SourceCatalog(Folders folders, RigNote rig_note)
    : folders_(std::move(folders)), rig_note_(std::move(rig_note)) {}

const json& SourceCatalog::entries() {
  if (std::chrono::steady_clock::now() - looked_at_ >= kFreshFor) look();
  return entries_;
}

const std::string& SourceCatalog::entries_text() {
  entries();
  return entries_text_;
}

json SourceCatalog::read_entry(const std::string& kind, const fs::path& p) const {
  if (kind == "log") {
    // Logs are listed by name and size only: indexing a large log takes a moment, so it waits until picked.
    std::error_code ec;
    json entry = {{"kind", "log"}, {"name", p.filename().string()}, {"bytes", fs::file_size(p, ec)}};
    if (!inside_folder(folders_.logs, p)) entry["error"] = "a link to a file outside the logs folder";
    return entry;
  }
  json entry = {{"kind", kind}, {"name", p.stem().string()}};
  if (!inside_folder(kind == "scenario" ? folders_.scenarios : folders_.rigs, p)) {
    entry["error"] = std::string("a link to a file outside ") + folder_label(kind);
    return entry;
  }
  try {
    if (kind == "scenario") {
      const Scenario s = load_scenario(p);
      entry["description"] = s.description;
      entry["targets"] = s.targets.size();
    } else {
      const Rig r = load_rig(p);
      entry["description"] = r.description;
      entry["targets"] = r.target_bodies.size();
      entry["type"] = r.type == Rig::Type::camera ? "camera" : "pose_stream";
      if (rig_note_) rig_note_(r, p, entry);
    }
  } catch (const json_read::Error& e) {
    entry["error"] = e.what();
  }
  return entry;
}

void SourceCatalog::look() {
  looked_at_ = std::chrono::steady_clock::now();
  json out = json::array();
  std::map<fs::path, Cached> next;
  auto scan = [&](const std::string& kind, const fs::path& dir) {
    std::vector<fs::path> files;
    std::error_code ec;
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
      const std::string name = it->path().filename().string();
      const bool wanted = kind == "log" ? http_policy::is_log_file_name(name)
                                        : it->path().extension() == ".json" && http_policy::is_plain_file_name(name);
      if (wanted && it->is_regular_file(ec)) files.push_back(it->path());
    }
    std::sort(files.begin(), files.end());
    for (const auto& p : files) {
      Cached c;
      c.time = fs::last_write_time(p, ec);
      c.size = fs::file_size(p, ec);
      const auto old = cache_.find(p);
      if (old != cache_.end() && old->second.time == c.time && old->second.size == c.size) {
        c.entry = std::move(old->second.entry);
      } else {
        c.entry = read_entry(kind, p);
      }
      out.push_back(c.entry);
      next.emplace(p, std::move(c));
    }
  };
  scan("scenario", folders_.scenarios);
  scan("rig", folders_.rigs);
  scan("log", folders_.logs);
  cache_ = std::move(next);
  if (out != entries_) {
    entries_ = std::move(out);
    entries_text_ = entries_.dump(-1, ' ', false, json::error_handler_t::replace);
  }
}

SourceCatalog::Pick SourceCatalog::resolve(const std::string& kind, const std::string& name) const {
  const bool named_json = kind == "scenario" || kind == "rig";
  const auto& dir = kind == "scenario" ? folders_.scenarios : kind == "rig" ? folders_.rigs : folders_.logs;
  if (!http_policy::is_plain_file_name(name))
    return {{}, "a " + kind + " source needs \"name\": a file name in " + folder_label(kind) +
                    (named_json ? " without .json" : "")};
  const fs::path file = dir / (named_json ? name + ".json" : name);
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) return {{}, "no " + kind + " \"" + name + "\" in " + folder_label(kind)};
  if (!inside_folder(dir, file))
    return {{}, name + " is a link to a file outside " + std::string(folder_label(kind)) + "; it is not served"};
  return {file, ""};
}

}  // namespace encircle
