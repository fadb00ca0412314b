#include "capture/segmentation.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "capture/image_io.h"
#include "core/atomic_file.h"
#include "core/error.h"

namespace drapelab::capture {

std::string SegmentationOptions::Check() const {
  std::ostringstream s;
  if (threshold > 255)
    s << "threshold must be < 0 (Otsu) or in [0, 255], got " << threshold;
  else if (morphology_radius_px < 0 || morphology_radius_px > 50)
    s << "morphology_radius_px must be in [0, 50]";
  else if (!(hysteresis_ratio >= 0 && hysteresis_ratio < 1))
    s << "hysteresis_ratio must be in [0, 1)";
  else if (grow_into_depth_px < 0 || grow_into_depth_px > 500)
    s << "grow_into_depth_px must be in [0, 500]";
  else if (!(grow_depth_step_m > 0))
    s << "grow_depth_step_m must be > 0";
  return s.str();
}

cv::Mat SegmentCloth(const cv::Mat& image, const cv::Mat& depth,
                     const SegmentationOptions& options) {
  const std::string problem = options.Check();
  DRAPELAB_CHECK_INPUT(problem.empty(), "segmentation options: " << problem);
  DRAPELAB_CHECK_INPUT(!image.empty() && image.depth() == CV_8U,
                       "segmentation: image must be 8-bit");
  cv::Mat gray;
  if (image.channels() == 1)
    gray = image;
  else
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  {
    // An image of one grey level (a capped lens, a blank frame) shows no cloth: Otsu's threshold
    // would put every pixel above it.
    double lo = 0, hi = 0;
    cv::minMaxLoc(gray, &lo, &hi);
    if (lo == hi) return cv::Mat::zeros(gray.size(), CV_8U);
  }
  cv::Mat bright;
  double threshold_used = options.threshold;
  if (options.threshold < 0)
    threshold_used = cv::threshold(gray, bright, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
  else
    cv::threshold(gray, bright, options.threshold, 255, cv::THRESH_BINARY);
  if (options.morphology_radius_px > 0) {
    const int k = 2 * options.morphology_radius_px + 1;
    const cv::Mat se = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(k, k));
    cv::morphologyEx(bright, bright, cv::MORPH_OPEN, se);
    cv::morphologyEx(bright, bright, cv::MORPH_CLOSE, se);
  }
  // Hysteresis (Canny 1986): pixels above the lower threshold join where they connect to the
  // pixels above the threshold (the cloth in its own shade: a fold turning away from the light).
  // The lower threshold lies hysteresis_ratio of the way from the background's level (the median
  // of the pixels below the threshold) up to the threshold: a grey backdrop stays background.
  if (options.hysteresis_ratio > 0) {
    int histogram[256] = {0};
    for (int y = 0; y < gray.rows; ++y) {
      const uchar* g = gray.ptr<uchar>(y);
      for (int x = 0; x < gray.cols; ++x) ++histogram[g[x]];
    }
    long below = 0;  // pixels at or below the threshold
    for (int v = 0; v <= 255 && v <= threshold_used; ++v) below += histogram[v];
    int background = 0;  // their median grey level (at most the threshold)
    for (long seen = 0; background < 255; ++background) {
      seen += histogram[background];
      if (2 * seen >= below) break;
    }
    const double low = background + options.hysteresis_ratio * (threshold_used - background);
    cv::Mat weak;
    cv::threshold(gray, weak, low, 255, cv::THRESH_BINARY);
    if (options.morphology_radius_px > 0) {
      const int k = 2 * options.morphology_radius_px + 1;
      const cv::Mat se = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(k, k));
      cv::morphologyEx(weak, weak, cv::MORPH_OPEN, se);
      cv::morphologyEx(weak, weak, cv::MORPH_CLOSE, se);
    }
    // Not the silhouette's anti-aliased rim: a pixel partly on the cloth is darker than the
    // cloth but brighter than the lower threshold; only weak pixels whose four neighbours are
    // weak too join (measured: a 1 px rim, 862 pixels, on the test tea towel otherwise).
    cv::erode(weak, weak, cv::getStructuringElement(cv::MORPH_CROSS, cv::Size(3, 3)));
    weak |= bright;
    cv::Mat labels;
    const int n = cv::connectedComponents(weak, labels, 8, CV_32S);
    std::vector<uchar> strong(n, 0);
    for (int y = 0; y < gray.rows; ++y) {
      const int* l = labels.ptr<int>(y);
      const uchar* b = bright.ptr<uchar>(y);
      for (int x = 0; x < gray.cols; ++x)
        if (b[x]) strong[l[x]] = 1;
    }
    for (int y = 0; y < gray.rows; ++y) {
      const int* l = labels.ptr<int>(y);
      uchar* b = bright.ptr<uchar>(y);
      for (int x = 0; x < gray.cols; ++x) b[x] = l[x] > 0 && strong[l[x]] ? 255 : 0;
    }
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
  if (!depth.empty()) {
    DRAPELAB_CHECK_INPUT(depth.size() == gray.size() && depth.type() == CV_32F,
                         "segmentation: depth must be CV_32F of the image size");
  }
  if (!depth.empty() && image.channels() == 3 && options.grow_into_depth_px > 0) {
    cv::Mat chroma(image.size(), CV_8U);
    for (int y = 0; y < image.rows; ++y) {
      const cv::Vec3b* p = image.ptr<cv::Vec3b>(y);
      uchar* c = chroma.ptr<uchar>(y);
      for (int x = 0; x < image.cols; ++x) {
        c[x] = static_cast<uchar>(std::max({p[x][0], p[x][1], p[x][2]}) -
                                  std::min({p[x][0], p[x][1], p[x][2]}));
      }
    }
    // Geodesic growth, one pixel ring per pass: a pixel joins when its depth is finite and
    // within grow_depth_step_m of the nearest-depth range of its cloth neighbours (3×3).
    // Pixels joining in a pass are marked 2 and count as cloth only from the next pass on.
    // A pixel can newly join only beside one that joined in the previous pass (nothing else
    // in its neighbourhood changed), so after the first pass only the bounding box of the
    // previous pass's additions, grown by 1 px, is scanned.
    const float step = static_cast<float>(options.grow_depth_step_m);
    const int H = depth.rows, W = depth.cols;
    cv::Rect roi(0, 0, W, H);
    for (int pass = 0; pass < options.grow_into_depth_px; ++pass) {
      int added = 0, bx0 = W, by0 = H, bx1 = -1, by1 = -1;
      for (int y = roi.y; y < roi.y + roi.height; ++y) {
        uchar* m = mask.ptr<uchar>(y);
        const float* d = depth.ptr<float>(y);
        const uchar* c = chroma.ptr<uchar>(y);
        const uchar* g = gray.ptr<uchar>(y);
        for (int x = roi.x; x < roi.x + roi.width; ++x) {
          if (m[x] || !std::isfinite(d[x])) continue;
          // Cloth-like: bright (thin white gaps the opening removed) or coloured print.
          if (c[x] < options.grow_min_chroma && g[x] <= threshold_used) continue;
          float lo = 1e30f, hi = -1e30f;  // depth range of the cloth neighbours
          for (int yy = std::max(0, y - 1); yy <= std::min(H - 1, y + 1); ++yy) {
            const uchar* mm = mask.ptr<uchar>(yy);
            const float* dd = depth.ptr<float>(yy);
            for (int xx = std::max(0, x - 1); xx <= std::min(W - 1, x + 1); ++xx) {
              if (mm[xx] != 1 || !std::isfinite(dd[xx])) continue;
              lo = std::min(lo, dd[xx]);
              hi = std::max(hi, dd[xx]);
            }
          }
          if (hi < -1e29f) continue;  // no cloth neighbour
          if (d[x] >= lo - step && d[x] <= hi + step) {
            m[x] = 2;
            ++added;
            bx0 = std::min(bx0, x);
            bx1 = std::max(bx1, x);
            by0 = std::min(by0, y);
            by1 = std::max(by1, y);
          }
        }
      }
      if (added == 0) break;
      for (int y = by0; y <= by1; ++y) {
        uchar* m = mask.ptr<uchar>(y);
        for (int x = bx0; x <= bx1; ++x)
          if (m[x] == 2) m[x] = 1;
      }
      roi = cv::Rect(bx0 - 1, by0 - 1, bx1 - bx0 + 3, by1 - by0 + 3) & cv::Rect(0, 0, W, H);
    }
  }
  if (options.require_valid_depth && !depth.empty()) {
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
  RequireReadableFile(path, "mask image");
  const cv::Mat m = ReadImage(path, ImageReadMode::kGrayscale);
  DRAPELAB_CHECK_INPUT(m.cols == width && m.rows == height, path << ": mask is " << m.cols << "×"
                                                                 << m.rows << ", expected " << width
                                                                 << "×" << height);
  cv::Mat out = (m != 0) / 255;
  return out;
}

}  // namespace drapelab::capture
