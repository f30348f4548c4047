#pragma once
// How full a folder of logs may get (recordings, uploads): a quota of bytes and files and a floor of free space on
// its file system. A new file asks before it is created; a growing recording asks as it goes. Answers are reasons a
// person can act on, empty when the write may go ahead.
#include <cstdint>
#include <filesystem>
#include <string>

namespace encircle {

struct LogQuota {
  std::uintmax_t max_bytes = 4ull << 30;      ///< every regular file in the folder together (serve --logs-max-bytes)
  std::size_t max_files = 2000;               ///< log files in the folder (serve --logs-max-files)
  std::uintmax_t min_free_bytes = 64u << 20;  ///< what the file system keeps free for everything else
};

struct FolderUsage {
  std::size_t files = 0;        ///< .jsonl files, and uploads in progress
  std::uintmax_t bytes = 0;     ///< every regular file
  std::uintmax_t free_bytes = UINTMAX_MAX;  ///< available to this process on the folder's file system
};

/// Scans `dir` (one stat per entry); a folder that does not exist yet is empty, and its parent's free space counts.
FolderUsage measure_folder(const std::filesystem::path& dir);
/// Free space on the file system that holds `dir` (or its nearest existing parent).
std::uintmax_t free_space(const std::filesystem::path& dir);

/// Why a new file of about `bytes` may not be added to a folder with usage `u`; `folder` names it ("the logs folder").
std::string refuse_new_file(const FolderUsage& u, const LogQuota& q, std::uintmax_t bytes, const std::string& folder);
/// Why a recording that has written `written` bytes since `u` was measured must stop, with `free_now` free.
std::string refuse_growth(const FolderUsage& u, const LogQuota& q, std::uintmax_t written, std::uintmax_t free_now,
                          const std::string& folder);

/// "1.5 GiB", "12 MiB", "800 bytes".
std::string byte_text(std::uintmax_t bytes);

}  // namespace encircle
