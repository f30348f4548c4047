// libFuzzer harness: bytes as a log file, opened, indexed and read frame by frame, as replay and upload do.
// Only LogError may come out.
#include "replay/log_reader.h"

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <string>
#include <unistd.h>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace encircle;
  static const std::string path = "/tmp/encircle-fuzz-log-" + std::to_string(::getpid()) + ".jsonl";
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  try {
    LogReader reader(path);
    log_format::Record rec;
    for (std::size_t i = 0; i < reader.frame_count(); ++i) {
      try {
        reader.read(i, rec);
      } catch (const LogError&) {
      }
    }
    (void)reader.gains_at(reader.frame_count() ? reader.step_of(reader.frame_count() - 1) : 0);
    reader.validate_all();
  } catch (const LogError&) {
  }
  std::remove(path.c_str());
  return 0;
}
