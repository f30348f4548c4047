#include "sensors/pose_stream.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <stdexcept>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

namespace encircle {

std::optional<PosePacket> parse_pose_packet(std::string_view line, std::string& error) {
  if (line.size() > kMaxPoseLineBytes) {
    error = "pose line of " + std::to_string(line.size()) + " bytes; the limit is " + std::to_string(kMaxPoseLineBytes);
    return std::nullopt;
  }
  const nlohmann::json j = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    error = "not valid JSON";
    return std::nullopt;
  }
  if (!j.is_object()) {
    error = "a pose must be a JSON object {\"body\", \"t\", \"p\"}";
    return std::nullopt;
  }
  for (const auto& item : j.items())
    if (item.key() != "body" && item.key() != "t" && item.key() != "p") {
      error = "unknown key \"" + item.key().substr(0, kMaxBodyNameBytes) + "\" (known: body, t, p)";
      return std::nullopt;
    }
  PosePacket out;
  const auto body = j.find("body");
  if (body == j.end() || !body->is_string()) {
    error = "missing \"body\" (a string such as \"agent1\")";
    return std::nullopt;
  }
  out.body = body->get<std::string>();
  const bool plain = !out.body.empty() && out.body.size() <= kMaxBodyNameBytes &&
                     std::all_of(out.body.begin(), out.body.end(), [](char c) {
                       return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
                     });
  if (!plain) {
    error = "body must be 1-64 characters of letters, digits, '_', '-' and '.'";
    return std::nullopt;
  }
  const auto t = j.find("t");
  if (t == j.end() || !t->is_number() || !std::isfinite(t->get<double>()) || t->get<double>() < 0 ||
      t->get<double>() >= 1e10) {
    error = "body " + out.body + ": \"t\" must be a time in seconds, 0 <= t < 1e10";
    return std::nullopt;
  }
  out.t = t->get<double>();
  const auto p = j.find("p");
  if (p == j.end() || !p->is_array() || p->size() != 3) {
    error = "body " + out.body + ": \"p\" must be [x, y, z] in metres";
    return std::nullopt;
  }
  for (int i = 0; i < 3; ++i) {
    const auto& v = (*p)[i];
    if (!v.is_number() || !std::isfinite(v.get<double>()) || std::fabs(v.get<double>()) > kMaxMetres) {
      error = "body " + out.body + ": \"p\" must hold three finite numbers within 1000 km";
      return std::nullopt;
    }
    out.p[i] = v.get<double>();
  }
  return out;
}

PoseTrack::Added PoseTrack::add(double t, const Vec3& p) {
  if (!poses_.empty()) {
    if (t == poses_.back().t) return Added::duplicate;
    if (t < poses_.back().t) return Added::out_of_order;  // arrived after a newer one: the order is the sender's
  }
  poses_.push_back({t, p});
  while (poses_.size() > max_poses_ || (poses_.size() > 2 && poses_.back().t - poses_[1].t > horizon_)) poses_.pop_front();
  return Added::used;
}

std::optional<Vec3> PoseTrack::at(double t, double max_gap) const {
  if (poses_.empty() || !(t >= poses_.front().t) || !(t <= poses_.back().t)) return std::nullopt;
  const auto after = std::lower_bound(poses_.begin(), poses_.end(), t, [](const Pose& a, double v) { return a.t < v; });
  if (after->t == t) return after->p;
  const auto before = after - 1;
  if (after->t - before->t > max_gap) return std::nullopt;
  const double u = (t - before->t) / (after->t - before->t);
  return before->p + u * (after->p - before->p);
}

}  // namespace encircle

// ---- PoseStreamSource ----

