#include "core/encirclement_loop.h"

#include "core/clearance_guard.h"
#include "core/controller.h"
#include "core/displacement_output.h"
#include "core/radius.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace encircle {

EncirclementLoop::EncirclementLoop(const Gains& gains, const LoopSetup& setup)
    : gains_(gains), start_phase_(setup.start_phase), gamma_(setup.target_weights),
      estimator_(make_estimator(gains, setup.center_estimate, Vec3::Zero())), radius_(gains), screen_(gains),
      ranged_(setup.target_weights.size(), 0),
      psi_j_(setup.target_weights.size(), 0.0), psi_var_(setup.target_weights.size(), 0.0),
      images_(setup.target_weights.size()), l1_(setup.target_weights.size(), 0.0),
      l2_(setup.target_weights.size(), 0.0), range_var_(setup.target_weights.size(), 0.0),
      reference_(setup.target_weights.size()), reference_k_(setup.target_weights.size(), -1) {
  last_.center_estimate = setup.center_estimate;
}

void EncirclementLoop::set_gains(const Gains& gains) {
  if (gains.estimator != gains_.estimator) {
    estimator_ = make_estimator(gains, last_.center_estimate, last_.displacement_prediction);
    // The images are not followed for an estimator that does not take them: one that does starts them afresh.
    if (!estimator_->takes_across()) images_ = TargetImages(gamma_.size());
  } else {
    estimator_->set_gains(gains);
  }
  gains_ = gains;
  radius_.set_gains(gains);
  screen_.set_gains(gains);
  if (tracks_) tracks_->set_gains(gains);
}

std::uint32_t EncirclementLoop::screen_against_tracks(const Frame& f, const std::array<Vec3, 2>& x_then) {
  // Decision (docs/decisions.md, "A range far off its track"): the range screen bounds a range's change by what
  // the agent and a target can move, about 1.5 m a step; a camera's range 0.46 m off at 3.8 m passes it, raises the
  // radius requirement by 0.65 m and moves C_hat 0.08 m. A located track predicts that range to a few centimetres.
  // A range that disagrees with its track beyond kOffTrackSigmas of both spreads is left out, but never twice
  // running: a target that really moved is taken back on the next step and its track follows; a range with a
  // lasting bias is taken every other step.
  // Only ranges from images, whose variance is told (TargetTracks::psi_variance); other sources state none.
  const std::size_t n = usable_.size(), m = n / 2;
  if (off_track_.size() != n) off_track_.assign(n, 0);
  if (!tracks_ || f.detections.empty()) {
    std::fill(off_track_.begin(), off_track_.end(), 0);
    return 0;
  }
  std::uint32_t flags = 0;
  const double target_height = last_.center_estimate.z();
  for (int i = 0; i < 2; ++i) {
    for (std::size_t j = 0; j < m; ++j) {
      const std::size_t idx = static_cast<std::size_t>(i) * m + j;
      const bool was_off = off_track_[idx] != 0;
      off_track_[idx] = 0;
      if (!usable_[idx] || was_off) continue;
      const std::optional<TargetTracks::ExpectedRange> expected =
          tracks_->expected_range(j, x_then[static_cast<std::size_t>(i)], target_height);
      if (!expected) continue;
      const double l = f.ranges[idx];
      const double range_variance = TargetTracks::range_variance(TargetTracks::psi_variance(gains_, l, 0.0), l, 0.0);
      const double gate = kOffTrackSigmas * std::sqrt(range_variance + expected->variance);
      if (std::fabs(l - expected->range) > gate) {
        usable_[idx] = 0;
        off_track_[idx] = 1;
        flags |= kRangeOffTrack;
      }
    }
  }
  return flags;
}

bool EncirclementLoop::known_step(std::int64_t k, int age) const {
  return age >= 0 && age <= kMaxRangeAge && age <= k &&
         past_[static_cast<std::size_t>(k - age) % past_.size()].k == k - age;
}

