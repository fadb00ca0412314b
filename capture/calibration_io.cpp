#include "capture/calibration_io.h"

#include <fstream>

#include <opencv2/core.hpp>

#include "core/atomic_file.h"
#include "core/error.h"

namespace drapelab::capture {

namespace {

cv::Mat ToCv(const Eigen::MatrixXd& m) {
  cv::Mat out(static_cast<int>(m.rows()), static_cast<int>(m.cols()), CV_64F);
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) out.at<double>(r, c) = m(r, c);
  return out;
}

/// Reads a matrix key; `rows`/`cols` < 0 accept any size; a vector key accepts 1×N or N×1.
Eigen::MatrixXd ReadMat(const cv::FileStorage& fs, const std::string& key, int rows, int cols,
                        const std::string& file) {
  const cv::FileNode node = fs[key];
  DRAPELAB_CHECK_INPUT(!node.empty() && !node.isNone(), file << ": missing key '" << key << "'");
  cv::Mat m;
  try {
    node >> m;
  } catch (const cv::Exception& e) {
    throw InputError(file + ": key '" + key + "' is not an OpenCV matrix: " + e.what());
  }
  DRAPELAB_CHECK_INPUT(!m.empty(),
                       file << ": key '" << key << "' is not an OpenCV matrix (!!opencv-matrix)");
  DRAPELAB_CHECK_INPUT(m.channels() == 1, file << ": key '" << key << "' must be single-channel");
  m.convertTo(m, CV_64F);
  if (rows >= 0 && cols >= 0) {
    DRAPELAB_CHECK_INPUT(m.rows == rows && m.cols == cols, file << ": key '" << key << "' must be "
                                                                << rows << "×" << cols << ", got "
                                                                << m.rows << "×" << m.cols);
  }
  Eigen::MatrixXd out(m.rows, m.cols);
  for (int r = 0; r < m.rows; ++r)
    for (int c = 0; c < m.cols; ++c) out(r, c) = m.at<double>(r, c);
  DRAPELAB_CHECK_INPUT(out.allFinite(), file << ": key '" << key << "' has non-finite values");
  return out;
}

Eigen::VectorXd ReadVec(const cv::FileStorage& fs, const std::string& key,
                        const std::string& file) {
  Eigen::MatrixXd m = ReadMat(fs, key, -1, -1, file);
  DRAPELAB_CHECK_INPUT(m.rows() == 1 || m.cols() == 1, file << ": key '" << key
                                                            << "' must be a 1×N or N×1 vector, got "
                                                            << m.rows() << "×" << m.cols());
  return Eigen::Map<Eigen::VectorXd>(m.data(), m.size());
}

int ReadInt(const cv::FileStorage& fs, const std::string& key, const std::string& file) {
  const cv::FileNode node = fs[key];
  DRAPELAB_CHECK_INPUT(!node.empty() && !node.isNone(), file << ": missing key '" << key << "'");
  DRAPELAB_CHECK_INPUT(node.isInt(), file << ": key '" << key << "' must be an integer");
  return static_cast<int>(node);
}

void WriteRequired(cv::FileStorage& fs, const StereoCalibration& c) {
  fs << "image_width" << c.image_width;
  fs << "image_height" << c.image_height;
  fs << "K1" << ToCv(c.left.K);
  fs << "D1" << ToCv(c.left.distortion.transpose());
  fs << "K2" << ToCv(c.right.K);
  fs << "D2" << ToCv(c.right.distortion.transpose());
  fs << "R" << ToCv(c.R);
  fs << "T" << ToCv(c.T);
}

void WriteString(const std::filesystem::path& path, const std::string& text) {
  AtomicOutput out(path);
  {
    std::ofstream f(out.temp_path(), std::ios::binary);
    DRAPELAB_CHECK_INPUT(f.good(), path.string() << ": cannot open for writing");
    f << text;
    f.close();
    DRAPELAB_CHECK_INPUT(f.good(), path.string() << ": write failed");
  }
  out.Commit();
}

}  // namespace

