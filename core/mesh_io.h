#pragma once
/// Mesh and table I/O for interchange with viewers and scripts: PLY (ASCII and binary
/// little-endian), Wavefront OBJ with texture coordinates, and the CSV tables of DESIGN.md
/// (corners.csv, vertices.csv). drapelab's own format is HDF5 (datasets/h5_store.h); these
/// are for MeshLab, Blender, numpy and pandas.
///
/// Every writer writes to a temporary file and renames it (core/atomic_file.h). Every reader
/// throws InputError naming the file and the line (text) or element (binary) at fault: wrong
/// counts, truncated data, bad header, non-finite coordinates, indices out of range, and
/// finally ClothMesh::Validate (degenerate triangles).
///
/// Invalid vertices (ClothMesh::valid == 0, e.g. grid intersections that were not measured)
/// are written, so vertex indices and triangles survive a round trip, but their position is
/// written as (0, 0, 0) — a placeholder, never a measurement — and they are marked:
///  - PLY: a `uchar valid` vertex property (0 = invalid);
///  - OBJ: `# drapelab invalid <k> <k> ...` comment lines (0-based vertex indices);
///  - vertices.csv: `nan` in x_m, y_m, z_m.
/// Readers restore valid = 0 and NaN positions for them. Viewers show invalid vertices at the
/// origin; set `skip_faces_with_invalid_vertices` for a clean picture (triangles are then lost).
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "core/cloth_mesh.h"
#include "core/types.h"

namespace drapelab {

/// N×3 or M×3 RGB colours, 0..255.
using MatrixX3u8 = Eigen::Matrix<uint8_t, Eigen::Dynamic, 3, Eigen::RowMajor>;

/// Per-element extras of a PLY file beside the ClothMesh itself.
struct MeshAttributes {
  /// Named per-vertex scalars (each N values), written as PLY `float` properties.
  /// Names must be PLY identifiers ([A-Za-z0-9_]) and not clash with the mesh's own properties
  /// (x y z s t u_m v_m valid i j red green blue).
  std::vector<std::pair<std::string, Eigen::VectorXd>> vertex_scalars;
  /// Named per-face scalars (each M values), e.g. "strain_u_pct"; PLY `float` properties.
  std::vector<std::pair<std::string, Eigen::VectorXd>> face_scalars;
  /// N×3 per-vertex RGB colours (`uchar red green blue`), or empty.
  MatrixX3u8 vertex_colors;
  /// M×3 per-face RGB colours, or empty.
  MatrixX3u8 face_colors;

  /// The per-vertex scalar called `name`, or nullptr.
  const Eigen::VectorXd* FindVertexScalar(const std::string& name) const;
  /// The per-face scalar called `name`, or nullptr.
  const Eigen::VectorXd* FindFaceScalar(const std::string& name) const;
};

enum class PlyFormat { kAscii, kBinaryLittleEndian };

struct MeshWriteOptions {
  /// PLY only: ASCII (readable) or binary little-endian (smaller, faster).
  PlyFormat ply_format = PlyFormat::kBinaryLittleEndian;
  /// Texture coordinates (PLY `s`,`t`; OBJ `vt`) in [0, 1] over the bounding box of uv, as
  /// viewers expect; false writes uv in metres. The rest uv in metres is kept either way (PLY
  /// `u_m`,`v_m`; OBJ a `# drapelab uv_bounds_m` comment), so readers restore it exactly.
  bool normalize_texture_coordinates = true;
  /// Leaves out every triangle that uses an invalid vertex (for viewing; not a round trip).
  bool skip_faces_with_invalid_vertices = false;
};

/// Writes `mesh` (and optional `attributes`, whose sizes must match the mesh) as PLY.
/// Vertex properties: double x y z, float s t, double u_m v_m, uchar valid, int i j
/// [, uchar red green blue][, float <vertex scalars>]; face: list uchar int vertex_indices
/// [, uchar red green blue][, float <face scalars>]. Throws InputError on inconsistent sizes,
/// bad names or an unwritable path.
void WritePly(const std::filesystem::path& path, const ClothMesh& mesh,
              const MeshAttributes& attributes = {}, const MeshWriteOptions& options = {});

/// Reads a PLY file (ASCII or binary little-endian; any numeric property types; extra elements
/// skipped). uv comes from `u_m`,`v_m`, else from texture coordinates (`s`,`t`, `u`,`v` or
/// `texture_u`,`texture_v`, taken as metres); `valid` and `i`,`j` are optional (default 1 and
/// −1). Faces must be triangles. Other float properties and colours go to `attributes` when
/// given. Throws InputError naming the file and the line/element at fault.
ClothMesh ReadPly(const std::filesystem::path& path, MeshAttributes* attributes = nullptr);

/// Writes `v x y z`, `vt s t` and `f a/a b/b c/c` (1-based; one vt per vertex). Invalid
/// vertices as described above; ij is not stored in OBJ.
void WriteObj(const std::filesystem::path& path, const ClothMesh& mesh,
              const MeshWriteOptions& options = {});

/// Reads an OBJ file: `v`, `vt`, `f` with v, v/vt, v/vt/vn or v//vn references (negative =
/// relative); polygons are split into triangle fans. Every vertex used by a face needs exactly
/// one texture coordinate (no UV seams). uv = vt mapped back through the
/// `# drapelab uv_bounds_m` comment when present, else vt as metres. ij = −1.
ClothMesh ReadObj(const std::filesystem::path& path);

/// One row of corners.csv (DESIGN.md): a detected grid intersection.
struct CornerCsvRow {
  int i = -1;                         ///< grid index along u
  int j = -1;                         ///< grid index along v
  Vector2d uv_m = Vector2d::Zero();   ///< rest (u,v), metres
  Vector2d px = Vector2d::Zero();     ///< position in the original left image, pixels
                                      ///< (OpenCV pixel-centre convention)
  Vector3d xyz_m = Vector3d::Zero();  ///< left camera frame, metres; NaN when unknown
};

/// Header `i,j,u_m,v_m,px,py,x_m,y_m,z_m`, one row per corner, numbers in shortest round-trip
/// form, NaN xyz as `nan`.
void WriteCornersCsv(const std::filesystem::path& path, const std::vector<CornerCsvRow>& rows);
/// Reads corners.csv; the header must be exactly the one above. i, j, uv and px must be finite
/// numbers; xyz may be `nan`. Throws InputError naming the file and line.
std::vector<CornerCsvRow> ReadCornersCsv(const std::filesystem::path& path);

/// Header `u_m,v_m,x_m,y_m,z_m`, one row per vertex of `mesh` (invalid vertices: `nan` xyz).
void WriteVerticesCsv(const std::filesystem::path& path, const ClothMesh& mesh);
/// Reads vertices.csv into a ClothMesh without triangles: uv, xyz, valid = (xyz finite),
/// ij = −1. Throws InputError naming the file and line.
ClothMesh ReadVerticesCsv(const std::filesystem::path& path);

}  // namespace drapelab
