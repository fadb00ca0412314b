#include "fit/material_fit.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <limits>
#include <set>
#include <sstream>

#include <Eigen/Eigenvalues>
#include <ceres/ceres.h>

#include "core/error.h"
#include "fit/residuals.h"

namespace drapelab::fit {

std::string ToString(RobustLoss loss) {
  switch (loss) {
    case RobustLoss::kNone:
      return "none";
    case RobustLoss::kHuber:
      return "huber";
    case RobustLoss::kCauchy:
      return "cauchy";
  }
  return "unknown";
}

RobustLoss RobustLossFromString(const std::string& name) {
  if (name == "none") return RobustLoss::kNone;
  if (name == "huber") return RobustLoss::kHuber;
  if (name == "cauchy") return RobustLoss::kCauchy;
  throw InputError("unknown robust loss '" + name + "' (expected none, huber or cauchy)");
}

std::vector<MaterialParameter> ParseParameterList(const std::string& list) {
  std::vector<MaterialParameter> out;
  std::set<int> seen;
  std::stringstream stream(list);
  std::string item;
  while (std::getline(stream, item, ',')) {
    item.erase(0, item.find_first_not_of(" \t"));
    item.erase(item.find_last_not_of(" \t") + 1);
    if (item.empty()) continue;
    const MaterialParameter p = MaterialParameterFromString(item);
    DRAPELAB_CHECK_INPUT(seen.insert(static_cast<int>(p)).second,
                         "--params: '" << item << "' is listed twice");
    out.push_back(p);
  }
  DRAPELAB_CHECK_INPUT(!out.empty(),
                       "--params: empty list (expected names among stretch_u, "
                       "stretch_v, shear, bend_u, bend_v)");
  return out;
}

bool FitOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return false;
  };
  if (parameters.empty() && !fit_gravity_direction) return fail("no parameter to fit");
  std::set<int> seen;
  for (MaterialParameter p : parameters)
    if (!seen.insert(static_cast<int>(p)).second)
      return fail("parameter listed twice: " + std::string(ToString(p)));
  if (!(loss_scale_m > 0.0) || !std::isfinite(loss_scale_m))
    return fail("loss_scale_m must be positive");
  if (max_iterations < 0) return fail("max_iterations must be ≥ 0");
  if (!(max_factor_from_start > 1.0)) return fail("max_factor_from_start must be > 1");
  if (!(function_tolerance >= 0.0) || !(parameter_tolerance >= 0.0) || !(gradient_tolerance >= 0.0))
    return fail("tolerances must be non-negative");
  if (!(max_relative_std_error > 0.0)) return fail("max_relative_std_error must be positive");
  if (!(correlation_warning > 0.0 && correlation_warning <= 1.0))
    return fail("correlation_warning must be in (0, 1]");
  return model.IsValid(error);
}

std::string FitSummary::BriefReport() const {
  std::ostringstream s;
  s << "fit: " << termination << ", " << iterations << " iterations, " << num_drape_solves
    << " drape solves, rms residual " << std::setprecision(3) << rms_residual_m * 1e3 << " mm";
  for (const ParameterEstimate& e : estimates) {
    s << ", " << ToString(e.parameter) << " = " << std::setprecision(4) << e.value_si;
    if (e.determined)
      s << " ± " << std::setprecision(2) << e.std_error_si;
    else
      s << " (not determined)";
  }
  if (!mismatch.empty()) s << "; MISMATCH: the measured mesh does not match the scene";
  return s.str();
}

namespace {

using Clock = std::chrono::steady_clock;

class ProgressCallback : public ceres::IterationCallback {
 public:
  ProgressCallback(ResidualEvaluator* evaluator, const std::vector<double>* log_parameters,
                   const std::vector<Eigen::Vector2d>* angles, int num_measurements,
                   const FitOptions* options, std::vector<FitIteration>* history,
                   Clock::time_point start)
      : evaluator_(evaluator),
        log_parameters_(log_parameters),
        angles_(angles),
        num_measurements_(num_measurements),
        options_(options),
        history_(history),
        start_(start) {}

