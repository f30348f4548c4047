#include "app/export_command.h"

#include "replay/mcap_log.h"
#include "replay/log_format.h"
#include "replay/log_reader.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <unistd.h>

namespace encircle {

namespace {

void cell(std::string& row, double v) {
  row += ',';
  if (std::isfinite(v)) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    row += buf;
  }  // empty cell: missing (NaN, unknown)
}
void cells(std::string& row, const Vec3& v) {
  for (int i = 0; i < 3; ++i) cell(row, v[i]);
}

constexpr const char* kUsage =
    "usage: encircle export LOG.jsonl --csv OUT.csv   ('-' writes to stdout; columns: docs/log-format.md)\n"
    "       encircle export LOG.jsonl --mcap OUT.mcap [--compression zstd|none]   (topics: docs/foxglove.md)\n";

/// Every frame and event of the log as MCAP (docs/foxglove.md); an output left incomplete is removed.
int write_mcap(const LogReader& reader, const std::string& out, mcap::Compression compression) {
  try {
    const std::uint64_t messages = export_log(reader, out, compression);
    std::fprintf(stderr, "encircle export: %s: %llu messages from %zu frames\n", out.c_str(),
                 static_cast<unsigned long long>(messages), reader.frame_count());
  } catch (const mcap::WriteError& e) {
    std::fprintf(stderr, "encircle export: %s\n", e.what());
    return 1;
  }
  return 0;
}

}  // namespace

int export_command(const std::vector<std::string>& args) {
  std::string log, csv, mcap_out, compression = "zstd";
  for (std::size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--help" || args[i] == "-h") {
      std::printf("%s", kUsage);
      return 0;
    }
    if (args[i] == "--csv" && i + 1 < args.size()) csv = args[++i];
    else if (args[i] == "--mcap" && i + 1 < args.size()) mcap_out = args[++i];
    else if (args[i] == "--compression" && i + 1 < args.size()) compression = args[++i];
    else if (log.empty() && args[i].rfind("--", 0) != 0) log = args[i];
    else {
      std::fprintf(stderr, "encircle export: unexpected '%s'\n%s", args[i].c_str(), kUsage);
      return 2;
    }
  }
  if (log.empty() || csv.empty() == mcap_out.empty()) {
    std::fprintf(stderr, "encircle export: a log and one of --csv or --mcap\n%s", kUsage);
    return 2;
  }
  if (compression != "zstd" && compression != "none") {
    std::fprintf(stderr, "encircle export: --compression is zstd or none, not '%s'\n", compression.c_str());
    return 2;
  }
  try {
    const LogReader reader(log);
    if (!reader.warning().empty()) std::fprintf(stderr, "encircle export: %s\n", reader.warning().c_str());
    if (!mcap_out.empty())
      return write_mcap(reader, mcap_out, compression == "zstd" ? mcap::Compression::zstd : mcap::Compression::none);
    std::FILE* out = stdout;
    if (csv != "-") {
      const int fd = ::open(csv.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
      if (fd < 0) {
        std::fprintf(stderr, "encircle export: %s: cannot create (%s)\n", csv.c_str(), std::strerror(errno));
        return 1;
      }
      out = ::fdopen(fd, "w");
    }
    const std::size_t m = reader.header().targets;
    log_format::Record rec;
    reader.read(0, rec);
    const bool truth = rec.frame.has_truth;
    std::string head =
        "k,t,x1,y1,z1,x2,y2,z2,chat_x,chat_y,chat_z,hhat_x,hhat_y,hhat_z,radius,radius_requirement,ups_x,ups_y,ups_z,"
        "u1_x,u1_y,u1_z,u2_x,u2_y,u2_z,e_x,e_y,e_z,e_norm,e1_norm,e2_norm,clearance,measured";
    if (truth) head += ",c_x,c_y,c_z,es_norm,x1_true,y1_true,z1_true,x2_true,y2_true,z2_true";
    for (int i = 1; i <= 2; ++i)
      for (std::size_t j = 1; j <= m; ++j) head += ",l" + std::to_string(i) + "_" + std::to_string(j);
    std::fprintf(out, "%s\n", head.c_str());
    for (std::size_t n = 0; n < reader.frame_count(); ++n) {
      reader.read(n, rec);
      const Frame& f = rec.frame;
      const StepResult& r = rec.result;
      std::string row = std::to_string(f.k);
      cell(row, f.t);
      cells(row, f.agents[0]);
      cells(row, f.agents[1]);
      cells(row, r.center_estimate);
      cells(row, r.displacement_prediction);
      cell(row, r.radius);
      cell(row, r.radius_requirement);
      cells(row, r.upsilon);
      cells(row, r.commands[0]);
      cells(row, r.commands[1]);
      cells(row, r.as_error);
      cell(row, r.as_error.norm());
      cell(row, r.agent_errors[0].norm());
      cell(row, r.agent_errors[1].norm());
      cell(row, r.clearance);
      row += r.has(kMeasurementUsed) ? ",1" : ",0";
      if (truth) {
        cells(row, f.center_true);
        cell(row, r.center_error.norm());
        cells(row, f.agents_true[0]);
        cells(row, f.agents_true[1]);
      }
      for (std::size_t i = 0; i < f.ranges.size(); ++i) cell(row, f.range_valid[i] ? f.ranges[i] : NAN);
      std::fprintf(out, "%s\n", row.c_str());
    }
    if (std::fflush(out) != 0 || (out != stdout && std::fclose(out) != 0)) {
      std::fprintf(stderr, "encircle export: %s: write failed (%s)\n", csv.c_str(), std::strerror(errno));
      return 1;
    }
  } catch (const LogError& e) {
    std::fprintf(stderr, "encircle export: %s\n", e.what());
    return 1;
  }
  return 0;
}

}  // namespace encircle
