#pragma once
// Every number the loop can be tuned by, with the paper's values as defaults, and their validation.
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace encircle {

enum class DisplacementOutputMode { raw, compensated };
enum class EstimatorKind { paper, kalman, imm };
enum class ControllerKind { paper, feedforward };

// Names of the choices, as written in files and on the wire.
const std::vector<std::string>& choice_names(DisplacementOutputMode);
const std::vector<std::string>& choice_names(EstimatorKind);
const std::vector<std::string>& choice_names(ControllerKind);
template <class E>
const std::string& choice_name(E value) { return choice_names(value)[static_cast<std::size_t>(value)]; }
/// Every name of a choice, ", "-separated, for a message that lists what is known.
template <class E>
std::string choice_list(E) {
  std::string out;
  for (const auto& n : choice_names(E{})) out += (out.empty() ? "" : ", ") + n;
  return out;
}
template <class E>
bool parse_choice(std::string_view name, E& out) {
  const auto& names = choice_names(E{});
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) {
      out = static_cast<E>(i);
      return true;
    }
  return false;
}

/// Largest radius_hold_steps: the radius rule keeps that many steps' ranges and may read them again on a step.
constexpr int kMaxRadiusHoldSteps = 200;

struct Gains {
  EstimatorKind estimator = EstimatorKind::paper;  ///< which centre estimator (center_estimator.h)
  // Controller and trajectory
  ControllerKind controller = ControllerKind::paper;  ///< (18) as published, or with Upsilon's advance fed forward (controller.h)
  double beta = -0.85;              ///< DASC gain (18); proven for (-1/sqrt3 - 1, 1/sqrt3 - 1] (35)
  double rho = 1.0 / 24.0;          ///< circumnavigation frequency of Upsilon, 0 < rho < 1
  double b = 0.8;                   ///< clearance added to the radius (19) [m]
  double max_step = 2.0;            ///< speed limit per step |u_i| <= max_step (Assumption 1) [m]
  // Estimator (14)-(15)
  double forgetting = 0.1;          ///< th1, exponential forgetting factor; proven for (0, 1/2) (Theorem 2)
  double information = 0.95;        ///< th2, new information utilisation factor, (0, 1]
  double initial_covariance = 1.0;  ///< xi(-1) = this * I; the paper does not give it
  double covariance_min = 1e-9;     ///< eigenvalues of xi are kept in [min, max] (bounded covariance)
  double covariance_max = 1e3;
  DisplacementOutputMode displacement_output = DisplacementOutputMode::compensated;
  // FWNN (12)-(13)
  double alpha = 0.01;              ///< learning rate; proven for 0 < alpha < 2 / nu_bar (23)
  double nu_bar = 5.8726;           ///< upper bound of the eigenvalues of p12 p12^T used by (23)
  int rules = 1;                    ///< l, fuzzy rules
  int sets = 5;                     ///< nu, fuzzy sets per rule
  double spread = 128.0;            ///< varsigma, Gaussian membership width
  double sigma = 9.0;               ///< membership centre offset
  double varrho = 3.0;              ///< membership centre spacing
  double wavelet_scale = 0.001;     ///< a in eta = -z exp(-z^2/2), z = a dpsi - a
  // Radius rule (19)
  double radius_step = 0.1;         ///< q: r rises to ceil(max d_j / q) q + b [m]
  double radius_fall_margin = 0.05; ///< r falls a level only when max d_j is this far below it [m]
  int radius_hold_steps = 20;       ///< ... for this many consecutive steps
  double radius_lead = 2.0;         ///< r covers max d_j this many steps ahead at its present growth [steps]
  double radius_max = 0.0;          ///< workspace bound on r(k) [m]: a room, a camera's range; 0 = none (the paper)
  // Beyond the paper: a geofence, the box in the plane the agents' commands never leave (a room, a field) [m]
  double geofence_x_min = -1e6, geofence_x_max = 1e6, geofence_y_min = -1e6, geofence_y_max = 1e6;
  bool conservative_mirror = true;  ///< take the larger of the two acos readings of d_j
  double target_max_step = 0.0;     ///< the targets' speed limit per step [m], for the clearance guard; 0 = the largest step seen lately
  // Beyond the paper: range screening (range_screen.h)
  int frozen_range_steps = 3;       ///< a range repeated bit for bit this many steps while its agent moves is frozen; 0 = off
  double range_jump_limit = 1.0;    ///< a target's largest plausible step [m]; a range changing by more than that plus its agent's motion jumped; 0 = off
  // Beyond the paper: 3-D observability
  double vertical_excitation = 0.0;         ///< agents' opposite height offsets +-a sin(2 pi k / T) [m]; 0 = off
  double vertical_excitation_period = 40.0; ///< T [steps]
  // Kalman estimator (kalman_estimator.h), beyond the paper
  double kalman_position_noise = 0.002;    ///< std of the centre's unmodelled motion per step [m]
  double kalman_velocity_noise = 0.002;    ///< std of the change of h per step [m per step]
  double kalman_measurement_noise = 0.05;  ///< std of psi [m^2]
  double kalman_initial_center_std = 3.0;  ///< prior std of C_hat(0)'s error [m]
  // IMM estimator (imm_estimator.h): the Kalman filter's constant-velocity model and noises, beside a
  // constant-acceleration and a coordinated-turn one
  double imm_acceleration_noise = 0.0007;  ///< std of the change of a (h's change) per step [m per step^2]
  double imm_turn_rate_noise = 0.002;      ///< std of the change of the turn rate per step [rad per step]
  double imm_switch_probability = 0.015;   ///< chance per step that the group leaves its model

  bool operator==(const Gains&) const = default;
};

struct GainProblem {
  enum class Severity { error, outside_proof };
  std::string field;
  Severity severity;
  std::string message;  ///< says the value and the range, for a person
};

/// Every problem with `g` at once. Errors refuse the gains; outside_proof entries are accepted but flagged.
std::vector<GainProblem> validate(const Gains& g);
bool has_errors(const std::vector<GainProblem>& problems);

/// One tunable, by the name used in scenario files, logs and the wire protocol.
struct GainField {
  const char* name;
  std::variant<double Gains::*, int Gains::*, bool Gains::*, DisplacementOutputMode Gains::*, EstimatorKind Gains::*,
               ControllerKind Gains::*> member;
  const char* help;  ///< meaning and unit, one line
};
const std::vector<GainField>& gain_fields();
const GainField* find_gain_field(std::string_view name);

/// The range a theorem proves a gain for; `text` reads like "(-1.577, -0.423] (35)".
struct ProvenRange {
  std::string field;
  double low, high;
  bool low_open, high_open;
  std::string text;
  bool contains(double v) const;
};
std::vector<ProvenRange> proven_ranges(const Gains& g);

}  // namespace encircle