  /// Added to Ceres' iteration numbers (a restarted solve continues the count).
  int iteration_offset = 0;

  ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
    FitIteration it;
    it.iteration = iteration_offset + summary.iteration;
    it.cost = summary.cost;
    it.gradient_max_norm = summary.gradient_max_norm;
    it.step_norm = summary.step_norm;
    it.step_is_successful = summary.step_is_successful || summary.iteration == 0;
    for (double p : *log_parameters_) it.parameters_si.push_back(std::exp(p));
    double sum = 0.0;
    for (int e = 0; e < evaluator_->num_experiments(); ++e)
      sum += evaluator_->SquaredResidualSumAt(e, log_parameters_->data(), (*angles_)[e].data());
    it.rms_residual_m = std::sqrt(sum / std::max(1, num_measurements_));
    it.time_s = std::chrono::duration<double>(Clock::now() - start_).count();
    history_->push_back(it);
    if (options_->progress) options_->progress(it);
    return ceres::SOLVER_CONTINUE;
  }

 private:
  ResidualEvaluator* evaluator_;
  const std::vector<double>* log_parameters_;
  const std::vector<Eigen::Vector2d>* angles_;
  int num_measurements_;
  const FitOptions* options_;
  std::vector<FitIteration>* history_;
  Clock::time_point start_;
};

std::string FormatPercent(double x) {
  std::ostringstream s;
  s << std::setprecision(2) << 100.0 * x << "%";
  return s.str();
}

}  // namespace

