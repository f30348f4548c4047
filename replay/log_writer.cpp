#include "replay/log_writer.h"

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace encircle {

LogWriter::~LogWriter() { close(); }

bool LogWriter::open(const std::filesystem::path& path) {
  close();
  error_.clear();
  path_ = path;
  lines_ = 0;
  bytes_ = 0;
  if (path == "-") {
    file_ = stdout;
    owns_ = false;
    return true;
  }
  // O_EXCL: a new recording never overwrites an old one.
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) {
    error_ = path.string() + ": cannot create the log (" + std::strerror(errno) + ")";
    return false;
  }
  file_ = ::fdopen(fd, "w");
  if (!file_) {
    ::close(fd);
    error_ = path.string() + ": cannot open the log (" + std::strerror(errno) + ")";
    return false;
  }
  owns_ = true;
  last_flush_ = std::chrono::steady_clock::now();
  return true;
}

void LogWriter::fail(const std::string& what, bool with_errno) {
  error_ = path_.string() + ": " + what + (with_errno ? std::string(" (") + std::strerror(errno) + ")" : "") +
           "; recording stopped after " + std::to_string(lines_) + " lines";
  if (owns_) std::fclose(file_);
  file_ = nullptr;
}

bool LogWriter::write(const nlohmann::ordered_json& line) {
  if (!file_) return false;
  const std::string text = line.dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace) + "\n";
  if (std::fwrite(text.data(), 1, text.size(), file_) != text.size()) {
    fail("write failed");
    return false;
  }
  ++lines_;
  bytes_ += text.size();
  const auto now = std::chrono::steady_clock::now();
  if (now - last_flush_ >= flush_interval) {
    last_flush_ = now;
    return flush();
  }
  return true;
}

bool LogWriter::flush() {
  if (!file_) return false;
  if (std::fflush(file_) != 0) {
    fail("flush failed");
    return false;
  }
  struct stat st{};
  if (owns_ && ::fstat(::fileno(file_), &st) == 0 && st.st_nlink == 0) {
    fail("the file was deleted (or its folder removed) while recording", false);
    return false;
  }
  return true;
}

void LogWriter::close() {
  if (!file_ || !flush()) return;  // a failed flush has closed the file already
  if (owns_) std::fclose(file_);
  file_ = nullptr;
}

}  // namespace encircle
