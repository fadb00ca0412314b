#include "fit/fit_io.h"

#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>

#include <nlohmann/json.hpp>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/units.h"

namespace drapelab::fit {
namespace {

nlohmann::json Number(double x) {
  return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr);
}

nlohmann::json MaterialJson(const Material& m) {
  nlohmann::json j;
  j["density_kg_m2"] = m.density_kg_m2;
  for (int k = 0; k < kNumMaterialParameters; ++k) {
    const auto p = static_cast<MaterialParameter>(k);
    j[std::string(KeyWithUnit(p))] = Get(m, p);
  }
  return j;
}

/// SI value of one parameter converted to KES / FAST units (bending and shear only).
double ToKesUnits(MaterialParameter p, double si) {
  if (p == MaterialParameter::kShear) return units::SIShearToKes(si);
  return units::SIBendingToKes(si);
}
double ToFastUnits(MaterialParameter p, double si) {
  if (p == MaterialParameter::kShear) return units::SIShearToFast(si);
  return units::SIBendingToFast(si);
}
bool HasInstrumentUnits(MaterialParameter p) {
  return p == MaterialParameter::kShear || p == MaterialParameter::kBendU ||
         p == MaterialParameter::kBendV;
}

}  // namespace

std::string FitSummaryToJson(const FitSummary& s, const FitOptions& options) {
  nlohmann::json j;
  j["material"] = MaterialJson(s.material);
  nlohmann::json se = nlohmann::json::object(), rel = nlohmann::json::object(),
                 det = nlohmann::json::object(), initial = nlohmann::json::object();
  nlohmann::json names = nlohmann::json::array();
  for (const ParameterEstimate& e : s.estimates) {
    const std::string key(KeyWithUnit(e.parameter)), name(ToString(e.parameter));
    se[key] = e.determined ? Number(e.std_error_si) : nlohmann::json(nullptr);
    rel[name] = Number(e.relative_std_error);
    det[name] = e.determined;
    initial[key] = e.initial_si;
    names.push_back(name);
  }
  j["std_error"] = se;
  j["rms_residual_m"] = s.rms_residual_m;
  j["converged"] = s.converged;
  j["mismatch"] = s.mismatch.empty() ? nlohmann::json(nullptr) : nlohmann::json(s.mismatch);
  j["fitted_parameters"] = names;
  j["initial_material"] = initial;
  j["relative_std_error"] = rel;
  j["determined"] = det;
  // Raw SEs even for undetermined parameters, for people who want them anyway.
  nlohmann::json raw = nlohmann::json::object();
  for (const ParameterEstimate& e : s.estimates)
    raw[std::string(KeyWithUnit(e.parameter))] = Number(e.std_error_si);
  j["std_error_unfiltered"] = raw;
  nlohmann::json corr = nlohmann::json::array();
  for (Eigen::Index a = 0; a < s.correlation.rows(); ++a) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index b = 0; b < s.correlation.cols(); ++b)
      row.push_back(Number(s.correlation(a, b)));
    corr.push_back(row);
  }
  j["correlation"] = {{"parameters", names}, {"matrix", corr}};
  j["covariance_available"] = s.covariance_available;
  j["reciprocal_condition_number"] = Number(s.reciprocal_condition_number);
  j["residual_sigma_m"] = Number(s.residual_sigma_m);
  j["termination"] = s.termination;
  j["message"] = s.message;
  j["iterations"] = s.iterations;
  j["initial_cost_m2"] = s.initial_cost;
  j["final_cost_m2"] = s.final_cost;
  nlohmann::json costs = nlohmann::json::array(), history = nlohmann::json::array();
  for (const FitIteration& it : s.history) {
    costs.push_back(it.cost);
    nlohmann::json h;
    h["iteration"] = it.iteration;
    h["cost_m2"] = it.cost;
    h["rms_residual_m"] = Number(it.rms_residual_m);
    h["gradient_max_norm"] = it.gradient_max_norm;
    h["step_norm"] = it.step_norm;
    h["step_is_successful"] = it.step_is_successful;
    h["time_s"] = it.time_s;
    nlohmann::json p = nlohmann::json::object();
    for (size_t k = 0; k < it.parameters_si.size() && k < s.parameters.size(); ++k)
      p[std::string(KeyWithUnit(s.parameters[k]))] = it.parameters_si[k];
    h["parameters"] = p;
    history.push_back(h);
  }
  j["cost_per_iteration"] = costs;
  j["history"] = history;
  j["warnings"] = s.warnings;
  const KesValues kes = ToKes(s.material);
  const FastValues fast = ToFast(s.material);
  j["kes"] = {{"bend_u_gf_cm2_per_cm", kes.bend_u_gf_cm2_per_cm},
              {"bend_v_gf_cm2_per_cm", kes.bend_v_gf_cm2_per_cm},
              {"shear_gf_per_cm_deg", kes.shear_gf_per_cm_deg}};
  j["fast"] = {{"bend_u_uNm", fast.bend_u_uNm},
               {"bend_v_uNm", fast.bend_v_uNm},
               {"shear_N_m", fast.shear_N_m}};
  nlohmann::json exps = nlohmann::json::array();
  for (const ExperimentFit& e : s.experiments) {
    exps.push_back(
        {{"name", e.name},
         {"num_measurements", e.num_measurements},
         {"rms_residual_m", e.rms_residual_m},
         {"max_residual_m", e.max_residual_m},
         {"num_outliers", e.num_outliers},
         {"gravity_m_s2", {e.gravity_m_s2.x(), e.gravity_m_s2.y(), e.gravity_m_s2.z()}}});
  }
  j["experiments"] = exps;
  j["num_measurements"] = s.num_measurements;
  j["num_drape_solves"] = s.num_drape_solves;
  j["time_s"] = s.total_time_s;
  j["options"] = {{"loss", ToString(options.loss)},
                  {"loss_scale_m", options.loss_scale_m},
                  {"fit_gravity_direction", options.fit_gravity_direction},
                  {"pin_placement", ToString(options.model.pin_placement)},
                  {"warm_start_from_previous", options.model.warm_start_from_previous},
                  {"check_measured_branch", options.check_measured_branch},
                  {"homotopy_stiffness_N_m", options.model.homotopy_stiffness_N_m},
                  {"max_iterations", options.max_iterations},
                  {"max_relative_std_error", options.max_relative_std_error}};
  return j.dump(2) + "\n";
}

