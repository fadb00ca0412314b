#pragma once
/// Stereo calibration from chessboard image pairs (Zhang 2000, "A flexible new technique for
/// camera calibration", IEEE TPAMI 22(11), through OpenCV's calibrateCamera/stereoCalibrate).
///
/// Pipeline: chessboard detection + cornerSubPix refinement in every image; per-camera
/// calibrateCamera; views whose per-view RMS reprojection error is an outlier are refused
/// and the cameras recalibrated; stereoCalibrate with the intrinsics fixed gives R, T.
#include <filesystem>
#include <string>
#include <vector>

#include "capture/calibration_io.h"
#include "core/stereo_calibration.h"

namespace drapelab::capture {

/// Options of CalibrateStereo.
struct CalibrationOptions {
  int board_cols = 9;            ///< inner corners along a row of the chessboard
  int board_rows = 6;            ///< inner corners along a column
  double square_size_m = 0.025;  ///< side of one chessboard square, metres
  int min_views = 3;             ///< fewer usable pairs than this → FailureError
  /// A view is an outlier when its RMS reprojection error (px) exceeds both
  /// `outlier_factor` × the median view error and `outlier_min_px`.
  double outlier_factor = 3.0;
  double outlier_min_px = 1.0;            ///< px
  bool refine_stereo_intrinsics = false;  ///< false: CALIB_FIX_INTRINSIC in stereoCalibrate

  /// Empty string when valid, otherwise what is wrong.
  std::string Check() const;
};

/// One input pair, after detection.
struct CalibrationView {
  std::string left_name;       ///< file name of the left image
  std::string right_name;      ///< file name of the right image
  bool used = false;           ///< true if the view entered the final calibration
  std::string refused_reason;  ///< why it was refused (empty if used)
  double left_error_px = -1;   ///< RMS reprojection error in the left image, px
  double right_error_px = -1;  ///< RMS reprojection error in the right image, px
};

/// Result of CalibrateStereo.
struct CalibrationSummary {
  std::vector<CalibrationView> views;  ///< every input pair, in input order
  int num_used = 0;
  double left_rms_px = 0;    ///< calibrateCamera RMS, left camera, px
  double right_rms_px = 0;   ///< calibrateCamera RMS, right camera, px
  double stereo_rms_px = 0;  ///< stereoCalibrate RMS over both cameras, px
  std::string BriefReport() const;
  /// The report section of calib.yaml.
  CalibrationYamlReport YamlReport(const CalibrationOptions& options) const;
};

/// Expands a glob pattern ("calib/left*.png"), sorted by name. Throws InputError when
/// nothing matches.
std::vector<std::filesystem::path> ExpandGlob(const std::string& pattern);

/// Pairs left and right files: one file each → that pair; else by the last number in the file name
/// when every file has a distinct one (left03 ↔ right03), otherwise by sorted order (counts must
/// match). Throws InputError naming the unmatched file.
std::vector<std::pair<std::filesystem::path, std::filesystem::path>> PairFiles(
    const std::vector<std::filesystem::path>& left,
    const std::vector<std::filesystem::path>& right);

/// Calibrates a stereo rig from image pairs of a chessboard. Throws InputError for an
/// unreadable image or size mismatch, FailureError when fewer than options.min_views
/// pairs are usable (the message lists every refused view with its reason).
StereoCalibration CalibrateStereo(
    const std::vector<std::pair<std::filesystem::path, std::filesystem::path>>& pairs,
    const CalibrationOptions& options, CalibrationSummary* summary);

}  // namespace drapelab::capture
