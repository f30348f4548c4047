#pragma once
// Reading MCAP files (major version 0): the one place the format is read (docs/mcap.md). The summary (schemas,
// channels, chunk indexes, statistics) is read from the footer's offset and its CRC checked; chunks are found
// through the chunk index and decompressed (none or zstd) one at a time, each checked against its CRC. A file
// without a usable footer (a recording cut off mid-write) is read record by record from the start up to its last
// whole record, with a warning. Every length is checked against what is left of the file or the chunk before
// anything is held; what is wrong is told with the file, the byte offset and the reason.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace encircle::mcap {

/// what() is "FILE: offset N: problem" (or "FILE: problem").
struct ReadError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Reader {
 public:
  /// Limits decided before a record is held: a chunk's records uncompressed (the writer's are ~1 MiB), a schema
  /// or channel record, and how many of each a file may define.
  static constexpr std::uint64_t kMaxChunkBytes = 64u << 20;
  static constexpr std::uint64_t kMaxRecordBytes = 4u << 20;
  static constexpr std::size_t kMaxChannels = 4096;

  /// True when `first_bytes` (at least 8) begin with MCAP's magic.
  static bool is_mcap(std::string_view first_bytes);

  /// Opens and reads the summary (or scans the file when it has none); throws ReadError.
  explicit Reader(const std::filesystem::path& path);
  ~Reader();
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  struct Schema {
    std::uint16_t id = 0;
    std::string name, encoding, data;
  };
  struct Channel {
    std::uint16_t id = 0, schema_id = 0;
    std::string topic, message_encoding;
    std::map<std::string, std::string> metadata;
  };
  /// Where a message is: in chunk `chunk` at byte `offset` of its records (its data, not the record), or, when
  /// chunk is kNoChunk, at byte `offset` of the file.
  struct Message {
    static constexpr std::uint32_t kNoChunk = 0xFFFFFFFFu;
    std::uint16_t channel = 0;
    std::uint32_t sequence = 0;
    std::uint64_t log_time = 0, publish_time = 0;
    std::uint32_t chunk = kNoChunk;
    std::uint64_t offset = 0, length = 0;
  };

  const std::map<std::uint16_t, Schema>& schemas() const { return schemas_; }
  const std::map<std::uint16_t, Channel>& channels() const { return channels_; }
  std::optional<std::uint16_t> channel_id(std::string_view topic) const;

  /// Every message in the file's order with its data (valid during the call); with `only`, at least those of
  /// that channel (chunks known, from their indexes, to hold none of it are not even decompressed). Throws
  /// ReadError at a damaged chunk, and when the summary's statistics count other messages than the chunks hold.
  void for_each(const std::function<void(const Message&, std::string_view data)>& visit,
                std::optional<std::uint16_t> only = std::nullopt);
  /// The data of a message for_each met; the last chunk read is kept, so messages in order cost one
  /// decompression per chunk. Safe to call from several threads.
  std::string read(const Message& m) const;

  /// Set when the file was cut off (no footer, or one that does not fit): what was read and where it stopped.
  const std::string& warning() const { return warning_; }
  const std::filesystem::path& path() const { return path_; }

 private:
  struct Chunk {
    std::uint64_t offset = 0;          ///< of the chunk record
    std::uint64_t records_offset = 0;  ///< of its (compressed) records in the file
    std::uint64_t records_length = 0, uncompressed_size = 0;
    std::uint32_t crc = 0;
    bool zstd = false;
    std::vector<std::uint16_t> channels;  ///< those it holds, from its message indexes ...
    bool channels_known = false;          ///< ... if it has any
  };
  /// A record of the data section outside chunks, in file order: a chunk, or a message outside any chunk.
  struct Item {
    bool is_chunk;
    std::size_t index;  ///< into chunks_ or loose_
  };

  std::string at(std::uint64_t offset) const;  ///< "FILE: offset N"
  [[noreturn]] void fail(std::uint64_t offset, const std::string& why) const;
  std::string pread_exact(std::uint64_t offset, std::uint64_t length) const;
  enum class Footer { summary, no_summary, missing };
  /// The summary, when the footer is whole and points at one; else what to scan for.
  Footer read_footer();
  /// Every record from the start; `cut`: the footer was missing, so the file was cut off.
  void scan(bool cut);
  /// One record of the summary or the data section (schema, channel, chunk index, statistics, ...).
  void summary_record(std::uint8_t op, std::string_view content, std::uint64_t offset);
  Chunk chunk_at(std::uint64_t offset, std::uint64_t record_length) const;
  void define_schema(std::string_view content, std::uint64_t offset);
  void define_channel(std::string_view content, std::uint64_t offset);
  std::string decompress(std::size_t chunk) const;

  std::filesystem::path path_;
  int fd_ = -1;
  std::uint64_t size_ = 0;
  std::uint64_t data_end_ = 0;  ///< where the data section ends (the summary's start, or the file's end)
  std::map<std::uint16_t, Schema> schemas_;
  std::map<std::uint16_t, Channel> channels_;
  std::vector<Chunk> chunks_;
  std::vector<Message> loose_;
  std::vector<Item> items_;
  std::optional<std::uint64_t> counted_messages_;  ///< the Statistics record's message count ...
  std::map<std::uint16_t, std::uint64_t> counted_by_channel_;  ///< ... and per channel
  std::string warning_;

  mutable std::mutex cache_mutex_;
  mutable std::size_t cached_chunk_ = SIZE_MAX;
  mutable std::string cache_;
};

}  // namespace encircle::mcap
