#include "app/import_command.h"

#include "app/cli_args.h"
#include "core/closed_loop.h"
#include "replay/log_format.h"
#include "replay/run_log.h"
#include "sensors/range_noise.h"
#include "sensors/tum.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <cstdio>
#include <optional>
#include <random>

namespace encircle {

namespace {

struct Body {
  std::string file;
  Vec3 offset = Vec3::Zero();
  Trajectory trajectory;
};

/// "FILE" or "FILE@dx,dy,dz".
std::optional<Body> parse_body(const std::string& arg) {
  Body b;
  const auto at = arg.rfind('@');
  b.file = arg.substr(0, at);
  if (at != std::string::npos) {
    double x, y, z;
    char c1, c2;
    std::istringstream in(arg.substr(at + 1));
    if (!(in >> x >> c1 >> y >> c2 >> z) || c1 != ',' || c2 != ',') return std::nullopt;
    b.offset = Vec3(x, y, z);
  }
  return b;
}

std::optional<Vec3> parse_vec(const std::string& s) {
  double x, y, z;
  char c1, c2;
  std::istringstream in(s);
  if (!(in >> x >> c1 >> y >> c2 >> z) || c1 != ',' || c2 != ',') return std::nullopt;
  return Vec3(x, y, z);
}

/// The recorded flight as the loop's input, step by step (open loop: the agents fly as recorded, whatever the
/// commands): ranges between the interpolated poses, plus noise; displacements from the agents' successive poses.
class TumFlight final : public LoopPort {
 public:
  TumFlight(const std::optional<Body> (&agents)[2], const std::vector<Body>& targets, double dt, double max_gap,
            double sigma, std::uint64_t seed)
      : agents_{&*agents[0], &*agents[1]}, targets_(targets), dt_(dt), max_gap_(max_gap), sigma_(sigma), rng_(seed) {
    const std::size_t m = targets_.size();
    frame_.ranges.resize(2 * m);
    frame_.range_valid.resize(2 * m);
    frame_.targets_true.resize(m);
    frame_.has_truth = true;
    for (int i = 0; i < 2; ++i) held_[i] = position(*agents_[i], 0).value_or(Vec3::Zero());
    fill(0);
  }
  const Frame& frame() const override { return frame_; }
  void apply(const std::array<Vec3, 2>&) override { fill(frame_.k + 1); }

 private:
  std::optional<Vec3> position(const Body& b, std::int64_t k) const {
    auto p = b.trajectory.at(static_cast<double>(k) * dt_, max_gap_);
    if (p) *p += b.offset;
    return p;
  }
  bool center_at(std::int64_t k, Vec3& c) const {
    c.setZero();
    for (const Body& b : targets_) {
      const auto p = position(b, k);
      if (!p) return false;
      c += *p / static_cast<double>(targets_.size());
    }
    return true;
  }
  void fill(std::int64_t k) {
    Frame& f = frame_;
    const std::size_t m = targets_.size();
    f.k = k;
    f.t = static_cast<double>(k) * dt_;
    std::array<bool, 2> seen{};
    for (int i = 0; i < 2; ++i) {
      const auto p = position(*agents_[i], k);
      seen[i] = p.has_value();
      const Vec3 now = p.value_or(held_[i]);  // no pose: the agent is taken to hold still, its ranges missing
      f.displacements[i] = k == 0 ? Vec3::Zero() : Vec3(now - held_[i]);
      held_[i] = now;
      f.agents[i] = f.agents_true[i] = now;
    }
    for (std::size_t j = 0; j < m; ++j) {
      const auto s = position(targets_[j], k);
      if (s) f.targets_true[j] = *s;
      for (int i = 0; i < 2; ++i) {
        const bool ok = s && seen[i];
        f.range_valid[i * m + j] = ok;
        f.ranges[i * m + j] = ok ? (f.agents[i] - *s).norm() + (sigma_ > 0 ? sigma_ * noise_(rng_) : 0.0) : NAN;
      }
    }
    Vec3 c, c_next;
    const bool have_c = center_at(k, c);
    f.center_true = have_c ? c : f.center_true;
    f.center_displacement_true = have_c && center_at(k + 1, c_next) ? Vec3(c_next - c) : Vec3::Zero();
  }

