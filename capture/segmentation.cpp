#include "capture/segmentation.h"

#include <cmath>
#include <sstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace drapelab::capture {

std::string SegmentationOptions::Check() const {
  std::ostringstream s;
  if (threshold > 255) s << "threshold must be < 0 (Otsu) or in [0, 255], got " << threshold;
  else if (morphology_radius_px < 0 || morphology_radius_px > 50) s << "morphology_radius_px must be in [0, 50]";
  return s.str();
}

cv::Mat SegmentCloth(const cv::Mat& image, const cv::Mat& depth, const SegmentationOptions& options) {
  const std::string problem = options.Check();
  DRAPELAB_CHECK_INPUT(problem.empty(), "segmentation options: " << problem);
  DRAPELAB_CHECK_INPUT(!image.empty() && image.depth() == CV_8U, "segmentation: image must be 8-bit");
  cv::Mat gray;
  if (image.channels() == 1) gray = image;
  else cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  cv::Mat bright;
  if (options.threshold < 0) cv::threshold(gray, bright, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
  else cv::threshold(gray, bright, options.threshold, 255, cv::THRESH_BINARY);
  if (options.morphology_radius_px > 0) {
    const int k = 2 * options.morphology_radius_px + 1;
    const cv::Mat se = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(k, k));
    cv::morphologyEx(bright, bright, cv::MORPH_OPEN, se);
    cv::morphologyEx(bright, bright, cv::MORPH_CLOSE, se);
  }
  if (options.largest_component_only) {
    cv::Mat labels, stats, centroids;
    const int n = cv::connectedComponentsWithStats(bright, labels, stats, centroids, 8, CV_32S);
    int best = 0, best_area = 0;
    for (int i = 1; i < n; ++i) {
      if (stats.at<int>(i, cv::CC_STAT_AREA) > best_area) {
        best_area = stats.at<int>(i, cv::CC_STAT_AREA);
        best = i;
      }
    }
    bright = best > 0 ? (labels == best) : cv::Mat::zeros(gray.size(), CV_8U);
  }
  if (options.fill_holes) {
    // Background = what is reachable from the border through non-cloth pixels.
    cv::Mat padded;
    cv::copyMakeBorder(bright, padded, 1, 1, 1, 1, cv::BORDER_CONSTANT, 0);
    cv::floodFill(padded, cv::Point(0, 0), 128);
    bright = padded(cv::Rect(1, 1, gray.cols, gray.rows)) != 128;
  }
  cv::Mat mask = bright / 255;
  if (options.require_valid_depth && !depth.empty()) {
    DRAPELAB_CHECK_INPUT(depth.size() == gray.size() && depth.type() == CV_32F,
                         "segmentation: depth must be CV_32F of the image size");
    for (int y = 0; y < mask.rows; ++y) {
      uchar* m = mask.ptr<uchar>(y);
      const float* d = depth.ptr<float>(y);
      for (int x = 0; x < mask.cols; ++x)
        if (!std::isfinite(d[x])) m[x] = 0;
    }
  }
  return mask;
}

cv::Mat ReadManualMask(const std::string& path, int width, int height) {
  const cv::Mat m = cv::imread(path, cv::IMREAD_GRAYSCALE);
  DRAPELAB_CHECK_INPUT(!m.empty(), path << ": cannot read the mask image");
  DRAPELAB_CHECK_INPUT(m.cols == width && m.rows == height,
                       path << ": mask is " << m.cols << "×" << m.rows << ", expected " << width << "×" << height);
  cv::Mat out = (m != 0) / 255;
  return out;
}

}  // namespace drapelab::capture
