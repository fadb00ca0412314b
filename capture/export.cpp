#include "capture/export.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "capture/image_io.h"
#include "core/atomic_file.h"
#include "core/error.h"

namespace drapelab::capture {

namespace {
void WriteBytesAtomic(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes) {
  AtomicOutput out(path);
  WriteFileBytes(out.temp_path(), bytes);
  out.Commit();
}
}  // namespace

void WritePngAtomic(const std::filesystem::path& path, const cv::Mat& image) {
  WriteBytesAtomic(path, EncodePng(image, path.string()));
}

void WriteImageAtomic(const std::filesystem::path& path, const cv::Mat& image) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  std::vector<std::uint8_t> bytes;
  if (ext == ".png") {
    bytes = EncodePng(image, path.string());
  } else if (ext == ".tif" || ext == ".tiff") {
    bytes = EncodeTiff(image, path.string());
  } else {
    throw InputError(path.string() +
                     ": images are written as PNG (.png) or TIFF (.tif, .tiff), not '" + ext + "'");
  }
  WriteBytesAtomic(path, bytes);
}

int WritePointCloudPly(const std::filesystem::path& path, const cv::Mat& points,
                       const cv::Mat& color, const cv::Mat& mask) {
  DRAPELAB_CHECK(points.type() == CV_32FC3, "points must be CV_32FC3");
  struct Vertex {
    float x, y, z;
    uint8_t r, g, b;
  };
  std::vector<Vertex> v;
  for (int y = 0; y < points.rows; ++y) {
    const cv::Vec3f* p = points.ptr<cv::Vec3f>(y);
    for (int x = 0; x < points.cols; ++x) {
      if (!std::isfinite(p[x][0]) || !std::isfinite(p[x][1]) || !std::isfinite(p[x][2])) continue;
      if (!mask.empty() && !mask.at<uchar>(y, x)) continue;
      cv::Vec3b c = color.empty() ? cv::Vec3b(200, 200, 200) : color.at<cv::Vec3b>(y, x);
      v.push_back({p[x][0], p[x][1], p[x][2], c[2], c[1], c[0]});
    }
  }
  AtomicOutput out(path);
  {
    std::ofstream f(out.temp_path(), std::ios::binary);
    f << "ply\nformat binary_little_endian 1.0\ncomment drapelab capture point cloud, metres, left "
         "camera frame\n"
      << "element vertex " << v.size() << "\nproperty float x\nproperty float y\nproperty float z\n"
      << "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
    for (const Vertex& p : v) {  // x86/ARM are little-endian; write field by field (no padding)
      f.write(reinterpret_cast<const char*>(&p.x), 12);
      f.write(reinterpret_cast<const char*>(&p.r), 3);
    }
    DRAPELAB_CHECK_INPUT(f.good(), path.string() << ": write failed");
  }
  out.Commit();
  return static_cast<int>(v.size());
}

cv::Mat FalseColorWithBar(const cv::Mat& values, const std::string& units) {
  DRAPELAB_CHECK(values.type() == CV_32F, "values must be CV_32F");
  std::vector<float> finite;
  for (int y = 0; y < values.rows; ++y)
    for (int x = 0; x < values.cols; ++x)
      if (std::isfinite(values.at<float>(y, x))) finite.push_back(values.at<float>(y, x));
  double lo = 0, hi = 1;
  if (!finite.empty()) {
    std::sort(finite.begin(), finite.end());
    lo = finite[finite.size() / 100];
    hi = finite[finite.size() - 1 - finite.size() / 100];
    if (!(hi > lo)) hi = lo + 1e-6;
  }
  cv::Mat scaled(values.size(), CV_8U);
  for (int y = 0; y < values.rows; ++y)
    for (int x = 0; x < values.cols; ++x) {
      const float v = values.at<float>(y, x);
      scaled.at<uchar>(y, x) =
          std::isfinite(v) ? cv::saturate_cast<uchar>(255.0 * (v - lo) / (hi - lo)) : 0;
    }
  cv::Mat colored;
  cv::applyColorMap(scaled, colored, cv::COLORMAP_TURBO);
  colored.setTo(cv::Scalar(0, 0, 0), values != values);  // NaN → black
  // Colour bar: 24 px wide, 90 px label margin.
  const int bar_w = 24, margin = 100, h = values.rows;
  cv::Mat canvas(h, values.cols + bar_w + margin, CV_8UC3, cv::Scalar(255, 255, 255));
  colored.copyTo(canvas(cv::Rect(0, 0, values.cols, h)));
  const int top = 20, bottom = h - 20;
  for (int y = top; y <= bottom; ++y) {
    const uchar level = cv::saturate_cast<uchar>(255.0 * (bottom - y) / std::max(1, bottom - top));
    cv::Mat one(1, 1, CV_8U, cv::Scalar(level)), c;
    cv::applyColorMap(one, c, cv::COLORMAP_TURBO);
    cv::line(canvas, {values.cols + 8, y}, {values.cols + 8 + bar_w, y},
             cv::Scalar(c.at<cv::Vec3b>(0, 0)));
  }
  auto label = [&](double v, int y) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.3f %s", v, units.c_str());
    cv::putText(canvas, buf, {values.cols + bar_w + 12, y}, cv::FONT_HERSHEY_SIMPLEX, 0.4,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  };
  label(hi, top + 5);
  label(0.5 * (lo + hi), (top + bottom) / 2 + 5);
  label(lo, bottom + 5);
  return canvas;
}

void ExportCapture(const std::filesystem::path& dir, const Capture& c) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  DRAPELAB_CHECK_INPUT(
      std::filesystem::is_directory(dir),
      dir.string() << ": cannot create the export folder" << (ec ? ": " + ec.message() : ""));
  if (!c.color.empty()) WriteImageAtomic(dir / "color.png", c.color);
  if (!c.mask.empty()) WriteImageAtomic(dir / "mask.png", c.mask * 255);
  if (!c.depth.empty()) {
    WriteImageAtomic(dir / "depth.tiff", c.depth);
    WriteImageAtomic(dir / "depth_color.png", FalseColorWithBar(c.depth, "m"));
  }
  if (!c.points.empty()) WritePointCloudPly(dir / "points.ply", c.points, c.color);
  if (!c.disparity.empty()) {
    WriteImageAtomic(dir / "disparity.tiff", c.disparity);
    WriteImageAtomic(dir / "disparity_color.png", FalseColorWithBar(c.disparity, "px"));
  }
}

}  // namespace drapelab::capture