  std::array<const Body*, 2> agents_;
  const std::vector<Body>& targets_;
  double dt_, max_gap_, sigma_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> noise_{0.0, 1.0};
  std::array<Vec3, 2> held_{Vec3::Zero(), Vec3::Zero()};
  Frame frame_;
};

void usage(std::FILE* to) {
  std::fprintf(to,
               "usage: encircle import tum --agent1 FILE[@dx,dy,dz] --agent2 FILE[@dx,dy,dz]\n"
               "                           --target FILE[@dx,dy,dz] [--target ...] --out LOG.jsonl|LOG.mcap\n"
               "                           [--dt S] [--max-gap S] [--range-sigma M] [--seed N] [--center-estimate x,y,z]\n"
               "  Each file's first pose is time 0; step k is at k dt (default 1/7 s, the paper's flight rate).\n"
               "  Positions are interpolated linearly, never extrapolated, and not across gaps over --max-gap\n"
               "  (default 0.5 s): a body without a pose at a step has its ranges missing there. Ranges are the\n"
               "  distances between the interpolated poses (plus Gaussian noise of --range-sigma); displacements\n"
               "  are the agents' successive poses. The loop is run with the paper's gains to fill the results;\n"
               "  replay the log, or use it as recorded range input to try other gains.\n");
}

int import_tum(const std::vector<std::string>& args) {
  std::optional<Body> agent[2];
  std::vector<Body> targets;
  std::string out;
  double dt = 1.0 / 7.0, max_gap = 0.5, sigma = 0.0;
  std::uint64_t seed = 1;
  std::optional<Vec3> center;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "--help" || a == "-h") {
      usage(stdout);
      return 0;
    }
    if (i + 1 >= args.size()) {
      std::fprintf(stderr, "encircle import tum: %s needs a value\n", a.c_str());
      return 2;
    }
    const std::string v = args[++i];
    auto bad = [&](const char* what) {
      std::fprintf(stderr, "encircle import tum: %s '%s' is not %s\n", a.c_str(), v.c_str(), what);
      return 2;
    };
    if (a == "--agent1" || a == "--agent2" || a == "--target") {
      auto b = parse_body(v);
      if (!b) return bad("FILE or FILE@dx,dy,dz");
      if (a == "--target") targets.push_back(*b);
      else agent[a == "--agent2"] = b;
    } else if (a == "--out") {
      out = v;
    } else if (a == "--dt") {
      if (!parse_number(v, 1e-3, 60, dt)) return bad("a step from 0.001 to 60 s");
    } else if (a == "--max-gap") {
      if (!parse_number(v, 1e-6, 3600, max_gap)) return bad("a number of seconds from 1e-6 to 3600");
    } else if (a == "--range-sigma") {
      if (!parse_number(v, 0, 100, sigma)) return bad("a noise from 0 to 100 m");
    } else if (a == "--seed") {
      std::int64_t n = 0;
      if (!parse_integer(v, 0, std::numeric_limits<std::int64_t>::max(), n)) return bad("a non-negative integer");
      seed = static_cast<std::uint64_t>(n);
    } else if (a == "--center-estimate") {
      center = parse_vec(v);
      if (!center) return bad("x,y,z");
    } else {
      std::fprintf(stderr, "encircle import tum: unknown option '%s'\n", a.c_str());
      return 2;
    }
  }
  if (!agent[0] || !agent[1] || targets.empty() || out.empty()) {
    std::fprintf(stderr, "encircle import tum: --agent1, --agent2, at least one --target and --out are required\n");
    usage(stderr);
    return 2;
  }
  double duration = 1e300;
  try {
    for (Body* b : {&*agent[0], &*agent[1]}) b->trajectory = load_tum(b->file);
    for (Body& b : targets) b.trajectory = load_tum(b.file);
  } catch (const TrajectoryError& e) {
    std::fprintf(stderr, "encircle import tum: %s\n", e.what());
    return 1;
  }
  for (const Body* b : {&*agent[0], &*agent[1]}) duration = std::min(duration, b->trajectory.duration());
  for (const Body& b : targets) duration = std::min(duration, b.trajectory.duration());
  const std::size_t m = targets.size();
  const std::int64_t steps = static_cast<std::int64_t>(std::floor(duration / dt + 1e-9)) + 1;

