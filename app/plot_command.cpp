#include "app/plot_command.h"

#include "plot/figures.h"
#include "replay/log_reader.h"
#include "app/cli_args.h"

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <filesystem>
#include <limits>
#include <optional>
#include <sstream>

namespace encircle {

namespace {

namespace fs = std::filesystem;

// A figure has at most a few thousand pixel columns; more points than this only cost memory.
constexpr std::size_t kMaxPlottedFrames = 200'000;

struct PlotOptions {
  fs::path log, out;
  std::vector<std::int64_t> steps{110, 240};
  cv::Size size{900, 700};
};

std::optional<PlotOptions> parse(const std::vector<std::string>& args) {
  PlotOptions o;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a.rfind("--", 0) != 0) {
      if (!o.log.empty()) {
        std::fprintf(stderr, "encircle plot: one log at a time ('%s' and '%s')\n", o.log.c_str(), a.c_str());
        return std::nullopt;
      }
      o.log = a;
      continue;
    }
    if (i + 1 >= args.size()) {
      std::fprintf(stderr, "encircle plot: %s needs a value\n", a.c_str());
      return std::nullopt;
    }
    const std::string v = args[++i];
    if (a == "--out") {
      o.out = v;
    } else if (a == "--steps") {
      o.steps.clear();
      std::stringstream ss(v);
      for (std::string s; std::getline(ss, s, ',');) {
        std::int64_t k = 0;
        if (parse_integer(s, 0, std::numeric_limits<std::int64_t>::max(), k)) {
          o.steps.push_back(k);
        } else {
          std::fprintf(stderr, "encircle plot: --steps '%s': '%s' is not a step (a non-negative integer)\n", v.c_str(), s.c_str());
          return std::nullopt;
        }
      }
      if (o.steps.empty() || o.steps.size() > 100) {
        std::fprintf(stderr, "encircle plot: --steps takes 1 to 100 comma-separated steps\n");
        return std::nullopt;
      }
    } else if (a == "--size") {
      int w = 0, h = 0;
      char x = 0;
      std::istringstream in(v);
      if (!(in >> w >> x >> h) || x != 'x' || !in.eof() || w < 300 || h < 200 || w > 8000 || h > 8000) {
        std::fprintf(stderr, "encircle plot: --size '%s' is not WxH with 300 <= W, 200 <= H, both <= 8000\n", v.c_str());
        return std::nullopt;
      }
      o.size = {w, h};
    } else {
      std::fprintf(stderr, "encircle plot: unknown option '%s' (see encircle plot --help)\n", a.c_str());
      return std::nullopt;
    }
  }
  if (o.log.empty() || o.out.empty()) {
    std::fprintf(stderr, "encircle plot: usage: encircle plot LOG --out DIR (see encircle plot --help)\n");
    return std::nullopt;
  }
  return o;
}

std::string title_of(const LogReader& log) {
  const auto& s = log.header().scenario;
  if (s.is_object() && s.contains("name") && s["name"].is_string() && !s["name"].get<std::string>().empty())
    return s["name"].get<std::string>();
  return log.path().stem().string();
}

}  // namespace

void print_plot_help(std::FILE* to) {
  std::fprintf(to,
               "usage: encircle plot LOG --out DIR [--steps K1,K2,...] [--size WxH]\n"
               "Draws the paper's figures from a log as PNG files in DIR (created if missing):\n"
               "  trajectories_kK.png  top-down positions and trails at each step K (default 110,240)\n"
               "  as_error.png         AS error |x_1 + x_2 - 2C| and its components against k\n"
               "  radius.png           r(k) and max_j d_j + b against k\n"
               "  clearance.png        least agent-target distance against k, with b\n"
               "  --size WxH           pixels per figure (default 900x700)\n"
               "A log longer than %zu frames is drawn from every n-th frame.\n",
               kMaxPlottedFrames);
}

