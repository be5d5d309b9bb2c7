#pragma once
/// @file
/// The MPC controllers of the hierarchical scheme, as discrete-time components: thin
/// adapters over controllers/mpc (the expected cost of eq. (18), its adjoint gradient
/// and the solvers).
///
///  - "gpmpc_translation" / "nmpc_translation": inputs x, x_dot, y, y_dot, z, z_dot and
///    the reference over the horizon, x_ref_j, x_dot_ref_j, ..., z_dot_ref_j for
///    j = 1..H (a reference with preview >= H supplies them), and psi_d; outputs U1,
///    phi_d, theta_d, ux, uy as baseline_translation has. The desired attitude inverts
///    eq. (6) with psi_d: phi_d = asin(ux sin psi_d - uy cos psi_d),
///    theta_d = asin((ux cos psi_d + uy sin psi_d) / cos phi_d), both within max_tilt.
///    gpmpc_translation's structural parameter `attitude_states` = 1 adds the inputs
///    phi, phi_dot, theta, theta_dot as states of its model (after z_dot): a model of
///    the cascade, whose controls ux, uy are the commanded thrust direction and whose
///    targets include d_phi .. d_theta_dot, so that the attitude loop's lag is
///    predicted. They carry no weight in the cost.
///  - "gpmpc_rotation" / "nmpc_rotation": inputs phi, phi_dot, theta, theta_dot, psi,
///    psi_dot and phi_d, theta_d, psi_d, held over the horizon (rates 0); outputs U2,
///    U3, U4 as baseline_attitude has.
///
/// gpmpc_* predict with a GP model file (resolved against the resource directory: the
/// scenario's folder, or an FMU's resources/); nmpc_* with the deterministic model of
/// eqs. (5) and (7) and physical parameters of their own, so that a mismatch with the
/// plant can be set. The structural parameter `horizon` = H (1..50) is the prediction
/// and control horizon. G-PMPC is solver = lbfgs (or gauss_newton, slsqp, mma,
/// steepest), PMPC is solver = bobyqa (or cobyla, sbplx, neldermead).
///
/// Each sample: the measured state (covariance 0) and the reference set the cost; the
/// solver starts from the previous solution shifted by one sample (the trim at first);
/// the first control is applied. A solver failure or a non-finite cost holds the
/// previous control and sets `fallback`. The outputs iterations (cost evaluations),
/// cost (the predicted expected cost at the solution) and trace_sigma (tr Sigma at the
/// horizon's end) are deterministic; solve wall times are statistics only.

#include <array>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "components/component.hpp"
#include "components/registry.hpp"
#include "controllers/gp/gp_model.hpp"
#include "controllers/mpc/nominal_model.hpp"
#include "controllers/mpc/solver.hpp"

namespace gpmpc::controllers {

enum class MpcModelKind { gp, nominal };

/// Whether the type has the structural parameter `attitude_states`: gpmpc_translation only.
constexpr bool has_attitude_states(mpc::Subsystem subsystem, MpcModelKind kind) {
  return subsystem == mpc::Subsystem::translation && kind == MpcModelKind::gp;
}

/// Reads a GP model file; throws Error(bad_model_file) naming the file. The gpmpc
/// program reads the XML form and its text twin (gp::read_model_file); an FMU binary,
/// which has no XML library, the text twin only (gp::read_model_text).
using ModelReader = std::function<gp::GpModel(const std::filesystem::path&)>;

class MpcController final : public Component {
 public:
  MpcController(mpc::Subsystem subsystem, MpcModelKind kind, ModelReader reader, std::string instance_name,
                const StructuralValues& structural = {});
  ~MpcController() override;

  [[nodiscard]] std::string_view type_name() const override;
  [[nodiscard]] std::vector<Statistic> statistics() const override;
  [[nodiscard]] bool can_save_state() const override { return true; }
  [[nodiscard]] int horizon() const noexcept { return horizon_; }
  /// The number of states the model predicts: 6, or 10 with attitude_states.
  [[nodiscard]] Eigen::Index state_size() const noexcept { return static_cast<Eigen::Index>(state_names_.size()); }
  [[nodiscard]] std::optional<double> sample_period() const override { return sample_period_s_; }
  /// The model file, for a GP controller that names one.
  [[nodiscard]] std::vector<std::filesystem::path> input_files() const override;
  /// The model file the `model` parameter names, resolved against the resource
  /// directory (empty for nmpc_*).
  [[nodiscard]] std::filesystem::path model_path() const;
  /// What an FMU of this controller carries: the model in its text form, as
  /// resources/<stem>.gpmodel, and `model` set to that name (nothing for nmpc_*).
  /// Throws Error(bad_model_file) when the model cannot be read.
  [[nodiscard]] ExportAdditions export_additions() const;

