#include "replay/log_reader.h"

#include "json/json_read.h"
#include "replay/mcap_log.h"
#include "sensors/scenario.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace encircle {

using nlohmann::json;

namespace {

bool starts_with(std::string_view s, std::string_view prefix) { return s.substr(0, prefix.size()) == prefix; }

/// The integer right after `prefix`, as the writer puts it; false when the line is not of that form.
bool step_after(std::string_view line, std::string_view prefix, std::int64_t& k) {
  if (!starts_with(line, prefix)) return false;
  const char* p = line.data() + prefix.size();
  const char* end = line.data() + line.size();
  bool negative = false;
  if (p < end && *p == '-') { negative = true; ++p; }
  if (p == end || *p < '0' || *p > '9') return false;
  std::int64_t v = 0;
  for (; p < end && *p >= '0' && *p <= '9'; ++p) {
    if (v > (std::numeric_limits<std::int64_t>::max() - 9) / 10) return false;
    v = v * 10 + (*p - '0');
  }
  if (p == end || (*p != ',' && *p != '}')) return false;
  k = negative ? -v : v;
  return true;
}

}  // namespace

std::string LogReader::where(std::size_t line) const {
  // An MCAP log's lines are the messages of its /log channel, counted from 1 as a file's lines are.
  return path_.string() + (mcap_ ? ": /log line " : ":") + std::to_string(line);
}

void LogReader::index_line(std::string_view text, std::uint64_t start, std::size_t line) {
  if (!text.empty() && text.back() == '\r') text.remove_suffix(1);  // CRLF line ends (a log edited on Windows)
  if (text.size() > (line == 1 ? kMaxHeaderBytes : kMaxLineBytes))
    throw LogError(where(line) + ": line of " + std::to_string(text.size()) + " bytes; a log's " +
                   (line == 1 ? "header is at most 4 MiB" : "lines are at most 1 MiB (a frame of 1000 targets is ~100 kB)"));
  std::int64_t k = 0;
  if (line == 1) {
    json j = json::parse(text, nullptr, false);
    if (j.is_discarded() || !j.is_object())
      throw LogError(where(1) + ": not an encircle log (the first line is not a JSON header)");
    try {
      header_ = log_format::parse_header(j);
    } catch (const json_read::Error& e) {
      throw LogError(where(1) + ": " + e.what());
    }
    header_json_ = std::move(j);
    header_text_ = std::string(text);
    return;
  }
  if (text.empty()) return;
  if (step_after(text, R"({"type":"frame","k":)", k)) {
    if (text.back() != '}') throw LogError(where(line) + ": malformed line (a frame that does not end with '}')");
    if (!frames_.empty() && k <= frames_.back().k)
      throw LogError(where(line) + ": step " + std::to_string(k) + " after step " + std::to_string(frames_.back().k) +
                     ": frames must be in increasing order");
    frames_.push_back({start, static_cast<std::uint32_t>(text.size()), line, k});
    return;
  }
  // Anything else is parsed in full: events (few), and lines written by hand in another key order.
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw LogError(where(line) + ": malformed line (not a JSON object)");
  const std::string type = j.contains("type") && j["type"].is_string() ? j["type"].get<std::string>() : "";
  if (type == "event") {
    if (events_.size() >= kMaxEvents)
      throw LogError(where(line) + ": more than " + std::to_string(kMaxEvents) + " events; a log holds at most that many");
    const std::int64_t event_k = j.contains("k") && j["k"].is_number_integer() ? j["k"].get<std::int64_t>() : 0;
    events_.push_back({event_k, line});
    event_lines_.push_back({start, static_cast<std::uint32_t>(text.size()), line, event_k});
    if (j.value("event", json()) == "gains" && j.contains("gains")) {
      try {
        // Each change on the gains in force before it, read once here instead of once per frame shown; kept in
        // step order (events come in order; one that does not is put in its place).
        const auto at = std::upper_bound(gains_changes_.begin(), gains_changes_.end(), event_k,
                                         [](std::int64_t v, const auto& change) { return v < change.first; });
        const Gains before = at == gains_changes_.begin() ? header_.gains : std::prev(at)->second;
        gains_changes_.insert(at, {event_k, parse_gains(j["gains"], "gains", before)});
      } catch (const json_read::Error&) {
        // A gains event this program cannot read keeps the gains before it.
      }
    }
  } else if (type == "frame") {
    if (!j.contains("k") || !j["k"].is_number_integer()) throw LogError(where(line) + ": a frame without an integer \"k\"");
    k = j["k"].get<std::int64_t>();
    if (!frames_.empty() && k <= frames_.back().k)
      throw LogError(where(line) + ": frames must be in increasing order of k");
    frames_.push_back({start, static_cast<std::uint32_t>(text.size()), line, k});
  } else {
    throw LogError(where(line) + ": unknown line type \"" + type + "\" (expected frame or event)");
  }
}

