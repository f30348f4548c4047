#pragma once
// Strict reading of JSON documents written by people: every mistake is reported with the JSON path where it
// happened ("targets[2].motion.points[5]: expected [k, x, y, z]"), and unknown keys are errors, so a typo is
// never silently ignored. Shared by the scenario and rig loaders, the log reader and the wire protocol (json/: it depends on core and
// nlohmann-json only).
#include "core/types.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <stdexcept>
#include <string>

namespace encircle::json_read {

using nlohmann::json;

/// what() is "path: problem".
class Error : public std::runtime_error {
 public:
  Error(const std::string& path, const std::string& problem)
      : std::runtime_error(path.empty() ? problem : path + ": " + problem), path_(path) {}
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

std::string type_name(const json& j);
/// A number as a person reads it in an error: 6 significant digits, 5e-324 stays 4.94066e-324 (not 0.000000).
std::string format_number(double v);
std::string child(const std::string& path, const std::string& key);
std::string index(const std::string& path, std::size_t i);

/// An object whose keys must all be in `allowed`.
class Object {
 public:
  Object(const json& j, std::string path, std::initializer_list<const char*> allowed);

  bool has(const char* key) const { return j_.contains(key); }
  const json& at(const char* key) const;  ///< required
  std::string path(const char* key) const { return child(path_, key); }
  const std::string& path() const { return path_; }

  double number(const char* key) const;
  double number(const char* key, double fallback) const;
  double number_in(const char* key, double fallback, double low, double high) const;  ///< closed range
  std::int64_t integer(const char* key, std::int64_t fallback, std::int64_t low, std::int64_t high) const;
  bool boolean(const char* key, bool fallback) const;
  std::string string(const char* key, const std::string& fallback) const;
  Vec3 vec3(const char* key) const;

 private:
  const json& j_;
  std::string path_;
};

double number(const json& j, const std::string& path);
Vec3 vec3(const json& j, const std::string& path);
const json& array(const json& j, const std::string& path, std::size_t min_size, std::size_t max_size);

/// Parses text, turning nlohmann's byte offset into "line L, column C".
json parse(const std::string& text, const std::string& origin);

/// Reads and parses a JSON file of at most `limit` bytes; `noun` names it in errors ("the rig file is ... bytes").
json read_document(const std::filesystem::path& file, const std::string& noun, std::uintmax_t limit);

}  // namespace encircle::json_read
