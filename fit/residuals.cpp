#include "fit/residuals.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>

#include <Eigen/Geometry>
#include <ceres/cost_function.h>

#include "core/error.h"

namespace drapelab::fit {

Vector3d RotatedGravity(const Vector3d& g0_m_s2, double alpha_rad, double beta_rad,
                        Eigen::Matrix<double, 3, 2>* d_dangles) {
  const double magnitude = g0_m_s2.norm();
  DRAPELAB_CHECK(magnitude > 0.0, "gravity must be non-zero to fit its direction");
  const Vector3d g_hat = g0_m_s2 / magnitude;
  // A fixed frame perpendicular to ĝ0: e1 from the least aligned world axis.
  Eigen::Index least;
  g_hat.cwiseAbs().minCoeff(&least);
  const Vector3d e1 = g_hat.cross(Vector3d::Unit(least)).normalized();
  const Vector3d e2 = g_hat.cross(e1);
  const Eigen::AngleAxisd r1(alpha_rad, e1), r2(beta_rad, e2);
  const Vector3d after_alpha = r1 * g_hat;
  const Vector3d d = r2 * after_alpha;
  if (d_dangles) {
    d_dangles->col(0) = magnitude * (r2 * e1.cross(after_alpha));
    d_dangles->col(1) = magnitude * e2.cross(d);
  }
  return magnitude * d;
}

ResidualEvaluator::ResidualEvaluator(std::vector<DrapeModel>* models,
                                     std::vector<MaterialParameter> parameters,
                                     const Material& base, bool fit_gravity_direction)
    : models_(models),
      parameters_(std::move(parameters)),
      base_(base),
      fit_gravity_(fit_gravity_direction) {
  caches_.resize(models_->size());
}

Material ResidualEvaluator::MaterialAt(const double* log_parameters) const {
  Material m = base_;
  for (int k = 0; k < num_parameters(); ++k) Set(m, parameters_[k], std::exp(log_parameters[k]));
  return m;
}

std::vector<double> ResidualEvaluator::Key(const double* log_parameters,
                                           const double* angles) const {
  std::vector<double> key(log_parameters, log_parameters + num_parameters());
  if (fit_gravity_) key.insert(key.end(), angles, angles + 2);
  return key;
}

bool ResidualEvaluator::Ensure(int e, const double* log_parameters, const double* angles,
                               bool jacobians) {
  Cache& c = caches_[e];
  const std::vector<double> key = Key(log_parameters, angles);
  DrapeModel& model = (*models_)[e];
  Eigen::Matrix<double, 3, 2> dg_dangles = Eigen::Matrix<double, 3, 2>::Zero();
  const Vector3d gravity =
      fit_gravity_ ? RotatedGravity(model.scene_gravity_m_s2(), angles[0], angles[1], &dg_dangles)
                   : model.scene_gravity_m_s2();
  const Material material = MaterialAt(log_parameters);
  if (key != c.key) {
    c.key = key;
    c.has_jacobian = false;
    const sim::StaticSolverSummary solve_summary = model.Solve(material, gravity);
    c.ok = solve_summary.IsSolutionUsable();
    if (!c.ok) {
      ++num_failed_;
      c.key.clear();  // retry next time
      return false;
    }
    MatrixX3d r = model.SimulatedAtMeasurements() - model.measured_xyz();
    const std::vector<Matrix3d>& w = model.measurement_weights();
    for (Eigen::Index p = 0; p < r.rows(); ++p)
      r.row(p) = (w[p] * r.row(p).transpose()).transpose();
    c.residuals =
        Eigen::Map<const Eigen::VectorXd>(r.data(), r.size());  // row-major: x,y,z per point
    if (!c.residuals.allFinite()) {
      ++num_nonfinite_;
      c.ok = false;
      c.key.clear();
      return false;
    }
    c.recent.emplace_back(key, c.residuals.squaredNorm());
    if (c.recent.size() > 8) c.recent.erase(c.recent.begin());
  }
  if (!c.ok) return false;
  if (jacobians && !c.has_jacobian) {
    const int n = num_parameters();
    c.jacobian.resize(c.residuals.size(), n + (fit_gravity_ ? 2 : 0));
    for (int k = 0; k < n; ++k)
      c.jacobian.col(k) =
          Get(material, parameters_[k]) * model.MeasurementDerivative(parameters_[k]);
    if (fit_gravity_) c.jacobian.rightCols(2) = model.MeasurementGravityDerivative() * dg_dangles;
    const std::vector<Matrix3d>& w = model.measurement_weights();
    for (size_t p = 0; p < w.size(); ++p)
      c.jacobian.middleRows(3 * static_cast<Eigen::Index>(p), 3) =
          w[p] * c.jacobian.middleRows(3 * static_cast<Eigen::Index>(p), 3);
    // A singular equilibrium (a collapsed drape) gives NaN derivatives; Ceres would go on with
    // them into its linear algebra, and the covariance into an eigensolver that crashed.
    if (!c.jacobian.allFinite()) {
      ++num_nonfinite_;
      return false;
    }
    c.has_jacobian = true;
  }
  return true;
}

double ResidualEvaluator::SquaredResidualSumAt(int e, const double* log_parameters,
                                               const double* angles) const {
  const std::vector<double> key = Key(log_parameters, angles);
  for (const auto& [k, sum] : caches_[e].recent)
    if (k == key) return sum;
  return std::numeric_limits<double>::quiet_NaN();
}

namespace {

class BlockResidual : public ceres::CostFunction {
 public:
  /// Residual rows [3·first, 3·(first + count)) of experiment e.
  BlockResidual(ResidualEvaluator* evaluator, int e, int first, int count)
      : evaluator_(evaluator), e_(e), first_(first), count_(count) {
    set_num_residuals(3 * count);
    mutable_parameter_block_sizes()->push_back(evaluator->num_parameters());
    if (evaluator->fit_gravity_direction()) mutable_parameter_block_sizes()->push_back(2);
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const bool gravity = evaluator_->fit_gravity_direction();
    if (!evaluator_->Ensure(e_, parameters[0], gravity ? parameters[1] : nullptr,
                            jacobians != nullptr))
      return false;
    const int rows = 3 * count_, row0 = 3 * first_;
    Eigen::Map<Eigen::VectorXd>(residuals, rows) = evaluator_->residuals(e_).segment(row0, rows);
    if (jacobians) {
      using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
      const Eigen::MatrixXd& jac = evaluator_->jacobian(e_);
      const int n = evaluator_->num_parameters();
      if (jacobians[0]) Eigen::Map<RowMajor>(jacobians[0], rows, n) = jac.block(row0, 0, rows, n);
      if (gravity && jacobians[1])
        Eigen::Map<RowMajor>(jacobians[1], rows, 2) = jac.block(row0, n, rows, 2);
    }
    return true;
  }

 private:
  ResidualEvaluator* evaluator_;
  int e_, first_, count_;
};

}  // namespace

std::unique_ptr<ceres::CostFunction> NewPointResidual(ResidualEvaluator* evaluator, int e, int p) {
  return std::make_unique<BlockResidual>(evaluator, e, p, 1);
}

std::unique_ptr<ceres::CostFunction> NewExperimentResidual(ResidualEvaluator* evaluator, int e) {
  return std::make_unique<BlockResidual>(evaluator, e, 0, evaluator->model(e).num_measurements());
}

}  // namespace drapelab::fit
