#include "mcap/mcap_reader.h"

#include "mcap/mcap_writer.h"

#include <zstd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

namespace encircle::mcap {

namespace {

enum Op : std::uint8_t {
  kHeader = 0x01, kFooter = 0x02, kSchema = 0x03, kChannel = 0x04, kMessage = 0x05, kChunk = 0x06,
  kMessageIndex = 0x07, kChunkIndex = 0x08, kStatistics = 0x0B, kDataEnd = 0x0F,
};
constexpr std::string_view kMagic("\x89MCAP0\r\n", 8);
constexpr std::uint64_t kRecordHead = 9;           // opcode, u64 length
constexpr std::uint64_t kFooterBytes = 9 + 20 + 8;  // the footer record and the closing magic

/// A field that runs past its record: the text says which.
struct Short {
  std::string what;
};

/// Little-endian fields of one record's content, each checked against what is left of it.
class Cursor {
 public:
  explicit Cursor(std::string_view bytes) : bytes_(bytes) {}
  explicit Cursor(std::string&&) = delete;  // a view of a temporary would dangle (found by ASan, twice)
  std::uint64_t le(int n, const char* what) {
    need(static_cast<std::size_t>(n), what);
    std::uint64_t v = 0;
    for (int i = n - 1; i >= 0; --i) v = v << 8 | static_cast<unsigned char>(bytes_[at_ + i]);
    at_ += static_cast<std::size_t>(n);
    return v;
  }
  std::uint16_t u16(const char* what) { return static_cast<std::uint16_t>(le(2, what)); }
  std::uint32_t u32(const char* what) { return static_cast<std::uint32_t>(le(4, what)); }
  std::uint64_t u64(const char* what) { return le(8, what); }
  std::string_view bytes(std::uint64_t n, const char* what) {
    need(n, what);
    std::string_view v = bytes_.substr(at_, n);
    at_ += n;
    return v;
  }
  std::string_view str(const char* what) { return bytes(u32(what), what); }
  std::map<std::string, std::string> string_map(const char* what) {
    Cursor inner(bytes(u32(what), what));
    std::map<std::string, std::string> m;
    while (!inner.done()) {
      std::string key(inner.str(what));
      m[std::move(key)] = std::string(inner.str(what));
    }
    return m;
  }
  bool done() const { return at_ == bytes_.size(); }
  std::size_t position() const { return at_; }
  std::string_view rest() const { return bytes_.substr(at_); }

 private:
  void need(std::uint64_t n, const char* what) const {
    if (n > bytes_.size() - at_)
      throw Short{std::string(what) + " needs " + std::to_string(n) + " bytes, " + std::to_string(bytes_.size() - at_) +
                  " are left in its record"};
  }
  std::string_view bytes_;
  std::size_t at_ = 0;
};

/// A message record's fixed fields (22 bytes); its data is what follows.
Reader::Message message_head(Cursor& c) {
  Reader::Message m;
  m.channel = c.u16("message channel");
  m.sequence = c.u32("message sequence");
  m.log_time = c.u64("message log time");
  m.publish_time = c.u64("message publish time");
  return m;
}

}  // namespace

bool Reader::is_mcap(std::string_view first_bytes) { return first_bytes.substr(0, kMagic.size()) == kMagic; }

std::string Reader::at(std::uint64_t offset) const { return path_.string() + ": offset " + std::to_string(offset); }

void Reader::fail(std::uint64_t offset, const std::string& why) const { throw ReadError(at(offset) + ": " + why); }

std::string Reader::pread_exact(std::uint64_t offset, std::uint64_t length) const {
  if (offset > size_ || length > size_ - offset) fail(offset, std::to_string(length) + " bytes asked beyond the end of the file");
  std::string out(length, '\0');
  std::size_t done = 0;
  while (done < out.size()) {
    const ssize_t n = ::pread(fd_, out.data() + done, out.size() - done, static_cast<off_t>(offset + done));
    if (n < 0) fail(offset + done, std::string("read failed (") + std::strerror(errno) + ")");
    if (n == 0) fail(offset + done, "the file shrank while it was read");
    done += static_cast<std::size_t>(n);
  }
  return out;
}

Reader::Reader(const std::filesystem::path& path) : path_(path) {
  fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw ReadError(path_.string() + ": cannot open (" + std::strerror(errno) + ")");
  try {
    struct stat st{};
    if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) throw ReadError(path_.string() + ": not a regular file");
    size_ = static_cast<std::uint64_t>(st.st_size);
    if (size_ < kMagic.size() || !is_mcap(pread_exact(0, kMagic.size())))
      throw ReadError(path_.string() + ": not an MCAP file (it does not begin with MCAP's magic bytes)");
    switch (read_footer()) {
      case Footer::summary: break;
      case Footer::no_summary: scan(false); break;
      case Footer::missing: scan(true); break;
    }
  } catch (...) {
    ::close(fd_);
    fd_ = -1;
    throw;
  }
}