LogReader::LogReader(const std::filesystem::path& file) : path_(file) {
  fd_ = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw LogError(path_.string() + ": cannot open (" + std::strerror(errno) + ")");
  struct stat st{};
  if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd_);
    throw LogError(path_.string() + ": not a regular file");
  }
  try {
    char magic[8] = {};
    if (::pread(fd_, magic, sizeof magic, 0) == static_cast<ssize_t>(sizeof magic) &&
        mcap::Reader::is_mcap(std::string_view(magic, sizeof magic))) {
      ::close(fd_);
      fd_ = -1;
      index_mcap();
      return;
    }
    // One pass over the file in large blocks: find every line, classify it by its first bytes.
    std::vector<char> block(4u << 20);
    std::string carry;  // a line split across blocks
    std::uint64_t offset = 0, line_start = 0;
    std::size_t line = 0;
    for (;;) {
      const ssize_t n = ::pread(fd_, block.data(), block.size(), static_cast<off_t>(offset));
      if (n < 0) throw LogError(path_.string() + ": read failed (" + std::strerror(errno) + ")");
      if (n == 0) break;
      std::size_t pos = 0;
      const std::size_t size = static_cast<std::size_t>(n);
      while (pos < size) {
        const void* nl = std::memchr(block.data() + pos, '\n', size - pos);
        if (!nl) {
          carry.append(block.data() + pos, size - pos);
          if (carry.size() > (line == 0 ? kMaxHeaderBytes : kMaxLineBytes) + 1)  // decided before the line is held whole
            throw LogError(where(line + 1) + ": line of more than " + std::to_string(carry.size() - 1) + " bytes; a log's " +
                           (line == 0 ? "header is at most 4 MiB" : "lines are at most 1 MiB"));
          break;
        }
        const std::size_t end = static_cast<const char*>(nl) - block.data();
        if (carry.empty()) {
          index_line(std::string_view(block.data() + pos, end - pos), line_start, ++line);
        } else {
          carry.append(block.data() + pos, end - pos);
          index_line(carry, line_start, ++line);
          carry.clear();
        }
        pos = end + 1;
        line_start = offset + pos;
      }
      offset += size;
    }
    if (line == 0 && carry.empty()) throw LogError(path_.string() + ": empty file, not an encircle log");
    if (!carry.empty()) {
      // The last line has no newline: a recording that was cut off. Keep it if it is whole, else report it.
      const bool whole = !json::parse(carry, nullptr, false).is_discarded();
      if (line == 0 || whole) {
        index_line(carry, line_start, ++line);
      } else {
        warning_ = where(line + 1) + ": the last line is truncated (the recording was cut off); it was skipped, the " +
                   std::to_string(frames_.size()) + " frames before it read normally";
      }
    }
    if (frames_.empty()) throw LogError(path_.string() + ": the log has a header but no frames");
  } catch (...) {
    ::close(fd_);
    fd_ = -1;
    throw;
  }
}

