#include "sensors/range_noise.h"

#include "json/json_read.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace encircle {

namespace {

struct Csv {
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
  int column(const std::string& name, const std::string& file) const {
    for (std::size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return static_cast<int>(i);
    throw std::runtime_error(file + ":1: no column \"" + name + "\"");
  }
};

Csv read_csv(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error(file.string() + ": cannot open");
  Csv csv;
  std::string line;
  if (!std::getline(in, line)) throw std::runtime_error(file.string() + ": empty");
  for (std::stringstream s(line); std::getline(s, line, ',');) csv.header.push_back(line);
  for (std::size_t n = 2; std::getline(in, line); ++n) {
    if (line.empty() || line == "\r") continue;
    std::vector<double> row;
    std::stringstream s(line);
    for (std::string cell; std::getline(s, cell, ',');) {
      char* end = nullptr;
      const double v = std::strtod(cell.c_str(), &end);
      if (end == cell.c_str() || !std::isfinite(v))
        throw std::runtime_error(file.string() + ":" + std::to_string(n) + ": \"" + cell + "\" is not a number");
      row.push_back(v);
    }
    if (row.size() != csv.header.size())
      throw std::runtime_error(file.string() + ":" + std::to_string(n) + ": expected " + std::to_string(csv.header.size()) + " columns");
    csv.rows.push_back(std::move(row));
  }
  return csv;
}

}  // namespace

double RangeNoiseProfile::quantile(double p) const {
  if (quantiles.empty()) return 0.0;
  const double x = std::clamp(p, 0.0, 1.0) * static_cast<double>(quantiles.size() - 1);
  const std::size_t i = std::min(static_cast<std::size_t>(x), quantiles.size() - 2 + (quantiles.size() == 1));
  if (quantiles.size() == 1) return quantiles[0];
  const double u = x - static_cast<double>(i);
  return quantiles[i] + u * (quantiles[i + 1] - quantiles[i]);
}

RangeNoiseProfile uwb_residuals(const std::filesystem::path& dir, std::size_t quantile_count) {
  const auto traj_file = dir / "trajectory.csv";
  const Csv traj = read_csv(traj_file);
  const int tc = traj.column("timestamp", traj_file.string()), xc = traj.column("x", traj_file.string()),
            yc = traj.column("y", traj_file.string()), zc = traj.column("z", traj_file.string());
  std::vector<double> t;
  for (const auto& r : traj.rows) t.push_back(r[tc]);
  if (t.size() < 2 || !std::is_sorted(t.begin(), t.end())) throw std::runtime_error(traj_file.string() + ": timestamps must increase");
  std::vector<double> residuals;
  std::size_t received = 0, missing = 0;
  std::vector<std::filesystem::path> anchors;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().filename().string().rfind("A", 0) == 0 && e.path().extension() == ".csv") anchors.push_back(e.path());
  std::sort(anchors.begin(), anchors.end());
  if (anchors.empty()) throw std::runtime_error(dir.string() + ": no anchor files A*.csv");
  for (const auto& file : anchors) {
    const Csv a = read_csv(file);
    const int sc = a.column("field.stamp", file.string()), ax = a.column("field.x", file.string()),
              ay = a.column("field.y", file.string()), az = a.column("field.z", file.string()),
              dc = a.column("field.distanceFromTag", file.string());
    std::vector<double> stamps;
    for (const auto& r : a.rows) {
      stamps.push_back(r[sc]);
      const auto hi = std::lower_bound(t.begin(), t.end(), r[sc]);
      if (hi == t.begin() || hi == t.end()) continue;  // outside the reference: no truth to compare with
      const std::size_t j = static_cast<std::size_t>(hi - t.begin()), i = j - 1;
      const double u = (r[sc] - t[i]) / (t[j] - t[i]);
      const auto& p = traj.rows[i];
      const auto& q = traj.rows[j];
      const double px = p[xc] + u * (q[xc] - p[xc]), py = p[yc] + u * (q[yc] - p[yc]), pz = p[zc] + u * (q[zc] - p[zc]);
      residuals.push_back(r[dc] - std::sqrt((px - r[ax]) * (px - r[ax]) + (py - r[ay]) * (py - r[ay]) + (pz - r[az]) * (pz - r[az])));
    }
    // Dropouts: gaps longer than 1.5 nominal intervals (the median one) hold samples that never arrived.
    std::vector<double> gaps;
    for (std::size_t k = 1; k < stamps.size(); ++k) gaps.push_back(stamps[k] - stamps[k - 1]);
    if (gaps.empty()) continue;
    std::vector<double> sorted = gaps;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double nominal = sorted[sorted.size() / 2];
    received += stamps.size();
    for (double g : gaps)
      if (g > 1.5 * nominal) missing += static_cast<std::size_t>(std::llround(g / nominal)) - 1;
  }
  if (residuals.size() < 10) throw std::runtime_error(dir.string() + ": fewer than 10 ranges overlap the reference trajectory");
  std::sort(residuals.begin(), residuals.end());
  RangeNoiseProfile p;
  p.source = dir.string();
  p.samples = residuals.size();
  p.dropout = received + missing ? double(missing) / double(received + missing) : 0.0;
  for (std::size_t q = 0; q < quantile_count; ++q) {
    const double x = double(q) / double(quantile_count - 1) * double(residuals.size() - 1);
    const std::size_t i = std::min(static_cast<std::size_t>(x), residuals.size() - 2);
    p.quantiles.push_back(residuals[i] + (x - double(i)) * (residuals[i + 1] - residuals[i]));
  }
  return p;
}

void save_profile(const RangeNoiseProfile& p, const std::filesystem::path& file) {
  const nlohmann::json j = {{"format", "encircle-range-noise"}, {"version", 1}, {"source", p.source},
                            {"samples", p.samples}, {"dropout", p.dropout}, {"quantiles", p.quantiles}};
  std::ofstream out(file);
  out << j.dump(1) << "\n";
  if (!out) throw std::runtime_error(file.string() + ": cannot write");
}

RangeNoiseProfile load_profile(const std::filesystem::path& file) {
  const std::string name = file.string();
  std::ifstream in(file);
  if (!in) throw json_read::Error(name, "cannot open the range noise profile");
  std::stringstream text;
  text << in.rdbuf();
  const auto j = json_read::parse(text.str(), name);
  try {
    json_read::Object o(j, "", {"format", "version", "source", "samples", "dropout", "quantiles"});
    if (o.string("format", "") != "encircle-range-noise") throw json_read::Error("format", "expected \"encircle-range-noise\"");
    RangeNoiseProfile p;
    p.source = o.string("source", "");
    p.dropout = o.number_in("dropout", 0.0, 0.0, 1.0);
    const auto& q = json_read::array(o.at("quantiles"), "quantiles", 2, 100000);
    for (std::size_t i = 0; i < q.size(); ++i) {
      p.quantiles.push_back(json_read::number(q[i], json_read::index("quantiles", i)));
      if (i > 0 && p.quantiles[i] < p.quantiles[i - 1]) throw json_read::Error(json_read::index("quantiles", i), "quantiles must not decrease");
      if (std::abs(p.quantiles[i]) > 100) throw json_read::Error(json_read::index("quantiles", i), "a range error beyond 100 m");
    }
    p.samples = static_cast<std::size_t>(o.integer("samples", 0, 0, std::numeric_limits<std::int64_t>::max()));
    return p;
  } catch (const json_read::Error& e) {
    throw json_read::Error(name + ": " + e.path(), std::string(e.what()).substr(e.path().empty() ? 0 : e.path().size() + 2));
  }
}

}  // namespace encircle
