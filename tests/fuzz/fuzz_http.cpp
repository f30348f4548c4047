// libFuzzer harness: bytes as an HTTP request head, parsed by Beast as the server does, then every decision the
// server takes from a head alone (http_policy.h): Host, upload, upgrade, token, static file. Never crashes, and
// what it lets through keeps the promises: a static file lies inside the web root and is never a package or test
// file, an accepted upload name is a plain .jsonl or .mcap name.
#include "server/http_policy.h"

#include <boost/beast/core/flat_buffer.hpp>
#include <boost/beast/http.hpp>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <unistd.h>

namespace {

namespace fs = std::filesystem;

/// A small dashboard folder: what may be served beside what must never be.
const fs::path& web_root() {
  static const fs::path root = [] {
    const fs::path r = fs::temp_directory_path() / ("encircle-fuzz-web-" + std::to_string(::getpid()));
    fs::create_directories(r / "node_modules" / "uplot" / "dist");
    fs::create_directories(r / "node_modules" / "ws");
    fs::create_directories(r / "tests");
    for (const char* f : {"index.html", "app.js", "style.css", "package.json", "package-lock.json", ".secret.js",
                          "node_modules/uplot/dist/uPlot.iife.min.js", "node_modules/uplot/package.json",
                          "node_modules/ws/index.js", "tests/t.js"})
      std::ofstream(r / f) << "x";
    std::error_code ec;
    fs::create_symlink("/etc/hostname", r / "out.js", ec);
    return fs::canonical(r);
  }();
  return root;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace encircle;
  namespace http = boost::beast::http;
  http::request_parser<http::empty_body> parser;
  parser.header_limit(8 * 1024);
  parser.eager(false);
  boost::beast::error_code ec;
  parser.put(boost::asio::buffer(data, size), ec);
  if (ec || !parser.is_header_done()) return 0;
  const auto& head = parser.get().base();
  static http_policy::Policy policy = [] {
    http_policy::Policy p;
    p.allowed_hosts = {"encircle.lan"};
    p.control_token = "t%k";
    return p;
  }();
  (void)http_policy::check_host(policy, head);
  std::string subprotocol;
  (void)http_policy::check_upgrade(policy, head, subprotocol);
  const std::string target(head.target());
  if (!http_policy::check_upload(policy, head)) {
    const auto name = http_policy::query_value(target, "name");
    if (!name || !http_policy::is_plain_file_name(*name) || !(name->ends_with(".jsonl") || name->ends_with(".mcap"))) std::abort();
  }
  (void)http_policy::token_in_query(policy, target);
  const fs::path file = http_policy::resolve_static(web_root(), target);
  if (!file.empty()) {
    const std::string rel = file.lexically_relative(web_root()).string();
    if (rel.rfind("..", 0) == 0) std::abort();
    if (rel.find("node_modules/") == 0 && rel.rfind("node_modules/uplot/dist/", 0) != 0) std::abort();
    if (rel.find("package") != std::string::npos || rel.find("tests/") == 0 || rel.front() == '.') std::abort();
  }
  (void)http_policy::is_plain_file_name(target);
  return 0;
}
