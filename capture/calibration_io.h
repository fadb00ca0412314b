#pragma once
/// calib.yaml: OpenCV FileStorage YAML with image_width, image_height, K1, D1, K2, D2, R, T
/// (x_right = R·x_left + T, T in metres) — DESIGN.md contract.
#include <filesystem>
#include <string>
#include <vector>

#include "core/stereo_calibration.h"

namespace drapelab::capture {

/// Reads and validates calib.yaml. Throws InputError naming the file and the missing/bad key.
StereoCalibration ReadCalibrationYaml(const std::filesystem::path& path);

/// ReadCalibrationYaml for images of width × height pixels: also throws InputError, "<path>:
/// calibration is for W×H images, <images> is width×height", when it was made for another size.
StereoCalibration ReadCalibrationYamlFor(const std::filesystem::path& path, int width, int height,
                                         const std::string& images);

/// Writes calib.yaml atomically (temporary file + rename). Extra fields (per-view errors etc.)
/// may follow the required ones.
void WriteCalibrationYaml(const std::filesystem::path& path, const StereoCalibration& calibration);

/// Optional report written after the required keys of calib.yaml by `drapelab calibrate`.
struct CalibrationYamlReport {
  double rms_px = -1;                   ///< stereoCalibrate RMS reprojection error, px (<0: omit)
  double left_rms_px = -1;              ///< calibrateCamera RMS of the left camera, px
  double right_rms_px = -1;             ///< calibrateCamera RMS of the right camera, px
  std::string board;                    ///< e.g. "9x6" (inner corners)
  double square_size_m = 0;             ///< chessboard square side, metres
  std::vector<std::string> view_names;  ///< used views (left file names)
  std::vector<double> view_left_error_px;   ///< per used view, RMS reprojection error, px
  std::vector<double> view_right_error_px;  ///< per used view, RMS reprojection error, px
  std::vector<std::string> refused_views;   ///< "name: reason" for every refused view
};

/// Same as above, followed by `report` (keys rms_px, left_rms_px, right_rms_px, board,
/// square_size_m, views [{name, left_error_px, right_error_px}], refused_views).
void WriteCalibrationYaml(const std::filesystem::path& path, const StereoCalibration& calibration,
                          const CalibrationYamlReport& report);

}  // namespace drapelab::capture