 private:
  static constexpr int kStates = 6;  ///< the weighted states; all of the state unless attitude_states
  static constexpr int kControls = 3;

  void declare_variables();
  void validate(std::vector<ParameterProblem>& problems) const override;
  void on_enter_initialization() override;
  /// Builds the step model, the cost and the bounds from the parameters.
  void prepare();
  void on_exit_initialization() override;
  void on_do_step(double t, double h) override;
  void save_internal(StateWriter& out) const override;
  void restore_internal(StateReader& in, LifecycleState restored) override;

  /// Loads (once per path) and checks the GP model; the problem text, or empty.
  std::string load_model() const;
  /// The lower and upper bounds of the stacked controls (H times the per-control ones).
  [[nodiscard]] std::pair<std::vector<double>, std::vector<double>> control_bounds() const;
  [[nodiscard]] mpc::Vector measured_state() const;
  [[nodiscard]] mpc::Matrix reference() const;
  void solve(double t);
  void publish(const std::vector<double>& u);

  mpc::Subsystem subsystem_;
  MpcModelKind kind_;
  std::int32_t horizon_;
  std::int32_t horizon_parameter_;
  std::int32_t attitude_states_;  ///< gpmpc_translation: 1 when phi .. theta_dot are model states
  std::int32_t attitude_states_parameter_;
  std::vector<std::string> state_names_;  ///< the model's state, kStates or kStates + 4
  std::vector<const char*> state_units_;

  // parameters
  ModelReader reader_;
  std::string model_file_;
  std::string solver_ = "lbfgs";
  std::string propagation_ = "exact";
  bool propagate_noise_ = true;
  std::vector<double> q_;  ///< one per state; the attitude states' are 0
  std::vector<double> qvar_;  ///< one per state, on its predicted variance only; the attitude states' are parameters
  std::array<double, kControls> r_{};
  std::array<double, kControls> trim_{};
  std::array<double, kControls> u_max_{};  ///< U1_max; or U2..U4 magnitudes
  double max_tilt_ = 0.5;                  ///< [rad], translation
  bool bound_to_data_ = true;
  double data_margin_ = 0.1;
  double rtol_ = 1e-6;
  double atol_ = 0;
  std::int32_t max_evaluations_ = 100;
  double step_size_ = 0.05;
  double max_solve_time_s_ = 0;
  double sample_period_s_ = 0.01;
  plant::QuadrotorParameters nominal_;  ///< nmpc_*: the model's own physical parameters
  std::int32_t substeps_ = 4;

  // inputs
  std::vector<double> state_in_;  ///< one per state
  std::vector<std::array<double, kStates>> reference_in_;  ///< translation: per preview sample
  std::array<double, 3> desired_{};                        ///< rotation: phi_d, theta_d, psi_d
  double psi_d_ = 0;                                       ///< translation: yaw for the inversion

  // outputs
  std::array<double, kControls> u_out_{};
  double phi_d_ = 0, theta_d_ = 0;
  std::int32_t iterations_ = 0;
  double cost_ = 0;
  double trace_sigma_ = 0;
  std::int32_t fallback_ = 0;

  // run state
  mutable std::shared_ptr<const gp::GpModel> model_;
  mutable std::vector<Eigen::Index> model_state_inputs_;  ///< the states the model reads
  mutable std::string model_path_loaded_;
  std::unique_ptr<mpc::StepModel> step_model_;
  std::unique_ptr<mpc::ExpectedCost> cost_function_;
  mpc::SolverOptions options_;
  std::vector<double> lower_, upper_;
  std::vector<double> warm_;  ///< last solution, H * 3
  double warm_time_ = -1;     ///< when it was computed [s]

  // statistics (not state: wall times differ between runs)
  std::vector<double> solve_seconds_;
  long total_evaluations_ = 0;
  long fallbacks_ = 0;
  long early_stops_ = 0;  ///< solves whose NLopt run ended in a generic failure after progress
};

/// Registers gpmpc_translation, gpmpc_rotation, nmpc_translation and nmpc_rotation,
/// the GP types reading their model files with `reader`. They are exported into the
/// gpmpc_mpc FMU binaries, which carry NLopt's shared library beside them.
void register_mpc_components(Registry& registry, const ModelReader& reader);

}  // namespace gpmpc::controllers
