#include "replay/log_store.h"

#include <sys/statvfs.h>

#include <cstdio>

namespace encircle {

namespace fs = std::filesystem;

std::string byte_text(std::uintmax_t bytes) {
  char text[48];
  if (bytes >= (1ull << 30)) std::snprintf(text, sizeof text, "%.1f GiB", double(bytes) / double(1ull << 30));
  else if (bytes >= (1u << 20)) std::snprintf(text, sizeof text, "%.0f MiB", double(bytes) / double(1u << 20));
  else std::snprintf(text, sizeof text, "%ju bytes", bytes);
  return text;
}

std::uintmax_t free_space(const fs::path& dir) {
  fs::path at = dir.empty() ? fs::path(".") : dir;
  std::error_code ec;
  while (!fs::exists(at, ec) && at.has_parent_path() && at != at.parent_path()) at = at.parent_path();
  struct statvfs st{};
  if (::statvfs(at.c_str(), &st) != 0) return UINTMAX_MAX;  // unknown: the write itself will say
  return static_cast<std::uintmax_t>(st.f_bavail) * st.f_frsize;
}

FolderUsage measure_folder(const fs::path& dir) {
  FolderUsage u;
  u.free_bytes = free_space(dir);
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const auto status = it->symlink_status(ec);
    if (ec || !fs::is_regular_file(status)) continue;
    const auto size = it->file_size(ec);
    if (!ec) u.bytes += size;
    const std::string name = it->path().filename().string();
    if (it->path().extension() == ".jsonl" || it->path().extension() == ".mcap" || name.find(".upload-") != std::string::npos) ++u.files;
  }
  return u;
}

std::string refuse_new_file(const FolderUsage& u, const LogQuota& q, std::uintmax_t bytes, const std::string& folder) {
  if (u.files >= q.max_files)
    return folder + " holds " + std::to_string(u.files) + (u.files == 1 ? " log" : " logs") +
           ", its limit (serve --logs-max-files); delete some";
  if (u.bytes + bytes > q.max_bytes)
    return folder + " holds " + byte_text(u.bytes) + " of its " + byte_text(q.max_bytes) +
           " quota (serve --logs-max-bytes)" + (bytes ? "; " + byte_text(bytes) + " more do not fit" : "");
  if (u.free_bytes < q.min_free_bytes || u.free_bytes - q.min_free_bytes < bytes)
    return "the disk under " + folder + " has " + byte_text(u.free_bytes) + " free; " + byte_text(q.min_free_bytes) +
           " stay free for everything else";
  return "";
}

std::string refuse_growth(const FolderUsage& u, const LogQuota& q, std::uintmax_t written, std::uintmax_t free_now,
                          const std::string& folder) {
  if (u.bytes + written > q.max_bytes)
    return folder + " reached its " + byte_text(q.max_bytes) + " quota (serve --logs-max-bytes)";
  if (free_now < q.min_free_bytes)
    return "the disk is nearly full (" + byte_text(free_now) + " free)";
  return "";
}

}  // namespace encircle
