#include "json/json_read.h"

#include <cstdio>


#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace encircle::json_read {

std::string type_name(const json& j) {
  switch (j.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return "a boolean";
    case json::value_t::string: return "a string";
    case json::value_t::array: return "an array";
    case json::value_t::object: return "an object";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned:
    case json::value_t::number_float: return "a number";
    default: return "an unsupported value";
  }
}

std::string child(const std::string& path, const std::string& key) { return path.empty() ? key : path + "." + key; }
std::string index(const std::string& path, std::size_t i) { return path + "[" + std::to_string(i) + "]"; }

Object::Object(const json& j, std::string path, std::initializer_list<const char*> allowed)
    : j_(j), path_(std::move(path)) {
  if (!j.is_object()) throw Error(path_, "expected an object, got " + type_name(j));
  for (const auto& [key, value] : j.items()) {
    bool known = false;
    for (const char* a : allowed) known = known || key == a;
    if (!known) {
      std::string list;
      for (const char* a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
      throw Error(child(path_, key), "unknown key (allowed here: " + list + ")");
    }
  }
}

const json& Object::at(const char* key) const {
  if (!j_.contains(key)) throw Error(path_, std::string("missing required key \"") + key + "\"");
  return j_.at(key);
}

double number(const json& j, const std::string& path) {
  if (!j.is_number()) throw Error(path, "expected a number, got " + type_name(j));
  const double v = j.get<double>();
  if (!std::isfinite(v)) throw Error(path, "expected a finite number");
  return v;
}

double Object::number(const char* key) const { return json_read::number(at(key), path(key)); }
double Object::number(const char* key, double fallback) const { return has(key) ? number(key) : fallback; }

std::string format_number(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.6g", v);
  return text;
}

double Object::number_in(const char* key, double fallback, double low, double high) const {
  const double v = number(key, fallback);
  if (!(v >= low && v <= high))
    throw Error(path(key), format_number(v) + " is outside [" + format_number(low) + ", " + format_number(high) + "]");
  return v;
}

std::int64_t Object::integer(const char* key, std::int64_t fallback, std::int64_t low, std::int64_t high) const {
  if (!has(key)) return fallback;
  const json& v = j_.at(key);
  if (!v.is_number_integer() && !v.is_number_unsigned()) {
    if (v.is_number_float()) {
      const double d = v.get<double>();
      if (std::isfinite(d) && d == std::floor(d) && std::fabs(d) < 9e15) {
        const auto i = static_cast<std::int64_t>(d);
        if (i < low || i > high)
          throw Error(path(key), std::to_string(i) + " is outside " + std::to_string(low) + ".." + std::to_string(high));
        return i;
      }
    }
    throw Error(path(key), "expected an integer, got " + type_name(v) + (v.is_number() ? " with a fraction" : ""));
  }
  const bool too_big = v.is_number_unsigned() && v.get<std::uint64_t>() > static_cast<std::uint64_t>(high);
  const std::int64_t i = too_big ? high + 1 : v.get<std::int64_t>();
  if (too_big || i < low || i > high)
    throw Error(path(key), v.dump() + " is outside " + std::to_string(low) + ".." + std::to_string(high));
  return i;
}

bool Object::boolean(const char* key, bool fallback) const {
  if (!has(key)) return fallback;
  const json& v = j_.at(key);
  if (!v.is_boolean()) throw Error(path(key), "expected true or false, got " + type_name(v));
  return v.get<bool>();
}

std::string Object::string(const char* key, const std::string& fallback) const {
  if (!has(key)) return fallback;
  const json& v = j_.at(key);
  if (!v.is_string()) throw Error(path(key), "expected a string, got " + type_name(v));
  return v.get<std::string>();
}

Vec3 vec3(const json& j, const std::string& path) {
  if (!j.is_array() || j.size() != 3)
    throw Error(path, "expected [x, y, z], got " + (j.is_array() ? "an array of " + std::to_string(j.size()) : type_name(j)));
  return Vec3(number(j[0], index(path, 0)), number(j[1], index(path, 1)), number(j[2], index(path, 2)));
}

Vec3 Object::vec3(const char* key) const { return json_read::vec3(at(key), path(key)); }

const json& array(const json& j, const std::string& path, std::size_t min_size, std::size_t max_size) {
  if (!j.is_array()) throw Error(path, "expected an array, got " + type_name(j));
  if (j.size() < min_size || j.size() > max_size)
    throw Error(path, "expected " + std::to_string(min_size) + ".." + std::to_string(max_size) + " entries, got " +
                          std::to_string(j.size()));
  return j;
}

json parse(const std::string& text, const std::string& origin) {
  try {
    return json::parse(text);
  } catch (const json::parse_error& e) {
    std::size_t line = 1, col = 1;
    const std::size_t end = std::min<std::size_t>(e.byte > 0 ? e.byte - 1 : 0, text.size());
    for (std::size_t i = 0; i < end; ++i) {
      if (text[i] == '\n') { ++line; col = 1; } else { ++col; }
    }
    std::string what = e.what();
    const auto cut = what.find("syntax error");
    throw Error(origin, "not valid JSON at line " + std::to_string(line) + ", column " + std::to_string(col) + " (" +
                            (cut == std::string::npos ? what : what.substr(cut)) + ")");
  } catch (const json::exception& e) {
    // Found by fuzz_scenario: a number too large for a double throws out_of_range, not parse_error.
    const std::string what = e.what();
    const auto cut = what.find("] ");
    throw Error(origin, "not valid JSON (" + (cut == std::string::npos ? what : what.substr(cut + 2)) + ")");
  }
}

json read_document(const std::filesystem::path& file, const std::string& noun, std::uintmax_t limit) {
  const std::string name = file.string();
  std::error_code ec;
  // Checked before reading, so that a huge or endless file (a device, a FIFO) is refused without being read.
  const auto size = std::filesystem::file_size(file, ec);
  if (ec) throw Error(name, "cannot read the " + noun + " (" + ec.message() + ")");
  if (size > limit)
    throw Error(name, "the " + noun + " is " + std::to_string(size) + " bytes; the limit is " + std::to_string(limit));
  std::ifstream in(file, std::ios::binary);
  if (!in) throw Error(name, "cannot open the " + noun);
  std::stringstream text;
  text << in.rdbuf();
  return parse(text.str(), name);
}

}  // namespace encircle::json_read