Reader::~Reader() {
  if (fd_ >= 0) ::close(fd_);
}

std::optional<std::uint16_t> Reader::channel_id(std::string_view topic) const {
  for (const auto& [id, c] : channels_)
    if (c.topic == topic) return id;
  return std::nullopt;
}

Reader::Footer Reader::read_footer() {
  if (size_ < kMagic.size() + kRecordHead + 4 + kFooterBytes) return Footer::missing;
  const std::uint64_t footer_at = size_ - kFooterBytes;
  const std::string tail = pread_exact(footer_at, kFooterBytes);
  if (tail.substr(kFooterBytes - kMagic.size()) != kMagic || static_cast<std::uint8_t>(tail[0]) != kFooter) return Footer::missing;
  Cursor footer(std::string_view(tail).substr(1, 28));
  try {
    if (footer.u64("footer length") != 20) fail(footer_at, "a footer record of a length other than 20");
    const std::uint64_t summary_start = footer.u64("summary start");
    const std::uint64_t summary_offset_start = footer.u64("summary offset start");
    const std::uint32_t summary_crc = footer.u32("summary crc");
    if (summary_start == 0) return Footer::no_summary;  // every record is read from the start
    if (summary_start < kMagic.size() || summary_start > footer_at)
      fail(footer_at, "the footer puts the summary at offset " + std::to_string(summary_start) + ", outside the file");
    if (summary_offset_start != 0 && (summary_offset_start < summary_start || summary_offset_start > footer_at))
      fail(footer_at, "the footer puts the summary offsets at " + std::to_string(summary_offset_start) + ", outside the summary");
    if (footer_at - summary_start > 64ull * kMaxRecordBytes)
      fail(summary_start, "a summary of " + std::to_string(footer_at - summary_start) + " bytes (at most 256 MiB)");
    const std::string summary = pread_exact(summary_start, footer_at - summary_start);
    if (summary_crc != 0) {
      const std::uint32_t crc = crc32(std::string_view(tail).substr(0, 1 + 8 + 16), crc32(summary));
      if (crc != summary_crc) fail(summary_start, "the summary's CRC does not match (the file is damaged)");
    }
    data_end_ = summary_start;
    std::uint64_t pos = 0;
    while (pos < summary.size()) {
      if (summary.size() - pos < kRecordHead) fail(summary_start + pos, "a record cut off inside the summary");
      Cursor head(std::string_view(summary).substr(pos, kRecordHead));
      const auto op = static_cast<std::uint8_t>(head.le(1, "opcode"));
      const std::uint64_t length = head.u64("record length");
      if (length > summary.size() - pos - kRecordHead)
        fail(summary_start + pos, "a record of " + std::to_string(length) + " bytes runs past the summary");
      summary_record(op, std::string_view(summary).substr(pos + kRecordHead, length), summary_start + pos);
      pos += kRecordHead + length;
    }
  } catch (const Short& s) {
    fail(footer_at, s.what);
  }
  std::sort(chunks_.begin(), chunks_.end(), [](const Chunk& a, const Chunk& b) { return a.offset < b.offset; });
  for (std::size_t i = 0; i < chunks_.size(); ++i) {
    if (i > 0 && chunks_[i].offset < chunks_[i - 1].records_offset + chunks_[i - 1].records_length)
      fail(chunks_[i].offset, "two chunk indexes point into the same chunk");
    items_.push_back({true, i});
  }
  if (chunks_.empty() && counted_messages_.value_or(0) > 0) {
    // Messages outside chunks have no index to find them by: read every record instead.
    return Footer::no_summary;
  }
  return Footer::summary;
}

