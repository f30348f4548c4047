// The MCAP writer's own guarantees (tests/e2e/mcap.test.js reads whole files back with the official readers).
#include "foxglove/channels.h"
#include "mcap/mcap_writer.h"

#include <gtest/gtest.h>

#include <fstream>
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