namespace encircle {

PoseStreamSource::PoseStreamSource(PoseStreamConfig config) : config_(std::move(config)) {
  names_ = {config_.agents[0], config_.agents[1]};
  names_.insert(names_.end(), config_.targets.begin(), config_.targets.end());
  tracks_.assign(names_.size(), PoseTrack(10.0, 100'000));
  preloaded_.assign(names_.size(), false);
  const std::size_t m = config_.targets.size();
  frame_.ranges.assign(2 * m, std::numeric_limits<double>::quiet_NaN());
  frame_.range_valid.assign(2 * m, 0);
  frame_.agents = {Vec3::Constant(NAN), Vec3::Constant(NAN)};
}

void PoseStreamSource::preload(const std::string& body, const std::vector<double>& t, const std::vector<Vec3>& p,
                               double time_offset) {
  std::lock_guard lock(mutex_);
  const auto it = std::find(names_.begin(), names_.end(), body);
  if (it == names_.end()) throw std::invalid_argument("no body \"" + body + "\" in this pose stream");
  PoseTrack track(std::numeric_limits<double>::infinity(), t.size() + 1);
  for (std::size_t i = 0; i < t.size() && i < p.size(); ++i) counts_.used += track.add(time_offset + t[i], p[i]) == PoseTrack::Added::used;
  tracks_[it - names_.begin()] = std::move(track);
  preloaded_[it - names_.begin()] = true;
}

void PoseStreamSource::restart() {
  std::lock_guard lock(mutex_);
  for (std::size_t b = 0; b < tracks_.size(); ++b)
    if (!preloaded_[b]) tracks_[b] = PoseTrack(10.0, 100'000);
  start_.reset();
  k_ = 0;
  sampled_until_ = -1.0;
  previous_agents_ = {};
}

bool PoseStreamSource::ready() const {
  std::lock_guard lock(mutex_);
  sample();
  if (!start_) return false;
  const double t = *start_ + static_cast<double>(k_) * config_.dt;
  double newest_any = -std::numeric_limits<double>::infinity();
  for (const PoseTrack& track : tracks_) newest_any = std::max(newest_any, track.newest().value_or(newest_any));
  for (const PoseTrack& track : tracks_) {
    const double newest = track.newest().value_or(-std::numeric_limits<double>::infinity());
    if (newest < t && newest_any < t + config_.silence_timeout) return false;
  }
  return true;
}

std::int64_t PoseStreamSource::steps_covered() const {
  std::lock_guard lock(mutex_);
  sample();
  if (!start_) return 0;
  double newest_all = std::numeric_limits<double>::infinity();
  for (const PoseTrack& track : tracks_) newest_all = std::min(newest_all, *track.newest());
  return static_cast<std::int64_t>(std::floor((newest_all - *start_) / config_.dt + 1e-9)) + 1;
}

void PoseStreamSource::count_malformed(const std::string& why) {
  std::lock_guard lock(mutex_);
  ++counts_.received;
  ++counts_.malformed;
  last_error_ = why;
}

void PoseStreamSource::ingest(std::string_view line) {
  std::string error;
  const auto packet = parse_pose_packet(line, error);
  std::lock_guard lock(mutex_);
  ++counts_.received;
  if (!packet) {
    ++counts_.malformed;
    last_error_ = error;
    return;
  }
  const auto it = std::find(names_.begin(), names_.end(), packet->body);
  if (it == names_.end()) {
    ++counts_.unknown_body;
    last_error_ = "unknown body \"" + packet->body + "\"";
    return;
  }
  if (start_ && packet->t < sampled_until_) ++counts_.late;
  switch (tracks_[it - names_.begin()].add(packet->t, packet->p)) {
    case PoseTrack::Added::used: ++counts_.used; break;
    case PoseTrack::Added::duplicate: ++counts_.duplicate; break;
    case PoseTrack::Added::out_of_order: ++counts_.out_of_order; break;
  }
}

void PoseStreamSource::sample() const {
  if (!start_) {
    // Step 0 is the first time at which every body has a pose.
    double latest_first = -1.0;
    for (const PoseTrack& t : tracks_) {
      if (t.size() == 0) return;
      latest_first = std::max(latest_first, *t.oldest());
    }
    start_ = latest_first;
  }
  const double t = *start_ + static_cast<double>(k_) * config_.dt;
  sampled_until_ = std::max(sampled_until_, t);
  frame_.k = k_;
  frame_.t = t - *start_;
  std::array<std::optional<Vec3>, 2> agents;
  for (int i = 0; i < 2; ++i) {
    agents[i] = tracks_[i].at(t, config_.max_gap);
    frame_.agents[i] = agents[i].value_or(Vec3::Constant(NAN));
    // w_i(k-1) (7): the agent's displacement since the last step, when both positions are known.
    frame_.displacements[i] = agents[i] && previous_agents_[i] ? Vec3(*agents[i] - *previous_agents_[i]) : Vec3::Zero();
  }
  const std::size_t m = config_.targets.size();
  for (std::size_t j = 0; j < m; ++j) {
    const auto s = tracks_[2 + j].at(t, config_.max_gap);
    for (int i = 0; i < 2; ++i) {
      const bool ok = s && agents[i];
      double l = ok ? (*agents[i] - *s).norm() : std::numeric_limits<double>::quiet_NaN();  // l_ij (7)
      if (ok && config_.range_sigma > 0) {
        // One generator per step and range, so that sampling a step twice gives the same noise.
        std::mt19937_64 rng(config_.seed ^ (0x9E3779B97F4A7C15ull * static_cast<std::uint64_t>(k_ * 2 * m + i * m + j + 1)));
        l = std::max(0.0, l + std::normal_distribution<double>(0.0, config_.range_sigma)(rng));
      }
      frame_.ranges[i * m + j] = l;
      frame_.range_valid[i * m + j] = ok;
    }
  }
  // The bodies' own poses are the truth the AS error is measured against, when every one is known.
  frame_.has_truth = agents[0] && agents[1] && m > 0;
  frame_.targets_true.assign(m, Vec3::Zero());
  Vec3 next_center = Vec3::Zero();
  bool next_known = true;
  for (std::size_t j = 0; j < m && frame_.has_truth; ++j) {
    const auto s = tracks_[2 + j].at(t, config_.max_gap);
    const auto s_next = tracks_[2 + j].at(t + config_.dt, config_.max_gap);
    frame_.has_truth = s.has_value();
    if (s) frame_.targets_true[j] = *s;
    if (s_next) next_center += *s_next / static_cast<double>(m);
    next_known = next_known && s_next.has_value();
  }
  if (frame_.has_truth) {
    frame_.agents_true = {*agents[0], *agents[1]};
    frame_.center_true = Vec3::Zero();
    for (const Vec3& s : frame_.targets_true) frame_.center_true += s / static_cast<double>(m);  // gamma_j = 1/M
    // h(k) = C(k+1) - C(k) (3), when the poses already reach the next step.
    frame_.center_displacement_true = next_known ? Vec3(next_center - frame_.center_true) : Vec3::Zero();
  }
}

const Frame& PoseStreamSource::frame() const {
  std::lock_guard lock(mutex_);
  sample();
  return frame_;
}

void PoseStreamSource::apply(const std::array<Vec3, 2>&) {
  std::lock_guard lock(mutex_);
  sample();
  if (!start_) return;  // waiting for every body: step 0 has not begun
  for (int i = 0; i < 2; ++i)
    previous_agents_[i] = frame_.agents[i].allFinite() ? std::optional<Vec3>(frame_.agents[i]) : std::nullopt;
  ++k_;
}

std::string PoseStreamSource::describe() const {
  return "pose stream: " + std::to_string(names_.size()) + " bodies at " + std::to_string(1.0 / config_.dt) + " Hz";
}

PoseStreamCounts PoseStreamSource::counts() const {
  std::lock_guard lock(mutex_);
  return counts_;
}
std::string PoseStreamSource::last_error() const {
  std::lock_guard lock(mutex_);
  return last_error_;
}
std::vector<std::string> PoseStreamSource::silent() const {
  std::lock_guard lock(mutex_);
  sample();
  // Only live bodies fall silent: a pose file ends, and the run with it. The newest live pose is the clock.
  double newest_live = -std::numeric_limits<double>::infinity();
  for (std::size_t b = 0; b < tracks_.size(); ++b)
    if (!preloaded_[b]) newest_live = std::max(newest_live, tracks_[b].newest().value_or(newest_live));
  const std::optional<double> now = start_ ? std::optional(*start_ + static_cast<double>(k_) * config_.dt) : std::nullopt;
  std::vector<std::string> out;
  for (std::size_t b = 0; b < tracks_.size(); ++b) {
    if (preloaded_[b]) continue;
    const auto newest = tracks_[b].newest();
    // Never heard from, or missing from this step and well behind the others (not merely on its way).
    if (!newest || (now && *newest < *now && *newest < newest_live - config_.silence_timeout)) out.push_back(names_[b]);
  }
  return out;
}

std::optional<double> PoseStreamSource::start() const {
  std::lock_guard lock(mutex_);
  if (!start_) sample();
  return start_;
}

// ---- UdpPoseReceiver ----

UdpPoseReceiver::UdpPoseReceiver(PoseStreamSource& sink, const std::string& host, unsigned short port) : sink_(sink) {
  fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0) throw std::runtime_error("cannot open a UDP socket: " + std::string(std::strerror(errno)));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  if (::inet_pton(AF_INET, host.c_str(), &addr.sin_addr) != 1) {
    ::close(fd_);
    throw std::runtime_error("'" + host + "' is not an IPv4 address");
  }
  const int buffer = 4 << 20;  // bursts of poses wait here while the thread parses
  ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &buffer, sizeof buffer);
  timeval tv{0, 100'000};  // wake up to see stop_
  ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    const std::string why = std::strerror(errno);
    ::close(fd_);
    throw std::runtime_error("cannot listen for poses on udp " + host + ":" + std::to_string(port) + " (" + why + ")");
  }
  socklen_t len = sizeof addr;
  ::getsockname(fd_, reinterpret_cast<sockaddr*>(&addr), &len);
  port_ = ntohs(addr.sin_port);
  thread_ = std::thread([this] { run(); });
}

UdpPoseReceiver::~UdpPoseReceiver() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  ::close(fd_);
}

void UdpPoseReceiver::run() {
  char buf[kMaxPoseLineBytes + 1];
  while (!stop_) {
    // MSG_TRUNC returns the datagram's real length, so an oversize one is refused, not half-read.
    const ssize_t n = ::recv(fd_, buf, sizeof buf, MSG_TRUNC);
    if (n < 0) continue;  // timeout or signal: look at stop_ again
    if (static_cast<std::size_t>(n) > kMaxPoseLineBytes) {
      sink_.count_malformed("a datagram of " + std::to_string(n) + " bytes; the limit is " +
                            std::to_string(kMaxPoseLineBytes));
      continue;
    }
    std::string_view rest(buf, static_cast<std::size_t>(n));
    while (!rest.empty()) {  // one line per datagram is the format; several are accepted
      const auto nl = rest.find('\n');
      const std::string_view line = rest.substr(0, nl);
      if (!line.empty()) sink_.ingest(line);
      rest = nl == std::string_view::npos ? std::string_view() : rest.substr(nl + 1);
    }
  }
}

}  // namespace encircle
