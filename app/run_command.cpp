#include "app/run_command.h"

#include "core/closed_loop.h"
#include "replay/log_format.h"
#include "replay/run_log.h"
#include "json/json_read.h"
#include "sensors/scenario.h"
#include "sensors/rig.h"
#include "sensors/simulator.h"
#include "app/cli_args.h"
#include "sensors/rig_source.h"

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include <chrono>
#include <filesystem>
#include <cstdio>
#include <optional>
#include <thread>
#include <unistd.h>

namespace encircle {

namespace {

struct RunOptions {
  std::string scenario;
  std::string rig;
  std::string out;
  std::string save_frames;
  std::optional<std::int64_t> steps;
  std::optional<std::uint64_t> seed;
  std::string estimator;
  std::string controller;
  std::int64_t settle = 50;
  bool summary = false;
};

std::optional<RunOptions> parse(const std::vector<std::string>& args) {
  RunOptions o;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    auto value = [&]() -> std::optional<std::string> {
      if (i + 1 >= args.size()) {
        std::fprintf(stderr, "encircle run: %s needs a value\n", a.c_str());
        return std::nullopt;
      }
      return args[++i];
    };
    std::int64_t n = 0;
    if (a == "--scenario") {
      auto v = value(); if (!v) return std::nullopt; o.scenario = *v;
    } else if (a == "--rig") {
      auto v = value(); if (!v) return std::nullopt; o.rig = *v;
    } else if (a == "--out") {
      auto v = value(); if (!v) return std::nullopt; o.out = *v;
    } else if (a == "--save-frames") {
      auto v = value(); if (!v) return std::nullopt; o.save_frames = *v;
    } else if (a == "--steps") {
      auto v = value(); if (!v) return std::nullopt;
      if (!parse_integer(*v, 1, kMaxSteps, n)) {
        std::fprintf(stderr, "encircle run: --steps '%s' is not an integer in 1..%lld\n", v->c_str(), (long long)kMaxSteps);
        return std::nullopt;
      }
      o.steps = n;
    } else if (a == "--seed") {
      auto v = value(); if (!v) return std::nullopt;
      if (!parse_integer(*v, 0, std::numeric_limits<std::int64_t>::max(), n)) {
        std::fprintf(stderr, "encircle run: --seed '%s' is not a non-negative integer\n", v->c_str());
        return std::nullopt;
      }
      o.seed = static_cast<std::uint64_t>(n);
    } else if (a == "--estimator") {
      auto v = value(); if (!v) return std::nullopt; o.estimator = *v;
    } else if (a == "--controller") {
      auto v = value(); if (!v) return std::nullopt; o.controller = *v;
    } else if (a == "--settle") {
      auto v = value(); if (!v) return std::nullopt;
      if (!parse_integer(*v, 0, kMaxSteps, n)) {
        std::fprintf(stderr, "encircle run: --settle '%s' is not a non-negative integer\n", v->c_str());
        return std::nullopt;
      }
      o.settle = n;
    } else if (a == "--summary") {
      o.summary = true;
    } else {
      std::fprintf(stderr, "encircle run: unknown option '%s' (see encircle run --help)\n", a.c_str());
      return std::nullopt;
    }
  }
  if (o.scenario.empty() == o.rig.empty()) {
    std::fprintf(stderr, "encircle run: give --scenario FILE or --rig FILE, one of them (see encircle run --help)\n");
    return std::nullopt;
  }
  if (!o.save_frames.empty() && o.scenario.empty()) {
    std::fprintf(stderr, "encircle run: --save-frames needs a --scenario with a camera sensor\n");
    return std::nullopt;
  }
  return o;
}

void progress(std::int64_t done, std::int64_t total, double seconds) {
  const double rate = seconds > 0 ? done / seconds : 0.0;
  const double left = rate > 0 ? (total - done) / rate : 0.0;
  std::fprintf(stderr, "\rstep %lld/%lld  %.0f steps/s  %.1f s left   ", (long long)done, (long long)total, rate, left);
}

}  // namespace

