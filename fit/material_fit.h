#pragma once
/// Ceres estimation of cloth stiffness from measured drapes (DESIGN.md "Fitting"; issue 8).
///
/// Unknowns: a subset of {stretch_u, stretch_v, shear, bend_u, bend_v}, log-parametrised
/// (θ = exp(p), so every stiffness stays positive and the covariance is relative), the other
/// fields (and the density, which is weighed, not fitted) fixed from the first experiment's scene;
/// optionally, per experiment, the gravity direction in the camera frame (two small rotation
/// angles about axes perpendicular to the scene's gravity, magnitude fixed).
/// Residuals: for every valid measured vertex p of every experiment, s_p(θ) − y_p (3 components,
/// m), s_p the static equilibrium at the measured (u,v); one residual block per vertex so that the
/// robust loss (Huber/Cauchy, scale in metres) discounts false corners individually.
/// Jacobians: implicit function theorem through the solver's factorization
/// (fit/drape_model.h) and the chain rule d/dp = θ d/dθ. All residual blocks of one experiment
/// share one drape solve per parameter value (a ceres::EvaluationCallback), warm-started from the
/// previous equilibrium. Several experiments of one fabric share the parameter block (joint fit).
/// Uncertainty: ceres::Covariance of the log parameters scaled by the residual variance
/// σ̂² = 2·cost/(m − n) (m residuals, n unknowns); SE(θ) = θ·SE(p) by the delta method.
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/material.h"
#include "core/types.h"
#include "fit/drape_model.h"

namespace drapelab::fit {

enum class RobustLoss { kNone = 0, kHuber, kCauchy };
/// "none", "huber", "cauchy".
std::string ToString(RobustLoss loss);
RobustLoss RobustLossFromString(const std::string& name);

/// Parses "shear,bend_u,bend_v" (names of MaterialParameter, no units); InputError on an
/// unknown or repeated name or an empty list.
std::vector<MaterialParameter> ParseParameterList(const std::string& list);

/// One completed iteration of the optimizer (passed to FitOptions::progress and kept in the
/// summary's history).
struct FitIteration {
  int iteration = 0;
  double cost = 0.0;            ///< robust cost ½Σρ(‖r‖²), m²
  double rms_residual_m = 0.0;  ///< √(Σ‖r‖²/#measurements) at the iterate (NaN if unknown)
  double gradient_max_norm = 0.0;  ///< max |∂cost/∂p|, m²
  double step_norm = 0.0;          ///< ‖Δp‖ in log space
  bool step_is_successful = false;
  std::vector<double> parameters_si;  ///< θ of the fitted parameters, SI, in FitOptions order
  double time_s = 0.0;                ///< wall time since the start of the fit
};

struct FitOptions {
  std::vector<MaterialParameter> parameters = {MaterialParameter::kShear, MaterialParameter::kBendU,
                                               MaterialParameter::kBendV};
  bool fit_gravity_direction = false;  ///< add two angles per experiment (rad)
  RobustLoss loss = RobustLoss::kHuber;
  double loss_scale_m = 0.005;        ///< residual distance where the robust loss bends, m
  int max_iterations = 50;            ///< Levenberg–Marquardt iterations
  double function_tolerance = 1e-8;   ///< relative cost change for convergence
  double parameter_tolerance = 1e-6;  ///< relative step in log space
  double gradient_tolerance = 1e-12;  ///< max-norm of the projected gradient
  /// Each fitted parameter is kept within this factor of its starting value (bounds on the log
  /// parameters, log θ₀ ± ln f): Levenberg–Marquardt otherwise sends a parameter the drape does
  /// not depend on to e^-50 in one step, since its regularised step along a near-zero Jacobian
  /// column is unbounded. An estimate that ends on a bound is reported in the warnings (restart
  /// from there if it is determined). > 1; infinity disables.
  double max_factor_from_start = 10.0;
  /// A parameter is reported as not determined when its relative standard error exceeds this
  /// (or the covariance is rank-deficient in its direction).
  double max_relative_std_error = 0.5;
  /// |correlation| above which a pair is reported as strongly correlated.
  double correlation_warning = 0.95;
  bool compute_covariance = true;
  /// With warm starts (model.warm_start_from_previous): after LM converges, relax each
  /// experiment's drape at the estimate again from the measured surface, and when that fits the
  /// measurement better (DrapeModel::SwitchToMeasuredBranch) continue LM from there (at most 3
  /// rounds; from the second on, every drape of that experiment from the measured surface). Costs
  /// one drape solve per experiment when nothing switches.
  bool check_measured_branch = true;
  DrapeModelOptions model;
  /// Called after every iteration (e.g. progress on stderr). May be empty.
  std::function<void(const FitIteration&)> progress;

