#include "measure/drape_shadow.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <vector>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <opencv2/imgproc.hpp>

#include "capture/segmentation.h"
#include "core/error.h"
#include "measure/corners_3d.h"
#include "measure/measure_capture.h"

namespace drapelab::measure {

void CaptureDrapeOptions::Check() const {
  auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  DRAPELAB_CHECK_INPUT(
      positive(specimen_diameter_m),
      "drape: the specimen's diameter must be positive, got " << specimen_diameter_m << " m");
  DRAPELAB_CHECK_INPUT(
      positive(disk_diameter_m),
      "drape: the disk's diameter must be positive, got " << disk_diameter_m << " m");
  DRAPELAB_CHECK_INPUT(specimen_diameter_m > disk_diameter_m,
                       "drape: the specimen (" << specimen_diameter_m * 1e3
                                               << " mm across) must be larger than the disk ("
                                               << disk_diameter_m * 1e3 << " mm)");
  DRAPELAB_CHECK_INPUT(positive(resolution_m) && resolution_m <= disk_diameter_m / 50,
                       "drape: the resolution must be positive and at most the disk's diameter / "
                       "50 ("
                           << disk_diameter_m / 50 * 1e3 << " mm), got " << resolution_m * 1e3
                           << " mm");
  DRAPELAB_CHECK_INPUT(positive(plane_inlier_m),
                       "drape: plane_inlier_m must be positive, got " << plane_inlier_m);
  DRAPELAB_CHECK_INPUT(outline_growth_px >= 0 && outline_growth_px <= 50,
                       "drape: outline_growth_px must be in [0, 50], got " << outline_growth_px);
  DRAPELAB_CHECK_INPUT(ransac_iterations >= 1,
                       "drape: ransac_iterations must be at least 1, got " << ransac_iterations);
}

namespace {

// The median of a histogram of n grey levels (0 when n is 0).
int HistogramMedian(const int (&hist)[256], int64_t n) {
  int64_t seen = 0;
  for (int v = 0; v < 256; ++v) {
    seen += hist[v];
    if (n > 0 && 2 * seen >= n) return v;
  }
  return 0;
}

// The median grey of `grey`'s pixels where `where` is nonzero (0 where none).
int MedianGrey(const cv::Mat& grey, const cv::Mat& where) {
  int hist[256] = {0};
  int64_t n = 0;
  for (int y = 0; y < grey.rows; ++y)
    for (int x = 0; x < grey.cols; ++x)
      if (where.at<uint8_t>(y, x)) {
        ++hist[grey.at<uint8_t>(y, x)];
        ++n;
      }
  return HistogramMedian(hist, n);
}

struct Plane {
  Vector3d point = Vector3d::Zero();
  Vector3d normal = Vector3d::UnitZ();
};

// Least-squares plane through `points` (at least 3): centroid and the covariance's least
// eigenvector.
Plane FitPlane(const std::vector<Vector3d>& points) {
  Plane p;
  for (const auto& q : points) p.point += q;
  p.point /= static_cast<double>(points.size());
  Eigen::Matrix3d c = Eigen::Matrix3d::Zero();
  for (const auto& q : points) c += (q - p.point) * (q - p.point).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(c);
  p.normal = eig.eigenvectors().col(0).normalized();
  return p;
}

}  // namespace

CaptureDrape CusickDrapeFromCapture(const capture::Capture& capture, const StereoCalibration* calib,
                                    const CaptureDrapeOptions& options) {
  options.Check();
  DRAPELAB_CHECK_INPUT(!capture.mask.empty(),
                       "drape: the capture has no cloth mask (/capture/mask)");
  DRAPELAB_CHECK_INPUT(!capture.depth.empty() || !capture.points.empty(),
                       "drape: the capture has no depth (/capture/depth): a --rectified capture "
                       "has disparity only");
  const cv::Mat& depth = capture.depth;
  const int H = capture.mask.rows, W = capture.mask.cols;
  DRAPELAB_CHECK_INPUT(depth.empty() || (depth.rows == H && depth.cols == W),
                       "drape: the depth map (" << depth.cols << "×" << depth.rows
                                                << ") and the mask (" << W << "×" << H
                                                << ") differ in size");
  if (calib) calib->Validate("calibration");
  CaptureDrape out;
  out.specimen_area_m2 = M_PI * std::pow(options.specimen_diameter_m / 2, 2);
  out.disk_area_m2 = M_PI * std::pow(options.disk_diameter_m / 2, 2);

  // The silhouette, and a depth for each of its pixels.
  capture::Capture cloth;
  cloth.depth = depth;
  cloth.points = capture.points;
  cloth.mask = capture.mask != 0;
  if (options.silhouette_from_colour && !capture.color.empty()) {
    DRAPELAB_CHECK_INPUT(capture.color.rows == H && capture.color.cols == W,
                         "drape: the colour image and the mask differ in size");
    DRAPELAB_CHECK_INPUT(capture.color.type() == CV_8UC3,
                         "drape: the colour image must be 8-bit with three channels (BGR)");
    capture::SegmentationOptions so;
    so.require_valid_depth = false;
    cv::Mat colour = capture::SegmentCloth(capture.color, depth, so) != 0;
    if (cv::countNonZero(cloth.mask) > 0) {
      // Only the colour's parts that touch the capture's cloth (not something else bright).
      cv::Mat labels;
      const int n = cv::connectedComponents(colour, labels, 8, CV_32S);
      std::vector<uint8_t> touches(n, 0);
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
          if (cloth.mask.at<uint8_t>(y, x)) touches[labels.at<int>(y, x)] = 1;
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
          const int l = labels.at<int>(y, x);
          if (l == 0 || !touches[l]) colour.at<uint8_t>(y, x) = 0;
        }
    }
    cloth.mask |= colour;
    // The outline at half intensity: a segmentation's opening and its rule against the
    // anti-aliased rim keep the silhouette a pixel or more inside the cloth's edge, and on a wall
    // turning away from the light more. A pixel beside the silhouette joins it where its grey is
    // above the midpoint between the background's level and the cloth's level beside it (the
    // median grey of the silhouette's pixels within 3 px): its centre then lies on the cloth for
    // an edge blurred symmetrically. Up to outline_growth_px rings. The grey is the brightest of
    // the three channels: print in a saturated colour along the outline is as bright there as
    // the cloth, and the background is dark in all three (the bundled drape's blue border
    // line, 2–3 px along its outline, was left out by the luma: silhouette IoU 0.989 → 0.996, DC
    // through SGBM −0.010 → −0.006).
    cv::Mat grey;  // the brightest channel (HSV's value), not the luma
    {
      std::vector<cv::Mat> ch;
      cv::split(capture.color, ch);
      grey = cv::max(cv::max(ch[0], ch[1]), ch[2]);
    }
    const int background = MedianGrey(grey, cloth.mask == 0);
    for (int ring = 0; ring < options.outline_growth_px; ++ring) {
      cv::Mat grown;
      cv::dilate(cloth.mask, grown, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(3, 3)));
      std::vector<cv::Point> join;
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
          if (!grown.at<uint8_t>(y, x) || cloth.mask.at<uint8_t>(y, x)) continue;
          int hist[256] = {0}, n = 0;
          for (int dy = -3; dy <= 3; ++dy)
            for (int dx = -3; dx <= 3; ++dx) {
              const int xx = x + dx, yy = y + dy;
              if (xx < 0 || yy < 0 || xx >= W || yy >= H || !cloth.mask.at<uint8_t>(yy, xx))
                continue;
              ++hist[grey.at<uint8_t>(yy, xx)];
              ++n;
            }
          const int level = HistogramMedian(hist, n);
          if (2 * grey.at<uint8_t>(y, x) > background + level) join.emplace_back(x, y);
        }
      if (join.empty()) break;
      for (const cv::Point& q : join) cloth.mask.at<uint8_t>(q) = 255;
    }
    out.pixels_from_colour = cv::countNonZero(cloth.mask & ~(capture.mask != 0));
  }
  int64_t own_depth = 0;
  if (!depth.empty()) {
    // Pixels of the silhouette without depth take the mean of their 8-neighbours' that have one,
    // layer by layer inwards from those that do.
    cv::Mat z = depth.clone();
    auto valid = [&](int x, int y) {  // on the silhouette, with depth (own or given)
      const float v = z.at<float>(y, x);
      return cloth.mask.at<uint8_t>(y, x) && std::isfinite(v) && v > 0;
    };
    std::vector<cv::Point> missing;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x)
        if (cloth.mask.at<uint8_t>(y, x)) {
          if (valid(x, y))
            ++own_depth;
          else
            missing.emplace_back(x, y);
        }
    while (!missing.empty()) {
      std::vector<std::pair<cv::Point, float>> set;
      std::vector<cv::Point> still;
      for (const cv::Point& p : missing) {
        double sum = 0;
        int n = 0;
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const int x = p.x + dx, y = p.y + dy;
            if ((dx || dy) && x >= 0 && y >= 0 && x < W && y < H && valid(x, y)) {
              sum += z.at<float>(y, x);
              ++n;
            }
          }
        if (n > 0)
          set.push_back({p, static_cast<float>(sum / n)});
        else
          still.push_back(p);
      }
      if (set.empty()) break;  // a part of the silhouette with no depth anywhere: left out
      for (const auto& [p, v] : set) z.at<float>(p) = v;
      missing = std::move(still);
    }
    cloth.depth = z;
  }
  const cv::Mat xyz = BackProjectDepth(cloth, calib, 1, cloth.mask);  // InputError if neither

  // The cloth's points.
  std::vector<Vector3d> points;
  std::vector<int> index(static_cast<size_t>(H) * W, -1);  // pixel → vertex
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      if (!cloth.mask.at<uint8_t>(y, x)) continue;
      ++out.cloth_pixels;
      const cv::Vec3f p = xyz.at<cv::Vec3f>(y, x);
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) continue;
      index[static_cast<size_t>(y) * W + x] = static_cast<int>(points.size());
      points.emplace_back(p[0], p[1], p[2]);
    }
  out.pixels_with_depth = depth.empty() ? static_cast<int64_t>(points.size()) : own_depth;
  if (out.cloth_pixels == 0) throw FailureError("drape: the cloth mask is empty");
  if (out.pixels_with_depth < 100) {
    std::ostringstream s;
    s << "drape: only " << out.pixels_with_depth << " of the cloth's " << out.cloth_pixels
      << " pixels have depth (at least 100 needed)";
    throw FailureError(s.str());
  }

  // The flat top: RANSAC over a subsample, then least squares on the inliers (twice).
  std::mt19937 rng(12345);
  std::vector<Vector3d> sample;
  {
    const size_t stride = std::max<size_t>(1, points.size() / 20000);
    for (size_t k = 0; k < points.size(); k += stride) sample.push_back(points[k]);
  }
  std::uniform_int_distribution<size_t> pick(0, sample.size() - 1);
  const double tol = options.plane_inlier_m;
  Plane best;
  size_t best_count = 0;
  for (int it = 0; it < options.ransac_iterations; ++it) {
    const Vector3d& a = sample[pick(rng)];
    const Vector3d& b = sample[pick(rng)];
    const Vector3d& c = sample[pick(rng)];
    const Vector3d n = (b - a).cross(c - a);
    if (n.norm() < 1e-9) continue;
    Plane h{a, n.normalized()};
    size_t count = 0;
    for (const auto& q : sample) count += std::abs((q - h.point).dot(h.normal)) <= tol;
    if (count > best_count) {
      best_count = count;
      best = h;
    }
  }
  if (best_count < 3) throw FailureError("drape: no plane found among the cloth's points");
  std::vector<uint8_t> on_plane(points.size(), 0);
  for (int round = 0; round < 2; ++round) {
    std::vector<Vector3d> inliers;
    for (size_t k = 0; k < points.size(); ++k) {
      on_plane[k] = std::abs((points[k] - best.point).dot(best.normal)) <= tol;
      if (on_plane[k]) inliers.push_back(points[k]);
    }
    if (inliers.size() < 3) throw FailureError("drape: no plane found among the cloth's points");
    best = FitPlane(inliers);
  }
  if (best.normal.dot(-best.point) < 0) best.normal = -best.normal;  // towards the camera
  {
    double s2 = 0;
    int64_t n = 0;
    for (size_t k = 0; k < points.size(); ++k) {
      const double d = (points[k] - best.point).dot(best.normal);
      on_plane[k] = std::abs(d) <= tol;
      if (on_plane[k]) {
        s2 += d * d;
        ++n;
      }
    }
    out.plane_rms_m = n > 0 ? std::sqrt(s2 / n) : 0;
    // The flat top's centroid, the centre of the nodes' profile.
    Vector3d centroid = Vector3d::Zero();
    for (size_t k = 0; k < points.size(); ++k)
      if (on_plane[k]) centroid += points[k];
    best.point = centroid / std::max<int64_t>(1, n);
  }
  out.plane_point_m = best.point;
  out.silhouette = cloth.mask;
  out.plane_normal = best.normal;

  // The specimen lies within a slab: from its flat top down to h_max = (d_specimen − d_disk) / 2
  // below it (hanging straight down from the disk's edge), and within its own radius of the
  // flat top's centre (it does not stretch). A point beyond, by more than 1 cm, is no part of it
  // (a stereo outlier, the tester's stand, the floor), and its triangles would cast a shadow of
  // any size.
  const double h_max = (options.specimen_diameter_m - options.disk_diameter_m) / 2;
  const double r_max = options.specimen_diameter_m / 2;
  constexpr double kSlabMargin_m = 0.01;
  std::vector<uint8_t> on_slab(points.size(), 0);
  for (size_t k = 0; k < points.size(); ++k) {
    const Vector3d d = points[k] - best.point;
    const double h = -d.dot(best.normal);  // > 0 below the flat top
    const double r = (d + h * best.normal).norm();
    on_slab[k] = h >= -kSlabMargin_m && h <= h_max + kSlabMargin_m && r <= r_max + kSlabMargin_m;
    out.pixels_off_specimen += !on_slab[k];
  }
  for (int& k : index)
    if (k >= 0 && !on_slab[k]) k = -1;

  // The pixel triangles: two per 2×2 block of the silhouette's pixels with depth.
  std::vector<Eigen::Vector3i> tris;
  tris.reserve(2 * points.size());
  auto flat = [&](int i0, int i1, int i2) {  // the triangle's area when it lies on the flat top
    return on_plane[i0] && on_plane[i1] && on_plane[i2]
               ? 0.5 * (points[i1] - points[i0]).cross(points[i2] - points[i0]).norm()
               : 0.0;
  };
  for (int y = 0; y + 1 < H; ++y)
    for (int x = 0; x + 1 < W; ++x) {
      const int p00 = index[static_cast<size_t>(y) * W + x],
                p10 = index[static_cast<size_t>(y) * W + x + 1],
                p01 = index[static_cast<size_t>(y + 1) * W + x],
                p11 = index[static_cast<size_t>(y + 1) * W + x + 1];
      if (p00 >= 0 && p10 >= 0 && p01 >= 0) {
        tris.emplace_back(p00, p10, p01);
        out.flat_area_m2 += flat(p00, p10, p01);
      }
      if (p10 >= 0 && p11 >= 0 && p01 >= 0) {
        tris.emplace_back(p10, p11, p01);
        out.flat_area_m2 += flat(p10, p11, p01);
      }
    }
  if (tris.empty())
    throw FailureError("drape: no surface: no 2×2 block of cloth pixels with depth");
  // The outline's pixels cast their whole footprint: the centres' triangles end half a pixel
  // inside the silhouette, whose pixels each stand for the cloth over their square (the outline
  // at half intensity puts a pixel in where its centre lies on the cloth).
  std::vector<Vector3d> footprint;  // four corners per outline pixel
  if (calib && options.outline_pixel_footprint) {
    std::vector<cv::Point2d> corner_px;
    std::vector<double> corner_z;
    auto on = [&](int x, int y) {
      return x >= 0 && y >= 0 && x < W && y < H && index[static_cast<size_t>(y) * W + x] >= 0;
    };
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const int k = index[static_cast<size_t>(y) * W + x];
        if (k < 0) continue;
        bool outline = false;
        for (int dy = -1; dy <= 1 && !outline; ++dy)
          for (int dx = -1; dx <= 1 && !outline; ++dx) outline = !on(x + dx, y + dy);
        if (!outline) continue;
        for (const auto& [cx, cy] : {std::pair{-0.5, -0.5}, std::pair{0.5, -0.5},
                                     std::pair{0.5, 0.5}, std::pair{-0.5, 0.5}}) {
          corner_px.emplace_back(x + cx, y + cy);
          corner_z.push_back(points[k].z());
        }
      }
    if (!corner_px.empty()) {
      const std::vector<cv::Point2d> n = UndistortPixels(calib->left, corner_px);
      for (size_t q = 0; q < n.size(); ++q)
        footprint.emplace_back(n[q].x * corner_z[q], n[q].y * corner_z[q], corner_z[q]);
      const int base = static_cast<int>(points.size());
      for (int q = 0; q + 3 < static_cast<int>(footprint.size()); q += 4) {
        tris.emplace_back(base + q, base + q + 1, base + q + 2);
        tris.emplace_back(base + q, base + q + 2, base + q + 3);
      }
    }
  }
  MatrixX3d vertices(static_cast<Eigen::Index>(points.size() + footprint.size()), 3);
  for (size_t k = 0; k < points.size(); ++k) vertices.row(static_cast<Eigen::Index>(k)) = points[k];
  for (size_t k = 0; k < footprint.size(); ++k)
    vertices.row(static_cast<Eigen::Index>(points.size() + k)) = footprint[k];
  MatrixX3i triangles(static_cast<Eigen::Index>(tris.size()), 3);
  for (size_t k = 0; k < tris.size(); ++k) triangles.row(static_cast<Eigen::Index>(k)) = tris[k];
  out.shadow = RasterizeShadow(vertices, triangles, best.point, best.normal, options.resolution_m,
                               /*fill_holes=*/true, /*e1_hint=*/Vector3d::UnitX());
  out.shadow_area_m2 = out.shadow.area_m2();
  out.filled_area_m2 =
      static_cast<double>(out.shadow.num_filled) * out.shadow.cell_m * out.shadow.cell_m;
  auto dc = [&](double shadow_m2) {
    return CusickCoefficient(shadow_m2, out.specimen_area_m2, out.disk_area_m2);
  };
  out.coefficient = dc(out.shadow_area_m2);
  out.nodes = CountShadowNodes(out.shadow, Vector2d::Zero());
  {
    // ShadowRadiusProfile's sector k starts at −180° + k°.
    const std::vector<double> r = ShadowRadiusProfile(out.shadow, Vector2d::Zero(), 360);
    out.radius_profile_m.assign(360, 0.0);
    for (int k = 0; k < 360; ++k) out.radius_profile_m[(k + 180) % 360] = r[k];
    out.radius_min_m = *std::min_element(r.begin(), r.end());
    out.radius_max_m = *std::max_element(r.begin(), r.end());
    for (double v : r) out.radius_mean_m += v / 360;
  }

  // The outline's two uncertainties, each as a width along the outline's length (of the shadow
  // raster's outer contour).
  // - Where the image puts the silhouette: to within a pixel, whose footprint on the plane is
  //   about Z / f there (1 / f from neighbouring pixels on the flat top: their spacing over Z).
  // - Cloth hidden below the outline: at a silhouette pixel the ray grazes the cloth; what hangs
  //   below it lies inside the cone of those rays (else the image would show it beyond the
  //   silhouette) and no lower than h_max = (d_specimen − d_disk) / 2 below the disk's plane,
  //   so within (h_max − h) · tan θ outwards of the pixel's shadow (h its drop, θ its ray's angle
  //   from the normal).
  {
    std::vector<double> inv_f;  // pixel spacing over depth on the flat top, 1/px
    for (int y = 0; y < H; y += 4)
      for (int x = 0; x + 1 < W; x += 4) {
        const int k0 = index[static_cast<size_t>(y) * W + x];
        const int k1 = index[static_cast<size_t>(y) * W + x + 1];
        if (k0 >= 0 && k1 >= 0 && on_plane[k0] && on_plane[k1])
          inv_f.push_back((points[k1] - points[k0]).norm() / points[k0].z());
      }
    double px_over_z = 0;
    if (!inv_f.empty()) {
      std::nth_element(inv_f.begin(), inv_f.begin() + inv_f.size() / 2, inv_f.end());
      px_over_z = inv_f[inv_f.size() / 2];
    }
    double hidden_sum = 0, footprint_sum = 0;
    int64_t n = 0;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const int k = index[static_cast<size_t>(y) * W + x];
        if (k < 0) continue;
        bool edge = x == 0 || y == 0 || x == W - 1 || y == H - 1;
        for (const auto& [dx, dy] :
             {std::pair{1, 0}, std::pair{-1, 0}, std::pair{0, 1}, std::pair{0, -1}})
          edge = edge || !cloth.mask.at<uint8_t>(std::clamp(y + dy, 0, H - 1),
                                                 std::clamp(x + dx, 0, W - 1));
        if (!edge) continue;
        const Vector3d& p = points[k];
        const double h = (best.point - p).dot(best.normal);  // > 0 below the plane
        const double c = std::abs(p.normalized().dot(best.normal));
        if (c < 1e-6) continue;
        hidden_sum += std::max(0.0, h_max - h) * std::sqrt(std::max(0.0, 1 - c * c)) / c;
        footprint_sum += p.z() * px_over_z;
        ++n;
      }
    // The outline's length on its radius profile (1° sectors; the raster's own contour is a
    // staircase of cells, twice as long).
    const std::vector<double>& r = out.radius_profile_m;
    double outline_m = 0;
    for (size_t k = 0; k < r.size(); ++k)
      outline_m += std::hypot(r[k] * 2 * M_PI / r.size(), r[(k + 1) % r.size()] - r[k]);
    out.outline_length_m = outline_m;
    out.hidden_area_bound_m2 = n > 0 ? hidden_sum / n * outline_m : 0;
    out.outline_uncertainty_m2 = n > 0 ? footprint_sum / n * outline_m : 0;
    out.coefficient_lower = dc(out.shadow_area_m2 - out.outline_uncertainty_m2);
    out.coefficient_upper =
        dc(out.shadow_area_m2 + out.outline_uncertainty_m2 + out.hidden_area_bound_m2);
  }

  if (out.shadow_area_m2 - out.outline_uncertainty_m2 > out.specimen_area_m2) {
    // A drape's shadow is no larger than the flat specimen (DC ≤ 1).
    std::ostringstream f;
    f << "drape: the shadow (" << out.shadow_area_m2 << " m², ± " << out.outline_uncertainty_m2
      << " m² for the outline) is larger than the flat specimen (" << out.specimen_area_m2
      << " m², " << options.specimen_diameter_m * 1e3
      << " mm across), which no drape's shadow is: this is no drape tester seen from above, "
         "or the specimen's diameter is wrong, or the mask holds more than the cloth";
    throw FailureError(f.str());
  }
  if (out.pixels_off_specimen > out.cloth_pixels / 2) {
    // Most of what was measured is not the specimen (a mask of the whole frame: the plane found
    // was the background's, and the "drape" a patch of it).
    std::ostringstream f;
    f << "drape: " << out.pixels_off_specimen << " of the silhouette's " << out.cloth_pixels
      << " pixels lie outside the space the specimen can take (from its flat top to " << h_max * 1e3
      << " mm below it, within " << r_max * 1e3
      << " mm of its centre): the mask holds more than the cloth, or this is no drape tester "
         "seen from above";
    throw FailureError(f.str());
  }
  if (out.shadow_area_m2 + out.outline_uncertainty_m2 + out.hidden_area_bound_m2 <
      out.disk_area_m2) {
    // The specimen covers the disk, so its shadow is no smaller than the disk (DC ≥ 0).
    std::ostringstream f;
    f << "drape: the shadow (" << out.shadow_area_m2 << " m², at most "
      << out.outline_uncertainty_m2 + out.hidden_area_bound_m2
      << " m² more for the outline and the cloth hidden below it) is smaller than the disk ("
      << out.disk_area_m2 << " m², " << options.disk_diameter_m * 1e3
      << " mm across), which the specimen covers: this is no drape tester seen from above, or "
         "the disk's diameter or the calibration is wrong";
    throw FailureError(f.str());
  }
  std::ostringstream w;
  if (out.flat_area_m2 < 0.5 * out.disk_area_m2)
    w << "the flat top (" << out.flat_area_m2 << " m²) is less than half the disk's area ("
      << out.disk_area_m2
      << " m²): is the camera looking down on the tester, and is --disk-diameter-mm right?";
  if (out.pixels_off_specimen > 0.01 * out.cloth_pixels) {
    if (!w.str().empty()) w << "; ";
    w << out.pixels_off_specimen << " of the silhouette's " << out.cloth_pixels
      << " pixels lie outside the space the specimen can take (from its flat top to " << h_max * 1e3
      << " mm below it, within " << r_max * 1e3
      << " mm of its centre) and are left out: a mask that holds more than the cloth?";
  }
  if (!calib && out.pixels_with_depth < out.cloth_pixels) {
    if (!w.str().empty()) w << "; ";
    w << out.cloth_pixels - out.pixels_with_depth
      << " pixels of the silhouette have no depth and, without the calibration, no ray: they are "
         "left out";
  }
  out.warning = w.str();
  return out;
}

