// encircle: the program. Subcommands live in their own files; this only dispatches.
#include "app/export_command.h"
#include "app/import_command.h"
#include "app/plot_command.h"
#include "app/run_command.h"
#include "app/serve_command.h"
#include "app/stand_in_command.h"
#include "app/suite_command.h"

#include <csignal>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

namespace {

void usage(std::FILE* to) {
  std::fprintf(to,
               "encircle %s: two drones encircle moving targets from ranges alone\n"
               "usage: encircle <command> [options]\n"
               "  run     run a scenario headless (encircle run --help)\n"
               "  serve   start the dashboard server (encircle serve --help)\n"
               "  export  write a log as CSV or MCAP (encircle export --help)\n"
               "  import  turn recorded trajectories (TUM) into a log of ranges (encircle import --help)\n"
               "  plot    draw the paper's figures from a log as PNG (encircle plot --help)\n"
               "  stand-in  a simulated world over UDP for a pose-stream rig (encircle stand-in --help)\n"
               "  suite   compare the estimators over a suite of scenarios and seeds (encircle suite --help)\n",
               ENCIRCLE_VERSION);
}

}  // namespace

int main(int argc, char** argv) {
  // A file size limit must fail the write (and stop only the recording), not kill the program.
  std::signal(SIGXFSZ, SIG_IGN);
  std::signal(SIGPIPE, SIG_IGN);
  if (argc < 2) {
    usage(stderr);
    return 2;
  }
  const std::string cmd = argv[1];
  const std::vector<std::string> args(argv + 2, argv + argc);
  if (cmd == "run") return encircle::run_command(args);
  if (cmd == "serve") return encircle::serve_command(args);
  if (cmd == "export") return encircle::export_command(args);
  if (cmd == "import") return encircle::import_command(args);
  if (cmd == "plot") return encircle::plot_command(args);
  if (cmd == "suite") return encircle::suite_command(args);
  if (cmd == "stand-in") return encircle::stand_in_command(args);
  if (cmd == "--help" || cmd == "-h" || cmd == "help") {
    usage(stdout);
    return 0;
  }
  if (cmd == "--version") {
    std::printf("encircle %s\n", ENCIRCLE_VERSION);
    return 0;
  }
  std::fprintf(stderr, "encircle: unknown command '%s'\n", cmd.c_str());
  usage(stderr);
  return 2;
}