int EncirclementLoop::pair_uncertain_age(const Frame& f, int stated) {
  // Decision (uncertain latency, docs/decisions.md): a live camera's range_age is a guess from its latency in
  // seconds, and a loaded machine reads images a step or two later than that says. Paired with the wrong step the
  // ranges put each target off by as far as the agents moved in between: at the start, where the agents cross
  // meters a step, that has sent C_hat meters away. The targets move little in a step, so of the steps the ranges
  // may be of, the one whose positions put the targets' mirror images nearest where the last steps put them is
  // taken; where the agents barely moved, every candidate agrees and the choice does not matter.
  const std::size_t m = gamma_.size();
  const double height = last_.center_estimate.z();
  const auto fresh = [&](std::size_t j) {
    const std::int64_t since = f.k - reference_k_[j];
    return reference_k_[j] >= 0 && since >= 0 && since <= kReferenceSteps;
  };
  const auto line_at = [&](int age) {
    const std::array<Vec3, 2>& x = past_[static_cast<std::size_t>(f.k - age) % past_.size()].x;
    return agents_line(x[0], x[1], height);
  };
  int compared = 0;
  const auto mismatch = [&](int age) {
    compared = 0;
    const std::optional<AgentsLine> line = line_at(age);
    double sum = 0.0;
    for (std::size_t j = 0; j < m; ++j) {
      if (!f.range_ok(0, j) || !f.range_ok(1, j) || !fresh(j)) continue;
      if (!line) return std::numeric_limits<double>::infinity();  // a target to compare, and no images of it
      const MirrorImages images = mirror_images(*line, f.range(0, j), f.range(1, j));
      double nearest = std::numeric_limits<double>::infinity();
      for (const auto& p : images.at)
        for (const auto& q : reference_[j]) nearest = std::min(nearest, (p - q).norm());
      sum += nearest;
      ++compared;
    }
    return sum;
  };
  // Each candidate's mismatch; the stated age is kept unless another is clearly better: half its mismatch, and
  // kDecisiveShift per target less (the ranges' noise moves the images by centimetres, more near the agents' line;
  // a wrong step by the agents' travel).
  int best = stated;
  double best_mismatch = mismatch(stated), runner_up = std::numeric_limits<double>::infinity();
  int compared_best = compared;
  const int spread = std::min(f.range_age_spread, kMaxRangeAge);
  for (int age = stated - spread; age <= stated + spread; ++age) {
    if (age == stated || !known_step(f.k, age)) continue;
    const double d = mismatch(age);
    if (d < 0.5 * best_mismatch && best_mismatch - d > kDecisiveShift * compared) {
      runner_up = std::min(runner_up, best_mismatch);
      best = age, best_mismatch = d, compared_best = compared;
    } else {
      runner_up = std::min(runner_up, d);
    }
  }
  // The references: each target's images as paired now, where the choice was clear (else a wrong pairing, kept as
  // the reference, would agree with the next wrong one while the agents fly steadily), or the old one is stale.
  const bool decisive = compared_best > 0 && runner_up > 2.0 * best_mismatch + kDecisiveShift * compared_best;
  // Decision (a lasting lag, docs/decisions.md "Latency"): a machine that reads images late mostly keeps reading
  // them late, so a step no candidate clearly fits (steady flight, where the agents step about the decisiveness
  // margin) is paired at the offset from the stated age that the last kLagAgreement clear choices all found, not at
  // the stated age; where they disagree (a lag that jitters), at the stated age. Ranges 3 steps old told 2 +- 1:
  // 1.04 m mean AS error at the stated age on those steps, 0.053 m at the offset (as told 3).
  if (decisive) {
    lag_offsets_[lag_next_] = best - stated;
    lag_next_ = (lag_next_ + 1) % kLagAgreement;
  } else if (const int offset = lag_offsets_[0];
             offset != 0 && std::all_of(lag_offsets_.begin(), lag_offsets_.end(), [&](int o) { return o == offset; }) &&
             known_step(f.k, stated + offset)) {
    best = stated + offset;
  }
  const std::optional<AgentsLine> line = line_at(best);
  for (std::size_t j = 0; line && j < m; ++j) {
    if (!f.range_ok(0, j) || !f.range_ok(1, j) || !(decisive || !fresh(j))) continue;
    reference_[j] = mirror_images(*line, f.range(0, j), f.range(1, j)).at;
    reference_k_[j] = f.k;
  }
  return best;
}