void print_run_help(std::FILE* to) {
  std::fprintf(to,
               "usage: encircle run (--scenario FILE.json | --rig FILE.json) [--out LOG.jsonl|LOG.mcap] [--steps N] [--seed S]\n"
               "                    [--estimator NAME] [--controller NAME] [--settle K] [--summary] [--save-frames DIR]\n"
               "  --scenario FILE   a simulated run (docs/scenario-format.md)\n"
               "  --rig FILE        ranges from outside: pose streams (UDP, TUM files) or cameras (docs/sources.md);\n"
               "                    a live rig waits for its poses and needs --steps\n"
               "  --out LOG         write the log (docs/log-format.md): JSON lines, or MCAP for a name ending in .mcap;\n"
               "                    '-' writes JSON lines to stdout; none: no log\n"
               "  --steps N         run N steps instead of the scenario's or rig's\n"
               "  --seed S          seed for every random draw instead of the scenario's noise.seed\n"
               "  --estimator NAME  centre estimator:\n"
               "                      paper   the paper's FWNN displacement predictor + RLS (12)-(15)\n"
               "                      kalman  constant-velocity Kalman filter on [C, h], same measurement (9)\n"
               "                      imm     interacting multiple models (constant velocity, acceleration, turn),\n"
               "                              for manoeuvring groups, same measurement (9)\n"
               "                    (default: the scenario's gains.estimator, else paper)\n"
               "  --controller NAME agents' controller:\n"
               "                      paper        the DASC (18) as published\n"
               "                      feedforward  (18) steering to where the agent's point on the circle will be\n"
               "                    (default: the scenario's gains.controller, else paper)\n"
               "  --settle K        summary errors count from step K on (default 50)\n"
               "  --summary         print one JSON object of headline figures to stdout\n"
               "  --save-frames DIR a scenario with a camera sensor: write each agent's rendered image of each step, the\n"
               "                    markers found drawn, as DIR/k000123-agent1.jpg (DIR new or empty; at most 100000 images)\n");
}