void WriteFitJson(const std::filesystem::path& path, const FitSummary& summary,
                  const FitOptions& options) {
  WriteTextFileAtomically(path, FitSummaryToJson(summary, options));
}

std::string FitReportText(const FitSummary& s) {
  std::ostringstream o;
  o << "drapelab fit report\n===================\n";
  o << "converged: " << (s.converged ? "yes" : "NO") << " (" << s.termination << ", "
    << s.iterations << " iterations, " << s.num_drape_solves << " drape solves, " << std::fixed
    << std::setprecision(1) << s.total_time_s << " s)\n";
  if (!s.mismatch.empty()) o << "MISMATCH: " << s.mismatch << "\n";
  o << std::defaultfloat << std::setprecision(4);
  o << "rms residual: " << s.rms_residual_m * 1e3 << " mm over " << s.num_measurements
    << " measured vertices; residual sigma " << s.residual_sigma_m * 1e3 << " mm\n\n";
  o << "Fitted parameters (SI)\n";
  for (const ParameterEstimate& e : s.estimates) {
    o << "  " << std::left << std::setw(10) << ToString(e.parameter) << std::right << " = "
      << std::setw(11) << e.value_si << " "
      << (e.parameter == MaterialParameter::kBendU || e.parameter == MaterialParameter::kBendV
              ? "N·m"
              : "N/m");
    if (e.determined)
      o << "  ± " << std::setprecision(2) << e.std_error_si << std::setprecision(4) << "  ("
        << std::setprecision(2) << 100.0 * e.relative_std_error << std::setprecision(4) << "%)";
    else
      o << "  NOT DETERMINED by these data";
    o << "   [start " << e.initial_si << "]\n";
  }
  o << "\nInstrument units\n";
  o << "  " << std::left << std::setw(10) << "" << std::setw(26) << "Kawabata KES-F"
    << "FAST\n"
    << std::right;
  for (const ParameterEstimate& e : s.estimates) {
    if (!HasInstrumentUnits(e.parameter)) continue;
    const bool bend = e.parameter != MaterialParameter::kShear;
    std::ostringstream kes, fast;
    kes << std::setprecision(4) << ToKesUnits(e.parameter, e.value_si);
    fast << std::setprecision(4) << ToFastUnits(e.parameter, e.value_si);
    if (e.determined) {
      kes << " ± " << std::setprecision(2) << ToKesUnits(e.parameter, e.std_error_si);
      fast << " ± " << std::setprecision(2) << ToFastUnits(e.parameter, e.std_error_si);
    } else {
      kes << " (n.d.)";
      fast << " (n.d.)";
    }
    kes << (bend ? " gf·cm²/cm" : " gf/cm/deg");
    fast << (bend ? " µN·m" : " N/m");
    o << "  " << std::left << std::setw(10) << ToString(e.parameter) << std::setw(26) << kes.str()
      << fast.str() << "\n"
      << std::right;
  }
  if (s.correlation.size() > 0) {
    o << "\nCorrelations (log parameters)\n  " << std::setw(10) << "";
    for (const ParameterEstimate& e : s.estimates) o << std::setw(10) << ToString(e.parameter);
    o << "\n";
    for (Eigen::Index a = 0; a < s.correlation.rows(); ++a) {
      o << "  " << std::left << std::setw(10) << ToString(s.estimates[a].parameter) << std::right;
      for (Eigen::Index b = 0; b < s.correlation.cols(); ++b)
        o << std::setw(10) << std::fixed << std::setprecision(3) << s.correlation(a, b);
      o << "\n" << std::defaultfloat << std::setprecision(4);
    }
  }
  o << "\nExperiments\n";
  for (const ExperimentFit& e : s.experiments)
    o << "  " << e.name << ": " << e.num_measurements << " vertices, rms " << e.rms_residual_m * 1e3
      << " mm, max " << e.max_residual_m * 1e3 << " mm, " << e.num_outliers << " outliers\n";
  o << "\nConvergence (cost m², rms mm)\n";
  for (const FitIteration& it : s.history)
    o << "  " << std::setw(3) << it.iteration << "  " << std::setw(11) << it.cost << "  "
      << std::setw(9) << it.rms_residual_m * 1e3
      << (it.step_is_successful ? "" : "  (rejected step)") << "\n";
  if (!s.warnings.empty()) {
    o << "\nWarnings\n";
    for (const std::string& w : s.warnings) o << "  - " << w << "\n";
  }
  return o.str();
}

}  // namespace drapelab::fit
