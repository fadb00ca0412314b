#pragma once
/// fit.json (DESIGN.md contract) and the text report of a fit.
///
/// fit.json:
///   {"material": {"density_kg_m2": ..., "stretch_u_N_m": ..., ..., "bend_v_Nm": ...},
///    "std_error": {"<key with unit>": SE in SI, or null when not determined},
///    "rms_residual_m": r, "converged": true|false,
///    "fitted_parameters": ["shear", ...], "relative_std_error": {"shear": 0.03, ...},
///    "determined": {"shear": true, ...},
///    "correlation": {"parameters": [...], "matrix": [[...]]},
///    "iterations": k, "cost_per_iteration": [...], "history": [{...}],
///    "termination": "CONVERGENCE", "message": "...", "warnings": [...],
///    "kes": {...}, "fast": {...}, "experiments": [{...}], ...}
#include <filesystem>
#include <string>

#include "fit/material_fit.h"

namespace drapelab::fit {

/// fit.json text of a summary (pretty-printed). NaN values are written as null.
std::string FitSummaryToJson(const FitSummary& summary, const FitOptions& options);
/// Writes fit.json atomically (temporary file + rename). Throws InputError if it cannot.
void WriteFitJson(const std::filesystem::path& path, const FitSummary& summary,
                  const FitOptions& options);

/// Human-readable report: convergence, parameters in SI, Kawabata KES-F (B gf·cm²/cm,
/// G gf/cm/deg) and FAST (B µN·m, G N/m) units with standard errors, correlations, residuals per
/// experiment and the warnings (a parameter not determined is printed as such, not as a number).
std::string FitReportText(const FitSummary& summary);

}  // namespace drapelab::fit