  bool IsValid(std::string* error = nullptr) const;
};

/// Estimate of one fitted parameter.
struct ParameterEstimate {
  MaterialParameter parameter = MaterialParameter::kShear;
  double initial_si = 0.0;          ///< starting value, SI
  double value_si = 0.0;            ///< estimate θ̂, SI (N/m or N·m)
  double std_error_si = 0.0;        ///< θ̂·SE(log θ̂), SI; NaN when not available
  double relative_std_error = 0.0;  ///< SE(log θ̂) ≈ SE(θ)/θ; NaN when not available
  bool determined = false;          ///< false: the data do not determine it (see warnings)
};

/// Per-experiment result.
struct ExperimentFit {
  std::string name;
  int num_measurements = 0;
  double rms_residual_m = 0.0;  ///< over its measurements, at the estimate
  double max_residual_m = 0.0;
  int num_outliers = 0;  ///< residuals > 3 loss scales (down-weighted by the loss)
  Vector3d gravity_m_s2 = Vector3d::Zero();  ///< used (fitted when fit_gravity_direction)
  /// Per vertex of the measured mesh: residual distance ‖s − y‖ at the estimate, m (NaN where the
  /// vertex was not used).
  Eigen::VectorXd residual_m;
  ClothMesh equilibrium;  ///< simulated drape at the estimate (simulation mesh)
};

struct FitSummary {
  bool converged = false;
  std::string termination;  ///< Ceres termination type, or why the fit stopped
  std::string message;
  Material material;  ///< full material at the estimate (unfitted fields from the scene)
  std::vector<ParameterEstimate> estimates;  ///< in FitOptions::parameters order
  Eigen::MatrixXd correlation;  ///< n×n correlations of the log parameters (empty if none)
  bool covariance_available = false;
  double reciprocal_condition_number = 0.0;  ///< of JᵀJ in log space (smallest/largest eigenvalue)
  double residual_sigma_m = 0.0;             ///< σ̂ per residual component, m
  double rms_residual_m = 0.0;               ///< over all measurements
  double initial_cost = 0.0, final_cost = 0.0;
  int iterations = 0;
  int num_drape_solves = 0;
  int num_measurements = 0;
  double total_time_s = 0.0;
  std::vector<FitIteration> history;
  std::vector<ExperimentFit> experiments;
  std::vector<std::string> warnings;
  std::vector<MaterialParameter> parameters;  ///< the fitted ones
  /// Why the measurement does not match the model at all, empty when it does: more than half of
  /// an experiment's measured vertices lie over 3 loss scales from the fitted drape (a mesh of
  /// another experiment, in another frame, or of another scene). The estimate is then
  /// meaningless even where the optimiser converged; `drapelab fit` exits 1.
  std::string mismatch;

  /// One line: termination, iterations, rms residual, estimates ± SE.
  std::string BriefReport() const;
};

/// Fits the material to one or more experiments of one fabric (shared parameters). The starting
/// values and the fixed fields come from experiments[0].scene.material. Throws InputError for
/// invalid options or experiments (a fitted parameter starting at 0 cannot be log-parametrised);
/// a fit that does not converge is reported in the summary (converged = false), not thrown.
FitSummary FitMaterial(const std::vector<FitExperiment>& experiments, const FitOptions& options);

}  // namespace drapelab::fit