void EncirclementLoop::known_places(const std::array<Vec3, 2>& x_then, const Frame& f, const Vec3& center,
                                     bool group_disk) {
  const std::size_t m = gamma_.size();
  blind_places_.clear();
  const std::optional<AgentsLine> line = agents_line(x_then[0], x_then[1], center.z());
  for (std::size_t j = 0; j < m; ++j) {
    if (ranged_[j]) {
      // Both images: nothing here has ruled one out. Agents one above the other place it nowhere.
      if (line)
        blind_places_.push_back({mirror_images(*line, f.range(0, j), f.range(1, j)).at, 2, 0.0});
      else
        blind_places_.push_back({{Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()}, 0, 0.0});
    } else if (tracks_ && tracks_->located(j)) {
      const Eigen::Vector2d at(tracks_->position(j).x(), tracks_->position(j).y());
      blind_places_.push_back({{at, at}, 1, 2.0 * tracks_->planar_std(j)});
    }
  }
  if (!group_disk || blind_places_.empty() || blind_places_.size() == m) return;
  // Decision (the group's disk, docs/decisions.md "Clearance from what is known"): a target with no place is one of
  // a group about C (the paper's premise), so it is taken to be as near C_hat as the farthest target placed (each
  // at its image nearer C_hat): the agents go round that disk rather than cross it to their points on the circle.
  // Not a bound (the step stays clearance_not_assured), but a target no camera has found yet is most likely there.
  // Only for a filter that takes the tracks' spread: the paper's RLS, measuring the targets ranged alone, learned a
  // 4 m jump across a p12 the detour barely turned (camera-paper seed 7) and starved at dusk (camera-low-light).
  const Eigen::Vector2d c(center.x(), center.y());
  double extent = 0.0;
  for (const TargetPlace& p : blind_places_) {
    double nearest = std::numeric_limits<double>::infinity();
    for (int i = 0; i < p.count; ++i) nearest = std::min(nearest, (p.at[static_cast<std::size_t>(i)] - c).norm());
    if (p.count > 0) extent = std::max(extent, nearest + p.margin);
  }
  blind_places_.push_back({{c, c}, 1, extent});
}

