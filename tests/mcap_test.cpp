// The MCAP writer's and reader's own guarantees (tests/e2e/mcap.test.js reads whole files back with the official
// readers): what is written reads back, in order, compressed or not; a file cut off anywhere reads up to its last
// whole chunk; a damaged or foreign file is refused with its offset and reason.
#include "foxglove/channels.h"
#include "mcap/mcap_reader.h"
#include "mcap/mcap_writer.h"

#include <gtest/gtest.h>

#include <fstream>
#include <set>
#include <sstream>

namespace encircle {
namespace {

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(Mcap, Crc32IsZlibs) {
  EXPECT_EQ(mcap::crc32("123456789"), 0xCBF43926u);  // the check value of CRC-32/ISO-HDLC
  EXPECT_EQ(mcap::crc32(""), 0u);
  EXPECT_EQ(mcap::crc32("56789", mcap::crc32("1234")), 0xCBF43926u);  // in parts, as a file is written
}

TEST(Mcap, AFileStartsAndEndsWithTheMagicAndItsFooterPointsAtTheSummary) {
  const auto path = std::filesystem::temp_directory_path() / "encircle_mcap_test.mcap";
  std::filesystem::remove(path);
  {
    mcap::Writer w(path, mcap::Compression::none, "test");
    const auto schema = w.add_schema("s", "jsonschema", "{}");
    const auto channel = w.add_channel(schema, "/t", "json");
    w.write(channel, 5, "{\"a\":1}");
    w.close();
  }
  const std::string bytes = slurp(path);
  const std::string magic("\x89MCAP0\r\n", 8);
  ASSERT_GT(bytes.size(), 2 * magic.size() + 29);
  EXPECT_EQ(bytes.substr(0, 8), magic);
  EXPECT_EQ(bytes.substr(bytes.size() - 8), magic);
  // Footer: opcode 0x02, length 20, summary_start, summary_offset_start, summary_crc; just before the magic.
  const std::string footer = bytes.substr(bytes.size() - 8 - 29, 29);
  EXPECT_EQ(footer[0], '\x02');
  std::uint64_t summary_start = 0;
  for (int i = 0; i < 8; ++i) summary_start |= std::uint64_t(static_cast<unsigned char>(footer[9 + i])) << (8 * i);
  ASSERT_LT(summary_start, bytes.size());
  EXPECT_EQ(bytes[summary_start], '\x03');  // the summary starts with its schemas
  std::uint32_t crc = 0;
  for (int i = 0; i < 4; ++i) crc |= std::uint32_t(static_cast<unsigned char>(footer[25 + i])) << (8 * i);
  EXPECT_EQ(crc, mcap::crc32(std::string_view(bytes).substr(summary_start, bytes.size() - 8 - 4 - summary_start)));
  // Never overwritten.
  EXPECT_THROW(mcap::Writer(path, mcap::Compression::none, "test"), mcap::WriteError);
  std::filesystem::remove(path);
}

TEST(Mcap, AMessageOnAChannelThatDoesNotExistIsRefused) {
  const auto path = std::filesystem::temp_directory_path() / "encircle_mcap_test_refused.mcap";
  std::filesystem::remove(path);
  mcap::Writer w(path, mcap::Compression::zstd, "test");
  EXPECT_THROW(w.write(3, 0, "{}"), std::invalid_argument);
  EXPECT_THROW(w.add_channel(7, "/x", "json"), std::invalid_argument);
  std::filesystem::remove(path);
}

void spit(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << bytes;
}

/// A file of `n` messages on two channels (the second every third message), each `size` bytes, a chunk flushed
/// every `per_chunk` messages (0: only when full).
std::filesystem::path written(const std::string& name, mcap::Compression compression, int n, std::size_t size, int per_chunk) {
  const auto path = std::filesystem::temp_directory_path() / name;
  std::filesystem::remove(path);
  mcap::Writer w(path, compression, "test");
  const auto a = w.add_channel(w.add_schema("a", "jsonschema", "{}"), "/a", "json", {{"k", "v"}});
  const auto b = w.add_channel(w.add_schema("b", "jsonschema", "{}"), "/b", "json");
  for (int i = 0; i < n; ++i) {
    std::string data = std::to_string(i) + ":";
    data.resize(size, static_cast<char>('a' + i % 26));
    w.write(i % 3 == 2 ? b : a, 1000u * static_cast<std::uint64_t>(i), data);
    if (per_chunk && (i + 1) % per_chunk == 0) w.flush();
  }
  w.close();
  return path;
}

std::vector<std::pair<mcap::Reader::Message, std::string>> all_messages(mcap::Reader& r) {
  std::vector<std::pair<mcap::Reader::Message, std::string>> out;
  r.for_each([&](const mcap::Reader::Message& m, std::string_view data) { out.emplace_back(m, std::string(data)); });
  return out;
}

TEST(McapReader, ReadsBackWhatWasWrittenInOrderCompressedOrNot) {
  for (const auto compression : {mcap::Compression::none, mcap::Compression::zstd}) {
    // 3000 messages of 1 kB: three chunks and a bit.
    const auto path = written("encircle_mcap_read.mcap", compression, 3000, 1000, 0);
    mcap::Reader r(path);
    EXPECT_EQ(r.warning(), "");
    ASSERT_EQ(r.channels().size(), 2u);
    EXPECT_EQ(r.channels().at(*r.channel_id("/a")).metadata.at("k"), "v");
    EXPECT_EQ(r.schemas().at(r.channels().at(*r.channel_id("/b")).schema_id).name, "b");
    EXPECT_FALSE(r.channel_id("/c"));
    const auto messages = all_messages(r);
    ASSERT_EQ(messages.size(), 3000u);
    std::set<std::uint32_t> chunks;
    for (int i = 0; i < 3000; ++i) {
      const auto& [m, data] = messages[i];
      EXPECT_EQ(m.log_time, 1000u * i);
      EXPECT_EQ(m.channel, *r.channel_id(i % 3 == 2 ? "/b" : "/a"));
      ASSERT_EQ(data.size(), 1000u);
      EXPECT_EQ(data.substr(0, data.find(':')), std::to_string(i));
      chunks.insert(m.chunk);
    }
    EXPECT_EQ(chunks.size(), 3u);
    // Read again out of order, as a seek does: through the chunk each is in.
    for (int i : {2999, 0, 1500, 1501, 7})
      EXPECT_EQ(r.read(messages[i].first), messages[i].second) << i;
    std::filesystem::remove(path);
  }
}

TEST(McapReader, AFileCutOffAnywhereReadsItsWholeChunksWithAWarning) {
  // A recording flushed every 5 messages: 8 chunks of 5. Cut at every 7th byte: what is whole still reads.
  const auto path = written("encircle_mcap_cut.mcap", mcap::Compression::zstd, 40, 300, 5);
  const std::string bytes = slurp(path);
  const auto cut_path = std::filesystem::temp_directory_path() / "encircle_mcap_cut_prefix.mcap";
  std::size_t last = 0;
  for (std::size_t cut = 0; cut < bytes.size(); cut += 7) {
    spit(cut_path, bytes.substr(0, cut));
    try {
      mcap::Reader r(cut_path);
      const auto messages = all_messages(r);
      EXPECT_NE(r.warning(), "") << cut;
      EXPECT_EQ(messages.size() % 5, 0u) << cut;  // whole chunks only
      EXPECT_GE(messages.size(), last) << cut;    // never fewer for a longer file
      last = messages.size();
      for (std::size_t i = 0; i < messages.size(); ++i) EXPECT_EQ(messages[i].first.log_time, 1000u * i);
    } catch (const mcap::ReadError& e) {
      // Only a file cut before its header ends is not an MCAP file at all.
      EXPECT_LT(cut, 8u + 9u + 4u + 4u + 4u) << cut << ": " << e.what();
    }
  }
  EXPECT_EQ(last, 40u);  // the data section whole, the summary cut: every message
  std::filesystem::remove(cut_path);
  std::filesystem::remove(path);
}

TEST(McapReader, ADamagedOrForeignFileIsRefusedWithItsOffsetAndReason) {
  const auto path = written("encircle_mcap_damaged.mcap", mcap::Compression::zstd, 50, 200, 10);
  const std::string bytes = slurp(path);
  const auto bad = std::filesystem::temp_directory_path() / "encircle_mcap_bad.mcap";
  auto refusal = [&](const std::string& content) -> std::string {
    spit(bad, content);
    try {
      mcap::Reader r(bad);
      all_messages(r);
    } catch (const mcap::ReadError& e) {
      return e.what();
    }
    return "";
  };
  // A byte of the first chunk's compressed records flipped.
  const std::size_t zstd_at = bytes.find("zstd");
  ASSERT_NE(zstd_at, std::string::npos);
  std::string flipped = bytes;
  flipped[zstd_at + 4 + 8 + 20] ^= 0x5A;
  {
    const std::string why = refusal(flipped);
    EXPECT_NE(why.find(bad.string() + ": offset "), std::string::npos) << why;
    EXPECT_TRUE(why.find("CRC") != std::string::npos || why.find("decompress") != std::string::npos) << why;
  }
  // A byte of the summary flipped.
  std::uint64_t summary_start = 0;
  for (int i = 0; i < 8; ++i) summary_start |= std::uint64_t(static_cast<unsigned char>(bytes[bytes.size() - 37 + 9 + i])) << (8 * i);
  std::string summary = bytes;
  summary[summary_start + 12] ^= 0x01;
  EXPECT_NE(refusal(summary).find("the summary's CRC does not match"), std::string::npos);
  // A compression this reader does not know.
  std::string lz4 = bytes;
  lz4.replace(zstd_at, 4, "lz4x");
  EXPECT_NE(refusal(lz4).find("chunk compression \"lz4x\" is not read here"), std::string::npos) << refusal(lz4);
  // Not MCAP at all; empty; the magic alone.
  EXPECT_NE(refusal("{\"type\":\"header\"}\n").find("not an MCAP file"), std::string::npos);
  EXPECT_NE(refusal("").find("not an MCAP file"), std::string::npos);
  EXPECT_EQ(refusal(bytes.substr(0, 8)), "");  // a recording cut off at once: no records, a warning
  std::filesystem::remove(bad);
  std::filesystem::remove(path);
}

TEST(McapReader, AFileWithoutSummaryOrChunksIsReadRecordByRecord) {
  // As another writer may make one: messages outside chunks, a footer with no summary.
  auto le = [](std::string& o, std::uint64_t v, int n) { for (int i = 0; i < n; ++i) o += static_cast<char>(v >> (8 * i)); };
  auto str = [&](std::string& o, std::string_view v) { le(o, v.size(), 4); o += v; };
  auto record = [&](std::string& o, int op, const std::string& content) { o += static_cast<char>(op); le(o, content.size(), 8); o += content; };
  std::string file("\x89MCAP0\r\n", 8), c;
  str(c, ""); str(c, "hand");
  record(file, 0x01, c);
  c.clear(); le(c, 1, 2); str(c, "s"); str(c, "jsonschema"); str(c, "{}");
  record(file, 0x03, c);
  c.clear(); le(c, 4, 2); le(c, 1, 2); str(c, "/x"); str(c, "json"); le(c, 0, 4);
  record(file, 0x04, c);
  for (int i = 0; i < 3; ++i) {
    c.clear(); le(c, 4, 2); le(c, i, 4); le(c, 100 + i, 8); le(c, 100 + i, 8); c += "{\"i\":" + std::to_string(i) + "}";
    record(file, 0x05, c);
  }
  c.clear(); le(c, 0, 4);
  record(file, 0x0F, c);
  c.clear(); le(c, 0, 8); le(c, 0, 8); le(c, 0, 4);
  record(file, 0x02, c);
  file += std::string("\x89MCAP0\r\n", 8);
  const auto path = std::filesystem::temp_directory_path() / "encircle_mcap_loose.mcap";
  spit(path, file);
  mcap::Reader r(path);
  EXPECT_EQ(r.warning(), "");
  const auto messages = all_messages(r);
  ASSERT_EQ(messages.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(messages[i].first.chunk, mcap::Reader::Message::kNoChunk);
    EXPECT_EQ(messages[i].first.log_time, 100u + i);
    EXPECT_EQ(messages[i].second, "{\"i\":" + std::to_string(i) + "}");
    EXPECT_EQ(r.read(messages[i].first), messages[i].second);
  }
  // Cut inside the last message: the two before it, and a warning.
  spit(path, file.substr(0, file.find("{\"i\":2}") + 3));
  mcap::Reader cut(path);
  EXPECT_EQ(all_messages(cut).size(), 2u);
  EXPECT_NE(cut.warning().find("the file ends inside a record"), std::string::npos) << cut.warning();
  std::filesystem::remove(path);
}

TEST(Foxglove, TimesAreSecondsAndNanosecondsNeverNegative) {
  EXPECT_EQ(foxglove::nanoseconds(1.5), 1'500'000'000u);
  EXPECT_EQ(foxglove::nanoseconds(-2.0), 0u);
  EXPECT_EQ(foxglove::nanoseconds(std::nan("")), 0u);
  Frame f;
  f.t = 2.25;
  f.ranges.assign(2, 1.0);
  f.range_valid.assign(2, 1);
  const auto scene = nlohmann::json::parse(foxglove::scene(f, StepResult{}, {}));
  EXPECT_EQ(scene["entities"][0]["timestamp"], nlohmann::json({{"sec", 2}, {"nsec", 250000000}}));
}

}  // namespace
}  // namespace encircle