FitSummary FitMaterial(const std::vector<FitExperiment>& experiments, const FitOptions& options) {
  const Clock::time_point start = Clock::now();
  std::string error;
  DRAPELAB_CHECK_INPUT(options.IsValid(&error), "fit options: " << error);
  DRAPELAB_CHECK_INPUT(!experiments.empty(), "fit: no experiment given");
  const Material base = experiments[0].scene.material;
  base.Validate(experiments[0].name + ": material");

  FitSummary summary;
  summary.parameters = options.parameters;
  for (size_t e = 1; e < experiments.size(); ++e) {
    if (std::abs(experiments[e].scene.material.density_kg_m2 - base.density_kg_m2) >
        1e-9 * base.density_kg_m2) {
      summary.warnings.push_back(experiments[e].name + ": material.density_kg_m2 differs from " +
                                 experiments[0].name + "'s; the joint fit uses the first one");
    }
  }

  const int n = static_cast<int>(options.parameters.size());
  std::vector<double> log_parameters(n);
  for (int k = 0; k < n; ++k) {
    const double v = Get(base, options.parameters[k]);
    DRAPELAB_CHECK_INPUT(v > 0.0 && std::isfinite(v),
                         experiments[0].name << ": material." << KeyWithUnit(options.parameters[k])
                                             << " = " << v
                                             << " cannot start a log-parametrised fit "
                                                "(give a positive initial guess)");
    log_parameters[k] = std::log(v);
  }

  for (const FitExperiment& ex : experiments)
    CheckMeasuredSpread(ex.measured, ex.name + ": measured mesh");
  std::vector<DrapeModel> models;
  models.reserve(experiments.size());
  for (const FitExperiment& ex : experiments) {
    models.emplace_back(ex, options.model);
    for (const std::string& w : models.back().warnings()) summary.warnings.push_back(w);
    summary.num_measurements += models.back().num_measurements();
  }
  const int num_experiments = static_cast<int>(models.size());
  std::vector<Eigen::Vector2d> angles(num_experiments, Eigen::Vector2d::Zero());

  ResidualEvaluator evaluator(&models, options.parameters, base, options.fit_gravity_direction);
  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::TAKE_OWNERSHIP;
  problem_options.loss_function_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  for (int e = 0; e < num_experiments; ++e) {
    for (int p = 0; p < models[e].num_measurements(); ++p) {
      ceres::LossFunction* loss = nullptr;
      // ρ acts on the squared distance ‖r‖²; Ceres' Huber/Cauchy take the scale as a distance.
      if (options.loss == RobustLoss::kHuber) loss = new ceres::HuberLoss(options.loss_scale_m);
      if (options.loss == RobustLoss::kCauchy) loss = new ceres::CauchyLoss(options.loss_scale_m);
      std::vector<double*> blocks = {log_parameters.data()};
      if (options.fit_gravity_direction) blocks.push_back(angles[e].data());
      problem.AddResidualBlock(NewPointResidual(&evaluator, e, p).release(), loss, blocks);
    }
  }
  if (n == 0) problem.AddParameterBlock(log_parameters.data(), 0);
  const double log_bound = std::log(options.max_factor_from_start);
  std::vector<double> log_start = log_parameters;
  if (n > 0 && std::isfinite(log_bound))
    for (int k = 0; k < n; ++k) {
      problem.SetParameterLowerBound(log_parameters.data(), k, log_start[k] - log_bound);
      problem.SetParameterUpperBound(log_parameters.data(), k, log_start[k] + log_bound);
    }

  ceres::Solver::Options solver_options;
  solver_options.minimizer_type = ceres::TRUST_REGION;
  solver_options.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.parameter_tolerance = options.parameter_tolerance;
  solver_options.gradient_tolerance = options.gradient_tolerance;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  solver_options.update_state_every_iteration = true;
  ProgressCallback callback(&evaluator, &log_parameters, &angles, summary.num_measurements,
                            &options, &summary.history, start);
  solver_options.callbacks.push_back(&callback);

  ceres::Solver::Summary ceres_summary;
  ceres::Solve(solver_options, &problem, &ceres_summary);
  summary.iterations = static_cast<int>(ceres_summary.iterations.size()) - 1;
  summary.initial_cost = ceres_summary.initial_cost;

  // Measured-branch check (issue 8, two-corner hang): warm-started drapes continue the fold the
  // first drape fell into at the starting material, so LM can converge on a branch the
  // measurement is not on (rms 3.57 mm where relaxing the measured surface at the same material
  // gives 2.89 mm). At the estimate, each experiment's drape is relaxed again from the measured
  // surface; if that fits the measurement better, it replaces the warm one and LM continues from
  // the estimate (warm starts from the new branch; from the second switch on, every drape from
  // the measured surface).
  if (options.check_measured_branch && options.model.warm_start_from_previous && n > 0) {
    for (int round = 0; round < 3; ++round) {
      bool switched = false;
      const Material material = evaluator.MaterialAt(log_parameters.data());
      for (int e = 0; e < num_experiments; ++e) {
        if (!evaluator.Ensure(e, log_parameters.data(), angles[e].data(), false)) continue;
        const Vector3d gravity =
            options.fit_gravity_direction
                ? RotatedGravity(models[e].scene_gravity_m_s2(), angles[e][0], angles[e][1])
                : models[e].scene_gravity_m_s2();
        if (!models[e].SwitchToMeasuredBranch(material, gravity)) continue;
        switched = true;
        evaluator.Invalidate(e);
        if (round > 0) models[e].set_warm_start_from_previous(false);
        std::ostringstream w;
        w << models[e].name() << ": after LM iteration " << summary.iterations
          << " the drape relaxed from the measured surface fitted the measurement better than the "
             "warm-started one (another fold branch); the fit continued from there"
          << (round > 0 ? " with every drape relaxed from the measured surface" : "");
        summary.warnings.push_back(w.str());
      }
      if (!switched) break;
      callback.iteration_offset = summary.iterations + 1;
      ceres::Solve(solver_options, &problem, &ceres_summary);
      summary.iterations += static_cast<int>(ceres_summary.iterations.size());
    }
  }
  summary.termination = ceres::TerminationTypeToString(ceres_summary.termination_type);
  summary.message = ceres_summary.message;
  summary.final_cost = ceres_summary.final_cost;

  // Evaluations Ceres could not use because the drape's residuals or derivatives were not
  // finite (a singular equilibrium): say so, Ceres' own message only says evaluation failed.
  const int nonfinite_during_fit = evaluator.num_nonfinite_evaluations();
  if (nonfinite_during_fit > 0) {
    std::ostringstream s;
    s << "; the residuals or their derivatives with respect to the parameters (the Jacobian) were "
         "not finite at "
      << nonfinite_during_fit
      << " evaluation(s): the simulated equilibrium is singular there (a collapsed drape?)";
    summary.message += s.str();
  }

  // Final state: solve (cached) with Jacobians at the estimate.
  bool final_ok = true;
  for (int e = 0; e < num_experiments; ++e)
    final_ok = evaluator.Ensure(e, log_parameters.data(), angles[e].data(), true) && final_ok;
  summary.converged = ceres_summary.termination_type == ceres::CONVERGENCE && final_ok;
  if (!final_ok) {
    if (evaluator.num_nonfinite_evaluations() > nonfinite_during_fit) {
      summary.message +=
          "; at the estimate the residuals or the Jacobian are not finite (singular equilibrium)";
      summary.termination = "NONFINITE_JACOBIAN";
    } else {
      summary.message += "; the drape at the estimate did not converge";
      summary.termination = "DRAPE_SOLVE_FAILED";
    }
  }
  summary.material = evaluator.MaterialAt(log_parameters.data());

  double total_sq = 0.0;
  for (int e = 0; e < num_experiments && final_ok; ++e) {
    ExperimentFit fe;
    fe.name = models[e].name();
    fe.num_measurements = models[e].num_measurements();
    fe.gravity_m_s2 = options.fit_gravity_direction ? RotatedGravity(models[e].scene_gravity_m_s2(),
                                                                     angles[e][0], angles[e][1])
                                                    : models[e].scene_gravity_m_s2();
    const Eigen::VectorXd& r = evaluator.residuals(e);
    fe.residual_m = Eigen::VectorXd::Constant(experiments[e].measured.num_vertices(),
                                              std::numeric_limits<double>::quiet_NaN());
    double sq = 0.0;
    int num_far = 0;  // over 3 loss scales, whatever the loss
    for (int p = 0; p < fe.num_measurements; ++p) {
      const double d = r.segment<3>(3 * p).norm();
      fe.residual_m[models[e].measured_vertices()[p]] = d;
      sq += d * d;
      fe.max_residual_m = std::max(fe.max_residual_m, d);
      if (d > 3.0 * options.loss_scale_m) ++num_far;
    }
    if (options.loss != RobustLoss::kNone) fe.num_outliers = num_far;  // down-weighted by the loss
    if (fe.num_measurements > 0 && 2 * num_far > fe.num_measurements && summary.mismatch.empty()) {
      std::ostringstream s;
      s.precision(3);
      s << fe.name << ": " << num_far << " of its " << fe.num_measurements
        << " measured vertices are more than 3 loss scales (" << 3e3 * options.loss_scale_m
        << " mm) from the fitted drape (rms " << 1e3 * std::sqrt(sq / fe.num_measurements)
        << " mm): the measured mesh does not match the scene (another experiment's mesh, another "
           "frame, or the pins or the cloth size differ?)";
      summary.mismatch = s.str();
    }
    total_sq += sq;
    fe.rms_residual_m = std::sqrt(sq / std::max(1, fe.num_measurements));
    fe.equilibrium = models[e].EquilibriumMesh();
    if (fe.num_outliers > 0) {
      std::ostringstream s;
      s << fe.name << ": " << fe.num_outliers << " measured vertices are more than 3 loss scales ("
        << 3e3 * options.loss_scale_m << " mm) from the fitted drape (outliers, down-weighted)";
      summary.warnings.push_back(s.str());
    }
    summary.experiments.push_back(std::move(fe));
  }
  summary.rms_residual_m = std::sqrt(total_sq / std::max(1, summary.num_measurements));

  // Uncertainty (Ceres Covariance on the log parameters and gravity angles).
  const int num_unknowns = n + (options.fit_gravity_direction ? 2 * num_experiments : 0);
  const int num_residuals = 3 * summary.num_measurements;
  summary.estimates.resize(n);
  for (int k = 0; k < n; ++k) {
    ParameterEstimate& est = summary.estimates[k];
    est.parameter = options.parameters[k];
    est.initial_si = Get(base, est.parameter);
    est.value_si = Get(summary.material, est.parameter);
    est.std_error_si = std::numeric_limits<double>::quiet_NaN();
    est.relative_std_error = std::numeric_limits<double>::quiet_NaN();
  }
  const bool covariance_wanted =
      options.compute_covariance && final_ok && num_residuals > num_unknowns && n > 0;
  std::vector<const double*> blocks = {log_parameters.data()};
  if (options.fit_gravity_direction)
    for (auto& a : angles) blocks.push_back(a.data());
  bool jacobian_usable = false;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig;
  if (covariance_wanted) {
    summary.residual_sigma_m = std::sqrt(2.0 * summary.final_cost / (num_residuals - num_unknowns));

    // Spectrum of JᵀJ (robustified, as Ceres sees it) for the rank diagnosis.
    ceres::Problem::EvaluateOptions eval_options;
    for (const double* b : blocks) eval_options.parameter_blocks.push_back(const_cast<double*>(b));
    ceres::CRSMatrix crs;
    double cost = 0.0;
    const bool evaluated = problem.Evaluate(eval_options, &cost, nullptr, nullptr, &crs);
    Eigen::MatrixXd jtj = Eigen::MatrixXd::Zero(num_unknowns, num_unknowns);
    jacobian_usable = evaluated && crs.num_cols == num_unknowns && std::isfinite(cost);
    for (int row = 0; jacobian_usable && row < crs.num_rows; ++row)
      for (int a = crs.rows[row]; a < crs.rows[row + 1]; ++a)
        for (int b = crs.rows[row]; b < crs.rows[row + 1]; ++b)
          jtj(crs.cols[a], crs.cols[b]) += crs.values[a] * crs.values[b];
    jacobian_usable = jacobian_usable && jtj.allFinite();
    if (jacobian_usable) {
      eig.compute(jtj);
      jacobian_usable = eig.info() == Eigen::Success && eig.eigenvalues().allFinite() &&
                        eig.eigenvectors().allFinite();
    }
    if (!jacobian_usable) {
      summary.warnings.push_back(
          "standard errors are not available: the Jacobian at the estimate could not be "
          "evaluated or is not finite; no parameter is reported as determined");
    }
  }
  if (covariance_wanted && jacobian_usable) {
    const double max_eig = eig.eigenvalues().maxCoeff();
    summary.reciprocal_condition_number =
        max_eig > 0.0 ? eig.eigenvalues().minCoeff() / max_eig : 0.0;
    const double rank_threshold = 1e-10;
    std::vector<bool> in_null_space(num_unknowns, false);
    for (int i = 0; i < eig.eigenvalues().size(); ++i)
      if (!(eig.eigenvalues()[i] > rank_threshold * max_eig))
        for (int k = 0; k < num_unknowns; ++k)
          if (std::abs(eig.eigenvectors()(k, i)) > 0.1) in_null_space[k] = true;

    ceres::Covariance::Options cov_options;
    cov_options.algorithm_type = ceres::DENSE_SVD;
    cov_options.min_reciprocal_condition_number = rank_threshold;
    cov_options.null_space_rank = -1;  // pseudo-inverse: numbers even when rank-deficient
    cov_options.num_threads = 1;
    ceres::Covariance covariance(cov_options);
    std::vector<std::pair<const double*, const double*>> pairs;
    for (const double* a : blocks)
      for (const double* b : blocks) pairs.emplace_back(a, b);
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> cov(num_unknowns,
                                                                               num_unknowns);
    const bool computed = covariance.Compute(pairs, &problem) &&
                          covariance.GetCovarianceMatrix(blocks, cov.data()) && cov.allFinite();
    if (computed) {
      cov *= summary.residual_sigma_m * summary.residual_sigma_m;
      summary.covariance_available = true;
      summary.correlation.resize(n, n);
      for (int a = 0; a < n; ++a)
        for (int b = 0; b < n; ++b)
          summary.correlation(a, b) =
              cov(a, b) / std::sqrt(std::max(cov(a, a) * cov(b, b), 1e-300));
      for (int k = 0; k < n; ++k) {
        ParameterEstimate& est = summary.estimates[k];
        const double se_log = std::sqrt(std::max(cov(k, k), 0.0));
        est.relative_std_error = se_log;
        est.std_error_si = est.value_si * se_log;  // delta method: dθ/dp = θ
        est.determined = !in_null_space[k] && se_log <= options.max_relative_std_error;
        const std::string name(ToString(est.parameter));
        if (in_null_space[k]) {
          summary.warnings.push_back(name +
                                     " is not determined by the data: the covariance is "
                                     "rank-deficient in its direction (the drape does not "
                                     "change when it changes); its value is the starting guess "
                                     "moved arbitrarily (within max_factor_from_start), not a "
                                     "measurement");
          est.std_error_si = std::numeric_limits<double>::quiet_NaN();
          est.relative_std_error = std::numeric_limits<double>::quiet_NaN();
        } else if (!est.determined) {
          summary.warnings.push_back(
              name + " is not determined by the data: relative standard error " +
              FormatPercent(se_log) + " > " + FormatPercent(options.max_relative_std_error));
        }
      }
      for (int a = 0; a < n; ++a)
        for (int b = a + 1; b < n; ++b)
          if (std::abs(summary.correlation(a, b)) > options.correlation_warning) {
            std::ostringstream s;
            s << ToString(options.parameters[a]) << " and " << ToString(options.parameters[b])
              << " are strongly correlated (" << std::setprecision(3) << summary.correlation(a, b)
              << "): the data determine a combination of them better than each";
            summary.warnings.push_back(s.str());
          }
    } else {
      summary.warnings.push_back(
          "the covariance could not be computed (Jacobian rank-deficient, or not finite); "
          "no parameter is reported as determined");
    }
  } else if (!covariance_wanted && options.compute_covariance && n > 0) {
    summary.warnings.push_back(
        "no covariance: the fit failed or there are not more residuals than unknowns");
  }
  if (std::isfinite(log_bound))
    for (int k = 0; k < n; ++k)
      if (std::abs(log_parameters[k] - log_start[k]) >= log_bound * (1.0 - 1e-9)) {
        std::ostringstream s;
        s << ToString(options.parameters[k]) << " ended on its bound, a factor "
          << options.max_factor_from_start << " from the start (" << std::exp(log_start[k])
          << " -> " << std::exp(log_parameters[k])
          << "): if it is determined, restart from there or raise max_factor_from_start";
        summary.warnings.push_back(s.str());
      }
  if (!summary.converged)
    summary.warnings.insert(
        summary.warnings.begin(),
        "the fit did not converge (" + summary.termination + "): " + summary.message);
  for (const DrapeModel& m : models) summary.num_drape_solves += m.num_solves();
  summary.total_time_s = std::chrono::duration<double>(Clock::now() - start).count();
  return summary;
}

}  // namespace drapelab::fit
