#include "core/gains.h"

#include "core/types.h"

#include <cmath>
#include <sstream>
#include <tuple>

namespace encircle {

namespace {

std::string number(double v) {
  std::ostringstream s;
  s.precision(6);
  s << v;
  return s.str();
}

}  // namespace

bool ProvenRange::contains(double v) const {
  const bool above = low_open ? v > low : v >= low;
  const bool below = high_open ? v < high : v <= high;
  return above && below;
}

const std::vector<std::string>& choice_names(DisplacementOutputMode) {
  static const std::vector<std::string> names = {"raw", "compensated"};
  return names;
}
const std::vector<std::string>& choice_names(EstimatorKind) {
  static const std::vector<std::string> names = {"paper", "kalman", "imm"};
  return names;
}
const std::vector<std::string>& choice_names(ControllerKind) {
  static const std::vector<std::string> names = {"paper", "feedforward"};
  return names;
}

const std::vector<GainField>& gain_fields() {
  static const std::vector<GainField> fields = {
      {"estimator", &Gains::estimator, "centre estimator: \"paper\" (FWNN + RLS), \"kalman\" (constant velocity) or \"imm\" (manoeuvring groups)"},
      {"controller", &Gains::controller, "\"paper\" (18) or \"feedforward\" (18) plus the advance of Upsilon to k + 1"},
      {"beta", &Gains::beta, "DASC gain (18)"},
      {"rho", &Gains::rho, "circumnavigation frequency, 0 < rho < 1"},
      {"b", &Gains::b, "clearance added to the radius (19) [m]"},
      {"max_step", &Gains::max_step, "agent speed limit per step [m]"},
      {"forgetting", &Gains::forgetting, "th1, exponential forgetting factor (15)"},
      {"information", &Gains::information, "th2, new information utilisation factor (15)"},
      {"initial_covariance", &Gains::initial_covariance, "xi(-1) = value * I"},
      {"covariance_min", &Gains::covariance_min, "lower bound of xi's eigenvalues"},
      {"covariance_max", &Gains::covariance_max, "upper bound of xi's eigenvalues"},
      {"displacement_output", &Gains::displacement_output, "\"raw\" (paper) or \"compensated\""},
      {"alpha", &Gains::alpha, "FWNN learning rate (12)"},
      {"nu_bar", &Gains::nu_bar, "upper bound of |p12|^2 used by (23) [m^2]"},
      {"rules", &Gains::rules, "FWNN fuzzy rules l"},
      {"sets", &Gains::sets, "FWNN fuzzy sets per rule nu"},
      {"spread", &Gains::spread, "FWNN membership width varsigma"},
      {"sigma", &Gains::sigma, "FWNN membership centre offset"},
      {"varrho", &Gains::varrho, "FWNN membership centre spacing"},
      {"wavelet_scale", &Gains::wavelet_scale, "a in the mother wavelet"},
      {"radius_step", &Gains::radius_step, "radius quantum q [m]"},
      {"radius_fall_margin", &Gains::radius_fall_margin, "margin before the radius falls a level [m]"},
      {"radius_hold_steps", &Gains::radius_hold_steps, "steps the margin must hold before r falls"},
      {"radius_lead", &Gains::radius_lead, "r covers the farthest target this many steps ahead [steps]"},
      {"radius_max", &Gains::radius_max, "workspace bound on the radius, flagged when it binds [m]; 0 = none"},
      {"geofence_x_min", &Gains::geofence_x_min, "geofence: the agents never fly below this x [m]"},
      {"geofence_x_max", &Gains::geofence_x_max, "geofence: the agents never fly beyond this x [m]"},
      {"geofence_y_min", &Gains::geofence_y_min, "geofence: the agents never fly below this y [m]"},
      {"geofence_y_max", &Gains::geofence_y_max, "geofence: the agents never fly beyond this y [m]"},
      {"conservative_mirror", &Gains::conservative_mirror, "take the larger mirror reading of d_j"},
      {"target_max_step", &Gains::target_max_step, "the targets' speed limit per step, for the clearance guard [m]; 0 = their largest recent step"},
      {"frozen_range_steps", &Gains::frozen_range_steps, "steps a bit-identical range marks a frozen sensor; 0 = off"},
      {"range_jump_limit", &Gains::range_jump_limit, "largest plausible target step; larger range changes are jumps [m]; 0 = off"},
      {"vertical_excitation", &Gains::vertical_excitation, "opposite height offsets of the agents, makes z observable [m]"},
      {"vertical_excitation_period", &Gains::vertical_excitation_period, "period of the vertical excitation [steps]"},
      {"kalman_position_noise", &Gains::kalman_position_noise, "Kalman: centre motion noise per step [m]"},
      {"kalman_velocity_noise", &Gains::kalman_velocity_noise, "Kalman: change of h per step [m/step]"},
      {"kalman_measurement_noise", &Gains::kalman_measurement_noise, "Kalman: std of psi [m^2]"},
      {"kalman_initial_center_std", &Gains::kalman_initial_center_std, "Kalman: prior std of C_hat(0)'s error [m]"},
      {"imm_acceleration_noise", &Gains::imm_acceleration_noise, "IMM: change of the acceleration per step [m/step^2]"},
      {"imm_turn_rate_noise", &Gains::imm_turn_rate_noise, "IMM: change of the turn rate per step [rad/step]"},
      {"imm_switch_probability", &Gains::imm_switch_probability, "IMM: chance per step of changing model"},
  };
  return fields;
}

const GainField* find_gain_field(std::string_view name) {
  for (const auto& f : gain_fields())
    if (name == f.name) return &f;
  return nullptr;
}

std::vector<ProvenRange> proven_ranges(const Gains& g) {
  const double s3 = 1.0 / std::sqrt(3.0);
  const double alpha_high = g.nu_bar > 0 ? 2.0 / g.nu_bar : 0.0;
  return {
      {"beta", -s3 - 1.0, s3 - 1.0, true, false, "(" + number(-s3 - 1.0) + ", " + number(s3 - 1.0) + "] (35)"},
      {"forgetting", 0.0, 0.5, true, true, "(0, 0.5) (Theorem 2)"},
      {"information", 0.0, 1.0, true, false, "(0, 1] (15)"},
      {"alpha", 0.0, alpha_high, true, true, "(0, 2/nu_bar) = (0, " + number(alpha_high) + ") (23)"},
      // Small rho keeps <Upsilon(k+1), p_1C> ~ <Upsilon(k), p_1C>, which Theorem 3's proof uses.
      {"rho", 0.0, 1.0 / 6.0, true, false, "(0, 1/6]: Upsilon must turn slowly (Theorem 3)"},
  };
}

std::vector<GainProblem> validate(const Gains& g) {
  std::vector<GainProblem> out;
  auto error = [&](const char* field, std::string msg) {
    out.push_back({field, GainProblem::Severity::error, std::move(msg)});
  };
  for (const auto& f : gain_fields()) {
    if (auto m = std::get_if<double Gains::*>(&f.member); m && !std::isfinite(g.**m))
      error(f.name, std::string(f.name) + " must be a finite number");
  }
  if (!out.empty()) return out;  // the range checks below would only repeat the NaN

  // Every gain has a hard range: what no physical set-up needs is refused, so that no value (1e308, 1e-320)
  // can overflow a product or vanish into a denormal further on. The proven ranges below are narrower and only
  // flagged.
  auto within = [&](const char* field, double v, double low, double high, const char* unit, bool low_open = false) {
    const bool ok = (low_open ? v > low : v >= low) && v <= high;
    if (!ok)
      error(field, std::string(field) + " = " + number(v) + " is outside " + (low_open ? "(" : "[") + number(low) + ", " +
                       number(high) + "]" + unit);
  };
  if (!(g.beta > -2.0 && g.beta < 0.0))
    error("beta", "beta = " + number(g.beta) + " makes |1 + beta| >= 1: the AS error cannot converge; need -2 < beta < 0");
  if (!(g.rho > 0.0 && g.rho < 1.0)) error("rho", "rho = " + number(g.rho) + " is outside (0, 1)");
  if (!(g.b > 0.0)) error("b", "b = " + number(g.b) + " must be > 0 m");
  else within("b", g.b, 1e-3, 100.0, " m");
  if (!(g.max_step > 0.0)) error("max_step", "max_step = " + number(g.max_step) + " must be > 0 m");
  else within("max_step", g.max_step, 1e-6, 100.0, " m per step");
  within("forgetting", g.forgetting, 1e-6, 1.0, "");
  within("information", g.information, 1e-6, 1.0, "");
  if (!(g.covariance_min > 0.0)) error("covariance_min", "covariance_min must be > 0");
  else within("covariance_min", g.covariance_min, 1e-15, 1e6, "");
  if (!(g.covariance_max > g.covariance_min))
    error("covariance_max", "covariance_max = " + number(g.covariance_max) + " must exceed covariance_min = " +
                                number(g.covariance_min));
  else within("covariance_max", g.covariance_max, 1e-15, 1e12, "");
  if (!(g.initial_covariance >= g.covariance_min && g.initial_covariance <= g.covariance_max))
    error("initial_covariance", "initial_covariance = " + number(g.initial_covariance) +
                                    " must lie in [covariance_min, covariance_max]");
  if (!(g.alpha >= 0.0 && g.alpha < 1.0)) error("alpha", "alpha = " + number(g.alpha) + " is outside [0, 1)");
  if (!(g.nu_bar > 0.0)) error("nu_bar", "nu_bar must be > 0 m^2");
  else within("nu_bar", g.nu_bar, 1e-6, 1e12, " m^2");
  if (g.rules < 1 || g.rules > 64) error("rules", "rules = " + std::to_string(g.rules) + " is outside 1..64");
  if (g.sets < 1 || g.sets > 64) error("sets", "sets = " + std::to_string(g.sets) + " is outside 1..64");
  if (!(g.spread > 0.0)) error("spread", "spread must be > 0");
  else within("spread", g.spread, 1e-6, 1e6, "");
  within("sigma", g.sigma, -1e6, 1e6, "");
  within("varrho", g.varrho, -1e6, 1e6, "");
  if (!(g.wavelet_scale > 0.0)) error("wavelet_scale", "wavelet_scale must be > 0");
  else within("wavelet_scale", g.wavelet_scale, 1e-9, 1e3, "");
  if (!(g.radius_step > 0.0)) error("radius_step", "radius_step must be > 0 m");
  else within("radius_step", g.radius_step, 1e-4, 100.0, " m");
  if (!(g.radius_fall_margin >= 0.0)) error("radius_fall_margin", "radius_fall_margin must be >= 0 m");
  else within("radius_fall_margin", g.radius_fall_margin, 0.0, 100.0, " m");
  if (!(g.vertical_excitation >= 0.0 && g.vertical_excitation <= 100.0))
    error("vertical_excitation", "vertical_excitation = " + number(g.vertical_excitation) + " is outside [0, 100] m");
  if (!(g.vertical_excitation_period >= 2.0))
    error("vertical_excitation_period", "vertical_excitation_period must be >= 2 steps");
  else within("vertical_excitation_period", g.vertical_excitation_period, 2.0, 1e6, " steps");
  if (!(g.kalman_position_noise >= 0.0)) error("kalman_position_noise", "kalman_position_noise must be >= 0 m");
  else within("kalman_position_noise", g.kalman_position_noise, 0.0, 100.0, " m");
  if (!(g.kalman_velocity_noise > 0.0)) error("kalman_velocity_noise", "kalman_velocity_noise must be > 0 m per step");
  else within("kalman_velocity_noise", g.kalman_velocity_noise, 1e-9, 100.0, " m per step");
  if (!(g.kalman_measurement_noise > 0.0)) error("kalman_measurement_noise", "kalman_measurement_noise must be > 0 m^2");
  else within("kalman_measurement_noise", g.kalman_measurement_noise, 1e-6, 1e6, " m^2");
  if (!(g.kalman_initial_center_std > 0.0 && g.kalman_initial_center_std <= 1e4))
    error("kalman_initial_center_std", "kalman_initial_center_std = " + number(g.kalman_initial_center_std) +
                                           " is outside (0, 10000] m");
  else within("kalman_initial_center_std", g.kalman_initial_center_std, 1e-6, 1e4, " m");
  if (!(g.imm_acceleration_noise > 0.0)) error("imm_acceleration_noise", "imm_acceleration_noise must be > 0 m per step^2");
  else within("imm_acceleration_noise", g.imm_acceleration_noise, 1e-9, 100.0, " m per step^2");
  if (!(g.imm_turn_rate_noise > 0.0)) error("imm_turn_rate_noise", "imm_turn_rate_noise must be > 0 rad per step");
  else within("imm_turn_rate_noise", g.imm_turn_rate_noise, 1e-9, 1.0, " rad per step");
  if (!(g.imm_switch_probability >= 1e-6 && g.imm_switch_probability <= 0.5))
    error("imm_switch_probability", "imm_switch_probability = " + number(g.imm_switch_probability) + " is outside [1e-6, 0.5]");
  if (!(g.radius_lead >= 0.0 && g.radius_lead <= 100.0))
    error("radius_lead", "radius_lead = " + number(g.radius_lead) + " is outside [0, 100] steps");
  if (!(g.radius_max == 0.0 || (g.radius_max >= g.b && g.radius_max <= 1e6)))
    error("radius_max", "radius_max = " + number(g.radius_max) + " is neither 0 (no bound) nor in [b, 1e6] m");
  for (const auto& [axis, low, high] : {std::tuple{"x", g.geofence_x_min, g.geofence_x_max},
                                         std::tuple{"y", g.geofence_y_min, g.geofence_y_max}}) {
    const std::string lo = std::string("geofence_") + axis + "_min", hi = std::string("geofence_") + axis + "_max";
    within(lo.c_str(), low, -kMaxMetres, kMaxMetres, " m");
    within(hi.c_str(), high, -kMaxMetres, kMaxMetres, " m");
    if (!(low < high))
      error(hi.c_str(), hi + " = " + number(high) + " is not above " + lo + " = " + number(low) + ": the geofence holds no room");
  }
  if (!(g.target_max_step >= 0.0 && g.target_max_step <= 100.0))
    error("target_max_step", "target_max_step = " + number(g.target_max_step) + " is outside [0, 100] m");
  if (g.frozen_range_steps < 0 || g.frozen_range_steps > 1000000)
    error("frozen_range_steps", "frozen_range_steps = " + std::to_string(g.frozen_range_steps) + " is outside 0..1000000");
  if (!(g.range_jump_limit >= 0.0 && g.range_jump_limit <= 1e6))
    error("range_jump_limit", "range_jump_limit = " + number(g.range_jump_limit) + " is outside [0, 1e6] m");
  // The radius rule keeps and may read again this many steps' samples each step (radius.h): bounded before held.
  if (g.radius_hold_steps < 0 || g.radius_hold_steps > kMaxRadiusHoldSteps)
    error("radius_hold_steps", "radius_hold_steps = " + std::to_string(g.radius_hold_steps) + " is outside 0.." +
                                   std::to_string(kMaxRadiusHoldSteps));

  for (const auto& range : proven_ranges(g)) {
    const auto* f = find_gain_field(range.field);
    const double v = g.*std::get<double Gains::*>(f->member);
    bool refused = false;
    for (const auto& p : out) refused = refused || p.field == range.field;
    if (!refused && !range.contains(v))
      out.push_back({range.field, GainProblem::Severity::outside_proof,
                     range.field + " = " + number(v) + " is outside its proven range " + range.text});
  }
  return out;
}

bool has_errors(const std::vector<GainProblem>& problems) {
  for (const auto& p : problems)
    if (p.severity == GainProblem::Severity::error) return true;
  return false;
}

}  // namespace encircle