void Reader::summary_record(std::uint8_t op, std::string_view content, std::uint64_t offset) {
  try {
    Cursor c(content);
    switch (op) {
      case kSchema: define_schema(content, offset); break;
      case kChannel: define_channel(content, offset); break;
      case kChunkIndex: {
        c.u64("start time");
        c.u64("end time");
        const std::uint64_t chunk_offset = c.u64("chunk offset");
        const std::uint64_t chunk_length = c.u64("chunk length");
        if (chunk_offset < kMagic.size() || chunk_offset > data_end_ || chunk_length > data_end_ - chunk_offset)
          fail(offset, "a chunk index points at " + std::to_string(chunk_offset) + " (+" + std::to_string(chunk_length) +
                           " bytes), outside the data section");
        Chunk chunk = chunk_at(chunk_offset, chunk_length);
        Cursor channels(c.bytes(c.u32("message index offsets"), "message index offsets"));
        while (!channels.done()) {
          chunk.channels.push_back(channels.u16("message index channel"));
          channels.u64("message index offset");
        }
        chunk.channels_known = true;
        chunks_.push_back(std::move(chunk));
        break;
      }
      case kStatistics: {
        counted_messages_ = c.u64("message count");
        c.u16("schema count");
        c.u32("channel count");
        c.u32("attachment count");
        c.u32("metadata count");
        c.u32("chunk count");
        c.u64("message start time");
        c.u64("message end time");
        Cursor counts(c.bytes(c.u32("channel message counts"), "channel message counts"));
        while (!counts.done()) {
          const std::uint16_t channel = counts.u16("channel message count's channel");
          counted_by_channel_[channel] = counts.u64("channel message count");
        }
        break;
      }
      default: break;  // summary offsets, metadata and attachment indexes: not needed to read messages
    }
  } catch (const Short& s) {
    fail(offset, s.what);
  }
}

void Reader::define_schema(std::string_view content, std::uint64_t offset) {
  Cursor c(content);
  Schema s;
  s.id = c.u16("schema id");
  s.name = c.str("schema name");
  s.encoding = c.str("schema encoding");
  s.data = c.str("schema data");
  if (s.id == 0) fail(offset, "schema id 0 is reserved");
  if (schemas_.size() >= kMaxChannels && !schemas_.count(s.id))
    fail(offset, "more than " + std::to_string(kMaxChannels) + " schemas");
  schemas_[s.id] = std::move(s);
}

void Reader::define_channel(std::string_view content, std::uint64_t offset) {
  Cursor c(content);
  Channel ch;
  ch.id = c.u16("channel id");
  ch.schema_id = c.u16("channel schema id");
  ch.topic = c.str("channel topic");
  ch.message_encoding = c.str("channel message encoding");
  ch.metadata = c.string_map("channel metadata");
  if (channels_.size() >= kMaxChannels && !channels_.count(ch.id))
    fail(offset, "more than " + std::to_string(kMaxChannels) + " channels");
  channels_[ch.id] = std::move(ch);
}

Reader::Chunk Reader::chunk_at(std::uint64_t offset, std::uint64_t record_length) const {
  // The fixed fields and the compression's name: at most 9 + 28 + 4 + 64 + 8 bytes.
  const std::uint64_t head_bytes = std::min<std::uint64_t>(record_length, kRecordHead + 28 + 4 + 64 + 8);
  if (head_bytes < kRecordHead) fail(offset, "a chunk record of " + std::to_string(record_length) + " bytes");
  const std::string head = pread_exact(offset, head_bytes);
  if (static_cast<std::uint8_t>(head[0]) != kChunk) fail(offset, "the chunk index points at a record that is not a chunk");
  Cursor c(head);
  Chunk chunk;
  chunk.offset = offset;
  try {
    c.le(1, "opcode");
    const std::uint64_t length = c.u64("chunk length");
    if (length != record_length - kRecordHead)
      fail(offset, "the chunk's length " + std::to_string(length) + " is not the index's " + std::to_string(record_length - kRecordHead));
    c.u64("chunk start time");
    c.u64("chunk end time");
    chunk.uncompressed_size = c.u64("chunk uncompressed size");
    chunk.crc = c.u32("chunk crc");
    const std::string_view compression = c.str("chunk compression");
    if (compression == "zstd") chunk.zstd = true;
    else if (!compression.empty())
      fail(offset, "chunk compression \"" + std::string(compression.substr(0, 16)) +
                       "\" is not read here (encircle reads uncompressed and zstd chunks)");
    chunk.records_length = c.u64("chunk records length");
    chunk.records_offset = offset + c.position();
    if (chunk.records_length > length - (c.position() - kRecordHead))
      fail(offset, "the chunk's records (" + std::to_string(chunk.records_length) + " bytes) run past the chunk");
  } catch (const Short& s) {
    fail(offset, s.what);
  }
  if (chunk.uncompressed_size > kMaxChunkBytes)
    fail(offset, "a chunk of " + std::to_string(chunk.uncompressed_size) + " bytes uncompressed (at most 64 MiB)");
  if (!chunk.zstd && chunk.records_length != chunk.uncompressed_size)
    fail(offset, "an uncompressed chunk whose records are not its stated size");
  if (chunk.zstd && chunk.records_length > ZSTD_compressBound(kMaxChunkBytes))
    fail(offset, "a compressed chunk of " + std::to_string(chunk.records_length) + " bytes");
  return chunk;
}