StereoCalibration ReadCalibrationYaml(const std::filesystem::path& path) {
  RequireReadableFile(path, "calibration file");
  const std::string file = path.string();
  cv::FileStorage fs;
  try {
    fs.open(file, cv::FileStorage::READ | cv::FileStorage::FORMAT_YAML);
  } catch (const cv::Exception& e) {
    throw InputError(file + ": not a valid OpenCV FileStorage YAML file: " + e.what());
  }
  DRAPELAB_CHECK_INPUT(fs.isOpened(), file << ": cannot be parsed as OpenCV FileStorage YAML");
  StereoCalibration c;
  try {
    c.image_width = ReadInt(fs, "image_width", file);
    c.image_height = ReadInt(fs, "image_height", file);
    c.left.K = ReadMat(fs, "K1", 3, 3, file);
    c.left.distortion = ReadVec(fs, "D1", file);
    c.right.K = ReadMat(fs, "K2", 3, 3, file);
    c.right.distortion = ReadVec(fs, "D2", file);
    c.R = ReadMat(fs, "R", 3, 3, file);
    Eigen::VectorXd t = ReadVec(fs, "T", file);
    DRAPELAB_CHECK_INPUT(t.size() == 3, file << ": key 'T' must have 3 entries, got " << t.size());
    c.T = t;
  } catch (const cv::Exception& e) {
    throw InputError(file + ": " + e.what());
  }
  c.Validate(file);
  return c;
}

void WriteCalibrationYaml(const std::filesystem::path& path, const StereoCalibration& calibration) {
  WriteCalibrationYaml(path, calibration, CalibrationYamlReport{});
}

void WriteCalibrationYaml(const std::filesystem::path& path, const StereoCalibration& calibration,
                          const CalibrationYamlReport& report) {
  calibration.Validate(path.string() + " (calibration to write)");
  cv::FileStorage fs(
      ".yaml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY | cv::FileStorage::FORMAT_YAML);
  WriteRequired(fs, calibration);
  fs.writeComment("T in metres; x_right = R * x_left + T (OpenCV stereoCalibrate convention)");
  if (report.rms_px >= 0) fs << "rms_px" << report.rms_px;
  if (report.left_rms_px >= 0) fs << "left_rms_px" << report.left_rms_px;
  if (report.right_rms_px >= 0) fs << "right_rms_px" << report.right_rms_px;
  if (!report.board.empty()) fs << "board" << report.board;
  if (report.square_size_m > 0) fs << "square_size_m" << report.square_size_m;
  if (!report.view_names.empty()) {
    DRAPELAB_CHECK(report.view_left_error_px.size() == report.view_names.size() &&
                       report.view_right_error_px.size() == report.view_names.size(),
                   "per-view error arrays must match view_names");
    fs << "views"
       << "[";
    for (size_t i = 0; i < report.view_names.size(); ++i) {
      fs << "{"
         << "name" << report.view_names[i] << "left_error_px" << report.view_left_error_px[i]
         << "right_error_px" << report.view_right_error_px[i] << "}";
    }
    fs << "]";
  }
  if (!report.refused_views.empty()) {
    fs << "refused_views"
       << "[";
    for (const auto& r : report.refused_views) fs << r;
    fs << "]";
  }
  WriteString(path, fs.releaseAndGetString());
}

StereoCalibration ReadCalibrationYamlFor(const std::filesystem::path& path, int width, int height,
                                         const std::string& images) {
  StereoCalibration calib = ReadCalibrationYaml(path);
  DRAPELAB_CHECK_INPUT(calib.image_width == width && calib.image_height == height,
                       path.string() << ": calibration is for " << calib.image_width << "×"
                                     << calib.image_height << " images, " << images << " is "
                                     << width << "×" << height);
  return calib;
}

}  // namespace drapelab::capture
