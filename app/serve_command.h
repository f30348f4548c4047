#pragma once
#include <cstdio>
#include <string>
#include <vector>

namespace encircle {

/// `encircle serve [--host H] [--port P] [--scenario FILE] ...`: runs until SIGINT or SIGTERM.
int serve_command(const std::vector<std::string>& args);

}  // namespace encircle
