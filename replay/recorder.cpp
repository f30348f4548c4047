#include "replay/recorder.h"

#include <algorithm>
#include <cstdio>
#include <cstring>

namespace encircle {

Recorder::Recorder(Options options)
    : options_(std::move(options)),
      tokens_(std::max(1.0, options_.files_per_minute)),
      tokens_at_(std::chrono::steady_clock::now()) {}

std::string Recorder::start(const std::string& source_name, const log_format::Header& header, RunLog::Format format) {
  if (writer_.is_open()) return "";
  reason_ = refuse_new_file(measure_folder(options_.dir), options_.quota, 0, options_.folder);
  if (!reason_.empty()) return reason_;
  // New files at most files_per_minute a minute: a client that resets a recorded run at full speed, or
  // --record --repeat at --speed 0, cannot fill the folder with files.
  const auto now = std::chrono::steady_clock::now();
  tokens_ = std::min(std::max(1.0, options_.files_per_minute),
                     tokens_ + options_.files_per_minute / 60.0 * std::chrono::duration<double>(now - tokens_at_).count());
  tokens_at_ = now;
  if (tokens_ < 1.0) {
    char text[160];
    std::snprintf(text, sizeof text, "at most %g new recordings a minute (serve --recordings-per-minute); this run is not recorded",
                  options_.files_per_minute);
    return reason_ = text;
  }
  std::error_code ec;
  std::filesystem::create_directories(options_.dir, ec);
  std::string stamp = log_format::utc_now_iso8601();
  std::replace(stamp.begin(), stamp.end(), ':', '-');
  std::string base = source_name;
  for (const char* ext : {".jsonl", ".mcap"})
    if (base.size() > std::strlen(ext) && base.ends_with(ext)) base.resize(base.size() - std::strlen(ext));
  bool opened = false;
  for (int n = 0; n < 1000 && !opened; ++n) {  // a new recording never overwrites an old one
    opened = writer_.open(options_.dir / (base + "-" + stamp + (n ? "-" + std::to_string(n) : "") + RunLog::extension(format)),
                          header);
    if (!opened && writer_.error().find("File exists") == std::string::npos) break;
  }
  if (!opened) {
    reason_ = writer_.error();
    writer_.close();
    return reason_;
  }
  tokens_ -= 1.0;
  usage_ = measure_folder(options_.dir);
  return "";
}

bool Recorder::stop(std::string reason) {
  writer_.close();
  reason_ = std::move(reason);
  return false;
}

bool Recorder::frame(const Frame& f, const StepResult& r, const std::vector<std::string>& gains_outside_proof) {
  if (!writer_.is_open()) return false;
  if (!writer_.frame(f, r, gains_outside_proof)) return stop(writer_.error());
  // At --speed 0 a run writes 100 MB a second: the quota is looked at every frame once it is near.
  if (usage_.bytes + writer_.bytes() > options_.quota.max_bytes) return check();
  return true;
}

bool Recorder::event(std::int64_t k, const std::string& kind, const nlohmann::json& body) {
  if (!writer_.is_open()) return false;
  if (!writer_.event(k, kind, body)) return stop(writer_.error());
  return true;
}

bool Recorder::check() {
  if (!writer_.is_open()) return false;
  if (!writer_.flush()) return stop(writer_.error());
  const std::string full = refuse_growth(usage_, options_.quota, writer_.bytes(), free_space(options_.dir), options_.folder);
  if (!full.empty()) return stop("recording stopped after " + std::to_string(writer_.lines()) + " lines: " + full);
  return true;
}

void Recorder::close() { writer_.close(); }

}  // namespace encircle
