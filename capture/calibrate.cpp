#include "capture/calibrate.h"

#include <algorithm>
#include <cmath>
#include <glob.h>
#include <map>
#include <regex>
#include <sstream>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "capture/image_io.h"
#include "core/error.h"

namespace drapelab::capture {

namespace {

using Points2 = std::vector<cv::Point2f>;
using Points3 = std::vector<cv::Point3f>;

struct Detection {
  bool found = false;
  Points2 corners;
};

Detection DetectBoard(const cv::Mat& gray, const cv::Size& board) {
  Detection d;
  d.found = cv::findChessboardCorners(
      gray, board, d.corners,
      cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK);
  if (!d.found) {  // FAST_CHECK occasionally rejects valid boards; retry without it
    d.found = cv::findChessboardCorners(
        gray, board, d.corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
  }
  if (d.found) {
    cv::cornerSubPix(gray, d.corners, cv::Size(11, 11), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
  }
  return d;
}

double ViewRms(const Points3& object, const Points2& image, const cv::Mat& K, const cv::Mat& D,
               const cv::Mat& rvec, const cv::Mat& tvec) {
  Points2 projected;
  cv::projectPoints(object, rvec, tvec, K, D, projected);
  double sum = 0;
  for (size_t i = 0; i < image.size(); ++i) {
    const cv::Point2f e = projected[i] - image[i];
    sum += e.dot(e);
  }
  return std::sqrt(sum / std::max<size_t>(1, image.size()));
}

Matrix3d ToEigen3(const cv::Mat& m) {
  Matrix3d out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out(r, c) = m.at<double>(r, c);
  return out;
}

Eigen::VectorXd ToEigenVec(const cv::Mat& m) {
  Eigen::VectorXd out(m.total());
  for (int i = 0; i < static_cast<int>(m.total()); ++i) out[i] = m.at<double>(i);
  return out;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

/// Last run of digits in the file stem, or -1.
long LastNumber(const std::filesystem::path& p) {
  static const std::regex kDigits("(\\d+)(?!.*\\d)");
  const std::string stem = p.stem().string();
  std::smatch m;
  if (!std::regex_search(stem, m, kDigits)) return -1;
  return std::stol(m[1].str());
}

}  // namespace

std::string CalibrationOptions::Check() const {
  if (board_cols < 2 || board_rows < 2) return "board must have at least 2×2 inner corners";
  if (board_cols == board_rows) return "board must not be square (orientation is ambiguous)";
  if (!(square_size_m > 0) || !std::isfinite(square_size_m)) return "square size must be > 0";
  if (min_views < 1) return "min_views must be ≥ 1";
  if (!(outlier_factor > 1)) return "outlier_factor must be > 1";
  if (!(outlier_min_px > 0)) return "outlier_min_px must be > 0";
  return "";
}

std::string CalibrationSummary::BriefReport() const {
  std::ostringstream s;
  s << "calibration: " << num_used << "/" << views.size() << " views used; RMS left " << left_rms_px
    << " px, right " << right_rms_px << " px, stereo " << stereo_rms_px << " px";
  return s.str();
}

CalibrationYamlReport CalibrationSummary::YamlReport(const CalibrationOptions& options) const {
  CalibrationYamlReport r;
  r.rms_px = stereo_rms_px;
  r.left_rms_px = left_rms_px;
  r.right_rms_px = right_rms_px;
  r.board = std::to_string(options.board_cols) + "x" + std::to_string(options.board_rows);
  r.square_size_m = options.square_size_m;
  for (const auto& v : views) {
    if (v.used) {
      r.view_names.push_back(v.left_name + " | " + v.right_name);
      r.view_left_error_px.push_back(v.left_error_px);
      r.view_right_error_px.push_back(v.right_error_px);
    } else {
      r.refused_views.push_back(v.left_name + " | " + v.right_name + ": " + v.refused_reason);
    }
  }
  return r;
}

std::vector<std::filesystem::path> ExpandGlob(const std::string& pattern) {
  glob_t g{};
  const int rc = ::glob(pattern.c_str(), 0, nullptr, &g);
  std::vector<std::filesystem::path> out;
  if (rc == 0) {
    for (size_t i = 0; i < g.gl_pathc; ++i) out.emplace_back(g.gl_pathv[i]);
  }
  globfree(&g);
  DRAPELAB_CHECK_INPUT(!out.empty(), "'" << pattern << "': no file matches this pattern");
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<std::pair<std::filesystem::path, std::filesystem::path>> PairFiles(
    const std::vector<std::filesystem::path>& left,
    const std::vector<std::filesystem::path>& right) {
  std::vector<std::pair<std::filesystem::path, std::filesystem::path>> pairs;
  if (left.size() == 1 && right.size() == 1)
    return {{left[0], right[0]}};  // e.g. im2.png + im6.png
  std::map<long, std::filesystem::path> left_by_number, right_by_number;
  bool numbered = true;
  for (const auto& p : left)
    numbered = numbered && LastNumber(p) >= 0 && left_by_number.emplace(LastNumber(p), p).second;
  for (const auto& p : right)
    numbered = numbered && LastNumber(p) >= 0 && right_by_number.emplace(LastNumber(p), p).second;
  if (numbered) {
    for (const auto& [n, l] : left_by_number) {
      auto it = right_by_number.find(n);
      DRAPELAB_CHECK_INPUT(it != right_by_number.end(),
                           l.string() << ": no right image with number " << n);
      pairs.emplace_back(l, it->second);
    }
    for (const auto& [n, r] : right_by_number) {
      DRAPELAB_CHECK_INPUT(left_by_number.count(n), r.string()
                                                        << ": no left image with number " << n);
    }
    return pairs;
  }
  DRAPELAB_CHECK_INPUT(left.size() == right.size(),
                       "cannot pair " << left.size() << " left images with " << right.size()
                                      << " right images (file names are not numbered)");
  for (size_t i = 0; i < left.size(); ++i) pairs.emplace_back(left[i], right[i]);
  return pairs;
}

StereoCalibration CalibrateStereo(
    const std::vector<std::pair<std::filesystem::path, std::filesystem::path>>& pairs,
    const CalibrationOptions& options, CalibrationSummary* summary) {
  const std::string problem = options.Check();
  DRAPELAB_CHECK_INPUT(problem.empty(), "calibration options: " << problem);
  DRAPELAB_CHECK_INPUT(!pairs.empty(), "calibration: no image pairs given");
  CalibrationSummary local;
  CalibrationSummary& sum = summary ? *summary : local;
  sum = CalibrationSummary{};

  const cv::Size board(options.board_cols, options.board_rows);
  Points3 object;
  for (int r = 0; r < board.height; ++r)
    for (int c = 0; c < board.width; ++c)
      object.emplace_back(static_cast<float>(c * options.square_size_m),
                          static_cast<float>(r * options.square_size_m), 0.0f);

  cv::Size image_size;
  std::vector<Points2> left_pts, right_pts;
  std::vector<int> view_of;  // index into sum.views
  for (const auto& [lp, rp] : pairs) {
    CalibrationView v;
    v.left_name = lp.filename().string();
    v.right_name = rp.filename().string();
    const cv::Mat l = ReadImage(lp, ImageReadMode::kGrayscale);
    const cv::Mat r = ReadImage(rp, ImageReadMode::kGrayscale);
    if (image_size.empty()) image_size = l.size();
    DRAPELAB_CHECK_INPUT(l.size() == image_size && r.size() == image_size,
                         lp.string() << " / " << rp.string() << ": image size " << l.cols << "×"
                                     << l.rows << " / " << r.cols << "×" << r.rows
                                     << " differs from the first pair's " << image_size.width << "×"
                                     << image_size.height);
    const Detection dl = DetectBoard(l, board), dr = DetectBoard(r, board);
    if (!dl.found || !dr.found) {
      v.refused_reason = std::string("chessboard ") + std::to_string(board.width) + "x" +
                         std::to_string(board.height) + " not found in the " +
                         (!dl.found && !dr.found ? "left and right images"
                          : !dl.found            ? "left image"
                                                 : "right image");
    } else {
      left_pts.push_back(dl.corners);
      right_pts.push_back(dr.corners);
      view_of.push_back(static_cast<int>(sum.views.size()));
    }
    sum.views.push_back(v);
  }

  cv::Mat K1, D1, K2, D2;
  auto refused_list = [&] {
    std::ostringstream s;
    for (const auto& v : sum.views)
      if (!v.refused_reason.empty())
        s << "\n  " << v.left_name << " | " << v.right_name << ": " << v.refused_reason;
    return s.str();
  };
  // Calibrate each camera; refuse outlier views and recalibrate until none is left.
  for (int round = 0;; ++round) {
    if (static_cast<int>(left_pts.size()) < options.min_views) {
      throw FailureError("calibration: only " + std::to_string(left_pts.size()) +
                         " usable view(s), need " + std::to_string(options.min_views) +
                         ". Refused views:" + refused_list());
    }
    std::vector<Points3> objects(left_pts.size(), object);
    std::vector<cv::Mat> rl, tl, rr, tr;
    K1 = cv::Mat();
    D1 = cv::Mat();
    K2 = cv::Mat();
    D2 = cv::Mat();
    sum.left_rms_px = cv::calibrateCamera(objects, left_pts, image_size, K1, D1, rl, tl);
    sum.right_rms_px = cv::calibrateCamera(objects, right_pts, image_size, K2, D2, rr, tr);
    std::vector<double> errors;
    for (size_t i = 0; i < left_pts.size(); ++i) {
      auto& v = sum.views[view_of[i]];
      v.left_error_px = ViewRms(object, left_pts[i], K1, D1, rl[i], tl[i]);
      v.right_error_px = ViewRms(object, right_pts[i], K2, D2, rr[i], tr[i]);
      errors.push_back(std::max(v.left_error_px, v.right_error_px));
    }
    const double threshold =
        std::max(options.outlier_factor * Median(errors), options.outlier_min_px);
    std::vector<size_t> keep;
    for (size_t i = 0; i < errors.size(); ++i) {
      if (errors[i] <= threshold) {
        keep.push_back(i);
      } else {
        std::ostringstream s;
        s << "outlier: reprojection error " << errors[i] << " px > " << threshold << " px (max of "
          << options.outlier_factor << "× median and " << options.outlier_min_px << " px)";
        sum.views[view_of[i]].refused_reason = s.str();
      }
    }
    if (keep.size() == errors.size()) break;
    std::vector<Points2> l2, r2;
    std::vector<int> v2;
    for (size_t i : keep) {
      l2.push_back(left_pts[i]);
      r2.push_back(right_pts[i]);
      v2.push_back(view_of[i]);
    }
    left_pts.swap(l2);
    right_pts.swap(r2);
    view_of.swap(v2);
  }

  std::vector<Points3> objects(left_pts.size(), object);
  cv::Mat R, T, E, F;
  const int flags =
      options.refine_stereo_intrinsics ? cv::CALIB_USE_INTRINSIC_GUESS : cv::CALIB_FIX_INTRINSIC;
  sum.stereo_rms_px = cv::stereoCalibrate(
      objects, left_pts, right_pts, K1, D1, K2, D2, image_size, R, T, E, F, flags,
      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 100, 1e-6));
  for (int i : view_of) sum.views[i].used = true;
  sum.num_used = static_cast<int>(view_of.size());

  StereoCalibration c;
  c.image_width = image_size.width;
  c.image_height = image_size.height;
  c.left.K = ToEigen3(K1);
  c.left.distortion = ToEigenVec(D1);
  c.right.K = ToEigen3(K2);
  c.right.distortion = ToEigenVec(D2);
  c.R = ToEigen3(R);
  c.T = Vector3d(T.at<double>(0), T.at<double>(1), T.at<double>(2));
  if (!c.R.allFinite() || !c.T.allFinite() || c.T.norm() == 0)
    throw FailureError("calibration: stereoCalibrate did not converge to a valid R, T");
  return c;
}

}  // namespace drapelab::capture