void Reader::scan(bool cut) {
  // No summary to go by: every record from the start, in order, until the data section ends or the file does.
  schemas_.clear();
  channels_.clear();
  chunks_.clear();
  items_.clear();
  counted_messages_.reset();
  std::uint64_t pos = kMagic.size();
  std::size_t records = 0;
  auto cut_off = [&](const std::string& what) {
    warning_ = at(pos) + ": " + what + "; the file was cut off (a recording that stopped mid-write); the " +
               std::to_string(records) + " records before it read normally";
  };
  for (;;) {
    if (pos == size_) {
      cut_off("the file ends without a footer");
      break;
    }
    if (size_ - pos < kRecordHead) {
      cut_off("the file ends inside a record's head");
      break;
    }
    const std::string head = pread_exact(pos, kRecordHead);
    Cursor h(head);
    const auto op = static_cast<std::uint8_t>(h.le(1, "opcode"));
    const std::uint64_t length = h.u64("record length");
    if (length > size_ - pos - kRecordHead) {
      cut_off("the file ends inside a record of " + std::to_string(length) + " bytes");
      break;
    }
    if (records == 0 && op != kHeader) fail(pos, "the first record is not a header");
    if (op == 0x00) fail(pos, "opcode 0 is reserved (the file is damaged)");
    if (op == kDataEnd || op == kFooter) {
      if (op == kDataEnd && cut) {
        // The data section is whole; the summary after it is not readable (its footer was missing or cut off).
        warning_ = at(pos) + ": the file's summary or footer is incomplete; every message was read from the data section";
      }
      break;
    }
    const std::uint64_t content_at = pos + kRecordHead;
    switch (op) {
      case kSchema:
      case kChannel: {
        if (length > kMaxRecordBytes) fail(pos, "a schema or channel record of " + std::to_string(length) + " bytes");
        const std::string content = pread_exact(content_at, length);
        try {
          if (op == kSchema) define_schema(content, pos);
          else define_channel(content, pos);
        } catch (const Short& s) {
          fail(pos, s.what);
        }
        break;
      }
      case kMessage: {
        if (length < 22) fail(pos, "a message record of " + std::to_string(length) + " bytes (at least 22)");
        const std::string head = pread_exact(content_at, 22);
        Cursor c(head);
        Message m = message_head(c);
        m.offset = content_at + 22;
        m.length = length - 22;
        if (!channels_.count(m.channel)) fail(pos, "a message on channel " + std::to_string(m.channel) + ", defined by no channel record before it");
        loose_.push_back(m);
        items_.push_back({false, loose_.size() - 1});
        break;
      }
      case kChunk:
        chunks_.push_back(chunk_at(pos, kRecordHead + length));
        items_.push_back({true, chunks_.size() - 1});
        break;
      case kMessageIndex:
        // The indexes after a chunk name the channels it holds.
        if (!items_.empty() && items_.back().is_chunk && length >= 2) {
          const std::string channel = pread_exact(content_at, 2);  // held: a Cursor only views its bytes
          Cursor c(channel);
          chunks_.back().channels.push_back(c.u16("message index channel"));
          chunks_.back().channels_known = true;
        }
        break;
      default: break;  // indexes, attachments, metadata: not needed to read messages in order
    }
    ++records;
    pos = content_at + length;
  }
  data_end_ = pos;
}

