#include "plot/figures.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace encircle::plot {

namespace {

// BGR
const cv::Scalar kInk(40, 40, 40), kGrid(225, 225, 225), kAgent1(180, 105, 30), kAgent2(40, 40, 200),
    kTarget(120, 120, 120), kEstimate(40, 150, 40), kTruth(0, 0, 0), kMark(0, 140, 255);
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

double nice_step(double span, int ticks) {
  const double raw = span / ticks;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double n = raw / mag;
  return (n < 1.5 ? 1.0 : n < 3.0 ? 2.0 : n < 7.0 ? 5.0 : 10.0) * mag;
}

std::string tick_text(double v, double step) {
  char buf[32];
  const int decimals = std::max(0, static_cast<int>(-std::floor(std::log10(step) + 1e-9)));
  std::snprintf(buf, sizeof buf, "%.*f", decimals, std::fabs(v) < step * 1e-6 ? 0.0 : v);
  return buf;
}

void text(cv::Mat& img, const std::string& s, cv::Point at, double scale = 0.45, const cv::Scalar& c = kInk) {
  cv::putText(img, s, at, kFont, scale, c, 1, cv::LINE_AA);
}
int text_width(const std::string& s, double scale = 0.45) {
  int base = 0;
  return cv::getTextSize(s, kFont, scale, 1, &base).width;
}

/// A plotting area inside an image: data coordinates to pixels, axes with ticks, lines that skip non-finite
/// points.
class Axes {
 public:
  Axes(cv::Mat& img, double x0, double x1, double y0, double y1)
      : img_(img), area_(70, 48, img.cols - 100, img.rows - 103), x0_(x0), x1_(x1), y0_(y0), y1_(y1) {
    if (!(x1_ > x0_)) x1_ = x0_ + 1.0;
    if (!(y1_ > y0_)) y1_ = y0_ + 1.0;
  }
  const cv::Rect& area() const { return area_; }

  /// Widens the smaller data span so that one metre is as long on both axes.
  void equal_scale() {
    const double sx = (x1_ - x0_) / area_.width, sy = (y1_ - y0_) / area_.height;
    if (sx > sy) {
      const double c = 0.5 * (y0_ + y1_), h = 0.5 * sx * area_.height;
      y0_ = c - h, y1_ = c + h;
    } else {
      const double c = 0.5 * (x0_ + x1_), h = 0.5 * sy * area_.width;
      x0_ = c - h, x1_ = c + h;
    }
  }

  cv::Point2d px(double x, double y) const {
    return {area_.x + (x - x0_) / (x1_ - x0_) * area_.width, area_.y + (y1_ - y) / (y1_ - y0_) * area_.height};
  }
  double px_per_unit_x() const { return area_.width / (x1_ - x0_); }

  void draw_frame(const std::string& title, const std::string& xlabel, const std::string& ylabel) {
    const double sx = nice_step(x1_ - x0_, 8), sy = nice_step(y1_ - y0_, 6);
    for (double v = std::ceil(x0_ / sx) * sx; v <= x1_ + 1e-9 * sx; v += sx) {
      const int x = static_cast<int>(std::lround(px(v, 0).x));
      cv::line(img_, {x, area_.y}, {x, area_.y + area_.height}, kGrid, 1);
      const std::string t = tick_text(v, sx);
      text(img_, t, {x - text_width(t) / 2, area_.y + area_.height + 18});
    }
    for (double v = std::ceil(y0_ / sy) * sy; v <= y1_ + 1e-9 * sy; v += sy) {
      const int y = static_cast<int>(std::lround(px(0, v).y));
      cv::line(img_, {area_.x, y}, {area_.x + area_.width, y}, kGrid, 1);
      const std::string t = tick_text(v, sy);
      text(img_, t, {area_.x - 8 - text_width(t), y + 5});
    }
    cv::rectangle(img_, area_, kInk, 1);
    text(img_, title, {std::max(area_.x, (img_.cols - text_width(title, 0.55)) / 2), 22}, 0.55);
    text(img_, xlabel, {area_.x + area_.width / 2 - text_width(xlabel) / 2, area_.y + area_.height + 42});
    // The y label goes above the axis: OpenCV cannot rotate text.
    text(img_, ylabel, {8, area_.y - 8});
  }

