#include "mcap/mcap_writer.h"

#include <zlib.h>
#include <zstd.h>

#include <algorithm>

#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace encircle::mcap {

namespace {

// Opcodes of the MCAP specification's records.
enum Op : std::uint8_t {
  kHeader = 0x01, kFooter = 0x02, kSchema = 0x03, kChannel = 0x04, kMessage = 0x05, kChunk = 0x06,
  kMessageIndex = 0x07, kChunkIndex = 0x08, kStatistics = 0x0B, kSummaryOffset = 0x0E, kDataEnd = 0x0F,
};
constexpr std::string_view kMagic("\x89MCAP0\r\n", 8);

// Little-endian fields, strings and maps as the specification's "Serialization" section has them.
void u8(std::string& o, std::uint8_t v) { o += static_cast<char>(v); }
void u16(std::string& o, std::uint16_t v) { for (int i = 0; i < 2; ++i) o += static_cast<char>(v >> (8 * i)); }
void u32(std::string& o, std::uint32_t v) { for (int i = 0; i < 4; ++i) o += static_cast<char>(v >> (8 * i)); }
void u64(std::string& o, std::uint64_t v) { for (int i = 0; i < 8; ++i) o += static_cast<char>(v >> (8 * i)); }
void str(std::string& o, std::string_view s) {
  u32(o, static_cast<std::uint32_t>(s.size()));
  o += s;
}
/// <opcode><uint64 content length><content>
std::string record(Op op, std::string_view content) {
  std::string r;
  r.reserve(9 + content.size());
  u8(r, op);
  u64(r, content.size());
  r += content;
  return r;
}
void string_map(std::string& o, const std::map<std::string, std::string>& m) {
  std::string body;
  for (const auto& [k, v] : m) {
    str(body, k);
    str(body, v);
  }
  str(o, body);  // a map is its byte length, then its pairs
}
void id_offset_map(std::string& o, const std::map<std::uint16_t, std::uint64_t>& m) {
  u32(o, static_cast<std::uint32_t>(m.size() * 10));
  for (const auto& [k, v] : m) {
    u16(o, k);
    u64(o, v);
  }
}



}  // namespace

std::uint32_t crc32(std::string_view bytes, std::uint32_t crc) {
  // zlib's (several times faster than a byte table: every byte of a file passes through it twice), in pieces
  // that fit its length type.
  while (!bytes.empty()) {
    const std::size_t n = std::min<std::size_t>(bytes.size(), 1u << 30);
    crc = static_cast<std::uint32_t>(::crc32(crc, reinterpret_cast<const Bytef*>(bytes.data()), static_cast<uInt>(n)));
    bytes.remove_prefix(n);
  }
  return crc;
}

Writer::Writer(const std::filesystem::path& path, Compression compression, std::string_view library)
    : path_(path), compression_(compression) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) throw WriteError(path.string() + ": cannot create (" + std::strerror(errno) + ")");
  file_ = ::fdopen(fd, "wb");
  if (!file_) {
    ::close(fd);
    throw WriteError(path.string() + ": cannot open for writing");
  }
  emit(kMagic);
  std::string header;
  str(header, "");  // profile: none of the well-known ones (no ROS)
  str(header, library);
  emit(record(kHeader, header));
}

Writer::~Writer() {
  if (file_) std::fclose(file_);
}

void Writer::emit(std::string_view bytes) {
  if (std::fwrite(bytes.data(), 1, bytes.size(), file_) != bytes.size())
    throw WriteError(path_.string() + ": write failed at byte " + std::to_string(offset_) + " (" + std::strerror(errno) + ")");
  offset_ += bytes.size();
  data_crc_ = crc32(bytes, data_crc_);
}

std::string Writer::schema_record(const Schema& s) const {
  std::string c;
  u16(c, s.id);
  str(c, s.name);
  str(c, s.encoding);
  str(c, s.data);
  return record(kSchema, c);
}