std::string Reader::decompress(std::size_t index) const {
  const Chunk& c = chunks_[index];
  std::string packed = pread_exact(c.records_offset, c.records_length);
  std::string records;
  if (c.zstd) {
    records.resize(c.uncompressed_size);
    const std::size_t n = ZSTD_decompress(records.data(), records.size(), packed.data(), packed.size());
    if (ZSTD_isError(n)) fail(c.offset, std::string("the chunk does not decompress (zstd: ") + ZSTD_getErrorName(n) + ")");
    if (n != c.uncompressed_size)
      fail(c.offset, "the chunk decompresses to " + std::to_string(n) + " bytes, not its stated " + std::to_string(c.uncompressed_size));
  } else {
    records = std::move(packed);
  }
  if (c.crc != 0 && crc32(records) != c.crc) fail(c.offset, "the chunk's CRC does not match its records (the file is damaged)");
  return records;
}

void Reader::for_each(const std::function<void(const Message&, std::string_view data)>& visit,
                      std::optional<std::uint16_t> only) {
  std::uint64_t seen = 0;
  for (const Item& item : items_) {
    if (!item.is_chunk) {
      const Message& m = loose_[item.index];
      visit(m, pread_exact(m.offset, m.length));
      seen += !only || m.channel == *only;
      continue;
    }
    const Chunk& chunk = chunks_[item.index];
    if (only && chunk.channels_known && std::find(chunk.channels.begin(), chunk.channels.end(), *only) == chunk.channels.end())
      continue;
    const std::string records = decompress(item.index);
    std::uint64_t pos = 0;
    while (pos < records.size()) {
      const auto where = [&](const std::string& what) {
        fail(chunk.offset, "byte " + std::to_string(pos) + " of the chunk's records: " + what);
      };
      if (records.size() - pos < kRecordHead) where("a record cut off");
      Cursor h(std::string_view(records).substr(pos, kRecordHead));
      const auto op = static_cast<std::uint8_t>(h.le(1, "opcode"));
      const std::uint64_t length = h.u64("record length");
      if (length > records.size() - pos - kRecordHead) where("a record of " + std::to_string(length) + " bytes runs past the chunk");
      const std::string_view content = std::string_view(records).substr(pos + kRecordHead, length);
      try {
        if (op == kMessage) {
          Cursor c(content);
          Message m = message_head(c);
          m.chunk = static_cast<std::uint32_t>(item.index);
          m.offset = pos + kRecordHead + 22;
          m.length = length - 22;
          if (!channels_.count(m.channel)) where("a message on channel " + std::to_string(m.channel) + ", defined by no channel record");
          visit(m, c.rest());
          seen += !only || m.channel == *only;
        } else if (op == kSchema) {
          define_schema(content, chunk.offset);
        } else if (op == kChannel) {
          define_channel(content, chunk.offset);
        } else if (op == 0x00) {
          where("opcode 0 is reserved (the file is damaged)");
        }
      } catch (const Short& s) {
        where(s.what);
      }
      pos += kRecordHead + length;
    }
  }
  const auto counted = !counted_messages_ ? std::nullopt
                     : !only                ? counted_messages_
                     : counted_by_channel_.count(*only) ? std::optional<std::uint64_t>(counted_by_channel_.at(*only))
                                                        : std::nullopt;
  if (counted && *counted != seen)
    fail(data_end_, "the summary counts " + std::to_string(*counted) + " messages" +
                        (only ? " on channel " + std::to_string(*only) : std::string()) + ", the chunks hold " +
                        std::to_string(seen) + " (the file is damaged, or has messages outside its chunks)");
}

std::string Reader::read(const Message& m) const {
  if (m.chunk == Message::kNoChunk) return pread_exact(m.offset, m.length);
  if (m.chunk >= chunks_.size()) fail(0, "no chunk " + std::to_string(m.chunk));
  std::lock_guard lock(cache_mutex_);
  if (cached_chunk_ != m.chunk) {
    cached_chunk_ = SIZE_MAX;
    cache_ = decompress(m.chunk);
    cached_chunk_ = m.chunk;
  }
  if (m.offset > cache_.size() || m.length > cache_.size() - m.offset) fail(chunks_[m.chunk].offset, "a message beyond its chunk");
  return cache_.substr(m.offset, m.length);
}

}  // namespace encircle::mcap