  auto position = [&](const Body& b, std::int64_t k) -> std::optional<Vec3> {
    auto p = b.trajectory.at(static_cast<double>(k) * dt, max_gap);
    if (p) *p += b.offset;
    return p;
  };
  log_format::Header h;
  h.program = std::string("encircle ") + ENCIRCLE_VERSION;
  h.created = log_format::utc_now_iso8601();
  nlohmann::json files = nlohmann::json::array();
  for (const Body& b : targets) files.push_back({{"file", b.file}, {"offset", log_format::vec(b.offset)}});
  h.source = {{"kind", "tum"},
              {"agents", {{{"file", agent[0]->file}, {"offset", log_format::vec(agent[0]->offset)}},
                          {{"file", agent[1]->file}, {"offset", log_format::vec(agent[1]->offset)}}}},
              {"targets", files}, {"max_gap", max_gap}, {"range_sigma", sigma}, {"seed", seed}};
  h.targets = m;
  h.dt = dt;
  const auto a0 = position(*agent[0], 0), a1 = position(*agent[1], 0);
  if (!a0 || !a1) {
    std::fprintf(stderr, "encircle import tum: the agents have no pose at time 0\n");
    return 1;
  }
  h.setup.center_estimate = center.value_or(Vec3(0.5 * (*a0 + *a1)));
  h.setup.target_weights.assign(m, 1.0 / m);
  RunLog log;  // JSON lines, or MCAP for a name ending in .mcap
  if (!log.open(out, h)) {
    std::fprintf(stderr, "encircle import tum: %s\n", log.error().c_str());
    return 1;
  }

  TumFlight flight(agent, targets, dt, max_gap, sigma, seed);
  ClosedLoop closed(h.gains, h.setup);
  std::size_t missing = 0;
  for (std::int64_t k = 0; k < steps && log.is_open(); ++k)
    closed.step(flight, [&](const Frame& f, const StepResult& r) {
      missing += std::count(f.range_valid.begin(), f.range_valid.end(), 0);
      if (!log.frame(f, r, {})) log.close();  // the error is kept for the report below
    });
  log.close();
  if (!log.error().empty()) {
    std::fprintf(stderr, "encircle import tum: %s\n", log.error().c_str());
    return 1;
  }
  std::size_t dups = 0, disorder = 0;
  for (const Body* b : {&*agent[0], &*agent[1]}) dups += b->trajectory.duplicates, disorder += b->trajectory.out_of_order;
  for (const Body& b : targets) dups += b.trajectory.duplicates, disorder += b.trajectory.out_of_order;
  std::fprintf(stderr, "encircle import tum: %lld steps of %.4f s into %s; %zu ranges missing; %zu duplicate and %zu out-of-order poses dropped\n",
               static_cast<long long>(steps), dt, out.c_str(), missing, dups, disorder);
  return 0;
}

int import_uwb(const std::vector<std::string>& args) {
  std::string dir, out;
  for (std::size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--out" && i + 1 < args.size()) out = args[++i];
    else if (dir.empty() && args[i].rfind("--", 0) != 0) dir = args[i];
    else {
      std::fprintf(stderr, "encircle import uwb: unexpected '%s'\n", args[i].c_str());
      return 2;
    }
  }
  if (dir.empty() || out.empty()) {
    std::fprintf(stderr, "usage: encircle import uwb DIR --out PROFILE.json\n"
                         "  DIR holds A*.csv (one per anchor) and trajectory.csv (the tag's reference path), as in\n"
                         "  the UWB-dataset; the profile is the distribution of measured range - reference distance.\n");
    return 2;
  }
  try {
    const RangeNoiseProfile p = uwb_residuals(dir);
    save_profile(p, out);
    std::fprintf(stderr, "encircle import uwb: %zu ranges; residual median %+.3f m, 5-95 %% %+.3f to %+.3f m; "
                         "dropout %.1f %%; profile in %s\n",
                 p.samples, p.quantile(0.5), p.quantile(0.05), p.quantile(0.95), 100 * p.dropout, out.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "encircle import uwb: %s\n", e.what());
    return 1;
  }
  return 0;
}

}  // namespace

int import_command(const std::vector<std::string>& args) {
  if (args.empty() || args[0] == "--help" || args[0] == "-h") {
    usage(args.empty() ? stderr : stdout);
    return args.empty() ? 2 : 0;
  }
  if (args[0] == "tum") return import_tum({args.begin() + 1, args.end()});
  if (args[0] == "uwb") return import_uwb({args.begin() + 1, args.end()});
  std::fprintf(stderr, "encircle import: unknown format '%s' (known: tum, uwb)\n", args[0].c_str());
  return 2;
}

}  // namespace encircle
