#include "replay/run_log.h"

namespace encircle {

namespace {
std::string text(const log_format::Line& line) { return line.dump(-1, ' ', false, log_format::Line::error_handler_t::replace); }
}  // namespace

RunLog::Format RunLog::format_of(const std::filesystem::path& path) {
  return path.extension() == ".mcap" ? Format::mcap : Format::jsonl;
}

RunLog::~RunLog() { close(); }

bool RunLog::fail(const std::string& what) {
  error_ = what + "; recording stopped after " + std::to_string(lines_) + " lines";
  mcap_.reset();  // the file as written so far: a reader sees it cut off, every flushed chunk whole
  return false;
}

bool RunLog::open(const std::filesystem::path& path, const log_format::Header& header) {
  close();
  error_.clear();
  path_ = path;
  format_ = format_of(path);
  lines_ = 0;
  dt_ = header.dt;
  t_ = 0;
  if (format_ == Format::jsonl) {
    jsonl_.flush_interval = flush_interval;
    if (!jsonl_.open(path) || !jsonl_.write(log_format::header(header))) return false;
    lines_ = 1;
    return true;
  }
  try {
    const std::map<std::string, std::string> metadata = {
        {"program", "encircle " ENCIRCLE_VERSION},
        {"source", header.source.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace)}};
    mcap_ = std::make_unique<McapLog>(path, mcap::Compression::zstd, header, text(log_format::header(header)), metadata);
  } catch (const mcap::WriteError& e) {
    error_ = e.what();
    return false;
  }
  lines_ = 1;
  last_flush_ = std::chrono::steady_clock::now();
  return true;
}

bool RunLog::maybe_flush() {
  const auto now = std::chrono::steady_clock::now();
  if (now - last_flush_ < flush_interval) return true;
  last_flush_ = now;
  return flush();
}

bool RunLog::frame(const Frame& f, const StepResult& r, const std::vector<std::string>& gains_outside_proof) {
  if (!mcap_) {
    if (!jsonl_.is_open() || !jsonl_.write(log_format::frame(f, r, gains_outside_proof))) return false;
    ++lines_;
    return true;
  }
  try {
    mcap_->frame(f, r, log_format::flag_names(r.flags), text(log_format::frame(f, r, gains_outside_proof)));
  } catch (const mcap::WriteError& e) {
    return fail(e.what());
  }
  ++lines_;
  t_ = f.t;
  return maybe_flush();
}

bool RunLog::event(std::int64_t k, const std::string& kind, const nlohmann::json& body) {
  const log_format::Line line = log_format::event(k, kind, body);
  if (!mcap_) {
    if (!jsonl_.is_open() || !jsonl_.write(line)) return false;
    ++lines_;
    return true;
  }
  try {
    mcap_->event(k, lines_ > 1 ? t_ : static_cast<double>(k) * dt_, nlohmann::json(line), text(line));
  } catch (const mcap::WriteError& e) {
    return fail(e.what());
  }
  ++lines_;
  return maybe_flush();
}

bool RunLog::flush() {
  if (!mcap_) return jsonl_.flush();
  try {
    mcap_->flush();
  } catch (const mcap::WriteError& e) {
    return fail(e.what());
  }
  if (!mcap_->still_linked()) return fail(path_.string() + ": the file was deleted (or its folder removed) while recording");
  return true;
}

void RunLog::close() {
  jsonl_.close();
  if (!mcap_) return;
  try {
    mcap_->close();
  } catch (const mcap::WriteError& e) {
    error_ = e.what();
  }
  mcap_.reset();
}

}  // namespace encircle