const StepResult& EncirclementLoop::step(const Frame& f) {
  // The result is written in place (the step's hot path copies no StepResult); every field is set below.
  StepResult& out = last_;
  const std::size_t m = gamma_.size();
  auto sane = [](const Vec3& x) { return x.allFinite() && x.cwiseAbs().maxCoeff() <= kMaxMetres; };
  if (!sane(f.agents[0]) || !sane(f.agents[1]) || f.target_count() != m ||
      f.range_valid.size() != f.ranges.size()) {
    // Nothing trustworthy to compute with: repeat the last result, flagged, and keep the state untouched.
    out.k = f.k;
    out.t = f.t;
    out.flags |= kInputRejected;
    return out;
  }
  out.k = f.k;
  out.t = f.t;
  out.flags = 0;
  const Vec3& x1 = f.agents[0];
  const Vec3& x2 = f.agents[1];
  past_[static_cast<std::size_t>(f.k) % past_.size()] = {f.k, f.agents};

  // Decision (latency): ranges measured range_age steps ago (a camera's image on its way) describe the geometry
  // of that step, not of this one; (8)-(9) pair them with where the agents were then. Paired with today's
  // positions they contradict the displacements, and one step of it at the speed limit sends C_hat away.
  // Ranges older than the positions kept, or than the run, are not used.
  const bool age_ok = f.range_age == 0 || (f.range_age > 0 && f.range_age <= kMaxRangeAge && f.range_age <= f.k);
  int paired_age = age_ok && known_step(f.k, f.range_age) ? f.range_age : -1;
  if (paired_age >= 0 && f.range_age_spread > 0) {
    paired_age = pair_uncertain_age(f, paired_age);
    if (paired_age != f.range_age) out.flags |= kRangeAgeCorrected;
  }
  const bool then_known = paired_age >= 0;
  const int age = then_known ? paired_age : 0;
  const std::array<Vec3, 2>& x_then = then_known ? past_[static_cast<std::size_t>(f.k - age) % past_.size()].x : f.agents;
  const Vec3 p12 = x_then[0] - x_then[1];  // §2.1, of the ranges' step

  out.flags |= screen_.screen(f, usable_);
  if (then_known) out.flags |= screen_against_tracks(f, x_then);
  // psi_j (8) of every target both agents ranged (range_ok and passed the screen); the tracks learn from each.
  std::size_t ranged = 0;
  for (std::size_t j = 0; j < m; ++j) {
    ranged_[j] = then_known && usable_[j] && usable_[m + j];
    if (!ranged_[j]) continue;
    psi_j_[j] = target_output(x_then[0], x_then[1], f.range(0, j), f.range(1, j));
    ++ranged;
  }
  const bool every_target = m > 0 && ranged == m;
  // The tracks start on the first step that lacks a range, from C_hat(k-1): a run whose ranges never miss pays
  // nothing for them (they cost as much as the loop's step itself).
  if (!every_target && !tracks_) tracks_.emplace(gains_, m, last_.center_estimate);
  // Ranges from images (a camera's error grows with the range) weigh psi by that; others by the gains' noise.
  const bool ranged_from_images = !f.detections.empty();
  if (tracks_ || ranged_from_images) {
    for (std::size_t j = 0; j < m; ++j)
      if (ranged_[j]) psi_var_[j] = TargetTracks::psi_variance(gains_, f.range(0, j), f.range(1, j));
  }
  // Beyond the paper (docs/decisions.md, "the centre across the agents' line"): the targets' mirror images,
  // resolved by continuity, measure n^T C as well, combined over the targets as psi is above.
  // Formed only for an estimator that takes it (the paper's RLS does not): a fifth of the loop's step.
  CentreProjection across;
  const TargetImages::Across* images = nullptr;
  const double gains_psi_variance = gains_.kalman_measurement_noise * gains_.kalman_measurement_noise;
  if (estimator_->takes_across()) {
    for (std::size_t j = 0; j < m; ++j) {
      if (!ranged_[j]) continue;
      l1_[j] = f.range(0, j);
      l2_[j] = f.range(1, j);
      range_var_[j] = TargetTracks::range_variance(ranged_from_images ? psi_var_[j] : gains_psi_variance, l1_[j], l2_[j]);
    }
    images = &images_.step(x_then[0], x_then[1], last_.center_estimate.z(), l1_, l2_, ranged_, range_var_);
  }
  if (tracks_) {
    // Besides psi_j, each track takes its target's place across the line where the images told it apart, and a
    // range from one agent alone (docs/decisions.md, "What a track learns besides psi_j").
    besides_.across.assign(m, CentreProjection{});
    besides_.lone.assign(m, TargetTracks::LoneRange{});
    besides_.agents = x_then;
    besides_.target_height = last_.center_estimate.z();
    for (std::size_t j = 0; j < m; ++j) {
      if (ranged_[j]) {
        if (images && images->told_apart[j])
          besides_.across[j] = CentreProjection{images->direction, images->value[j], images->variance[j]};
        continue;
      }
      if (!then_known || usable_[j] == usable_[m + j]) continue;
      const int agent = usable_[j] ? 0 : 1;
      const double l = f.range(agent, j);
      const double psi_var = ranged_from_images ? TargetTracks::psi_variance(gains_, l, 0.0) : gains_psi_variance;
      besides_.lone[j] = {agent, l, TargetTracks::range_variance(psi_var, l, 0.0)};
    }
    tracks_->step(p12, psi_j_, psi_var_, ranged_, besides_);
  }
  // Decision (partial ranges, docs/decisions.md): a step with only some targets ranged by both agents measures the
  // centre once the tracks have located every target (their shape is known), or before the radius has any
  // requirement (the blind start: a guess of C_hat is all there is, and a camera pointed at it may never see every
  // target at once).
  // A filter told psi's variance (ranges from images; other sources give it the gains' noise) also takes the tracks
  // not located, each with its spread, from the first step: a step that only predicted coasted the IMM out of the
  // group for tens of steps while both agents ranged two targets of three (camera-pedestrians-students003), and at
  // the blind start the centre of the targets ranged is biased by those not ranged, which no variance says: the
  // Kalman filter followed a switch of subsets 2.3 m off and sure of it (camera-low-light, docs/decisions.md
  // "Partial ranges").
  const bool spread_told = ranged_from_images && estimator_->weighs_psi();
  // Whether the tracks stand in for the targets not ranged (all located, or weighed by their spread).
  const bool tracks_stand_in = tracks_ && (tracks_->all_located() || spread_told);
  bool measured = every_target || (ranged > 0 && (tracks_stand_in || !radius_.started()));
  // At the blind start an estimator that differences psi (the paper's, §2.3) measures only a subset of targets also
  // ranged the step before: a switch of subsets (their centres 0.5 m apart on camera-pedestrians-students003) read
  // as target motion made the FWNN's displacement, and the RLS across a barely turning p12, jump 8-14 m
  // (docs/decisions.md, "Partial ranges").
  const bool blind_start = measured && !every_target && !tracks_stand_in;
  if (blind_start && estimator_->differences_psi()) {
    measured = blind_subset_ == ranged_;
    blind_subset_ = ranged_;
  } else {
    blind_subset_.clear();
  }
  double psi = 0.0, psi_variance = 0.0;  // of psi (9) as a weighted sum of independent psi_j
  if (every_target) {
    for (std::size_t j = 0; j < m; ++j) {
      psi += gamma_[j] * psi_j_[j];  // (9)
      psi_variance += gamma_[j] * gamma_[j] * psi_var_[j];
    }
  } else if (measured) {
    if (tracks_stand_in) {
      // (9) with each unranged target's psi_j from its track, p12^T s_hat_j; the targets ranged give their own, as
      // on a step with every range. The error is the unranged tracks' alone, weighted by gamma_j, and the
      // measurement does not jump as targets come and go: the RLS with forgetting 0.1 reads an error that flips
      // sign between steps of nearly parallel p12 as a large one across p12 (docs/decisions.md).
      for (std::size_t j = 0; j < m; ++j) {
        psi += gamma_[j] * (ranged_[j] ? psi_j_[j] : p12.dot(tracks_->position(j)));
        const double track_spread = p12.norm() * tracks_->planar_std(j);  // of p12^T s_hat_j
        psi_variance += gamma_[j] * gamma_[j] * (ranged_[j] ? psi_var_[j] : track_spread * track_spread);
      }
    } else {
      // The blind start: the centre of the targets ranged, the best there is until the tracks know the shape.
      double weight = 0.0;
      for (std::size_t j = 0; j < m; ++j) {
        if (!ranged_[j]) continue;
        psi += gamma_[j] * psi_j_[j];
        psi_variance += gamma_[j] * gamma_[j] * psi_var_[j];
        weight += gamma_[j];
      }
      psi /= weight;
      psi_variance /= weight * weight;
    }
    measured = std::isfinite(psi);  // gamma_j of the targets ranged all 0: nothing measured after all
    if (measured) out.flags |= kPartialRanges;
  }
  out.psi = measured ? psi : std::numeric_limits<double>::quiet_NaN();

  if (images && measured && images->direction.squaredNorm() > 0.0) {
    double value = 0.0, variance = 0.0, weight = 0.0;
    bool complete = true;
    for (std::size_t j = 0; j < m; ++j) {
      if (ranged_[j] && images->valid[j]) {
        value += gamma_[j] * images->value[j];
        variance += gamma_[j] * gamma_[j] * images->variance[j];
        weight += gamma_[j];
      } else if (ranged_[j] && tracks_stand_in && radius_.started()) {
        // Ranged, its images not told apart: its ranges put it within off of the line, on either side. Its track
        // says where in that interval, and no more: the track's place across the line is what the same psi history
        // put there, the filter's own belief. Taken as it was, with the track's spread alone, it told the filters
        // they were right where they were wrong (camera-pedestrians-students003: the across value 0.24 m off with
        // a stated 0.04 m; the centre's error beyond its 99 % ellipse on 72 % / 57 % of steps, Kalman / IMM;
        // docs/decisions.md, "Across the line while targets hide"). Held to the interval, with the interval's
        // spread, as TargetImages holds a target it carries on. Not at the blind start, where a target may have no
        // place yet and the track is all there is to keep the circle off it.
        const double off = images->off[j];
        const double track = images->direction.dot(tracks_->position(j));
        const double spread = tracks_->planar_std(j);
        value += gamma_[j] * std::clamp(track, images->line - off, images->line + off);
        variance += gamma_[j] * gamma_[j] * (off * off + spread * spread);
        weight += gamma_[j];
      } else if (!every_target && tracks_stand_in) {
        value += gamma_[j] * images->direction.dot(tracks_->position(j));
        variance += gamma_[j] * gamma_[j] * tracks_->planar_std(j) * tracks_->planar_std(j);
        weight += gamma_[j];
      } else if (ranged_[j]) {
        complete = false;  // psi holds this target and nothing places it across the line
      }
    }
    if (complete && weight > 0.0) {
      // weight is 1 but at the blind start: the targets ranged, renormalised as psi is.
      across.direction = images->direction;
      across.value = value / weight;
      across.variance = variance / (weight * weight);
    }
  }

  const EstimatorStep est = estimator_->step(p12, psi, measured,  // (12)-(15), or the Kalman filter
                                             ranged_from_images ? psi_variance : CenterEstimator::kGainsPsiVariance,
                                             across);
  const Vec3& h = est.displacement;
  // Fed the geometry of `age` steps ago, the estimator tracks C(k - age): the centre now is that plus age
  // displacements (the prediction of (13), carried forward).
  const Vec3 center = est.center + static_cast<double>(age) * h;
  out.displacement_output = est.displacement_output;
  if (est.trained) out.flags |= kFwnnTrained;
  if (est.step_condition_violated) out.flags |= kFwnnStepConditionViolated;

  // The farthest target from C_hat (19): from the ranges where both agents ranged it, from its located track where
  // they did not, on a step that measured nothing too; a target with neither, once the radius has started, within
  // the group's disk (known_places), and then b is not claimed. With nothing placed, before the radius has
  // started, or for an estimator that does not take the tracks' spread (as for the guard's disk: the paper's RLS,
  // its circle brought in to a disk drawn from one target at k = 1, was lost at dusk in 3 runs of 20, seeds 1, 4,
  // 5), there is no requirement: the radius is held.
  // Decision (docs/decisions.md, "A radius out of the camera's reach"): the requirement once waited for a
  // measurement and for every target located. At dusk (camera-low-light seeds 11, 18, 19) the clearance guard
  // took r to the room's 4 m at k = 2; at 4 m the camera gave one range a step, seldom both of one target, so
  // nothing was measured or one track was never located, r was held at 4 m for the rest of the run, and the
  // centre drifted up to 0.9 m off. Located tracks only (margin at most 2 kLocatedStd): with tracks of up to 1 m
  // spread, a group lost from view widened the circle with their spread, out of the camera's reach.
  bool requirement_known = measured || tracks_.has_value();
  bool requirement_guessed = false;  // a target taken within the group's disk
  sample_.clear();
  sample_.step = f.k - age;
  sample_.agents = x_then;
  for (std::size_t j = 0; j < m && requirement_known; ++j) {
    if (ranged_[j]) {
      sample_.target.push_back(static_cast<std::uint32_t>(j));
      sample_.ranges.push_back({f.range(0, j), f.range(1, j)});
    } else if (tracks_ && tracks_->located(j)) {
      // Two standard deviations beyond where the track puts it: a hidden target may have walked.
      sample_.located.push_back(tracks_->position(j));
      sample_.located_margin.push_back(2.0 * tracks_->planar_std(j));
    } else if (radius_.started() && spread_told) {
      requirement_guessed = true;
    } else {
      requirement_known = false;
    }
  }
  if (requirement_known && requirement_guessed) {
    // The disk is as wide as the farthest target placed; with none placed there is nothing to draw it from.
    known_places(x_then, f, est.center, true);
    if (!blind_places_.empty() && blind_places_.back().margin > 0.0) {
      sample_.located.push_back(est.center);
      sample_.located_margin.push_back(blind_places_.back().margin);
    } else {
      requirement_known = false;
    }
  }
  double radius;
  if (requirement_known) {
    radius = radius_.update(sample_, est.center, h, 1 + age);  // (19)
    out.radius_requirement = radius_.requirement();
  } else {
    out.radius_requirement = last_.radius_requirement;
    radius = radius_.hold();
    if (!radius_.started()) {
      // Decision (a blind start): before the first step with every range there is no requirement, and the paper's
      // r = b would fly the agents to within b of a centre that is only a guess, through targets not yet seen.
      // Until then the agents keep their distance from C_hat: r is their mean distance from it in the plane at the
      // first such step, held.
      if (!(blind_radius_ > 0)) {
        const auto plane = [&](const Vec3& x) { return std::hypot(x.x() - center.x(), x.y() - center.y()); };
        blind_radius_ = std::max(gains_.b, 0.5 * (plane(x1) + plane(x2)));
      }
      radius = blind_radius_;
    }
    out.flags |= kRadiusHeld;
  }

  if (gains_.radius_max > 0.0 && radius > gains_.radius_max) {
    // Beyond the paper: a workspace bound (a room's walls, a camera's reach). Flagged: the group needs more, and
    // the loop stays in the room; the clearance guard below says whether b still holds.
    radius = gains_.radius_max;
    out.flags |= kRadiusBound;
  }
  // Upsilon at step k, at radius r and this step's tilt (agent 1's elevation from C_hat).
  const auto upsilon_at = [&](double r, std::int64_t k) {
    Vec3 u = preset_trajectory(r, gains_.rho, k, x1, center, start_phase_);
    if (gains_.vertical_excitation > 0.0) {
      // Beyond the paper: with both agents at one height p12 has no z component and C's z is never observed
      // (ALGORITHM.md §5). Opposite height offsets (agent 1 at C - Upsilon + e, agent 2 at C + Upsilon - e) give
      // p12 a z component of 2 a sin(2 pi k / T) and leave the AS error x_1 + x_2 - 2C untouched.
      u.z() -= gains_.vertical_excitation *
               std::sin(2.0 * M_PI * static_cast<double>(k) / gains_.vertical_excitation_period);
    }
    return u;
  };
  const Geofence fence{gains_.geofence_x_min, gains_.geofence_x_max, gains_.geofence_y_min, gains_.geofence_y_max};
  const auto commands_at = [&](double r, double max_step) {
    const Vec3 upsilon = upsilon_at(r, f.k);
    // The feedforward controller steers to where the agents' points will be at k + 1 (controller.h).
    const Vec3 advance =
        gains_.controller == ControllerKind::feedforward ? Vec3(upsilon_at(r, f.k + 1) - upsilon) : Vec3::Zero();
    Commands c = dasc(f.agents, center, upsilon, advance, h, gains_.beta, max_step);  // (18)
    for (std::size_t i = 0; i < 2; ++i) c.fenced[i] = fence_in(f.agents[i], c.u[i], fence, max_step);
    return c;
  };
  // Decision (clearance by construction, docs/decisions.md): r(k) is raised until the agents' next positions, as
  // commanded, keep b from every place a target can be at k + 1; where no circle does, the agent steers clear. A
  // target not ranged and not located has no place: nothing is assured then.
  // How far a target may step before k + 1, for each step since the ranges' own: the speed limit the loop was
  // told, or else the largest step seen lately; before any step is seen nothing bounds it, and b is not claimed.
  const bool step_bounded = gains_.target_max_step > 0.0 || radius_.target_steps_seen() > 0;
  double target_step =
      static_cast<double>(1 + age) *
      (gains_.target_max_step > 0.0 ? gains_.target_max_step : radius_.recent_target_step());
  // Ranges some steps old: how far a target was seen to move over as many steps, where that was measured.
  if (gains_.target_max_step <= 0.0 && age > 0)
    if (const double seen = radius_.lookahead_target_step(1 + age); seen < target_step) target_step = seen;
  // Without a requirement the radius rule has no places; the guard still keeps b from every target that has one
  // (docs/decisions.md, "Clearance from what is known"): a blind start flies the agents across a group they see
  // in part.
  if (!requirement_known) known_places(x_then, f, center, spread_told);
  const std::vector<TargetPlace>& places = requirement_known ? radius_.places() : blind_places_;
  double assured_at = -1.0;  // a radius at which the guard found both agents' next positions clear
  if (requirement_known) {
    const auto next_positions = [&](double r) {
      const Commands c = commands_at(r, gains_.max_step);
      return std::array<Vec3, 2>{x1 + c.u[0], x2 + c.u[1]};
    };
    const double limit = gains_.radius_max > 0.0 ? gains_.radius_max : radius + 2.0 * gains_.max_step / std::abs(gains_.beta);
    const GuardedRadius guarded =
        guard_radius(next_positions, radius, gains_.radius_step, limit, gains_.b, places, target_step);
    if (guarded.radius > radius) {
      // Held as any rise of (19) is; the rule's own level is on the same grid as the guard's steps from r(k).
      radius = radius_.started() ? std::max(guarded.radius, radius_.raise_to(guarded.radius)) : guarded.radius;
      if (gains_.radius_max > 0.0) radius = std::min(radius, gains_.radius_max);
      out.flags |= kRadiusGuarded;
    }
    if (guarded.assured) assured_at = guarded.radius;
  }
  out.upsilon = upsilon_at(radius, f.k);
  Commands cmd = commands_at(radius, gains_.max_step);
  // The guard has already checked these very commands when r is the radius it assured: not again on the hot path.
  if (!requirement_known || radius != assured_at) {
    for (int i = 0; i < 2; ++i) {
      const Vec3& x = f.agents[static_cast<std::size_t>(i)];
      if (next_clearance(x + cmd.u[i], places, target_step) >= gains_.b) continue;
      // Where (18) wanted the agent, before the speed limit.
      const Vec3 wanted = commands_at(radius, std::numeric_limits<double>::infinity()).u[i];
      const SteeredCommand steered =
          steer_clear(x, cmd.u[i], wanted, gains_.max_step, gains_.b, places, target_step, fence);
      if (steered.changed) {
        cmd.u[i] = steered.u;
        cmd.saturated[i] = false;
        cmd.fenced[i] = steered.fenced;
        out.flags |= kSteeredClear;
      }
      if (steered.clearance < gains_.b) out.flags |= kClearanceNotAssured;
    }
  }
  if (!requirement_known || requirement_guessed || !step_bounded) out.flags |= kClearanceNotAssured;
  out.commands = cmd.u;
  if (cmd.saturated[0]) out.flags |= kAgent1Saturated;
  if (cmd.saturated[1]) out.flags |= kAgent2Saturated;
  if (cmd.fenced[0] || cmd.fenced[1]) out.flags |= kGeofenced;
  if (measured) out.flags |= kMeasurementUsed;

  out.center_estimate = center;
  out.displacement_prediction = h;
  out.radius = radius;
  out.covariance = est.covariance;

  // Errors, ALGORITHM.md §3.
  out.errors_from_truth = f.has_truth;
  const std::array<Vec3, 2>& xs = f.has_truth ? f.agents_true : f.agents;
  const Vec3 c_ref = f.has_truth ? f.center_true : center;
  const Vec3 p1c = xs[0] - c_ref, p2c = xs[1] - c_ref;
  out.as_error = p1c + p2c;
  out.agent_errors = {p1c + out.upsilon, p2c - out.upsilon};
  double clearance = std::numeric_limits<double>::infinity();
  if (f.has_truth) {
    out.center_error = f.center_true - center;                      // (16)
    out.displacement_error = f.center_displacement_true - h;
    for (const Vec3& s : f.targets_true)
      for (const Vec3& x : xs) clearance = std::min(clearance, (x - s).norm());
  } else {
    out.center_error.setZero();
    out.displacement_error.setZero();
    for (std::size_t j = 0; j < m; ++j)
      for (int i = 0; i < 2; ++i)
        if (usable_[i * m + j]) clearance = std::min(clearance, f.range(i, j));
  }
  out.clearance = clearance;
  if (clearance < gains_.b) out.flags |= kClearanceUnderB;
  return out;
}

}  // namespace encircle
