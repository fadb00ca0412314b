#pragma once
/// The picture of a fit (issue 8 "report"): for each experiment the residual distance of every
/// measured vertex on the cloth's rest (u,v) layout (datasets/figures.h), and the convergence of
/// the fit (robust cost and rms residual per iteration), stacked into one PNG.
#include <filesystem>
#include <vector>

#include "core/cloth_mesh.h"
#include "fit/material_fit.h"

namespace drapelab::datasets {

/// Writes the report PNG atomically. `measured[e]`: the measured mesh of experiment e (the uv
/// layout; summary.experiments[e].residual_m is per vertex of it). Throws InputError when the
/// file cannot be written or the meshes do not match the summary.
void WriteFitReportPng(const std::filesystem::path& path, const fit::FitSummary& summary,
                       const std::vector<ClothMesh>& measured);

}  // namespace drapelab::datasets
