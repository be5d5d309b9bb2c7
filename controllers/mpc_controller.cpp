#include "controllers/mpc_controller.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <tuple>

#include "components/error.hpp"
#include "components/state_bytes.hpp"
#include "controllers/gp/model_text.hpp"

namespace gpmpc::controllers {

namespace {

using mpc::Subsystem;

constexpr std::int32_t kMaxHorizon = 50;

struct SubsystemNames {
  std::array<const char*, 6> states;
  std::array<const char*, 6> state_units;
  std::array<const char*, 3> controls;
  std::array<const char*, 3> control_units;
};

const SubsystemNames& names_of(Subsystem s) {
  static const SubsystemNames translation{{"x", "x_dot", "y", "y_dot", "z", "z_dot"},
                                          {"m", "m/s", "m", "m/s", "m", "m/s"},
                                          {"U1", "ux", "uy"},
                                          {"N", "", ""}};
  static const SubsystemNames rotation{{"phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot"},
                                       {"rad", "rad/s", "rad", "rad/s", "rad", "rad/s"},
                                       {"U2", "U3", "U4"},
                                       {"N", "N", "N.m"}};
  return s == Subsystem::translation ? translation : rotation;
}

/// Weight units: Q in 1/(state unit)^2 and R in 1/(control unit)^2 make J dimensionless.
std::string inverse_square(const char* unit) {
  return std::string(unit).empty() ? "" : "1/(" + std::string(unit) + ")2";
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto k = static_cast<std::size_t>(std::ceil(p * static_cast<double>(v.size()))) - 1;
  return v[std::min(k, v.size() - 1)];
}

}  // namespace

MpcController::MpcController(Subsystem subsystem, MpcModelKind kind, ModelReader reader, std::string instance_name,
                             const StructuralValues& structural)
    : Component(std::move(instance_name)),
      subsystem_(subsystem),
      kind_(kind),
      horizon_(structural_integer(structural, "horizon", 1, 1, kMaxHorizon)),
      horizon_parameter_(horizon_),
      attitude_states_(has_attitude_states(subsystem, kind) ? structural_integer(structural, "attitude_states", 0, 0, 1)
                                                            : 0),
      attitude_states_parameter_(attitude_states_),
      reader_(std::move(reader)) {
  const auto& n = names_of(subsystem_);
  state_names_.assign(n.states.begin(), n.states.end());
  state_units_.assign(n.state_units.begin(), n.state_units.end());
  if (attitude_states_ != 0) {
    state_names_.insert(state_names_.end(), {"phi", "phi_dot", "theta", "theta_dot"});
    state_units_.insert(state_units_.end(), {"rad", "rad/s", "rad", "rad/s"});
  }
  state_in_.assign(state_names_.size(), 0.0);
  q_.assign(state_names_.size(), 0.0);
  qvar_.assign(state_names_.size(), 0.0);
  const plant::QuadrotorParameters plant_defaults;
  const double thrust_per_rotor = plant_defaults.b * plant_defaults.Omega_max * plant_defaults.Omega_max;
  if (subsystem_ == Subsystem::translation) {
    model_file_ = "models/translation.xml";
    // Tuned on lorenz_gpmpc.xml (H = 1) over 20 seeds: there the solution is nearly a
    // PD law of gains kp = Q_p h^2 / (2 R'), kd = Q_v h / R' (R' the control weight in
    // acceleration units), here about 12 / s^2 and 19 / s. With the models of before
    // the excited collection flight, lower gains let the tr(Q Sigma) term pull the
    // controls toward the data, and a stiffer law (Q_p = 5000, Q_v = 20) lost the
    // vehicle on 22 of 50 seeds. With today's models these weights lose none of 50.
    std::copy_n(std::array{2500.0, 20.0, 2500.0, 20.0, 2500.0, 20.0}.begin(), kStates, q_.begin());
    r_ = {0.025, 1, 1};
    trim_ = {plant_defaults.m * plant_defaults.g, 0, 0};
    u_max_ = {4 * thrust_per_rotor, 0, 0};
    reference_in_.resize(static_cast<std::size_t>(horizon_));
  } else {
    model_file_ = "models/rotation.xml";
    std::copy_n(std::array{4770.0, 2.9, 4770.0, 2.9, 2000.0, 2.5}.begin(), kStates, q_.begin());
    r_ = {1, 1, 1};
    trim_ = {0, 0, 0};
    u_max_ = {thrust_per_rotor, thrust_per_rotor,
              2 * plant_defaults.d * plant_defaults.Omega_max * plant_defaults.Omega_max};
  }
  if (kind_ == MpcModelKind::nominal) {
    solver_ = "lbfgs";
    bound_to_data_ = false;
  }
  declare_variables();
}

MpcController::~MpcController() = default;

std::string_view MpcController::type_name() const {
  if (kind_ == MpcModelKind::gp) return subsystem_ == Subsystem::translation ? "gpmpc_translation" : "gpmpc_rotation";
  return subsystem_ == Subsystem::translation ? "nmpc_translation" : "nmpc_rotation";
}

void MpcController::declare_variables() {
  using C = Causality;
  using V = Variability;
  const auto& n = names_of(subsystem_);
  const bool translation = subsystem_ == Subsystem::translation;
  // --- parameters -----------------------------------------------------------------
  declare("horizon", &horizon_parameter_, C::parameter, V::fixed,
          "structural: prediction and control horizon H in samples (1..50)");
  if (kind_ == MpcModelKind::gp) {
    declare("model", &model_file_, C::parameter, V::fixed,
            "GP model file (gpmpc train), relative to the scenario's folder or the FMU's resources");
    declare("propagation", &propagation_, C::parameter, V::fixed,
            "uncertainty propagation over the horizon: exact (moment matching), taylor or mean");
    declare("propagate_noise", &propagate_noise_, C::parameter, V::fixed,
            "add the GPs' noise variance to each predicted step");
    declare("bound_to_data", &bound_to_data_, C::parameter, V::fixed,
            "keep each control within its range in the model's training data (widened by data_margin)");
    declare("data_margin", &data_margin_, C::parameter, V::fixed, "",
            "widening of the training-data control range, as a fraction of it");
  } else {
    if (translation) {
      declare("m", &nominal_.m, C::parameter, V::fixed, "kg", "mass assumed by the model");
      declare("g", &nominal_.g, C::parameter, V::fixed, "m/s2", "gravity assumed by the model");
      declare("Kt_x", &nominal_.Kt[0], C::parameter, V::fixed, "N.s/m", "translational drag assumed, x");
      declare("Kt_y", &nominal_.Kt[1], C::parameter, V::fixed, "N.s/m", "translational drag assumed, y");
      declare("Kt_z", &nominal_.Kt[2], C::parameter, V::fixed, "N.s/m", "translational drag assumed, z");
    } else {
      declare("Ixx", &nominal_.Ixx, C::parameter, V::fixed, "kg.m2", "roll inertia assumed");
      declare("Iyy", &nominal_.Iyy, C::parameter, V::fixed, "kg.m2", "pitch inertia assumed");
      declare("Izz", &nominal_.Izz, C::parameter, V::fixed, "kg.m2", "yaw inertia assumed");
      declare("l", &nominal_.l, C::parameter, V::fixed, "m", "arm length assumed");
      declare("Kr_phi", &nominal_.Kr[0], C::parameter, V::fixed, "N.m.s", "roll drag assumed");
      declare("Kr_theta", &nominal_.Kr[1], C::parameter, V::fixed, "N.m.s", "pitch drag assumed");
      declare("Kr_psi", &nominal_.Kr[2], C::parameter, V::fixed, "N.m.s", "yaw drag assumed");
    }
    declare("substeps", &substeps_, C::parameter, V::fixed, "RK4 steps per sample of the model");
  }
  declare("solver", &solver_, C::parameter, V::fixed,
          "lbfgs, gauss_newton, slsqp, mma or steepest (analytic gradient: G-PMPC); bobyqa, cobyla, sbplx or neldermead (PMPC)");
  for (int i = 0; i < kStates; ++i) {
    declare(std::string("Q_") + n.states[i], &q_[i], C::parameter, V::fixed, inverse_square(n.state_units[i]),
            std::string("weight of the ") + n.states[i] + " error in the expected cost");
  }
  for (int i = 0; i < kControls; ++i) {
    declare(std::string("R_") + n.controls[i], &r_[i], C::parameter, V::fixed, inverse_square(n.control_units[i]),
            std::string("weight of ") + n.controls[i] + " - trim in the cost");
  }
  for (int i = 0; i < kControls; ++i) {
    declare(std::string(n.controls[i]) + "_trim", &trim_[i], C::parameter, V::fixed, n.control_units[i],
            std::string("trim value of ") + n.controls[i] + " (the cost's zero; the first warm start)");
  }
  if (translation) {
    declare("U1_max", &u_max_[0], C::parameter, V::fixed, "N", "largest thrust (default 4 b Omega_max^2)");
    declare("max_tilt", &max_tilt_, C::parameter, V::fixed, "rad",
            "largest tilt: |ux|, |uy| <= sin(max_tilt), |phi_d|, |theta_d| <= max_tilt");
  } else {
    declare("U2_max", &u_max_[0], C::parameter, V::fixed, "N", "largest |U2| (default b Omega_max^2)");
    declare("U3_max", &u_max_[1], C::parameter, V::fixed, "N", "largest |U3| (default b Omega_max^2)");
    declare("U4_max", &u_max_[2], C::parameter, V::fixed, "N.m", "largest |U4| (default 2 d Omega_max^2)");
  }
  declare("rtol", &rtol_, C::parameter, V::fixed, "", "solver tolerance, relative, on the scaled controls and the cost");
  declare("atol", &atol_, C::parameter, V::fixed, "", "solver tolerance, absolute, on the cost (0: off)");
  declare("max_evaluations", &max_evaluations_, C::parameter, V::fixed, "cost evaluations allowed per solve");
  declare("step_size", &step_size_, C::parameter, V::fixed, "", "steepest descent: fixed step on the scaled controls");
  declare("max_solve_time", &max_solve_time_s_, C::parameter, V::fixed, "s",
          "wall-time budget per solve; 0 is off (a budget breaks byte-identical runs)");
  declare("sample_period", &sample_period_s_, C::parameter, V::fixed, "s",
          "sample period: the component's period, and the model's");
  if (has_attitude_states(subsystem_, kind_)) {
    declare("attitude_states", &attitude_states_parameter_, C::parameter, V::fixed,
            "structural: 1 adds phi, phi_dot, theta, theta_dot as inputs and model states (the attitude loop's lag), 0 not");
  }
  // The attitude states have no reference here, so no Q: their weight is on the
  // predicted variance alone (ExpectedCost's V).
  for (std::size_t i = kStates; i < state_names_.size(); ++i) {
    declare("Qvar_" + state_names_[i], &qvar_[i], C::parameter, V::fixed, inverse_square(state_units_[i]),
            "weight of the predicted " + state_names_[i] + " variance in the expected cost (0: the paper's cost)");
  }
  // --- inputs -----------------------------------------------------------------------
  for (std::size_t i = 0; i < state_names_.size(); ++i) {
    declare(state_names_[i], &state_in_[i], C::input, V::continuous, state_units_[i], "measured " + state_names_[i]);
  }
  std::vector<std::string> inputs = state_names_;
  if (translation) {
    for (std::size_t j = 0; j < reference_in_.size(); ++j) {
      const std::string k = std::to_string(j + 1);
      for (int i = 0; i < kStates; ++i) {
        // x_ref_j, x_dot_ref_j, ...: the reference names of the preview outputs.
        const std::string name = (i % 2 == 0 ? std::string(n.states[i]) + "_ref_" : std::string(n.states[i - 1]) + "_dot_ref_") + k;
        declare(name, &reference_in_[j][static_cast<std::size_t>(i)], C::input, V::continuous, n.state_units[i],
                "reference of " + std::string(n.states[i]) + " " + k + " samples ahead");
        inputs.push_back(name);
      }
    }
    declare("psi_d", &psi_d_, C::input, V::continuous, "rad", "desired yaw used in the attitude inversion");
    inputs.emplace_back("psi_d");
  } else {
    for (int i = 0; i < 3; ++i) {
      const std::string name = std::string(n.states[2 * i]) + "_d";
      declare(name, &desired_[static_cast<std::size_t>(i)], C::input, V::continuous, "rad",
              "desired " + std::string(n.states[2 * i]) + ", held over the horizon");
      inputs.push_back(name);
    }
  }
  // --- outputs ----------------------------------------------------------------------
  std::vector<std::string> outputs;
  for (int i = 0; i < kControls; ++i) {
    const std::string what = translation ? (i == 0 ? "thrust command" : std::string("intermediate control ") + n.controls[i])
                                         : std::string("command ") + n.controls[i];
    declare(n.controls[i], &u_out_[i], C::output, V::discrete, n.control_units[i], what);
    outputs.emplace_back(n.controls[i]);
  }
  if (translation) {
    declare("phi_d", &phi_d_, C::output, V::discrete, "rad", "desired roll");
    declare("theta_d", &theta_d_, C::output, V::discrete, "rad", "desired pitch");
    outputs.insert(outputs.end(), {"phi_d", "theta_d"});
  }
  declare("iterations", &iterations_, C::output, V::discrete, "cost evaluations of the last solve");
  declare("cost", &cost_, C::output, V::discrete, "", "predicted expected cost at the solution");
  declare("trace_sigma", &trace_sigma_, C::output, V::discrete, "", "trace of the predicted state covariance at the horizon's end");
  declare("fallback", &fallback_, C::output, V::discrete,
          "1 when the solver failed or the cost was not finite and the previous control was held");
  outputs.insert(outputs.end(), {"iterations", "cost", "trace_sigma", "fallback"});
  const std::vector<std::string_view> input_views(inputs.begin(), inputs.end());
  for (const auto& o : outputs) declare_dependencies(o, input_views);
}

// --- parameters and the model ----------------------------------------------------------

std::vector<std::filesystem::path> MpcController::input_files() const {
  if (kind_ != MpcModelKind::gp || model_file_.empty()) return {};
  return {model_path()};
}

std::filesystem::path MpcController::model_path() const {
  if (kind_ != MpcModelKind::gp) return {};
  const std::filesystem::path file(model_file_);
  return file.is_absolute() ? file : resource_directory() / file;
}

ExportAdditions MpcController::export_additions() const {
  if (kind_ != MpcModelKind::gp) return {};
  const auto why = load_model();
  require(why.empty(), ErrorCode::bad_model_file, instance_name() + ".model: " + why);
  const std::string name = model_path().stem().string() + ".gpmodel";
  return {{{name, gp::model_text(*model_)}}, {{"model", name}}};
}

std::string MpcController::load_model() const {
  const auto path = model_path();
  if (model_ && model_path_loaded_ == path.string()) return {};
  model_.reset();
  std::shared_ptr<const gp::GpModel> model;
  try {
    model = std::make_shared<const gp::GpModel>(reader_(path));
  } catch (const Error& e) {
    return e.what();
  }
  const auto& n = names_of(subsystem_);
  const auto& states = state_names_;
  std::vector<std::string> inputs = states;
  inputs.insert(inputs.end(), n.controls.begin(), n.controls.end());
  std::vector<std::string> targets;
  for (const auto& s : states) targets.push_back("d_" + s);
  auto joined = [](const std::vector<std::string>& v) {
    std::string s;
    for (const auto& x : v) s += (s.empty() ? "" : ",") + x;
    return s;
  };
  // Inputs: some of the states, in their order, then every control in order (a model
  // may leave out states the dynamics do not depend on, e.g. the position).
  std::vector<Eigen::Index> state_inputs;
  const auto& names = model->input_names();
  bool inputs_ok = names.size() >= n.controls.size();
  std::size_t next = 0;
  for (std::size_t j = 0; inputs_ok && j + n.controls.size() < names.size(); ++j) {
    while (next < states.size() && names[j] != states[next]) ++next;
    inputs_ok = next < states.size();
    if (inputs_ok) state_inputs.push_back(static_cast<Eigen::Index>(next++));
  }
  for (std::size_t i = 0; inputs_ok && i < n.controls.size(); ++i) {
    inputs_ok = names[names.size() - n.controls.size() + i] == n.controls[i];
  }
  if (!inputs_ok || model->target_names() != targets) {
    return path.string() + ": the model's inputs are (" + joined(model->input_names()) + ") and its targets (" +
           joined(model->target_names()) + "); " + std::string(type_name()) + " needs the inputs (" + joined(inputs) +
           "; states it does not depend on may be left out) and the targets (" + joined(targets) + ")";
  }
  if (!model->sample_period()) {
    return path.string() + ": the model records no sample period; retrain it with gpmpc train --period " +
           format_real(sample_period_s_);
  }
  if (std::abs(*model->sample_period() - sample_period_s_) > 1e-9 * sample_period_s_) {
    return path.string() + ": the model was trained for a sample period of " + format_real(*model->sample_period()) +
           " s, but sample_period is " + format_real(sample_period_s_) + " s";
  }
  model_ = std::move(model);
  model_state_inputs_ = std::move(state_inputs);
  model_path_loaded_ = path.string();
  return {};
}

void MpcController::validate(std::vector<ParameterProblem>& problems) const {
  const auto& n = names_of(subsystem_);
  if (horizon_parameter_ != horizon_) {
    problems.push_back({"horizon", "is structural: it was " + std::to_string(horizon_) +
                                       " when the component was made and cannot change to " +
                                       std::to_string(horizon_parameter_)});
  }
  if (attitude_states_parameter_ != attitude_states_) {
    problems.push_back({"attitude_states", "is structural: it was " + std::to_string(attitude_states_) +
                                               " when the component was made and cannot change to " +
                                               std::to_string(attitude_states_parameter_)});
  }
  if (!mpc::parse_algorithm(solver_)) {
    problems.push_back({"solver", "'" + solver_ + "' is not a solver; valid solvers are: " + mpc::algorithm_names()});
  }
  for (int i = 0; i < kStates; ++i) {
    if (!(q_[i] >= 0)) problems.push_back({std::string("Q_") + n.states[i], "must be >= 0, got " + format_real(q_[i])});
  }
  for (std::size_t i = kStates; i < state_names_.size(); ++i) {
    if (!(qvar_[i] >= 0)) problems.push_back({"Qvar_" + state_names_[i], "must be >= 0, got " + format_real(qvar_[i])});
  }
  for (int i = 0; i < kControls; ++i) {
    if (!(r_[i] >= 0)) problems.push_back({std::string("R_") + n.controls[i], "must be >= 0, got " + format_real(r_[i])});
  }
  if (subsystem_ == Subsystem::translation) {
    if (!(u_max_[0] > 0)) problems.push_back({"U1_max", "must be positive [N], got " + format_real(u_max_[0])});
    if (!(max_tilt_ > 0 && max_tilt_ < 1.5)) {
      problems.push_back({"max_tilt", "must be in (0, 1.5) rad, got " + format_real(max_tilt_)});
    }
  } else {
    for (int i = 0; i < kControls; ++i) {
      if (!(u_max_[i] > 0)) {
        problems.push_back({std::string(n.controls[i]) + "_max", "must be positive, got " + format_real(u_max_[i])});
      }
    }
  }
  if (!(rtol_ > 0 && rtol_ < 1)) problems.push_back({"rtol", "must be in (0, 1), got " + format_real(rtol_)});
  if (!(atol_ >= 0)) problems.push_back({"atol", "must be >= 0, got " + format_real(atol_)});
  if (max_evaluations_ < 1) {
    problems.push_back({"max_evaluations", "must be at least 1, got " + std::to_string(max_evaluations_)});
  }
  if (!(step_size_ > 0)) problems.push_back({"step_size", "must be positive, got " + format_real(step_size_)});
  if (!(max_solve_time_s_ >= 0)) {
    problems.push_back({"max_solve_time", "must be >= 0 [s] (0 is off), got " + format_real(max_solve_time_s_)});
  }
  if (!(sample_period_s_ > 0)) {
    problems.push_back({"sample_period", "must be positive [s], got " + format_real(sample_period_s_)});
  }
  if (kind_ == MpcModelKind::gp) {
    if (!gp::parse_propagation_mode(propagation_)) {
      problems.push_back({"propagation", "'" + propagation_ + "' is not a propagation mode; valid modes are: exact, taylor, mean"});
    }
    if (!(data_margin_ >= 0)) problems.push_back({"data_margin", "must be >= 0, got " + format_real(data_margin_)});
    if (sample_period_s_ > 0) {
      if (const auto why = load_model(); !why.empty()) problems.push_back({"model", why});
    }
  } else {
    const auto& p = nominal_;
    const bool translation = subsystem_ == Subsystem::translation;
    for (const auto& [name, v] : translation ? std::vector<std::pair<const char*, double>>{{"m", p.m}}
                                             : std::vector<std::pair<const char*, double>>{
                                                   {"Ixx", p.Ixx}, {"Iyy", p.Iyy}, {"Izz", p.Izz}, {"l", p.l}}) {
      if (!(v > 0)) problems.push_back({name, "must be positive, got " + format_real(v)});
    }
    if (substeps_ < 1) problems.push_back({"substeps", "must be at least 1, got " + std::to_string(substeps_)});
  }
}

std::pair<std::vector<double>, std::vector<double>> MpcController::control_bounds() const {
  std::array<double, kControls> lo{}, hi{};
  if (subsystem_ == Subsystem::translation) {
    const double s = std::sin(max_tilt_);
    lo = {0, -s, -s};
    hi = {u_max_[0], s, s};
  } else {
    for (int i = 0; i < kControls; ++i) {
      lo[i] = -u_max_[i];
      hi[i] = u_max_[i];
    }
  }
  if (kind_ == MpcModelKind::gp && bound_to_data_) {
    // A GP knows nothing beyond its data: outside it the prediction reverts to the
    // prior and the optimiser would chase a flat cost.
    const auto& X = model_->training_inputs();
    for (int i = 0; i < kControls; ++i) {
      const auto col = X.col(X.cols() - kControls + i);
      const double a = col.minCoeff(), b = col.maxCoeff(), w = data_margin_ * (b - a);
      lo[i] = std::max(lo[i], a - w);
      hi[i] = std::min(hi[i], b + w);
      if (!(lo[i] < hi[i])) {
        lo[i] = std::min(lo[i], hi[i]);
        hi[i] = lo[i] + 1e-9 * std::max(1.0, std::abs(lo[i]));
      }
    }
  }
  std::pair<std::vector<double>, std::vector<double>> out;
  for (int j = 0; j < horizon_; ++j) {
    out.first.insert(out.first.end(), lo.begin(), lo.end());
    out.second.insert(out.second.end(), hi.begin(), hi.end());
  }
  return out;
}

// --- lifecycle -------------------------------------------------------------------------

void MpcController::on_enter_initialization() {
  prepare();
  warm_.clear();
  for (int j = 0; j < horizon_; ++j) {
    for (int i = 0; i < kControls; ++i) {
      const auto k = static_cast<std::size_t>(j * kControls + i);
      warm_.push_back(std::clamp(trim_[i], lower_[k], upper_[k]));
    }
  }
  warm_time_ = -1;
  publish(std::vector<double>(warm_.begin(), warm_.begin() + kControls));
}

void MpcController::prepare() {
  if (kind_ == MpcModelKind::gp) {
    const auto why = load_model();
    require(why.empty(), ErrorCode::bad_model_file, instance_name() + ".model: " + why);
    step_model_ = std::make_unique<mpc::GpStepModel>(*model_, *gp::parse_propagation_mode(propagation_), propagate_noise_,
                                                     model_state_inputs_);
  } else {
    step_model_ = std::make_unique<mpc::NominalStepModel>(subsystem_, nominal_, sample_period_s_, substeps_);
  }
  mpc::CostWeights w{Eigen::Map<const mpc::Vector>(q_.data(), state_size()), Eigen::Map<const mpc::Vector>(r_.data(), kControls),
                     Eigen::Map<const mpc::Vector>(trim_.data(), kControls),
                     Eigen::Map<const mpc::Vector>(qvar_.data(), state_size())};
  cost_function_ = std::make_unique<mpc::ExpectedCost>(*step_model_, std::move(w), horizon_);
  options_.algorithm = *mpc::parse_algorithm(solver_);
  options_.rtol = rtol_;
  options_.atol = atol_;
  options_.max_evaluations = max_evaluations_;
  options_.step_size = step_size_;
  options_.max_seconds = max_solve_time_s_;
  std::tie(lower_, upper_) = control_bounds();
}

void MpcController::on_exit_initialization() { solve(start_time()); }

void MpcController::on_do_step(double t, double h) {
  require(std::abs(h - sample_period_s_) <= 1e-9 * sample_period_s_, ErrorCode::component_error,
          instance_name() + ": stepped by " + format_real(h) + " s, but its sample_period is " +
              format_real(sample_period_s_) + " s; give it period=\"" + format_real(sample_period_s_) +
              "\" in the scenario");
  solve(t);
}

mpc::Vector MpcController::measured_state() const {
  return Eigen::Map<const mpc::Vector>(state_in_.data(), state_size());
}

mpc::Matrix MpcController::reference() const {
  // The attitude states carry no weight: their reference is 0.
  mpc::Matrix r = mpc::Matrix::Zero(horizon_, state_size());
  if (subsystem_ == Subsystem::translation) {
    for (int j = 0; j < horizon_; ++j) {
      for (int i = 0; i < kStates; ++i) r(j, i) = reference_in_[static_cast<std::size_t>(j)][static_cast<std::size_t>(i)];
    }
  } else {
    // Angles held at their desired values, rates at zero; the yaw error the short way.
    const double psi = state_in_[4];
    const double psi_ref = psi + std::remainder(desired_[2] - psi, 2 * std::numbers::pi);
    for (int j = 0; j < horizon_; ++j) r.row(j) << desired_[0], 0, desired_[1], 0, psi_ref, 0;
  }
  return r;
}

void MpcController::solve(double t) {
  // The warm start: the last solution shifted by one sample (its last control repeated),
  // unless it was computed at this very time (initialisation, then the first step).
  if (warm_time_ >= 0 && t > warm_time_ + 0.5 * sample_period_s_ && horizon_ > 1) {
    std::rotate(warm_.begin(), warm_.begin() + kControls, warm_.end());
    std::copy(warm_.end() - 2 * kControls, warm_.end() - kControls, warm_.end() - kControls);
  }
  cost_function_->set_initial_state({measured_state(), mpc::Matrix::Zero(state_size(), state_size())});
  cost_function_->set_reference(reference());
  const auto start = std::chrono::steady_clock::now();
  mpc::SolveResult result;
  try {
    result = mpc::solve(*cost_function_, lower_, upper_, warm_, options_);
  } catch (const Error& e) {
    result.success = false;
    result.message = e.what();
  }
  solve_seconds_.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  total_evaluations_ += result.evaluations;
  if (result.stopped_early) ++early_stops_;
  iterations_ = static_cast<std::int32_t>(result.evaluations);
  if (!result.success) {
    // Hold the previous control; keep the warm start for the next sample.
    fallback_ = 1;
    ++fallbacks_;
    cost_ = std::numeric_limits<double>::quiet_NaN();
    trace_sigma_ = std::numeric_limits<double>::quiet_NaN();
    warm_time_ = t;
    return;
  }
  fallback_ = 0;
  warm_ = result.controls;
  warm_time_ = t;
  // Cost and covariance at the solution itself: evaluated again only when the solver's
  // last evaluation was elsewhere (not counted as an iteration). The value is the same
  // either way: a cost evaluation computes it alike with or without its gradient.
  cost_ = result.trajectory_is_solution ? result.cost : cost_function_->evaluate(warm_, {});
  trace_sigma_ = cost_function_->trajectory().back().covariance.trace();
  publish(std::vector<double>(warm_.begin(), warm_.begin() + kControls));
}

void MpcController::publish(const std::vector<double>& u) {
  std::copy(u.begin(), u.begin() + kControls, u_out_.begin());
  if (subsystem_ != Subsystem::translation) return;
  // The box |ux|, |uy| <= sin(max_tilt) lets the total tilt reach asin(sqrt(2) sin(max_tilt))
  // on the diagonals. Past max_tilt the horizontal thrust direction is scaled back onto
  // it, keeping its heading; clamping phi_d and theta_d each would turn it instead (at
  // 8 m/s on a 5 m circle that turn lost the vehicle). ux, uy are published as flown.
  const double horizontal = std::hypot(u_out_[1], u_out_[2]), limit = std::sin(max_tilt_);
  if (horizontal > limit) {
    u_out_[1] *= limit / horizontal;
    u_out_[2] *= limit / horizontal;
  }
  // Invert eq. (6): ux sin psi - uy cos psi = sin phi, ux cos psi + uy sin psi = cos phi sin theta.
  const double s = std::sin(psi_d_), c = std::cos(psi_d_);
  const double ux = u_out_[1], uy = u_out_[2];
  const double phi = std::asin(std::clamp(ux * s - uy * c, -1.0, 1.0));
  const double theta = std::asin(std::clamp((ux * c + uy * s) / std::cos(phi), -1.0, 1.0));
  phi_d_ = std::clamp(phi, -max_tilt_, max_tilt_);
  theta_d_ = std::clamp(theta, -max_tilt_, max_tilt_);
}

std::vector<Statistic> MpcController::statistics() const {
  if (solve_seconds_.empty()) return {};
  return {{"solves", static_cast<double>(solve_seconds_.size())},
          {"solver_evaluations", static_cast<double>(total_evaluations_)},
          {"fallbacks", static_cast<double>(fallbacks_)},
          {"early_stops", static_cast<double>(early_stops_)},
          {"solve_ms_median", 1e3 * percentile(solve_seconds_, 0.5)},
          {"solve_ms_p95", 1e3 * percentile(solve_seconds_, 0.95)},
          {"solve_ms_max", 1e3 * percentile(solve_seconds_, 1.0)}};
}

void MpcController::save_internal(StateWriter& out) const {
  out.pod(warm_time_);
  out.pod(static_cast<std::uint64_t>(warm_.size()));
  for (double v : warm_) out.pod(v);
}

void MpcController::restore_internal(StateReader& in, LifecycleState restored) {
  const auto time = in.pod<double>();
  const auto n = in.pod<std::uint64_t>();
  const auto expected = static_cast<std::uint64_t>(horizon_ * kControls);
  const bool initialised = past_instantiation(restored);
  if ((n != 0 || initialised) && n != expected) {
    in.fail("the warm start has " + std::to_string(n) + " controls, expected " + std::to_string(expected) +
            (initialised ? " in an initialised controller" : ""));
  }
  std::vector<double> warm(n);
  for (auto& v : warm) v = in.pod<double>();
  in.expect_end();
  // A state saved after initialisation restores into a fresh instance too: build what
  // the solves need from the restored parameters (Component::restore_state has set
  // them; an initialised instance's fixed ones equal the saved ones, an instantiated
  // one's may have changed since it last prepared).
  if (initialised && (!cost_function_ || state() == LifecycleState::instantiated)) prepare();
  warm_time_ = time;
  warm_ = std::move(warm);
}

}  // namespace gpmpc::controllers