int plot_command(const std::vector<std::string>& args) {
  for (const auto& a : args)
    if (a == "--help" || a == "-h") {
      print_plot_help(stdout);
      return 0;
    }
  const auto opt = parse(args);
  if (!opt) return 2;
  std::unique_ptr<LogReader> log;
  try {
    log = std::make_unique<LogReader>(opt->log);
  } catch (const LogError& e) {
    std::fprintf(stderr, "encircle plot: %s\n", e.what());
    return 1;
  }
  if (!log->warning().empty()) std::fprintf(stderr, "encircle plot: note: %s\n", log->warning().c_str());

  const std::size_t n = log->frame_count();
  const std::size_t stride = (n + kMaxPlottedFrames - 1) / kMaxPlottedFrames;
  std::vector<std::size_t> picks;
  for (std::size_t i = 0; i < n; i += stride) picks.push_back(i);
  picks.push_back(n - 1);
  std::vector<std::size_t> snapshot_frames;
  for (std::int64_t k : opt->steps) {
    std::size_t i = log->index_of_step(k);
    if (i >= n) {
      std::fprintf(stderr, "encircle plot: note: the log ends at step %lld; step %lld is drawn at the last step\n",
                   (long long)log->step_of(n - 1), (long long)k);
      i = n - 1;
    }
    snapshot_frames.push_back(i);
    picks.push_back(i);
  }
  std::sort(picks.begin(), picks.end());
  picks.erase(std::unique(picks.begin(), picks.end()), picks.end());

  plot::RunTrace run;
  run.title = title_of(*log);
  run.b = log->header().gains.b;
  log_format::Record rec;
  try {
    for (std::size_t i : picks) {
      log->read(i, rec);
      const Frame& f = rec.frame;
      const StepResult& r = rec.result;
      run.has_truth = run.has_truth || f.has_truth;
      run.k.push_back(f.k);
      run.agents.push_back(f.has_truth ? f.agents_true : f.agents);
      if (f.has_truth) {
        run.targets.push_back(f.targets_true);
        run.center_true.push_back(f.center_true);
      }
      run.center_estimate.push_back(r.center_estimate);
      run.radius.push_back(r.radius);
      run.requirement.push_back(r.radius_requirement);
      run.clearance.push_back(r.clearance);
      run.as_error.push_back(r.as_error);
    }
  } catch (const LogError& e) {
    std::fprintf(stderr, "encircle plot: %s\n", e.what());
    return 1;
  }
  if (run.targets.size() != run.size()) run.targets.clear(), run.center_true.clear(), run.has_truth = false;

  std::error_code ec;
  fs::create_directories(opt->out, ec);
  if (ec) {
    std::fprintf(stderr, "encircle plot: cannot create %s (%s)\n", opt->out.c_str(), ec.message().c_str());
    return 1;
  }
  auto save = [&](const std::string& name, const cv::Mat& img) {
    const fs::path file = opt->out / name;
    bool ok = false;
    try {
      ok = cv::imwrite(file.string(), img);
    } catch (const cv::Exception&) {
      ok = false;
    }
    if (!ok) std::fprintf(stderr, "encircle plot: cannot write %s\n", file.c_str());
    else std::printf("%s\n", file.c_str());
    return ok;
  };
  bool ok = true;
  for (std::size_t s = 0; s < snapshot_frames.size(); ++s) {
    const std::size_t at = std::lower_bound(picks.begin(), picks.end(), snapshot_frames[s]) - picks.begin();
    ok = save("trajectories_k" + std::to_string(opt->steps[s]) + ".png", plot::trajectories(run, at, opt->size)) && ok;
  }
  ok = save("as_error.png", plot::as_error(run, opt->size)) && ok;
  ok = save("radius.png", plot::radius(run, opt->size)) && ok;
  ok = save("clearance.png", plot::clearance(run, opt->size)) && ok;
  return ok ? 0 : 1;
}

}  // namespace encircle
