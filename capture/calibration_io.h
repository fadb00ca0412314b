#pragma once
/// calib.yaml: OpenCV FileStorage YAML with image_width, image_height, K1, D1, K2, D2, R, T
/// (x_right = R·x_left + T, T in metres) — DESIGN.md contract.
#include <filesystem>

#include "core/stereo_calibration.h"

namespace drapelab::capture {

/// Reads and validates calib.yaml. Throws InputError naming the file and the missing/bad key.
StereoCalibration ReadCalibrationYaml(const std::filesystem::path& path);

/// Writes calib.yaml atomically (temporary file + rename). Extra fields (per-view errors etc.)
/// may follow the required ones.
void WriteCalibrationYaml(const std::filesystem::path& path, const StereoCalibration& calibration);

}  // namespace drapelab::capture
