#pragma once
#include <cstdio>
#include <string>
#include <vector>

namespace encircle {

/// `encircle plot LOG --out DIR [--steps K1,K2] [--size WxH]`: the paper's figures from a log as PNG files.
/// Returns the process exit code; messages go to stderr, the written files' names to stdout.
int plot_command(const std::vector<std::string>& args);
void print_plot_help(std::FILE* to);

}  // namespace encircle
