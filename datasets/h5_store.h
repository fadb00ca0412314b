#pragma once
/// HDF5 store for every drapelab product (cap.h5, mesh.h5, result.h5, truth.h5, maps.h5).
/// Layout and units: datasets/SCHEMA.md. HDF5 itself stays private to this library.
///
/// Every file has root attributes `format` = "drapelab" and `version` (integer schema
/// version, kSchemaVersion); every dataset has a `units` attribute ("m", "px", "1", ...).
/// Files are written to a temporary name and renamed on Commit(), so an error or a crash never
/// leaves a half-written file.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "capture/capture_types.h"
#include "core/cloth_mesh.h"

namespace drapelab::datasets {

inline constexpr int kSchemaVersion = 1;

/// One entry of a file's tree (for `drapelab inspect`).
struct H5Entry {
  std::string path;  ///< e.g. "/mesh/uv"
  bool is_group = false;
  std::vector<uint64_t> shape;  ///< dataset dimensions
  std::string dtype;            ///< "float64", "float32", "int32", "uint8", "string", ...
  std::string units;            ///< the `units` attribute, empty if none
  std::vector<std::pair<std::string, std::string>> attributes;  ///< other attributes, as text
};

using MatrixXdRow = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatrixXiRow = Eigen::Matrix<int32_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatrixXu8Row = Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// An open HDF5 file (RAII; move-only).
class H5File {
 public:
  /// Opens an existing file read-only. Throws InputError naming the file when it is missing,
  /// not HDF5, truncated/corrupt, or not a drapelab file of a supported version (files
  /// written by other tools, e.g. h5py, open with `require_drapelab_format = false`).
  static H5File OpenRead(const std::filesystem::path& path, bool require_drapelab_format = true);
  /// Creates a new file at a temporary name beside `path`, with the root `format`/`version`
  /// attributes. Nothing appears at `path` until Commit().
  static H5File Create(const std::filesystem::path& path);

  H5File(H5File&&) noexcept;
  H5File& operator=(H5File&&) noexcept;
  ~H5File();  ///< closes; an uncommitted created file is deleted
  H5File(const H5File&) = delete;
  H5File& operator=(const H5File&) = delete;

  /// Flushes, closes and renames the temporary file onto the final path.
  void Commit();
  const std::filesystem::path& path() const;

  bool Exists(const std::string& object_path) const;
  /// Every group and dataset, depth first, sorted by name.
  std::vector<H5Entry> List() const;

  // Numeric datasets (2-D; a vector is written as N×1 only when cols == 1 is requested by
  // WriteVector). Parent groups are created as needed. Throws InputError on failure.
  void WriteMatrix(const std::string& object_path, const MatrixXdRow& data,
                   const std::string& units);
  void WriteMatrixF32(const std::string& object_path, const MatrixXdRow& data,
                      const std::string& units);
  void WriteMatrix(const std::string& object_path, const MatrixXiRow& data,
                   const std::string& units);
  void WriteMatrix(const std::string& object_path, const MatrixXu8Row& data,
                   const std::string& units);
  /// 1-D datasets of length N.
  void WriteVector(const std::string& object_path, const Eigen::VectorXd& data,
                   const std::string& units);
  void WriteVector(const std::string& object_path, const Eigen::Matrix<uint8_t, -1, 1>& data,
                   const std::string& units);
  /// Any other Eigen matrix or expression (MatrixX3d, MatrixX2i, `a - b`, ...): evaluated into
  /// the row-major matrix of its scalar type and written by the overloads above — double →
  /// float64, float → float32, int32_t → int32, uint8_t → uint8. (Without this, such arguments
  /// make the overloads above ambiguous.)
  template <typename Derived>
  void WriteMatrix(const std::string& object_path, const Eigen::MatrixBase<Derived>& data,
                   const std::string& units) {
    using Scalar = typename Derived::Scalar;
    if constexpr (std::is_same_v<Scalar, double>) {
      WriteMatrix(object_path, MatrixXdRow(data), units);
    } else if constexpr (std::is_same_v<Scalar, float>) {
      WriteMatrixF32(object_path, MatrixXdRow(data.template cast<double>()), units);
    } else if constexpr (std::is_same_v<Scalar, int32_t>) {
      WriteMatrix(object_path, MatrixXiRow(data), units);
    } else {
      static_assert(std::is_same_v<Scalar, uint8_t>,
                    "H5File::WriteMatrix stores double, float, int32_t or uint8_t matrices");
      WriteMatrix(object_path, MatrixXu8Row(data), units);
    }
  }

  /// Reads a 1-D or 2-D numeric dataset, converting to the requested type. `expected_cols`
  /// ≥ 0 checks the second dimension (a 1-D dataset has 1 column). Throws InputError naming
  /// the file and dataset when it is missing, has the wrong rank/shape, or cannot be read.
  MatrixXdRow ReadMatrixD(const std::string& object_path, int expected_cols = -1) const;
  MatrixXiRow ReadMatrixI(const std::string& object_path, int expected_cols = -1) const;
  MatrixXu8Row ReadMatrixU8(const std::string& object_path, int expected_cols = -1) const;

  /// Images: CV_8UC1, CV_8UC3, CV_32FC1, CV_32FC3, CV_64FC1 as H×W or H×W×C datasets, chunked
  /// and deflate-compressed. Colour conversion (BGR↔RGB) is the caller's business.
  void WriteImage(const std::string& object_path, const cv::Mat& image, const std::string& units);
  cv::Mat ReadImage(const std::string& object_path) const;

  /// Attributes on a group or dataset ("/" for the root).
  void SetAttribute(const std::string& object_path, const std::string& name,
                    const std::string& value);
  void SetAttribute(const std::string& object_path, const std::string& name, double value);
  void SetAttribute(const std::string& object_path, const std::string& name, int64_t value);
  void SetAttribute(const std::string& object_path, const std::string& name,
                    const std::vector<double>& value);
  bool HasAttribute(const std::string& object_path, const std::string& name) const;
  std::string GetAttributeString(const std::string& object_path, const std::string& name) const;
  double GetAttributeDouble(const std::string& object_path, const std::string& name) const;
  std::vector<double> GetAttributeDoubles(const std::string& object_path,
                                          const std::string& name) const;

 private:
  struct Impl;
  explicit H5File(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// Writes a ClothMesh as `<group>/{uv, xyz, valid, ij, triangles}` (DESIGN.md mesh.h5).
void WriteMesh(H5File& file, const ClothMesh& mesh, const std::string& group = "/mesh");
/// Reads and validates (ClothMesh::Validate) a mesh group. Throws InputError naming the file.
ClothMesh ReadMesh(const H5File& file, const std::string& group = "/mesh");
/// Convenience: a file holding just /mesh.
void WriteMeshFile(const std::filesystem::path& path, const ClothMesh& mesh);
ClothMesh ReadMeshFile(const std::filesystem::path& path);

/// cap.h5: /capture/{color (RGB), depth, mask[, points][, disparity]}.
void WriteCapture(H5File& file, const capture::Capture& capture);
capture::Capture ReadCapture(const H5File& file);

}  // namespace drapelab::datasets
