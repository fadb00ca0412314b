#pragma once
/// Image files without OpenCV's imgcodecs module, whose shared library loads GDAL, GDCM and
/// some 140 other libraries at every start of the CLI (bench/results/io.md): PNG through
/// libpng, JPEG through libjpeg-turbo, and single-channel TIFF written uncompressed.
///
/// Reading gives what cv::imread gives for the same file, bit for bit (tests/capture/
/// image_io_test.cpp compares the two): libpng and libjpeg are driven with the transformations
/// OpenCV 4.6 asks of them, and the EXIF orientation is applied the same way. The format is
/// recognised from the file's first bytes, not its name.
///
/// Layouts (rows top to bottom, pixels left to right, channels interleaved):
///   CV_8UC1 grey, CV_8UC3 BGR, CV_8UC4 BGRA (alpha 255 = opaque), and the same with CV_16U
///   samples (0–65535, native byte order in memory; big-endian in the PNG file as the format
///   requires).
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace drapelab::capture {

/// What ReadImage converts the stored pixels to; the cv::imread flags of the same names.
enum class ImageReadMode {
  /// CV_8UC3 BGR. Grey is replicated into the three channels, a palette is expanded, alpha
  /// (an alpha channel or a PNG tRNS chunk) is dropped without compositing, 16-bit samples
  /// keep their high byte. The EXIF orientation (JPEG APP1, PNG eXIf) is applied.
  kColor,
  /// CV_8UC1. Colour becomes Y = 0.299 R + 0.587 G + 0.114 B in the decoder's fixed point
  /// (libpng's png_set_rgb_to_gray; for JPEG libjpeg's own YCbCr → Y, for CMYK JPEG OpenCV's
  /// formula), otherwise as kColor (alpha dropped, high byte, EXIF orientation applied).
  kGrayscale,
  /// As stored, as cv::IMREAD_UNCHANGED: PNG grey → CV_8UC1/CV_16UC1; RGB → BGR (CV_xxC3);
  /// RGB with a tRNS chunk, palette with tRNS, grey+alpha, RGBA → BGRA (CV_xxC4; grey is
  /// replicated); palette without tRNS → BGR; 1/2/4-bit grey is scaled to 8 bits; 16-bit
  /// stays 16-bit. JPEG: grey → CV_8UC1, colour → CV_8UC3 BGR. No EXIF orientation.
  kUnchanged,
};

/// Reads a PNG or JPEG image from `path` (see ImageReadMode for the layout returned); any other
/// format (PPM/PGM, BMP, TIFF, WebP, ...) through cv::imdecode in the video plugin
/// (capture/video_plugin.h), loaded only then, which gives cv::imread's layouts.
/// Throws InputError naming `path` and what is wrong: the file is missing or unreadable,
/// empty, truncated or corrupt (libpng's or libjpeg's message; for other formats "a BMP file
/// that OpenCV cannot decode ..."), in another format while the plugin cannot be loaded, or
/// larger than 2^20 pixels on a side or 2^30 pixels in all (cv::imread's limits).
cv::Mat ReadImage(const std::filesystem::path& path, ImageReadMode mode = ImageReadMode::kColor);

/// The same on a file's bytes in memory (`size` bytes at `data`); `name` names the source in
/// error messages (e.g. the file name, or "frame 12").
cv::Mat DecodeImage(const std::uint8_t* data, std::size_t size, ImageReadMode mode,
                    const std::string& name);

/// PNG file bytes of `image`: CV_8U or CV_16U with 1 (grey), 3 (BGR) or 4 (BGRA) channels,
/// any step. Compressed as cv::imwrite does by default (zlib level 1 with the Z_RLE strategy,
/// the Sub filter on every row), so the bytes are the same as cv::imencode(".png", image).
/// Throws InputError naming `name` for an empty image or another type.
std::vector<std::uint8_t> EncodePng(const cv::Mat& image, const std::string& name);

/// Baseline TIFF file bytes of a single-channel CV_8U, CV_16U or CV_32F image (32-bit float
/// stored as IEEE float, SampleFormat 3: depth in metres, disparity in px, NaN kept), in this
/// machine's byte order ("II", little-endian, on x86 and ARM), uncompressed, in strips of
/// about 64 KiB. Readable by libtiff (cv::imread
/// with IMREAD_UNCHANGED gives the image back bit for bit), tifffile, Pillow and ImageJ.
/// Throws InputError naming `name` for an empty image or another type.
std::vector<std::uint8_t> EncodeTiff(const cv::Mat& image, const std::string& name);

/// Writes EncodePng(image) to exactly `path` (the caller writes to a temporary name and renames
/// when the output must never be seen half-written; WriteImageAtomic in capture/export.h does
/// both). On failure the partial file is removed and InputError names `path`.
void WritePng(const std::filesystem::path& path, const cv::Mat& image);

/// Writes `bytes` to exactly `path`; on failure removes the partial file and throws InputError
/// naming `path`.
void WriteFileBytes(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes);

}  // namespace drapelab::capture
