#pragma once
// Helpers shared by the tests: matrix comparisons that print both sides, the program and temporary folders.
// Nothing here needs more than core/ (simulation_support.h adds scenarios and the closed loop).

#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <sys/wait.h>
#include <unistd.h>

namespace encircle::test {

template <typename A, typename B>
::testing::AssertionResult eigen_near(const char* ea, const char* eb, const char*, const A& a, const B& b, double tol) {
  if (a.rows() == b.rows() && a.cols() == b.cols() && ((a - b).cwiseAbs().maxCoeff() <= tol))
    return ::testing::AssertionSuccess();
  std::ostringstream s;
  s << ea << " and " << eb << " differ by more than " << tol << "\n" << ea << " =\n" << a << "\n" << eb << " =\n" << b;
  return ::testing::AssertionFailure() << s.str();
}
#define EXPECT_EIGEN_NEAR(a, b, tol) EXPECT_PRED_FORMAT3(::encircle::test::eigen_near, a, b, tol)

inline std::string source_dir() { return ENCIRCLE_SOURCE_DIR; }

/// Under AddressSanitizer (whose quarantine keeps freed memory) or ThreadSanitizer (5-15x slower), memory and
/// frame-rate figures say nothing about the program; tests that measure them assert them in plain builds only.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kSanitized = true;
#else
constexpr bool kSanitized = false;
#endif

/// A shell command's exit code, stdout and stderr.
struct Result { int code; std::string out, err; };
inline Result shell(const std::string& command) {
  const auto dir = std::filesystem::temp_directory_path();
  const std::string err_file = (dir / ("encircle_test_err_" + std::to_string(::getpid()))).string();
  const std::string cmd = "sh -c '" + command + "' 2>" + err_file;
  Result r{};
  std::FILE* p = ::popen(cmd.c_str(), "r");
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  r.code = WEXITSTATUS(::pclose(p));
  std::ifstream e(err_file);
  r.err.assign(std::istreambuf_iterator<char>(e), {});
  std::filesystem::remove(err_file);
  return r;
}
/// The built program with `args`.
inline Result run(const std::string& args) { return shell(std::string(ENCIRCLE_BINARY) + " " + args); }

/// A fresh temporary directory for one test.
inline std::filesystem::path temp_dir(const std::string& name) {
  const auto p = std::filesystem::temp_directory_path() / ("encircle_" + std::to_string(::getpid()) + "_" + name);
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p;
}

}  // namespace encircle::test