  void polyline(const std::vector<double>& xs, const std::vector<double>& ys, const cv::Scalar& color,
                int thickness = 1) {
    std::vector<cv::Point> run;
    auto flush = [&] {
      if (run.size() >= 2) cv::polylines(img_, run, false, color, thickness, cv::LINE_AA);
      run.clear();
    };
    for (std::size_t i = 0; i < xs.size() && i < ys.size(); ++i) {
      if (!std::isfinite(xs[i]) || !std::isfinite(ys[i])) {
        flush();
        continue;
      }
      const cv::Point2d p = px(xs[i], ys[i]);
      run.emplace_back(static_cast<int>(std::lround(std::clamp(p.x, -1e5, 1e5))),
                       static_cast<int>(std::lround(std::clamp(p.y, -1e5, 1e5))));
    }
    flush();
  }

  void hline(double y, const cv::Scalar& color, const std::string& label) {
    if (y < y0_ || y > y1_) return;
    const int py = static_cast<int>(std::lround(px(0, y).y));
    for (int x = area_.x; x < area_.x + area_.width; x += 12)
      cv::line(img_, {x, py}, {std::min(x + 6, area_.x + area_.width), py}, color, 1, cv::LINE_AA);
    text(img_, label, {area_.x + area_.width - text_width(label) - 6, py - 5}, 0.42, color);
  }

  /// Legend entries stacked in the top-right corner.
  void legend(const std::vector<std::pair<std::string, cv::Scalar>>& entries) {
    int w = 0;
    for (const auto& e : entries) w = std::max(w, text_width(e.first, 0.42));
    const int x = area_.x + area_.width - w - 40, h = 18 * static_cast<int>(entries.size()) + 6;
    cv::rectangle(img_, cv::Rect(x - 6, area_.y + 6, w + 42, h), cv::Scalar(255, 255, 255), cv::FILLED);
    cv::rectangle(img_, cv::Rect(x - 6, area_.y + 6, w + 42, h), kGrid, 1);
    for (std::size_t i = 0; i < entries.size(); ++i) {
      const int y = area_.y + 20 + 18 * static_cast<int>(i);
      cv::line(img_, {x, y - 4}, {x + 22, y - 4}, entries[i].second, 2, cv::LINE_AA);
      text(img_, entries[i].first, {x + 28, y}, 0.42);
    }
  }

 private:
  cv::Mat& img_;
  cv::Rect area_;
  double x0_, x1_, y0_, y1_;
};

cv::Mat blank(cv::Size size) {
  return cv::Mat(std::max(size.height, 200), std::max(size.width, 300), CV_8UC3, cv::Scalar(255, 255, 255));
}

struct Range {
  double lo = std::numeric_limits<double>::infinity(), hi = -std::numeric_limits<double>::infinity();
  void add(double v) {
    if (std::isfinite(v)) lo = std::min(lo, v), hi = std::max(hi, v);
  }
  bool empty() const { return !(hi >= lo); }
};

std::vector<double> steps_of(const RunTrace& run) { return {run.k.begin(), run.k.end()}; }

/// A chart of series against k, the y range from the data (and from `marks`, so a reference line shows).
cv::Mat chart(const RunTrace& run, cv::Size size, const std::string& title, const std::string& ylabel,
              const std::vector<std::tuple<std::string, cv::Scalar, std::vector<double>>>& series,
              const std::vector<std::pair<double, std::string>>& marks, bool from_zero) {
  cv::Mat img = blank(size);
  const std::vector<double> ks = steps_of(run);
  Range y;
  for (const auto& s : series)
    for (double v : std::get<2>(s)) y.add(v);
  for (const auto& m : marks) y.add(m.first);
  if (from_zero) y.add(0.0);
  if (y.empty()) y = {0.0, 1.0};
  const double pad = 0.05 * std::max(y.hi - y.lo, 1e-9);
  Axes ax(img, ks.empty() ? 0.0 : ks.front(), ks.empty() ? 1.0 : ks.back(), from_zero && y.lo >= 0 ? 0.0 : y.lo - pad,
          y.hi + pad);
  ax.draw_frame(title, "k (steps)", ylabel);
  for (const auto& m : marks) ax.hline(m.first, kMark, m.second);
  std::vector<std::pair<std::string, cv::Scalar>> legend;
  for (const auto& [name, color, values] : series) {
    ax.polyline(ks, values, color, 2);
    legend.emplace_back(name, color);
  }
  ax.legend(legend);
  return img;
}

}  // namespace