std::string Writer::channel_record(const Channel& ch) const {
  std::string c;
  u16(c, ch.id);
  u16(c, ch.schema_id);
  str(c, ch.topic);
  str(c, ch.encoding);
  string_map(c, ch.metadata);
  return record(kChannel, c);
}

std::uint16_t Writer::add_schema(std::string_view name, std::string_view encoding, std::string_view data) {
  flush_chunks();  // a schema precedes, in the file, every message that needs it
  schemas_.push_back({static_cast<std::uint16_t>(schemas_.size() + 1), std::string(name), std::string(encoding), std::string(data)});
  emit(schema_record(schemas_.back()));
  return schemas_.back().id;
}

std::uint16_t Writer::add_channel(std::uint16_t schema_id, std::string_view topic, std::string_view message_encoding,
                                  const std::map<std::string, std::string>& metadata, bool own_chunks) {
  if (schema_id > schemas_.size()) throw std::invalid_argument("mcap: channel " + std::string(topic) + " names no schema");
  flush_chunks();
  if (own_chunks) open_.emplace_back();
  chunk_of_channel_.push_back(own_chunks ? open_.size() - 1 : 0);
  Channel ch;
  ch.id = static_cast<std::uint16_t>(channels_.size());
  ch.schema_id = schema_id;
  ch.topic = topic;
  ch.encoding = message_encoding;
  ch.metadata = metadata;
  channels_.push_back(std::move(ch));
  emit(channel_record(channels_.back()));
  return channels_.back().id;
}

void Writer::write(std::uint16_t channel_id, std::uint64_t log_time_ns, std::string_view data) {
  if (channel_id >= channels_.size()) throw std::invalid_argument("mcap: no channel " + std::to_string(channel_id));
  Channel& ch = channels_[channel_id];
  OpenChunk& chunk = open_[chunk_of_channel_[channel_id]];
  if (chunk.records.empty()) chunk.start = chunk.end = log_time_ns;
  chunk.start = std::min(chunk.start, log_time_ns);
  chunk.end = std::max(chunk.end, log_time_ns);
  chunk.message_index[channel_id].emplace_back(log_time_ns, chunk.records.size());
  std::string c;
  c.reserve(22 + data.size());
  u16(c, channel_id);
  u32(c, ch.sequence++);
  u64(c, log_time_ns);
  u64(c, log_time_ns);  // publish time: the same, as nothing else published it
  c += data;
  chunk.records += record(kMessage, c);
  ++ch.messages;
  if (message_count_ == 0) first_time_ = last_time_ = log_time_ns;
  first_time_ = std::min(first_time_, log_time_ns);
  last_time_ = std::max(last_time_, log_time_ns);
  ++message_count_;
  // All chunks are ended together, so that a file cut off anywhere still holds every channel up to about there.
  if (chunk.records.size() >= kChunkBytes) flush_chunks();
}

void Writer::flush_chunks() {
  for (OpenChunk& chunk : open_) flush_chunk(chunk);
}

void Writer::flush_chunk(OpenChunk& chunk) {
  if (chunk.records.empty()) return;
  const std::string& records = chunk.records;
  std::string packed;
  if (compression_ == Compression::zstd) {
    packed.resize(ZSTD_compressBound(records.size()));
    const std::size_t n = ZSTD_compress(packed.data(), packed.size(), records.data(), records.size(), 3);
    if (ZSTD_isError(n)) throw WriteError(path_.string() + ": zstd: " + ZSTD_getErrorName(n));
    packed.resize(n);
  }
  const std::string_view body = compression_ == Compression::zstd ? std::string_view(packed) : std::string_view(records);
  std::string c;
  u64(c, chunk.start);
  u64(c, chunk.end);
  u64(c, records.size());
  u32(c, crc32(records));
  str(c, compression_ == Compression::zstd ? "zstd" : "");
  u64(c, body.size());
  c += body;
  ChunkIndex index{chunk.start, chunk.end, offset_, 0, {}, 0, body.size(), records.size()};
  const std::string chunk_record = record(kChunk, c);
  index.length = chunk_record.size();
  emit(chunk_record);
  const std::uint64_t indexes_start = offset_;
  for (const auto& [channel, entries] : chunk.message_index) {
    std::string m;
    u16(m, channel);
    u32(m, static_cast<std::uint32_t>(entries.size() * 16));
    for (const auto& [time, at] : entries) {
      u64(m, time);
      u64(m, at);
    }
    index.message_index_offsets[channel] = offset_;
    emit(record(kMessageIndex, m));
  }
  index.message_index_length = offset_ - indexes_start;
  chunk_indexes_.push_back(std::move(index));
  chunk.records.clear();
  chunk.message_index.clear();
}