cv::Mat DrawCaptureDrape(const CaptureDrape& drape, int size_px) {
  DRAPELAB_CHECK_INPUT(size_px >= 64, "drape picture: size_px must be at least 64");
  const ShadowRaster& s = drape.shadow;
  // The view spans the flat specimen's circle (and the shadow), centred on the flat top.
  const double r_specimen = std::sqrt(drape.specimen_area_m2 / M_PI);
  double half = 1.05 * r_specimen;
  for (int y = 0; y < s.height; ++y)
    for (int x = 0; x < s.width; ++x)
      if (s.at(x, y))
        half = std::max({half, std::abs(s.a_min_m + (x + 0.5) * s.cell_m) * 1.02,
                         std::abs(s.b_min_m + (y + 0.5) * s.cell_m) * 1.02});
  const double px_per_m = size_px / (2 * half);
  cv::Mat img(size_px, size_px, CV_8UC3, cv::Scalar(255, 255, 255));
  for (int r = 0; r < size_px; ++r)
    for (int c = 0; c < size_px; ++c) {
      const double a = (c + 0.5) / px_per_m - half, b = half - (r + 0.5) / px_per_m;
      const int x = static_cast<int>(std::floor((a - s.a_min_m) / s.cell_m));
      const int y = static_cast<int>(std::floor((b - s.b_min_m) / s.cell_m));
      if (x < 0 || y < 0 || x >= s.width || y >= s.height || !s.at(x, y)) continue;
      img.at<cv::Vec3b>(r, c) = cv::Vec3b(110, 110, 110);
    }
  const cv::Point centre(size_px / 2, size_px / 2);
  cv::circle(img, centre, static_cast<int>(std::lround(r_specimen * px_per_m)),
             cv::Scalar(0, 140, 0), 2, cv::LINE_AA);
  cv::circle(img, centre,
             static_cast<int>(std::lround(std::sqrt(drape.disk_area_m2 / M_PI) * px_per_m)),
             cv::Scalar(200, 80, 0), 2, cv::LINE_AA);
  std::ostringstream t;
  t.setf(std::ios::fixed);
  t.precision(3);
  t << "DC " << drape.coefficient << " in [" << drape.coefficient_lower << ", "
    << drape.coefficient_upper << "]   " << drape.nodes << " nodes";
  cv::putText(img, t.str(), cv::Point(12, 30), cv::FONT_HERSHEY_SIMPLEX, 0.8, cv::Scalar(0, 0, 0),
              2, cv::LINE_AA);
  // A 10 cm scale bar in the bottom right corner.
  const int bar_px = static_cast<int>(std::lround(0.1 * px_per_m));
  const cv::Point bar_end(size_px - 16, size_px - 36),
      bar_start(size_px - 16 - bar_px, size_px - 36);
  cv::line(img, bar_start, bar_end, cv::Scalar(0, 0, 0), 2, cv::LINE_AA);
  cv::putText(img, "10 cm", cv::Point(bar_start.x, bar_start.y - 8), cv::FONT_HERSHEY_SIMPLEX, 0.5,
              cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, "green: flat specimen   blue: disk   grey: shadow", cv::Point(12, size_px - 14),
              cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  return img;
}

cv::Mat DrawSilhouette(const capture::Capture& capture, const CaptureDrape& drape) {
  DRAPELAB_CHECK_INPUT(!capture.color.empty() && capture.color.type() == CV_8UC3,
                       "silhouette picture: the capture has no colour image");
  DRAPELAB_CHECK_INPUT(drape.silhouette.size() == capture.color.size(),
                       "silhouette picture: the silhouette is not of the capture's size");
  cv::Mat img = capture.color.clone();
  auto outline = [&](const cv::Mat& mask, const cv::Scalar& colour) {
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(mask.clone(), contours, cv::RETR_LIST, cv::CHAIN_APPROX_NONE);
    cv::drawContours(img, contours, -1, colour, 1, cv::LINE_8);
  };
  if (!capture.mask.empty()) outline(capture.mask != 0, cv::Scalar(0, 200, 0));
  outline(drape.silhouette, cv::Scalar(255, 0, 255));
  return img;
}

}  // namespace drapelab::measure