cv::Mat trajectories(const RunTrace& run, std::size_t at, cv::Size size) {
  cv::Mat img = blank(size);
  if (run.size() == 0) return img;
  at = std::min(at, run.size() - 1);
  Range x, y;
  for (std::size_t i = 0; i <= at; ++i) {
    for (const Vec3& a : run.agents[i]) x.add(a.x()), y.add(a.y());
    if (i < run.targets.size())
      for (const Vec3& s : run.targets[i]) x.add(s.x()), y.add(s.y());
  }
  const Vec3& c = run.center_estimate[at];
  const double r = run.radius[at];
  if (std::isfinite(r) && c.allFinite()) x.add(c.x() - r), x.add(c.x() + r), y.add(c.y() - r), y.add(c.y() + r);
  if (x.empty() || y.empty()) return img;
  const double pad = 0.06 * std::max({x.hi - x.lo, y.hi - y.lo, 1.0});
  Axes ax(img, x.lo - pad, x.hi + pad, y.lo - pad, y.hi + pad);
  ax.equal_scale();
  char title[160];
  std::snprintf(title, sizeof title, "%s: positions and trajectories at k = %lld", run.title.c_str(),
                static_cast<long long>(run.k[at]));
  ax.draw_frame(title, "x (m)", "y (m)");

  auto trail = [&](auto&& point_of, const cv::Scalar& color, int thickness) {
    std::vector<double> xs, ys;
    xs.reserve(at + 1), ys.reserve(at + 1);
    for (std::size_t i = 0; i <= at; ++i) {
      const Vec3 p = point_of(i);
      xs.push_back(p.x()), ys.push_back(p.y());
    }
    ax.polyline(xs, ys, color, thickness);
  };
  const std::size_t m = at < run.targets.size() ? run.targets[at].size() : 0;
  for (std::size_t j = 0; j < m; ++j)
    trail([&](std::size_t i) { return j < run.targets[i].size() ? run.targets[i][j] : Vec3::Constant(NAN); }, kTarget, 1);
  trail([&](std::size_t i) { return run.agents[i][0]; }, kAgent1, 1);
  trail([&](std::size_t i) { return run.agents[i][1]; }, kAgent2, 1);
  trail([&](std::size_t i) { return run.center_estimate[i]; }, kEstimate, 1);

  auto pt = [&](const Vec3& p) { return cv::Point(static_cast<int>(std::lround(ax.px(p.x(), p.y()).x)), static_cast<int>(std::lround(ax.px(p.x(), p.y()).y))); };
  if (std::isfinite(r) && c.allFinite())
    cv::circle(img, pt(c), static_cast<int>(std::lround(r * ax.px_per_unit_x())), kEstimate, 1, cv::LINE_AA);
  for (std::size_t j = 0; j < m; ++j) {
    cv::circle(img, pt(run.targets[at][j]), 5, kTarget, cv::FILLED, cv::LINE_AA);
    text(img, "T" + std::to_string(j + 1), pt(run.targets[at][j]) + cv::Point(7, -6), 0.4, kTarget);
  }
  cv::circle(img, pt(run.agents[at][0]), 6, kAgent1, cv::FILLED, cv::LINE_AA);
  cv::circle(img, pt(run.agents[at][1]), 6, kAgent2, cv::FILLED, cv::LINE_AA);
  cv::drawMarker(img, pt(c), kEstimate, cv::MARKER_CROSS, 14, 2);
  std::vector<std::pair<std::string, cv::Scalar>> legend{{"agent 1", kAgent1}, {"agent 2", kAgent2},
                                                         {"C_hat and r(k)", kEstimate}};
  if (run.has_truth && at < run.center_true.size()) {
    cv::drawMarker(img, pt(run.center_true[at]), kTruth, cv::MARKER_TILTED_CROSS, 12, 1);
    legend.emplace_back("targets", kTarget);
    legend.emplace_back("true centre C", kTruth);
  }
  ax.legend(legend);
  return img;
}

cv::Mat as_error(const RunTrace& run, cv::Size size) {
  std::vector<double> norm, ex, ey;
  for (const Vec3& e : run.as_error) norm.push_back(e.norm()), ex.push_back(e.x()), ey.push_back(e.y());
  return chart(run, size, run.title + ": AS error", "AS error (m)",
               {{"|e|", kInk, norm}, {"e_x", kAgent1, ex}, {"e_y", kAgent2, ey}}, {{0.5, "0.5 m"}, {-0.5, ""}},
               false);
}

cv::Mat radius(const RunTrace& run, cv::Size size) {
  std::vector<double> need;
  for (double d : run.requirement) need.push_back(d + run.b);
  return chart(run, size, run.title + ": encirclement radius", "radius (m)",
               {{"r(k)", kEstimate, run.radius}, {"max_j d_j + b", kTarget, need}}, {}, true);
}

cv::Mat clearance(const RunTrace& run, cv::Size size) {
  return chart(run, size, run.title + ": least agent-target distance", "distance (m)",
               {{run.has_truth ? "true clearance" : "least range", kInk, run.clearance}}, {{run.b, "b"}}, true);
}

}  // namespace encircle::plot
