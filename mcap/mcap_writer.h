#pragma once
// Writing MCAP files (major version 0), the container Foxglove, Lichtblick and PlotJuggler open: the one place
// the format is written (docs/mcap.md). Schemas and channels go to the data section as they are added and again
// to the summary; messages go into chunks of about 1 MiB (uncompressed or zstd), each followed by its message
// indexes; close() ends the data section (with its CRC) and writes the summary (schemas, channels, statistics,
// chunk indexes), the summary offsets and the footer (with the summary's CRC).
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace encircle::mcap {

enum class Compression { none, zstd };

/// A file that cannot be created or written: the message names the file and the reason.
struct WriteError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Writer {
 public:
  /// Chunks are closed once one's records reach this many bytes (uncompressed), all together.
  static constexpr std::size_t kChunkBytes = 1u << 20;

  /// Creates `path`; an existing file is never overwritten (WriteError). `library` names the writer in the
  /// header record.
  Writer(const std::filesystem::path& path, Compression compression, std::string_view library);
  /// Without close(), the file is left as written so far: a reader sees it truncated (no footer).
  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  /// A schema (`encoding` e.g. "jsonschema", `data` its text); its id, from 1.
  std::uint16_t add_schema(std::string_view name, std::string_view encoding, std::string_view data);
  /// A channel on `topic` with messages in `message_encoding` (e.g. "json"); its id, from 0. `own_chunks`: its
  /// messages go into chunks of their own, so that a reader after this channel alone decompresses only those.
  std::uint16_t add_channel(std::uint16_t schema_id, std::string_view topic, std::string_view message_encoding,
                            const std::map<std::string, std::string>& metadata = {}, bool own_chunks = false);
  /// One message at `log_time_ns` (also its publish time); the channel's own sequence number counts from 0.
  void write(std::uint16_t channel_id, std::uint64_t log_time_ns, std::string_view data);
  /// Ends the open chunk and hands everything to the file, so that the file cut off here (a crash) still holds
  /// every message so far; WriteError when a write fails.
  void flush();
  /// Finishes the file; WriteError when a write fails.
  void close();

  std::uint64_t message_count() const { return message_count_; }
  std::uint64_t bytes() const { return offset_; }
  /// False once the file has been deleted (or its folder removed) since it was created.
  bool still_linked() const;

 private:
  struct Schema {
    std::uint16_t id;
    std::string name, encoding, data;
  };
  struct Channel {
    std::uint16_t id, schema_id;
    std::string topic, encoding;
    std::map<std::string, std::string> metadata;
    std::uint32_t sequence = 0;
    std::uint64_t messages = 0;
  };
  struct ChunkIndex {
    std::uint64_t start_time, end_time, offset, length;
    std::map<std::uint16_t, std::uint64_t> message_index_offsets;
    std::uint64_t message_index_length, compressed_size, uncompressed_size;
  };

  void emit(std::string_view bytes);  ///< to the file, counted in the offset (and the data CRC before DataEnd)
  /// Chunks being filled: one for the channels that share, one for each channel with its own.
  struct OpenChunk {
    std::string records;  ///< uncompressed
    std::uint64_t start = 0, end = 0;
    std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> message_index;
  };
  void flush_chunk(OpenChunk& chunk);
  void flush_chunks();
  std::string schema_record(const Schema& s) const;
  std::string channel_record(const Channel& c) const;

  std::filesystem::path path_;
  std::FILE* file_ = nullptr;
  Compression compression_;
  std::uint64_t offset_ = 0;
  std::uint32_t data_crc_ = 0;  ///< running CRC32 of every byte written so far, until DataEnd
  bool closed_ = false;

  std::vector<Schema> schemas_;
  std::vector<Channel> channels_;
  std::vector<ChunkIndex> chunk_indexes_;

  std::vector<OpenChunk> open_ = std::vector<OpenChunk>(1);  ///< [0]: the shared one
  std::vector<std::size_t> chunk_of_channel_;                 ///< by channel id: its entry of open_
  std::uint64_t message_count_ = 0, first_time_ = 0, last_time_ = 0;
};

/// CRC-32 (ISO-HDLC, as zlib's crc32()) of `bytes`, continuing from `crc` (0 to start).
std::uint32_t crc32(std::string_view bytes, std::uint32_t crc = 0);

}  // namespace encircle::mcap
