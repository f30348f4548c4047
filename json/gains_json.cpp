#include "json/gains_json.h"

#include "json/json_read.h"

#include <cmath>
#include <type_traits>
#include <variant>

namespace encircle {

using json_read::Error;
using nlohmann::json;

Gains parse_gains(const json& j, const std::string& path, Gains g) {
  if (!j.is_object()) throw Error(path, "expected an object of gains, got " + json_read::type_name(j));
  for (const auto& item : j.items()) {
    // Not a structured binding: clang 14 (the fuzz build) cannot capture one in the lambda below.
    const std::string& key = item.key();
    const json& value = item.value();
    const std::string p = json_read::child(path, key);
    const GainField* f = find_gain_field(key);
    if (!f) {
      std::string list;
      for (const auto& gf : gain_fields()) list += (list.empty() ? "" : ", ") + std::string(gf.name);
      throw Error(p, "unknown gain (known: " + list + ")");
    }
    std::visit(
        [&](auto member) {
          using T = std::remove_cvref_t<decltype(g.*member)>;
          if constexpr (std::is_same_v<T, double>) {
            g.*member = json_read::number(value, p);
          } else if constexpr (std::is_same_v<T, int>) {
            const double v = json_read::number(value, p);
            if (v != std::floor(v) || std::fabs(v) > 1e9) throw Error(p, "expected an integer");
            g.*member = static_cast<int>(v);
          } else if constexpr (std::is_same_v<T, bool>) {
            if (!value.is_boolean()) throw Error(p, "expected true or false, got " + json_read::type_name(value));
            g.*member = value.get<bool>();
          } else {
            std::string list;
            for (const auto& n : choice_names(T{})) list += (list.empty() ? "\"" : ", \"") + n + "\"";
            if (!value.is_string() || !parse_choice(value.get<std::string>(), g.*member))
              throw Error(p, "expected one of " + list + ", got " + value.dump());
          }
        },
        f->member);
  }
  return g;
}

json gains_to_json(const Gains& g) {
  json j = json::object();
  for (const auto& f : gain_fields()) {
    std::visit(
        [&](auto member) {
          using T = std::remove_cvref_t<decltype(g.*member)>;
          if constexpr (std::is_enum_v<T>)
            j[f.name] = choice_name(g.*member);
          else
            j[f.name] = g.*member;
        },
        f.member);
  }
  return j;
}

}  // namespace encircle