int run_command(const std::vector<std::string>& args) {
  for (const auto& a : args)
    if (a == "--help" || a == "-h") {
      print_run_help(stdout);
      return 0;
    }
  const auto opt = parse(args);
  if (!opt) return 2;
  // One loop over either source: the simulator (closed loop) or a rig (sensors/rig.h, server/rig_source.h).
  std::unique_ptr<RangeSource> source;
  RigSource* rig = nullptr;
  log_format::Header header;
  Gains gains;
  LoopSetup setup;
  std::int64_t steps = 0;
  std::uint64_t seed = 0;
  try {
    if (!opt->scenario.empty()) {
      const Scenario scenario = load_scenario(opt->scenario);
      seed = opt->seed.value_or(scenario.noise.seed);
      source = std::make_unique<Simulator>(scenario, seed);
      header = log_format::simulation_header(scenario, seed, opt->scenario);
      gains = scenario.gains;
      setup = {scenario.center_estimate, scenario.target_weights()};
      steps = opt->steps.value_or(scenario.steps);
    } else {
      Rig r = load_rig(opt->rig);
      if (opt->seed) r.seed = *opt->seed;
      seed = r.seed;
      auto s = std::make_unique<RigSource>(r);
      rig = s.get();
      header = log_format::rig_header(r, opt->rig);
      gains = r.gains;
      setup = header.setup;
      if (s->length() < 0 && !opt->steps) {
        std::fprintf(stderr, "encircle run: %s: a live rig has no end of its own; give --steps N\n", opt->rig.c_str());
        return 2;
      }
      steps = opt->steps ? (s->length() < 0 ? *opt->steps : std::min(*opt->steps, s->length())) : s->length();
      if (r.listen) std::fprintf(stderr, "encircle run: waiting for poses on udp %s:%u\n", r.listen->host.c_str(), unsigned(s->listen_port()));
      source = std::move(s);
    }
  } catch (const json_read::Error& e) {
    std::fprintf(stderr, "encircle run: %s\n", e.what());
    return 1;
  } catch (const RigError& e) {
    std::fprintf(stderr, "encircle run: %s: %s\n", opt->rig.c_str(), e.what());
    return 1;
  }
  if (!opt->estimator.empty() && !parse_choice(opt->estimator, gains.estimator)) {
    std::fprintf(stderr, "encircle run: unknown estimator '%s' (known: %s)\n", opt->estimator.c_str(),
                 choice_list(EstimatorKind{}).c_str());
    return 2;
  }
  if (!opt->controller.empty() && !parse_choice(opt->controller, gains.controller)) {
    std::fprintf(stderr, "encircle run: unknown controller '%s' (known: %s)\n", opt->controller.c_str(),
                 choice_list(ControllerKind{}).c_str());
    return 2;
  }
  header.gains = gains;
  const bool log_to_stdout = opt->out == "-";
  if (log_to_stdout && opt->summary) {
    std::fprintf(stderr, "encircle run: --out - and --summary both write to stdout; choose one\n");
    return 2;
  }

  const Simulator* simulator = dynamic_cast<const Simulator*>(source.get());
  const CameraSensor* camera = simulator ? simulator->camera() : nullptr;
  const std::filesystem::path frames_dir = opt->save_frames;
  if (!frames_dir.empty()) {
    if (!camera) {
      std::fprintf(stderr, "encircle run: --save-frames: %s has no camera sensor (\"sensor\": {\"type\": \"camera\"})\n", opt->scenario.c_str());
      return 2;
    }
    std::error_code ec;
    std::filesystem::create_directories(frames_dir, ec);
    if (ec || !std::filesystem::is_directory(frames_dir)) {
      std::fprintf(stderr, "encircle run: --save-frames %s: cannot make the folder (%s)\n", frames_dir.c_str(), ec.message().c_str());
      return 1;
    }
    if (!std::filesystem::is_empty(frames_dir, ec)) {
      std::fprintf(stderr, "encircle run: --save-frames %s: the folder is not empty; frames are never written over others\n", frames_dir.c_str());
      return 1;
    }
  }
  constexpr std::uint64_t kMaxSavedFrames = 100'000;
  std::uint64_t frames_saved = 0;
  bool frames_failed = false;
  auto save_frames = [&](std::int64_t k) {
    if (frames_dir.empty() || frames_failed || camera->image_step() != k) return;
    if (frames_saved >= kMaxSavedFrames) {
      frames_failed = true;
      std::fprintf(stderr, "encircle run: --save-frames: %llu images written, the limit; the run goes on without more\n",
                   static_cast<unsigned long long>(frames_saved));
      return;
    }
    for (int i = 0; i < 2; ++i) {
      char name[64];
      std::snprintf(name, sizeof name, "k%06lld-agent%d.jpg", static_cast<long long>(k), i + 1);
      const std::filesystem::path file = frames_dir / name;
      bool ok = false;
      try {
        ok = cv::imwrite(file.string(), camera->annotated(i), {cv::IMWRITE_JPEG_QUALITY, 85});
      } catch (const cv::Exception&) {
        ok = false;
      }
      if (!ok) {
        frames_failed = true;
        std::fprintf(stderr, "encircle run: --save-frames: cannot write %s; the run goes on without frames\n", file.c_str());
        return;
      }
      ++frames_saved;
    }
  };

  RunLog log;  // JSON lines, or MCAP for a name ending in .mcap
  if (!opt->out.empty() && !log.open(opt->out, header)) {
    std::fprintf(stderr, "encircle run: %s\n", log.error().c_str());
    return 1;
  }

  ClosedLoop closed(gains, setup, opt->settle);
  RangeStatistics ranges;
  std::vector<std::string> outside;
  for (const auto& p : validate(gains))
    if (p.severity == GainProblem::Severity::outside_proof) {
      outside.push_back(p.field);
      std::fprintf(stderr, "encircle run: note: %s\n", p.message.c_str());
    }
  const double wait_limit = rig ? rig->rig().silence_timeout : 0.0;
  if (rig && (rig->rig().listen || !rig->started())) {
    // A live run begins when every body has sent a pose (and every live camera an image); until then there is
    // no step 0 to compute.
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    auto begun = [&] { return source->ready() && source->started(); };
    while (!begun() && std::chrono::steady_clock::now() < until)
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    if (!begun()) {
      std::fprintf(stderr, "encircle run: %s has not begun in 60 s (a pose from every body, an image from every "
                   "camera); stopping. What arrived: %s\n", rig->describe().c_str(), rig->status().dump().c_str());
      return 1;
    }
  }

  const bool show_progress = isatty(STDERR_FILENO) && steps >= 20000;
  const auto start = std::chrono::steady_clock::now();
  auto last_progress = start;
  bool log_failed = false;
  for (std::int64_t k = 0; k < steps; ++k) {
    if (!source->ready()) {
      // A live rig: wait for this step's poses, but never longer than its silence timeout.
      const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(wait_limit);
      while (!source->ready() && std::chrono::steady_clock::now() < until)
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    closed.step(*source, [&](const Frame& f, const StepResult& r) {
      save_frames(f.k);
      ranges.add(f);
      if (log.is_open() && !log.frame(f, r, outside) && !log_failed) {
        log_failed = true;
        std::fprintf(stderr, "encircle run: %s; the run goes on without it\n", log.error().c_str());
      }
    });
    if (show_progress && (k & 1023) == 0) {
      const auto now = std::chrono::steady_clock::now();
      if (now - last_progress > std::chrono::milliseconds(250)) {
        last_progress = now;
        progress(k + 1, steps, std::chrono::duration<double>(now - start).count());
      }
    }
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (show_progress) std::fprintf(stderr, "\r%80s\r", "");
  log.close();
  if (!log_failed && !log.error().empty()) {
    log_failed = true;
    std::fprintf(stderr, "encircle run: %s\n", log.error().c_str());
  }

  const RunStatistics& stats = closed.statistics();
  if (opt->summary) {
    auto finite_or_null = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
    nlohmann::json s{{opt->rig.empty() ? "scenario" : "rig", opt->rig.empty() ? opt->scenario : opt->rig},
                     {"estimator", choice_name(gains.estimator)},
                     {"controller", choice_name(gains.controller)},
                     {"seed", seed},
                     {"steps", stats.steps},
                     {"settle_step", stats.settle_step},
                     {"errors_from_truth", stats.errors_from_truth},
                     {"as_error_max", stats.as_error_max},
                     {"as_error_mean", stats.as_error_mean()},
                     {"center_error_max", stats.center_error_max},
                     {"center_error_mean", stats.center_error_mean()},
                     {"agent_error_mean", stats.agent_error_mean()},
                     {"clearance_min", finite_or_null(stats.clearance_min)},
                     {"clearance_min_settled", finite_or_null(stats.clearance_min_settled)},
                     {"steps_under_b", stats.steps_under_b},
                     {"converged_from_step", stats.first_converged_step},
                     {"radius_changes", closed.loop().radius_changes()},
                     {"saturated_steps", stats.saturated_steps},
                     {"measured_steps", stats.measured_steps},
                     {"steps_per_second", seconds > 0 ? stats.steps / seconds : 0.0}};
    if (rig) s["source_status"] = rig->status();
    if (ranges.measured + ranges.missing > 0) {
      s["ranges_missing_share"] = ranges.missing_share();
      s["range_error_median"] = finite_or_null(ranges.relative_error_quantile(0.5));
      s["range_error_p95"] = finite_or_null(ranges.relative_error_quantile(0.95));
    }
    if (camera) s["camera"] = simulator->status();
    std::printf("%s\n", s.dump(2).c_str());
  }
  return log_failed ? 1 : 0;
}

}  // namespace encircle
