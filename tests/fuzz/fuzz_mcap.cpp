// libFuzzer harness: bytes as an MCAP file, opened by the MCAP reader (footer, summary, chunk indexes, or a scan of
// a cut-off file), every message visited and read back through its chunk, as an MCAP log's replay does; then the
// same file through LogReader. Only ReadError and LogError may come out, and a message read back is the one met.
#include "mcap/mcap_reader.h"
#include "replay/log_reader.h"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <unistd.h>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace encircle;
  static const std::string path = "/tmp/encircle-fuzz-mcap-" + std::to_string(::getpid()) + ".mcap";
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  try {
    mcap::Reader reader(path);
    std::vector<std::pair<mcap::Reader::Message, std::string>> seen;
    reader.for_each([&](const mcap::Reader::Message& m, std::string_view bytes) {
      if (!reader.channels().count(m.channel)) std::abort();  // a message on a channel never defined
      if (seen.size() < 64) seen.emplace_back(m, std::string(bytes));
    });
    for (auto it = seen.rbegin(); it != seen.rend(); ++it)  // backwards: through the chunk cache both ways
      if (reader.read(it->first) != it->second) std::abort();
  } catch (const mcap::ReadError&) {
  }
  try {
    LogReader log(path);
    log_format::Record rec;
    for (std::size_t i = 0; i < log.frame_count(); ++i) {
      try {
        log.read(i, rec);
      } catch (const LogError&) {
      }
    }
  } catch (const LogError&) {
  }
  std::remove(path.c_str());
  return 0;
}