void Writer::flush() {
  if (closed_) return;
  flush_chunks();
  if (std::fflush(file_) != 0) throw WriteError(path_.string() + ": write failed at byte " + std::to_string(offset_) + " (" + std::strerror(errno) + ")");
}

bool Writer::still_linked() const {
  struct stat st{};
  return !file_ || ::fstat(::fileno(file_), &st) != 0 || st.st_nlink > 0;
}

void Writer::close() {
  if (closed_) return;
  flush_chunks();
  {
    std::string c;
    u32(c, data_crc_);  // every byte before this record
    emit(record(kDataEnd, c));
  }
  const std::uint64_t summary_start = offset_;
  data_crc_ = 0;  // from here it is the summary's CRC
  struct Group {
    Op op;
    std::uint64_t start, length;
  };
  std::vector<Group> groups;
  auto group = [&](Op op, const std::vector<std::string>& records) {
    if (records.empty()) return;
    const std::uint64_t start = offset_;
    for (const auto& r : records) emit(r);
    groups.push_back({op, start, offset_ - start});
  };
  std::vector<std::string> records;
  for (const auto& s : schemas_) records.push_back(schema_record(s));
  group(kSchema, records);
  records.clear();
  for (const auto& ch : channels_) records.push_back(channel_record(ch));
  group(kChannel, records);
  {
    std::string c;
    u64(c, message_count_);
    u16(c, static_cast<std::uint16_t>(schemas_.size()));
    u32(c, static_cast<std::uint32_t>(channels_.size()));
    u32(c, 0);  // attachments
    u32(c, 0);  // metadata
    u32(c, static_cast<std::uint32_t>(chunk_indexes_.size()));
    u64(c, message_count_ ? first_time_ : 0);
    u64(c, message_count_ ? last_time_ : 0);
    std::map<std::uint16_t, std::uint64_t> counts;
    for (const auto& ch : channels_) counts[ch.id] = ch.messages;
    id_offset_map(c, counts);
    group(kStatistics, {record(kStatistics, c)});
  }
  records.clear();
  for (const auto& i : chunk_indexes_) {
    std::string c;
    u64(c, i.start_time);
    u64(c, i.end_time);
    u64(c, i.offset);
    u64(c, i.length);
    id_offset_map(c, i.message_index_offsets);
    u64(c, i.message_index_length);
    str(c, compression_ == Compression::zstd ? "zstd" : "");
    u64(c, i.compressed_size);
    u64(c, i.uncompressed_size);
    records.push_back(record(kChunkIndex, c));
  }
  group(kChunkIndex, records);
  const std::uint64_t summary_offset_start = offset_;
  for (const auto& g : groups) {
    std::string c;
    u8(c, g.op);
    u64(c, g.start);
    u64(c, g.length);
    emit(record(kSummaryOffset, c));
  }
  // The footer: its CRC covers the summary and summary offsets and the footer up to the CRC itself.
  std::string footer;
  u8(footer, kFooter);
  u64(footer, 20);
  u64(footer, summary_start);
  u64(footer, summary_offset_start);
  const std::uint32_t summary_crc = crc32(footer, data_crc_);
  u32(footer, summary_crc);
  emit(footer);
  emit(kMagic);
  closed_ = true;
  if (std::fflush(file_) != 0 || std::fclose(file_) != 0) {
    file_ = nullptr;
    throw WriteError(path_.string() + ": write failed at close (" + std::strerror(errno) + ")");
  }
  file_ = nullptr;
}

}  // namespace encircle::mcap
