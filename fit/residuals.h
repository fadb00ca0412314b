#pragma once
/// Ceres cost functions of the material fit (used by fit/material_fit.cpp; public for the
/// Jacobian tests). Parameter blocks: the log parameters p (n = #fitted, θ = exp(p)) and, when
/// the gravity direction is fitted, two angles (rad) per experiment.
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "core/material.h"
#include "core/types.h"
#include "fit/drape_model.h"

namespace ceres {
class CostFunction;
}

namespace drapelab::fit {

/// Gravity of magnitude ‖g0‖ rotated from the direction of g0 by angle α about e1 and then β
/// about e2, where (e1, e2, ĝ0) is a fixed orthonormal frame: g = ‖g0‖ R(e2, β) R(e1, α) ĝ0.
/// `d_dangles` (3×2, optional) receives ∂g/∂(α, β), m/s² per rad.
Vector3d RotatedGravity(const Vector3d& g0_m_s2, double alpha_rad, double beta_rad,
                        Eigen::Matrix<double, 3, 2>* d_dangles = nullptr);

/// Evaluation state shared by every residual block of a fit: for each experiment, the last
/// parameter values solved and the residuals/Jacobians there (one drape solve serves all blocks of
/// an experiment; a new value re-solves, warm-started). Not thread-safe (Ceres num_threads = 1).
class ResidualEvaluator {
 public:
  /// `models` must outlive the evaluator. `base`: the material whose other fields stay fixed.
  ResidualEvaluator(std::vector<DrapeModel>* models, std::vector<MaterialParameter> parameters,
                    const Material& base, bool fit_gravity_direction);

  int num_parameters() const { return static_cast<int>(parameters_.size()); }
  bool fit_gravity_direction() const { return fit_gravity_; }
  int num_experiments() const { return static_cast<int>(models_->size()); }
  DrapeModel& model(int e) { return (*models_)[e]; }
  /// The material for log parameters p (n values).
  Material MaterialAt(const double* log_parameters) const;

  /// Makes experiment e's cache hold the solution at (log_parameters, gravity_angles —
  /// ignored unless gravity is fitted) and, when `jacobians`, the Jacobian there. False when the
  /// drape solve failed, or when the residuals or the Jacobian there are not finite (a singular
  /// equilibrium, e.g. a drape collapsed onto a degenerate measurement; counted in
  /// num_nonfinite_evaluations): Ceres then treats the point as one it cannot evaluate.
  bool Ensure(int e, const double* log_parameters, const double* gravity_angles, bool jacobians);

  /// After a successful Ensure: 3P residuals s − y (m) and 3P × (n [+2]) Jacobian (m per unit of
  /// log parameter / rad).
  const Eigen::VectorXd& residuals(int e) const { return caches_[e].residuals; }
  const Eigen::MatrixXd& jacobian(int e) const { return caches_[e].jacobian; }
  /// Σ‖r‖² over experiment e at the given point if it is one of the recently solved, else NaN.
  double SquaredResidualSumAt(int e, const double* log_parameters,
                              const double* gravity_angles) const;
  int num_failed_solves() const { return num_failed_; }
  /// Evaluations refused because the residuals or the Jacobian were not finite (see Ensure).
  int num_nonfinite_evaluations() const { return num_nonfinite_; }
  /// Forgets experiment e's cached solution (after its model's state was changed from outside,
  /// e.g. DrapeModel::SwitchToMeasuredBranch), so that the next Ensure solves again.
  void Invalidate(int e) { caches_[e] = Cache{}; }

 private:
  struct Cache {
    std::vector<double> key;
    bool ok = false;
    bool has_jacobian = false;
    Eigen::VectorXd residuals;
    Eigen::MatrixXd jacobian;
    std::vector<std::pair<std::vector<double>, double>> recent;  // key → Σ‖r‖²
  };
  std::vector<double> Key(const double* log_parameters, const double* gravity_angles) const;

  std::vector<DrapeModel>* models_;
  std::vector<MaterialParameter> parameters_;
  Material base_;
  bool fit_gravity_;
  std::vector<Cache> caches_;
  int num_failed_ = 0;
  int num_nonfinite_ = 0;
};

/// The 3 residuals of measurement p of experiment e (one block per vertex, for the robust loss).
std::unique_ptr<ceres::CostFunction> NewPointResidual(ResidualEvaluator* evaluator, int e, int p);
/// All 3P residuals of experiment e in one block (used for Jacobian checks).
std::unique_ptr<ceres::CostFunction> NewExperimentResidual(ResidualEvaluator* evaluator, int e);

}  // namespace drapelab::fit
