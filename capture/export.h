#pragma once
/// `drapelab capture --export DIR`: the capture as ordinary files for viewers and scripts.
///   color.png        the original left image (8-bit BGR)
///   depth.tiff       32-bit float depth, metres, NaN invalid (left image grid), uncompressed
///   mask.png         cloth mask, 0 / 255
///   points.ply       coloured point cloud (binary little-endian, x y z in metres in the
///                    left camera frame, uchar red green blue), valid pixels only
///   depth_color.png  false-colour depth (turbo colour map, invalid black) with a colour bar
///   disparity.tiff   (rectified input only) 32-bit float disparity, px, NaN invalid
/// Every file is written to a temporary name and renamed (core/atomic_file.h).
#include <filesystem>

#include <opencv2/core.hpp>

#include "capture/capture_types.h"

namespace drapelab::capture {

/// Writes the files above into `dir` (created if missing). Throws InputError when the folder
/// cannot be created or a file cannot be written.
void ExportCapture(const std::filesystem::path& dir, const Capture& capture);

/// Writes an image atomically, in the format `path`'s extension names (any case): .png through
/// EncodePng (CV_8U/CV_16U, 1, 3 or 4 channels), .tif/.tiff through EncodeTiff (one channel,
/// CV_8U, CV_16U or CV_32F, uncompressed); capture/image_io.h. Throws InputError naming `path`
/// for another extension, an image the format cannot hold, or a failed write.
void WriteImageAtomic(const std::filesystem::path& path, const cv::Mat& image);

/// Writes `image` as PNG (EncodePng: CV_8U/CV_16U, 1, 3 or 4 channels) atomically to `path`,
/// whatever its extension. Throws InputError naming `path` as WriteImageAtomic does.
void WritePngAtomic(const std::filesystem::path& path, const cv::Mat& image);

/// Writes a coloured point cloud PLY (binary little-endian) of the finite points of `points`
/// (CV_32FC3, metres) with colours from `color` (CV_8UC3 BGR, same size; may be empty);
/// `mask` (CV_8U, optional) restricts to nonzero pixels. Returns the number of points.
int WritePointCloudPly(const std::filesystem::path& path, const cv::Mat& points,
                       const cv::Mat& color, const cv::Mat& mask = cv::Mat());

/// False-colour rendering of a float map (depth in m or disparity in px; NaN → black) with a
/// vertical colour bar and min/max labels at the right; the range is the 1st–99th
/// percentile of the finite values. Returns CV_8UC3.
cv::Mat FalseColorWithBar(const cv::Mat& values, const std::string& units);

}  // namespace drapelab::capture