void LogReader::index_mcap() {
  try {
    mcap_ = std::make_unique<mcap::Reader>(path_);
    const auto channel = mcap_->channel_id(kLogTopic);
    if (!channel && mcap_->channels().empty() && !mcap_->warning().empty())
      throw LogError(mcap_->warning() + "; nothing of the log was written before it");
    if (!channel)
      throw LogError(path_.string() + ": an MCAP file without encircle's /log channel; encircle replays the MCAP files it "
                                      "records or exports (docs/log-format.md)");
    if (mcap_->channels().at(*channel).message_encoding != "json")
      throw LogError(path_.string() + ": the /log channel's messages are not \"json\"");
    std::size_t line = 0;
    mcap_->for_each([&](const mcap::Reader::Message& m, std::string_view data) {
      if (m.channel != *channel) return;
      mcap_lines_.push_back(m);
      index_line(data, mcap_lines_.size() - 1, ++line);
    }, channel);  // the log's own chunks only
    if (line == 0) throw LogError(path_.string() + ": the /log channel has no header line");
    if (!mcap_->warning().empty())
      warning_ = mcap_->warning() + " (" + std::to_string(frames_.size()) + " frames read)";
  } catch (const mcap::ReadError& e) {
    throw LogError(e.what());
  }
  if (frames_.empty()) throw LogError(path_.string() + ": the log has a header but no frames");
}

LogReader::~LogReader() {
  if (fd_ >= 0) ::close(fd_);
}

std::size_t LogReader::index_of_step(std::int64_t k) const {
  auto it = std::lower_bound(frames_.begin(), frames_.end(), k, [](const FrameIndex& f, std::int64_t v) { return f.k < v; });
  return static_cast<std::size_t>(it - frames_.begin());
}

std::string LogReader::read_line(const FrameIndex& at) const {
  if (mcap_) {
    try {
      return mcap_->read(mcap_lines_.at(at.offset));
    } catch (const mcap::ReadError& e) {
      throw LogError(where(at.line) + ": " + e.what());
    }
  }
  std::string text(at.length, '\0');
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::pread(fd_, text.data() + done, text.size() - done, static_cast<off_t>(at.offset + done));
    if (n <= 0) throw LogError(where(at.line) + ": read failed (" + (n < 0 ? std::strerror(errno) : "file shrank") + ")");
    done += static_cast<std::size_t>(n);
  }
  return text;
}

json LogReader::read_json(std::size_t index) const {
  const FrameIndex& at = frames_.at(index);
  json j = json::parse(read_line(at), nullptr, false);
  if (j.is_discarded()) throw LogError(where(at.line) + ": malformed line (not valid JSON)");
  return j;
}

void LogReader::read(std::size_t index, log_format::Record& out, std::string* text) const {
  const FrameIndex& at = frames_.at(index);
  std::string line = read_line(at);
  const json j = json::parse(line, nullptr, false);
  if (j.is_discarded()) throw LogError(where(at.line) + ": malformed line (not valid JSON)");
  if (text) *text = std::move(line);
  try {
    log_format::parse_frame(j, header_.targets, out);
  } catch (const json_read::Error& e) {
    throw LogError(where(frames_.at(index).line) + ": " + e.what());
  }
}

Gains LogReader::gains_at(std::int64_t k) const {
  const auto after = std::upper_bound(gains_changes_.begin(), gains_changes_.end(), k,
                                      [](std::int64_t v, const auto& change) { return v < change.first; });
  return after == gains_changes_.begin() ? header_.gains : std::prev(after)->second;
}

std::string LogReader::event_text(std::size_t index) const { return read_line(event_lines_.at(index)); }

json LogReader::read_event(std::size_t index) const {
  const FrameIndex& at = event_lines_.at(index);
  json j = json::parse(read_line(at), nullptr, false);
  if (j.is_discarded()) throw LogError(where(at.line) + ": malformed line (not valid JSON)");
  return j;
}

void LogReader::validate_all() const {
  log_format::Record r;
  for (std::size_t i = 0; i < frames_.size(); ++i) read(i, r);
  if (!mcap_) return;
  // An MCAP log's other chunks (the topics, which a replay never reads) must be whole too: an upload or an export
  // of a file other tools will open.
  try {
    mcap_->for_each([](const mcap::Reader::Message&, std::string_view) {});
  } catch (const mcap::ReadError& e) {
    throw LogError(e.what());
  }
}

}  // namespace encircle
