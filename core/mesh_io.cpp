// PLY, OBJ and CSV I/O (core/mesh_io.h).
//
// PLY: Greg Turk's format (http://paulbourke.net/dataformats/ply/), ASCII and
// binary_little_endian 1.0. OBJ: the Wavefront subset with v, vt and f.
#include "core/mesh_io.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <string_view>

#include "core/atomic_file.h"
#include "core/error.h"

namespace drapelab {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---------------------------------------------------------------------------------------------
// Text helpers.

std::string FormatDouble(double x) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), x);
  return std::string(buffer, result.ptr);
}

std::string FormatFloat(float x) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), x);
  return std::string(buffer, result.ptr);
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r')) {
    s.remove_prefix(1);
  }
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) {
    s.remove_suffix(1);
  }
  return s;
}

// Whitespace-separated tokens of one line.
std::vector<std::string_view> Tokens(std::string_view line) {
  std::vector<std::string_view> tokens;
  size_t k = 0;
  while (k < line.size()) {
    while (k < line.size() && std::isspace(static_cast<unsigned char>(line[k]))) ++k;
    const size_t start = k;
    while (k < line.size() && !std::isspace(static_cast<unsigned char>(line[k]))) ++k;
    if (k > start) tokens.push_back(line.substr(start, k - start));
  }
  return tokens;
}

// Parses a whole token as a number (also "nan", "inf"); false on anything else.
bool ParseDouble(std::string_view token, double* value) {
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  if (token.empty()) return false;
  const auto result = std::from_chars(token.data(), token.data() + token.size(), *value);
  return result.ec == std::errc() && result.ptr == token.data() + token.size();
}

bool ParseInt(std::string_view token, long long* value) {
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  if (token.empty()) return false;
  const auto result = std::from_chars(token.data(), token.data() + token.size(), *value);
  return result.ec == std::errc() && result.ptr == token.data() + token.size();
}

// The lines of a text file, without their line terminators (\n or \r\n).
std::vector<std::string_view> SplitLines(std::string_view text) {
  std::vector<std::string_view> lines;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(start, end - start);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    start = end + 1;
  }
  return lines;
}

std::string ReadWholeFile(const std::filesystem::path& path, const std::string& what) {
  RequireReadableFile(path, what);
  std::ifstream in(path, std::ios::binary);
  std::ostringstream contents;
  contents << in.rdbuf();
  DRAPELAB_CHECK_INPUT(!in.bad(), path.string() << ": error while reading the " << what);
  return contents.str();
}

void WriteFileAtomically(const std::filesystem::path& path, const std::string& contents) {
  AtomicOutput output(path);
  {
    std::ofstream out(output.temp_path(), std::ios::binary | std::ios::trunc);
    DRAPELAB_CHECK_INPUT(out.good(), path.string() << ": cannot open for writing");
    out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
    out.close();
    DRAPELAB_CHECK_INPUT(!out.fail(), path.string() << ": write failed (disk full?)");
  }
  output.Commit();
}

// Little-endian binary append.
template <typename T>
void AppendLittleEndian(std::string* out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  if constexpr (std::endian::native == std::endian::big) std::reverse(bytes, bytes + sizeof(T));
  out->append(bytes, sizeof(T));
}

void CheckMeshShapes(const ClothMesh& mesh, const std::filesystem::path& path) {
  const int n = mesh.num_vertices();
  DRAPELAB_CHECK_INPUT(mesh.xyz.rows() == n && mesh.valid.size() == n && mesh.ij.rows() == n,
                       path.string() << ": cannot write a mesh with inconsistent sizes (uv " << n
                                     << ", xyz " << mesh.xyz.rows() << ", valid "
                                     << mesh.valid.size() << ", ij " << mesh.ij.rows() << " rows)");
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    for (int c = 0; c < 3; ++c) {
      const int v = mesh.triangles(t, c);
      DRAPELAB_CHECK_INPUT(v >= 0 && v < n, path.string()
                                                << ": cannot write triangle " << t << ": vertex "
                                                << v << " is outside 0.." << n - 1);
    }
  }
}

// Texture coordinates: uv mapped to [0,1] over its bounding box, or uv itself.
struct TextureMap {
  Vector2d min_m = Vector2d::Zero();
  Vector2d scale = Vector2d::Ones();  // texture units per metre
  bool normalized = false;

  static TextureMap Make(const ClothMesh& mesh, bool normalize) {
    TextureMap map;
    if (!normalize || mesh.num_vertices() == 0) return map;
    map.normalized = true;
    map.min_m = mesh.uv.colwise().minCoeff().transpose();
    const Vector2d range = mesh.uv.colwise().maxCoeff().transpose() - map.min_m;
    for (int a = 0; a < 2; ++a) map.scale[a] = range[a] > 0 ? 1.0 / range[a] : 1.0;
    return map;
  }
  Vector2d ToTexture(const Vector2d& uv_m) const { return (uv_m - min_m).cwiseProduct(scale); }
  Vector2d max_m() const { return min_m + scale.cwiseInverse(); }
};

bool IsPlyIdentifier(const std::string& name) {
  return !name.empty() && std::all_of(name.begin(), name.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_';
  });
}

std::vector<int> FacesToWrite(const ClothMesh& mesh, const MeshWriteOptions& options) {
  std::vector<int> faces;
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    bool keep = true;
    if (options.skip_faces_with_invalid_vertices) {
      for (int c = 0; c < 3; ++c) keep = keep && mesh.valid(mesh.triangles(t, c)) != 0;
    }
    if (keep) faces.push_back(t);
  }
  return faces;
}

// ---------------------------------------------------------------------------------------------
// PLY reading.

enum class PlyType { kInt8, kUInt8, kInt16, kUInt16, kInt32, kUInt32, kFloat32, kFloat64 };

std::optional<PlyType> ParsePlyType(std::string_view name) {
  if (name == "char" || name == "int8") return PlyType::kInt8;
  if (name == "uchar" || name == "uint8") return PlyType::kUInt8;
  if (name == "short" || name == "int16") return PlyType::kInt16;
  if (name == "ushort" || name == "uint16") return PlyType::kUInt16;
  if (name == "int" || name == "int32") return PlyType::kInt32;
  if (name == "uint" || name == "uint32") return PlyType::kUInt32;
  if (name == "float" || name == "float32") return PlyType::kFloat32;
  if (name == "double" || name == "float64") return PlyType::kFloat64;
  return std::nullopt;
}

size_t PlyTypeSize(PlyType type) {
  switch (type) {
    case PlyType::kInt8:
    case PlyType::kUInt8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUInt16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUInt32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 0;
}

bool IsIntegerType(PlyType type) {
  return type != PlyType::kFloat32 && type != PlyType::kFloat64;
}

template <typename T>
T LoadLittleEndian(const char* bytes) {
  char copy[sizeof(T)];
  std::memcpy(copy, bytes, sizeof(T));
  if constexpr (std::endian::native == std::endian::big) std::reverse(copy, copy + sizeof(T));
  T value;
  std::memcpy(&value, copy, sizeof(T));
  return value;
}

double LoadBinary(PlyType type, const char* bytes) {
  switch (type) {
    case PlyType::kInt8:
      return LoadLittleEndian<int8_t>(bytes);
    case PlyType::kUInt8:
      return LoadLittleEndian<uint8_t>(bytes);
    case PlyType::kInt16:
      return LoadLittleEndian<int16_t>(bytes);
    case PlyType::kUInt16:
      return LoadLittleEndian<uint16_t>(bytes);
    case PlyType::kInt32:
      return LoadLittleEndian<int32_t>(bytes);
    case PlyType::kUInt32:
      return LoadLittleEndian<uint32_t>(bytes);
    case PlyType::kFloat32:
      return LoadLittleEndian<float>(bytes);
    case PlyType::kFloat64:
      return LoadLittleEndian<double>(bytes);
  }
  return kNaN;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;
  bool is_list = false;
  PlyType count_type = PlyType::kUInt8;
  // Read data: scalars one value per element; lists flattened with offsets (size count + 1).
  std::vector<double> values;
  std::vector<size_t> offsets;
};

struct PlyElement {
  std::string name;
  size_t count = 0;
  int header_line = 0;
  std::vector<PlyProperty> properties;
  std::vector<int> lines;  // ASCII: the line of each element, for messages

  const PlyProperty* Find(std::string_view property) const {
    for (const auto& p : properties) {
      if (p.name == property) return &p;
    }
    return nullptr;
  }
  // "line 17" (ASCII) or "face 3 of 8" (binary), for messages.
  std::string Where(size_t index) const {
    if (index < lines.size()) return "line " + std::to_string(lines[index]);
    return name + " " + std::to_string(index) + " of " + std::to_string(count);
  }
};

struct PlyFile {
  bool binary = false;
  std::vector<PlyElement> elements;
  const PlyElement* Find(std::string_view element) const {
    for (const auto& e : elements) {
      if (e.name == element) return &e;
    }
    return nullptr;
  }
};

PlyFile ParsePly(const std::filesystem::path& path, const std::string& data) {
  const std::string file = path.string();
  PlyFile ply;
  // Header: text lines up to "end_header".
  size_t position = 0;
  int line_number = 0;
  bool have_format = false, have_end = false;
  auto next_line = [&]() -> std::optional<std::string_view> {
    if (position >= data.size()) return std::nullopt;
    size_t end = data.find('\n', position);
    if (end == std::string::npos) end = data.size();
    std::string_view line(data.data() + position, end - position);
    position = std::min(end + 1, data.size());
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    return line;
  };
  const auto first = next_line();
  DRAPELAB_CHECK_INPUT(first && Trim(*first) == "ply",
                       file << ": not a PLY file (line 1 must be 'ply')");
  while (const auto line = next_line()) {
    const auto tokens = Tokens(*line);
    if (tokens.empty() || tokens[0] == "comment" || tokens[0] == "obj_info") continue;
    const std::string where = file + ": line " + std::to_string(line_number) + ": ";
    if (tokens[0] == "end_header") {
      have_end = true;
      break;
    }
    if (tokens[0] == "format") {
      DRAPELAB_CHECK_INPUT(tokens.size() == 3, where << "bad PLY header: '" << *line << "'");
      DRAPELAB_CHECK_INPUT(tokens[1] == "ascii" || tokens[1] == "binary_little_endian",
                           where << "PLY format '" << tokens[1]
                                 << "' is not supported (use ascii or binary_little_endian)");
      ply.binary = tokens[1] == "binary_little_endian";
      have_format = true;
    } else if (tokens[0] == "element") {
      long long count = -1;
      DRAPELAB_CHECK_INPUT(tokens.size() == 3 && ParseInt(tokens[2], &count) && count >= 0,
                           where << "bad PLY element declaration: '" << *line << "'");
      PlyElement element;
      element.name = std::string(tokens[1]);
      element.count = static_cast<size_t>(count);
      element.header_line = line_number;
      ply.elements.push_back(std::move(element));
    } else if (tokens[0] == "property") {
      DRAPELAB_CHECK_INPUT(!ply.elements.empty(),
                           where << "bad PLY header: property before any element");
      PlyProperty property;
      if (tokens.size() == 5 && tokens[1] == "list") {
        const auto count_type = ParsePlyType(tokens[2]);
        const auto type = ParsePlyType(tokens[3]);
        DRAPELAB_CHECK_INPUT(count_type && type && IsIntegerType(*count_type),
                             where << "bad PLY list property: '" << *line << "'");
        property.is_list = true;
        property.count_type = *count_type;
        property.type = *type;
        property.name = std::string(tokens[4]);
      } else {
        DRAPELAB_CHECK_INPUT(tokens.size() == 3 && ParsePlyType(tokens[1]),
                             where << "bad PLY property: '" << *line << "'");
        property.type = *ParsePlyType(tokens[1]);
        property.name = std::string(tokens[2]);
      }
      ply.elements.back().properties.push_back(std::move(property));
    } else {
      throw InputError(where + "bad PLY header: unexpected '" + std::string(*line) + "'");
    }
  }
  DRAPELAB_CHECK_INPUT(have_end, file << ": bad PLY header: no 'end_header' line");
  DRAPELAB_CHECK_INPUT(have_format, file << ": bad PLY header: no 'format' line");

  if (ply.binary) {
    const size_t size = data.size();
    for (auto& element : ply.elements) {
      // Guards allocations against absurd counts: every element takes at least this many bytes.
      size_t min_bytes = 0;
      for (const auto& p : element.properties) {
        min_bytes += PlyTypeSize(p.is_list ? p.count_type : p.type);
      }
      DRAPELAB_CHECK_INPUT(min_bytes == 0 || element.count <= (size - position) / min_bytes,
                           file << ": truncated binary PLY: the header declares " << element.count
                                << " " << element.name << " elements (at least "
                                << element.count * min_bytes << " bytes) but only "
                                << size - position << " bytes follow");
      for (auto& p : element.properties) {
        if (p.is_list) {
          p.offsets.reserve(element.count + 1);
          p.offsets.push_back(0);
        } else {
          p.values.reserve(element.count);
        }
      }
      for (size_t index = 0; index < element.count; ++index) {
        for (auto& p : element.properties) {
          auto load = [&](PlyType type) {
            const size_t bytes = PlyTypeSize(type);
            DRAPELAB_CHECK_INPUT(position + bytes <= size,
                                 file << ": truncated binary PLY: data ends inside " << element.name
                                      << " " << index << " of " << element.count << " (property '"
                                      << p.name << "')");
            const double value = LoadBinary(type, data.data() + position);
            position += bytes;
            return value;
          };
          if (p.is_list) {
            const double n = load(p.count_type);
            DRAPELAB_CHECK_INPUT(n >= 0, file << ": " << element.name << " " << index
                                              << ": negative list length " << n);
            for (long long k = 0; k < static_cast<long long>(n); ++k)
              p.values.push_back(load(p.type));
            p.offsets.push_back(p.values.size());
          } else {
            p.values.push_back(load(p.type));
          }
        }
      }
    }
    size_t trailing = 0;
    for (size_t k = position; k < data.size(); ++k) {
      if (!std::isspace(static_cast<unsigned char>(data[k]))) ++trailing;
    }
    DRAPELAB_CHECK_INPUT(trailing == 0,
                         file << ": binary PLY has " << data.size() - position
                              << " bytes after the last element declared in the header "
                                 "(wrong element counts?)");
  } else {
    for (auto& element : ply.elements) {
      for (auto& p : element.properties) {
        if (p.is_list) p.offsets.push_back(0);
      }
      for (size_t index = 0; index < element.count; ++index) {
        std::optional<std::string_view> line;
        std::vector<std::string_view> tokens;
        while ((line = next_line())) {
          tokens = Tokens(*line);
          if (!tokens.empty()) break;
        }
        DRAPELAB_CHECK_INPUT(line.has_value(), file << ": PLY ends after " << index << " of the "
                                                    << element.count << " " << element.name
                                                    << " elements declared on line "
                                                    << element.header_line);
        element.lines.push_back(line_number);
        const std::string where = file + ": line " + std::to_string(line_number) + ": ";
        size_t t = 0;
        auto take = [&](const PlyProperty& p) {
          DRAPELAB_CHECK_INPUT(t < tokens.size(), where << element.name << " " << index << " has "
                                                        << tokens.size()
                                                        << " values, too few for its properties");
          double value = 0;
          DRAPELAB_CHECK_INPUT(
              ParseDouble(tokens[t], &value),
              where << "'" << tokens[t] << "' is not a number (property '" << p.name << "')");
          ++t;
          // A float property holds a float: the same value a binary file would give.
          if (!p.is_list && p.type == PlyType::kFloat32) value = static_cast<float>(value);
          return value;
        };
        for (auto& p : element.properties) {
          if (p.is_list) {
            const double n = take(p);
            DRAPELAB_CHECK_INPUT(
                n >= 0 && n == std::floor(n) && n <= 1e6,
                where << "bad list length '" << n << "' (property '" << p.name << "')");
            for (int k = 0; k < static_cast<int>(n); ++k) p.values.push_back(take(p));
            p.offsets.push_back(p.values.size());
          } else {
            p.values.push_back(take(p));
          }
        }
        DRAPELAB_CHECK_INPUT(t == tokens.size(), where << element.name << " " << index << " has "
                                                       << tokens.size() << " values, expected "
                                                       << t);
      }
    }
    while (const auto line = next_line()) {
      DRAPELAB_CHECK_INPUT(Tokens(*line).empty(),
                           file << ": line " << line_number
                                << ": more data than the header declares (wrong element counts?)");
    }
  }
  return ply;
}

const std::set<std::string>& ReservedVertexProperties() {
  static const std::set<std::string> names = {"x",     "y", "z", "s",   "t",     "u_m", "v_m",
                                              "valid", "i", "j", "red", "green", "blue"};
  return names;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

const Eigen::VectorXd* MeshAttributes::FindVertexScalar(const std::string& name) const {
  for (const auto& [n, values] : vertex_scalars) {
    if (n == name) return &values;
  }
  return nullptr;
}

const Eigen::VectorXd* MeshAttributes::FindFaceScalar(const std::string& name) const {
  for (const auto& [n, values] : face_scalars) {
    if (n == name) return &values;
  }
  return nullptr;
}

void WritePly(const std::filesystem::path& path, const ClothMesh& mesh,
              const MeshAttributes& attributes, const MeshWriteOptions& options) {
  const std::string file = path.string();
  CheckMeshShapes(mesh, path);
  const int n = mesh.num_vertices();
  const int m = mesh.num_triangles();
  DRAPELAB_CHECK_INPUT(attributes.vertex_colors.rows() == 0 || attributes.vertex_colors.rows() == n,
                       file << ": " << attributes.vertex_colors.rows() << " vertex colours for "
                            << n << " vertices");
  DRAPELAB_CHECK_INPUT(
      attributes.face_colors.rows() == 0 || attributes.face_colors.rows() == m,
      file << ": " << attributes.face_colors.rows() << " face colours for " << m << " triangles");
  std::set<std::string> vertex_names = ReservedVertexProperties();
  for (const auto& [name, values] : attributes.vertex_scalars) {
    DRAPELAB_CHECK_INPUT(IsPlyIdentifier(name),
                         file << ": vertex property name '" << name << "' is not [A-Za-z0-9_]+");
    DRAPELAB_CHECK_INPUT(vertex_names.insert(name).second,
                         file << ": vertex property '" << name << "' is reserved or repeated");
    DRAPELAB_CHECK_INPUT(values.size() == n, file << ": vertex property '" << name << "' has "
                                                  << values.size() << " values for " << n
                                                  << " vertices");
  }
  std::set<std::string> face_names = {"vertex_indices", "red", "green", "blue"};
  for (const auto& [name, values] : attributes.face_scalars) {
    DRAPELAB_CHECK_INPUT(IsPlyIdentifier(name),
                         file << ": face property name '" << name << "' is not [A-Za-z0-9_]+");
    DRAPELAB_CHECK_INPUT(face_names.insert(name).second,
                         file << ": face property '" << name << "' is reserved or repeated");
    DRAPELAB_CHECK_INPUT(values.size() == m, file << ": face property '" << name << "' has "
                                                  << values.size() << " values for " << m
                                                  << " triangles");
  }
  const TextureMap texture = TextureMap::Make(mesh, options.normalize_texture_coordinates);
  const std::vector<int> faces = FacesToWrite(mesh, options);
  const bool binary = options.ply_format == PlyFormat::kBinaryLittleEndian;
  const bool vertex_colors = attributes.vertex_colors.rows() > 0;
  const bool face_colors = attributes.face_colors.rows() > 0;

  std::string out;
  out += "ply\n";
  out += binary ? "format binary_little_endian 1.0\n" : "format ascii 1.0\n";
  out += "comment drapelab mesh: x y z position (m); s t texture coordinates";
  out += texture.normalized ? " (uv normalized to [0,1] over its bounding box)\n" : " (= uv, m)\n";
  out += "comment u_m v_m rest coordinates (m); i j grid index (-1: not an intersection)\n";
  out += "comment valid = 0: position unknown, written as 0 0 0 (a placeholder)\n";
  out += "element vertex " + std::to_string(n) + "\n";
  for (const char* p : {"double x", "double y", "double z", "float s", "float t", "double u_m",
                        "double v_m", "uchar valid", "int i", "int j"}) {
    out += std::string("property ") + p + "\n";
  }
  if (vertex_colors) out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  for (const auto& [name, values] : attributes.vertex_scalars)
    out += "property float " + name + "\n";
  out += "element face " + std::to_string(faces.size()) + "\n";
  out += "property list uchar int vertex_indices\n";
  if (face_colors) out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  for (const auto& [name, values] : attributes.face_scalars) out += "property float " + name + "\n";
  out += "end_header\n";

  for (int k = 0; k < n; ++k) {
    const bool valid = mesh.valid(k) != 0;
    const Vector3d xyz = valid ? Vector3d(mesh.xyz.row(k).transpose()) : Vector3d::Zero();
    const Vector2d st = texture.ToTexture(mesh.uv.row(k).transpose());
    if (binary) {
      for (int a = 0; a < 3; ++a) AppendLittleEndian(&out, xyz[a]);
      AppendLittleEndian(&out, static_cast<float>(st.x()));
      AppendLittleEndian(&out, static_cast<float>(st.y()));
      AppendLittleEndian(&out, mesh.uv(k, 0));
      AppendLittleEndian(&out, mesh.uv(k, 1));
      AppendLittleEndian(&out, static_cast<uint8_t>(valid ? 1 : 0));
      AppendLittleEndian(&out, static_cast<int32_t>(mesh.ij(k, 0)));
      AppendLittleEndian(&out, static_cast<int32_t>(mesh.ij(k, 1)));
      if (vertex_colors) {
        for (int c = 0; c < 3; ++c) AppendLittleEndian(&out, attributes.vertex_colors(k, c));
      }
      for (const auto& [name, values] : attributes.vertex_scalars) {
        AppendLittleEndian(&out, static_cast<float>(values[k]));
      }
    } else {
      out += FormatDouble(xyz.x()) + " " + FormatDouble(xyz.y()) + " " + FormatDouble(xyz.z()) +
             " " + FormatFloat(static_cast<float>(st.x())) + " " +
             FormatFloat(static_cast<float>(st.y())) + " " + FormatDouble(mesh.uv(k, 0)) + " " +
             FormatDouble(mesh.uv(k, 1)) + " " + (valid ? "1" : "0") + " " +
             std::to_string(mesh.ij(k, 0)) + " " + std::to_string(mesh.ij(k, 1));
      if (vertex_colors) {
        for (int c = 0; c < 3; ++c) {
          out += ' ';
          out += std::to_string(attributes.vertex_colors(k, c));
        }
      }
      for (const auto& [name, values] : attributes.vertex_scalars) {
        out += ' ';
        out += FormatFloat(static_cast<float>(values[k]));
      }
      out += "\n";
    }
  }
  for (int t : faces) {
    if (binary) {
      AppendLittleEndian(&out, static_cast<uint8_t>(3));
      for (int c = 0; c < 3; ++c)
        AppendLittleEndian(&out, static_cast<int32_t>(mesh.triangles(t, c)));
      if (face_colors) {
        for (int c = 0; c < 3; ++c) AppendLittleEndian(&out, attributes.face_colors(t, c));
      }
      for (const auto& [name, values] : attributes.face_scalars) {
        AppendLittleEndian(&out, static_cast<float>(values[t]));
      }
    } else {
      out += "3 " + std::to_string(mesh.triangles(t, 0)) + " " +
             std::to_string(mesh.triangles(t, 1)) + " " + std::to_string(mesh.triangles(t, 2));
      if (face_colors) {
        for (int c = 0; c < 3; ++c) {
          out += ' ';
          out += std::to_string(attributes.face_colors(t, c));
        }
      }
      for (const auto& [name, values] : attributes.face_scalars) {
        out += ' ';
        out += FormatFloat(static_cast<float>(values[t]));
      }
      out += "\n";
    }
  }
  WriteFileAtomically(path, out);
}

ClothMesh ReadPly(const std::filesystem::path& path, MeshAttributes* attributes) {
  const std::string file = path.string();
  const std::string data = ReadWholeFile(path, "PLY file");
  const PlyFile ply = ParsePly(path, data);

  const PlyElement* vertex = ply.Find("vertex");
  DRAPELAB_CHECK_INPUT(vertex != nullptr, file << ": PLY has no 'vertex' element");
  const size_t n = vertex->count;
  DRAPELAB_CHECK_INPUT(n <= static_cast<size_t>(std::numeric_limits<int>::max()),
                       file << ": too many vertices (" << n << ")");
  auto scalar = [&](const PlyElement& element, const char* name) -> const PlyProperty* {
    const PlyProperty* p = element.Find(name);
    DRAPELAB_CHECK_INPUT(p == nullptr || !p->is_list, file << ": PLY " << element.name
                                                           << " property '" << name
                                                           << "' is a list, expected a scalar");
    return p;
  };
  const PlyProperty* x = scalar(*vertex, "x");
  const PlyProperty* y = scalar(*vertex, "y");
  const PlyProperty* z = scalar(*vertex, "z");
  DRAPELAB_CHECK_INPUT(x && y && z, file << ": PLY vertex element lacks x, y or z");
  const PlyProperty* u = nullptr;
  const PlyProperty* v = nullptr;
  for (const auto& [un, vn] : {std::pair{"u_m", "v_m"}, std::pair{"s", "t"}, std::pair{"u", "v"},
                               std::pair{"texture_u", "texture_v"}}) {
    u = scalar(*vertex, un);
    v = scalar(*vertex, vn);
    if (u && v) break;
  }
  DRAPELAB_CHECK_INPUT(u && v, file << ": PLY vertices have no rest/texture coordinates (u_m,v_m "
                                       "or s,t); a drapelab mesh needs the rest (u,v)");
  const PlyProperty* valid = scalar(*vertex, "valid");
  const PlyProperty* pi = scalar(*vertex, "i");
  const PlyProperty* pj = scalar(*vertex, "j");

  ClothMesh mesh;
  const int nv = static_cast<int>(n);
  mesh.uv.resize(nv, 2);
  mesh.xyz.resize(nv, 3);
  mesh.valid.resize(nv);
  mesh.ij.setConstant(nv, 2, -1);
  for (int k = 0; k < nv; ++k) {
    mesh.uv.row(k) << u->values[k], v->values[k];
    mesh.valid(k) = (valid == nullptr || valid->values[k] != 0) ? 1 : 0;
    if (mesh.valid(k)) {
      mesh.xyz.row(k) << x->values[k], y->values[k], z->values[k];
      DRAPELAB_CHECK_INPUT(mesh.xyz.row(k).allFinite(),
                           file << ": " << vertex->Where(k) << ": vertex " << k
                                << " has non-finite coordinates (" << mesh.xyz(k, 0) << ", "
                                << mesh.xyz(k, 1) << ", " << mesh.xyz(k, 2) << ")");
    } else {
      mesh.xyz.row(k).setConstant(kNaN);
    }
    DRAPELAB_CHECK_INPUT(mesh.uv.row(k).allFinite(), file << ": " << vertex->Where(k) << ": vertex "
                                                          << k << " has non-finite (u,v)");
    if (pi && pj) {
      for (const auto& [col, p] : {std::pair{0, pi}, std::pair{1, pj}}) {
        const double value = p->values[k];
        DRAPELAB_CHECK_INPUT(value == std::floor(value) && std::abs(value) < 1e9,
                             file << ": " << vertex->Where(k) << ": vertex " << k
                                  << " has a non-integer grid index " << value);
        mesh.ij(k, col) = static_cast<int32_t>(value);
      }
    }
  }

  // Faces: triangles; polygons are split into fans, their attributes repeated per triangle.
  std::vector<int> source_face;  // for each triangle, the PLY face it came from
  std::vector<std::array<int, 3>> triangles;
  const PlyElement* face = ply.Find("face");
  if (face != nullptr) {
    const PlyProperty* indices = face->Find("vertex_indices");
    if (indices == nullptr) indices = face->Find("vertex_index");
    DRAPELAB_CHECK_INPUT(indices && indices->is_list,
                         file << ": PLY face element has no 'vertex_indices' list");
    for (size_t f = 0; f < face->count; ++f) {
      const size_t begin = indices->offsets[f], end = indices->offsets[f + 1];
      DRAPELAB_CHECK_INPUT(end - begin >= 3, file << ": " << face->Where(f) << ": face " << f
                                                  << " has " << end - begin
                                                  << " vertices, expected at least 3");
      for (size_t c = begin; c < end; ++c) {
        const double index = indices->values[c];
        DRAPELAB_CHECK_INPUT(
            index >= 0 && index < static_cast<double>(n) && index == std::floor(index),
            file << ": " << face->Where(f) << ": face " << f << " refers to vertex " << index
                 << ", but the file has " << n << " vertices");
      }
      for (size_t c = begin + 1; c + 1 < end; ++c) {
        triangles.push_back({static_cast<int>(indices->values[begin]),
                             static_cast<int>(indices->values[c]),
                             static_cast<int>(indices->values[c + 1])});
        source_face.push_back(static_cast<int>(f));
      }
    }
  }
  mesh.triangles.resize(static_cast<Eigen::Index>(triangles.size()), 3);
  for (size_t t = 0; t < triangles.size(); ++t) {
    mesh.triangles.row(static_cast<Eigen::Index>(t)) << triangles[t][0], triangles[t][1],
        triangles[t][2];
  }

  if (attributes != nullptr) {
    *attributes = MeshAttributes{};
    auto colors = [&](const PlyElement& element, const std::vector<int>* rows, MatrixX3u8* out) {
      const PlyProperty* rgb[3] = {scalar(element, "red"), scalar(element, "green"),
                                   scalar(element, "blue")};
      if (!(rgb[0] && rgb[1] && rgb[2])) return;
      const size_t count = rows ? rows->size() : element.count;
      out->resize(static_cast<Eigen::Index>(count), 3);
      for (size_t r = 0; r < count; ++r) {
        const size_t source = rows ? static_cast<size_t>((*rows)[r]) : r;
        for (int c = 0; c < 3; ++c) {
          const double value = rgb[c]->values[source];
          DRAPELAB_CHECK_INPUT(value >= 0 && value <= 255, file << ": " << element.Where(source)
                                                                << ": colour value " << value
                                                                << " is outside 0..255");
          (*out)(static_cast<Eigen::Index>(r), c) = static_cast<uint8_t>(std::lround(value));
        }
      }
    };
    colors(*vertex, nullptr, &attributes->vertex_colors);
    const std::set<std::string> known_vertex = {"x",   "y",     "z",     "s",     "t",
                                                "u_m", "v_m",   "valid", "i",     "j",
                                                "red", "green", "blue",  u->name, v->name};
    for (const auto& p : vertex->properties) {
      if (p.is_list || known_vertex.count(p.name)) continue;
      attributes->vertex_scalars.emplace_back(
          p.name, Eigen::Map<const Eigen::VectorXd>(p.values.data(), nv));
    }
    if (face != nullptr) {
      colors(*face, &source_face, &attributes->face_colors);
      for (const auto& p : face->properties) {
        if (p.is_list || p.name == "red" || p.name == "green" || p.name == "blue") continue;
        Eigen::VectorXd values(static_cast<Eigen::Index>(source_face.size()));
        for (size_t t = 0; t < source_face.size(); ++t) values[t] = p.values[source_face[t]];
        attributes->face_scalars.emplace_back(p.name, std::move(values));
      }
    }
  }
  mesh.Validate(file);
  return mesh;
}

// ---------------------------------------------------------------------------------------------
// OBJ.

void WriteObj(const std::filesystem::path& path, const ClothMesh& mesh,
              const MeshWriteOptions& options) {
  CheckMeshShapes(mesh, path);
  const int n = mesh.num_vertices();
  const TextureMap texture = TextureMap::Make(mesh, options.normalize_texture_coordinates);
  std::string out = "# drapelab mesh: " + std::to_string(n) + " vertices, " +
                    std::to_string(mesh.num_triangles()) +
                    " triangles; v in metres; vt = rest (u,v)";
  out += texture.normalized ? " normalized to [0,1] over uv_bounds_m\n" : " in metres\n";
  if (texture.normalized) {
    const Vector2d max_m = texture.max_m();
    out += "# drapelab uv_bounds_m " + FormatDouble(texture.min_m.x()) + " " +
           FormatDouble(texture.min_m.y()) + " " + FormatDouble(max_m.x()) + " " +
           FormatDouble(max_m.y()) + "\n";
  }
  std::vector<int> invalid;
  for (int k = 0; k < n; ++k) {
    if (!mesh.valid(k)) invalid.push_back(k);
  }
  if (!invalid.empty()) {
    out += "# invalid vertices (position unknown, written as 0 0 0), 0-based:\n";
    for (size_t k = 0; k < invalid.size(); k += 16) {
      out += "# drapelab invalid";
      for (size_t l = k; l < std::min(invalid.size(), k + 16); ++l) {
        out += ' ';
        out += std::to_string(invalid[l]);
      }
      out += "\n";
    }
  }
  for (int k = 0; k < n; ++k) {
    const bool valid = mesh.valid(k) != 0;
    out += "v " + FormatDouble(valid ? mesh.xyz(k, 0) : 0.0) + " " +
           FormatDouble(valid ? mesh.xyz(k, 1) : 0.0) + " " +
           FormatDouble(valid ? mesh.xyz(k, 2) : 0.0) + "\n";
  }
  for (int k = 0; k < n; ++k) {
    const Vector2d st = texture.ToTexture(mesh.uv.row(k).transpose());
    out += "vt " + FormatDouble(st.x()) + " " + FormatDouble(st.y()) + "\n";
  }
  for (int t : FacesToWrite(mesh, options)) {
    out += "f";
    for (int c = 0; c < 3; ++c) {
      const std::string index = std::to_string(mesh.triangles(t, c) + 1);
      out += " " + index + "/" + index;
    }
    out += "\n";
  }
  WriteFileAtomically(path, out);
}

ClothMesh ReadObj(const std::filesystem::path& path) {
  const std::string file = path.string();
  const std::string data = ReadWholeFile(path, "OBJ file");
  const auto lines = SplitLines(data);

  std::vector<Vector3d> positions;
  std::vector<int> position_lines;
  std::vector<Vector2d> texcoords;
  struct Corner {
    long long v, vt;  // 0-based; vt = -1 when absent
  };
  struct Face {
    std::vector<Corner> corners;
    int line;
  };
  std::vector<Face> faces;
  std::set<long long> invalid;
  std::optional<std::array<double, 4>> bounds;

  for (size_t l = 0; l < lines.size(); ++l) {
    const int line_number = static_cast<int>(l) + 1;
    const std::string where = file + ": line " + std::to_string(line_number) + ": ";
    const auto tokens = Tokens(lines[l]);
    if (tokens.empty()) continue;
    if (tokens[0] == "#") {
      if (tokens.size() >= 2 && tokens[1] == "drapelab" && tokens.size() >= 3) {
        if (tokens[2] == "uv_bounds_m") {
          std::array<double, 4> b{};
          DRAPELAB_CHECK_INPUT(tokens.size() == 7, where << "bad uv_bounds_m comment");
          for (int k = 0; k < 4; ++k) {
            DRAPELAB_CHECK_INPUT(ParseDouble(tokens[3 + k], &b[k]) && std::isfinite(b[k]),
                                 where << "bad uv_bounds_m value '" << tokens[3 + k] << "'");
          }
          bounds = b;
        } else if (tokens[2] == "invalid") {
          for (size_t k = 3; k < tokens.size(); ++k) {
            long long index = 0;
            DRAPELAB_CHECK_INPUT(ParseInt(tokens[k], &index) && index >= 0,
                                 where << "bad invalid-vertex index '" << tokens[k] << "'");
            invalid.insert(index);
          }
        }
      }
      continue;
    }
    if (tokens[0] == "v") {
      DRAPELAB_CHECK_INPUT(tokens.size() >= 4 && tokens.size() <= 7,
                           where << "'v' needs 3 coordinates, got " << tokens.size() - 1);
      Vector3d p;
      for (int a = 0; a < 3; ++a) {
        DRAPELAB_CHECK_INPUT(ParseDouble(tokens[1 + a], &p[a]),
                             where << "'" << tokens[1 + a] << "' is not a number");
      }
      positions.push_back(p);
      position_lines.push_back(line_number);
    } else if (tokens[0] == "vt") {
      DRAPELAB_CHECK_INPUT(tokens.size() >= 3 && tokens.size() <= 4,
                           where << "'vt' needs 2 texture coordinates, got " << tokens.size() - 1);
      Vector2d st;
      for (int a = 0; a < 2; ++a) {
        DRAPELAB_CHECK_INPUT(ParseDouble(tokens[1 + a], &st[a]) && std::isfinite(st[a]),
                             where << "'" << tokens[1 + a] << "' is not a finite number");
      }
      texcoords.push_back(st);
    } else if (tokens[0] == "f") {
      DRAPELAB_CHECK_INPUT(tokens.size() >= 4,
                           where << "a face needs at least 3 vertices, got " << tokens.size() - 1);
      Face face;
      face.line = line_number;
      for (size_t k = 1; k < tokens.size(); ++k) {
        const std::string_view ref = tokens[k];
        const size_t slash = ref.find('/');
        const std::string_view v_text = ref.substr(0, slash);
        std::string_view vt_text;
        if (slash != std::string_view::npos) {
          const size_t slash2 = ref.find('/', slash + 1);
          vt_text = ref.substr(slash + 1, slash2 == std::string_view::npos ? std::string_view::npos
                                                                           : slash2 - slash - 1);
        }
        long long vi = 0, ti = 0;
        DRAPELAB_CHECK_INPUT(ParseInt(v_text, &vi) && vi != 0,
                             where << "bad face vertex reference '" << ref << "'");
        // Negative references count back from the latest definition.
        vi = vi > 0 ? vi - 1 : static_cast<long long>(positions.size()) + vi;
        long long vti = -1;
        if (!vt_text.empty()) {
          DRAPELAB_CHECK_INPUT(ParseInt(vt_text, &ti) && ti != 0,
                               where << "bad face texture reference '" << ref << "'");
          vti = ti > 0 ? ti - 1 : static_cast<long long>(texcoords.size()) + ti;
          DRAPELAB_CHECK_INPUT(
              vti >= 0, where << "texture reference '" << ref << "' points before the first vt");
        }
        DRAPELAB_CHECK_INPUT(vi >= 0,
                             where << "vertex reference '" << ref << "' points before the first v");
        face.corners.push_back({vi, vti});
      }
      faces.push_back(std::move(face));
    }
    // vn, g, o, s, usemtl, mtllib, l, p, ...: not part of a drapelab mesh.
  }

  const long long n = static_cast<long long>(positions.size());
  DRAPELAB_CHECK_INPUT(n > 0, file << ": OBJ has no vertices ('v' lines)");
  DRAPELAB_CHECK_INPUT(!texcoords.empty(),
                       file << ": OBJ has no texture coordinates ('vt' lines); a drapelab mesh "
                               "needs the rest (u,v) of every vertex");
  std::vector<long long> vt_of_vertex(positions.size(), -1);
  std::vector<int> vt_line(positions.size(), 0);
  ClothMesh mesh;
  std::vector<std::array<int, 3>> triangles;
  for (const Face& face : faces) {
    const std::string where = file + ": line " + std::to_string(face.line) + ": ";
    for (const Corner& c : face.corners) {
      DRAPELAB_CHECK_INPUT(c.v < n, where << "face refers to vertex " << c.v + 1
                                          << ", but the file has " << n << " vertices");
      long long vt = c.vt;
      // Faces without texture references use the vt of the same index (one vt per v).
      if (vt < 0 && static_cast<long long>(texcoords.size()) == n) vt = c.v;
      DRAPELAB_CHECK_INPUT(vt >= 0,
                           where << "face vertex " << c.v + 1 << " has no texture coordinate");
      DRAPELAB_CHECK_INPUT(vt < static_cast<long long>(texcoords.size()),
                           where << "face refers to texture coordinate " << vt + 1
                                 << ", but the file has " << texcoords.size());
      long long& assigned = vt_of_vertex[static_cast<size_t>(c.v)];
      DRAPELAB_CHECK_INPUT(assigned < 0 || assigned == vt ||
                               texcoords[assigned] == texcoords[static_cast<size_t>(vt)],
                           where << "vertex " << c.v + 1 << " has two different texture "
                                 << "coordinates (a UV seam, also on line "
                                 << vt_line[static_cast<size_t>(c.v)]
                                 << "); drapelab meshes need one (u,v) per vertex");
      if (assigned < 0) {
        assigned = vt;
        vt_line[static_cast<size_t>(c.v)] = face.line;
      }
    }
    for (size_t k = 1; k + 1 < face.corners.size(); ++k) {
      triangles.push_back({static_cast<int>(face.corners[0].v), static_cast<int>(face.corners[k].v),
                           static_cast<int>(face.corners[k + 1].v)});
    }
  }
  for (long long k : invalid) {
    DRAPELAB_CHECK_INPUT(k < n, file << ": invalid-vertex comment names vertex " << k
                                     << ", but the file has " << n << " vertices");
  }

  const int nv = static_cast<int>(n);
  mesh.uv.resize(nv, 2);
  mesh.xyz.resize(nv, 3);
  mesh.valid.resize(nv);
  mesh.ij.setConstant(nv, 2, -1);
  Vector2d min_m = Vector2d::Zero(), scale_m = Vector2d::Ones();  // metres per texture unit
  if (bounds) {
    min_m << (*bounds)[0], (*bounds)[1];
    for (int a = 0; a < 2; ++a) {
      const double range = (*bounds)[2 + a] - (*bounds)[a];
      scale_m[a] = range > 0 ? range : 1.0;
    }
  }
  for (int k = 0; k < nv; ++k) {
    long long vt = vt_of_vertex[k];
    if (vt < 0 && static_cast<long long>(texcoords.size()) == n) vt = k;  // unused vertex
    DRAPELAB_CHECK_INPUT(vt >= 0, file << ": line " << position_lines[k] << ": vertex " << k + 1
                                       << " is in no face and has no texture coordinate");
    mesh.uv.row(k) = (min_m + texcoords[static_cast<size_t>(vt)].cwiseProduct(scale_m)).transpose();
    mesh.valid(k) = invalid.count(k) ? 0 : 1;
    if (mesh.valid(k)) {
      mesh.xyz.row(k) = positions[k].transpose();
      DRAPELAB_CHECK_INPUT(positions[k].allFinite(),
                           file << ": line " << position_lines[k] << ": vertex " << k + 1
                                << " has non-finite coordinates (" << positions[k].x() << ", "
                                << positions[k].y() << ", " << positions[k].z() << ")");
    } else {
      mesh.xyz.row(k).setConstant(kNaN);
    }
  }
  mesh.triangles.resize(static_cast<Eigen::Index>(triangles.size()), 3);
  for (size_t t = 0; t < triangles.size(); ++t) {
    mesh.triangles.row(static_cast<Eigen::Index>(t)) << triangles[t][0], triangles[t][1],
        triangles[t][2];
  }
  mesh.Validate(file);
  return mesh;
}

// ---------------------------------------------------------------------------------------------
// CSV.

namespace {

constexpr std::string_view kCornersHeader = "i,j,u_m,v_m,px,py,x_m,y_m,z_m";
constexpr std::string_view kVerticesHeader = "u_m,v_m,x_m,y_m,z_m";

// Splits a CSV row into trimmed fields (no quoting: every field is a number).
std::vector<std::string_view> CsvFields(std::string_view line) {
  std::vector<std::string_view> fields;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    fields.push_back(Trim(line.substr(
        start, comma == std::string_view::npos ? std::string_view::npos : comma - start)));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return fields;
}

// Reads a CSV file with the given header: returns the data rows' fields and line numbers.
std::vector<std::pair<int, std::vector<std::string_view>>> ReadCsv(
    const std::filesystem::path& path, const std::string& data, std::string_view header) {
  const std::string file = path.string();
  const auto lines = SplitLines(data);
  size_t first = 0;
  while (first < lines.size() && Trim(lines[first]).empty()) ++first;
  DRAPELAB_CHECK_INPUT(first < lines.size(),
                       file << ": empty CSV file (expected header '" << header << "')");
  std::string got;
  for (const auto& f : CsvFields(lines[first])) {
    if (!got.empty()) got += ',';
    got += f;
  }
  // A UTF-8 byte-order mark (spreadsheet exports) is not part of the header.
  if (got.rfind("\xEF\xBB\xBF", 0) == 0) got.erase(0, 3);
  DRAPELAB_CHECK_INPUT(got == header, file << ": line " << first + 1 << ": header is '" << got
                                           << "', expected '" << header << "'");
  const size_t columns = CsvFields(header).size();
  std::vector<std::pair<int, std::vector<std::string_view>>> rows;
  for (size_t l = first + 1; l < lines.size(); ++l) {
    if (Trim(lines[l]).empty()) continue;
    auto fields = CsvFields(lines[l]);
    DRAPELAB_CHECK_INPUT(fields.size() == columns, file << ": line " << l + 1 << ": "
                                                        << fields.size() << " fields, expected "
                                                        << columns << " (" << header << ")");
    rows.emplace_back(static_cast<int>(l) + 1, std::move(fields));
  }
  return rows;
}

double CsvNumber(const std::string& file, int line, std::string_view header, size_t column,
                 std::string_view field, bool allow_nan) {
  const auto names = CsvFields(header);
  double value = 0;
  DRAPELAB_CHECK_INPUT(ParseDouble(field, &value), file << ": line " << line << ": "
                                                        << names[column] << " = '" << field
                                                        << "' is not a number");
  DRAPELAB_CHECK_INPUT(
      std::isfinite(value) || (allow_nan && std::isnan(value)),
      file << ": line " << line << ": " << names[column] << " = '" << field << "' is not finite");
  return value;
}

}  // namespace

void WriteCornersCsv(const std::filesystem::path& path, const std::vector<CornerCsvRow>& rows) {
  std::string out = std::string(kCornersHeader) + "\n";
  for (size_t r = 0; r < rows.size(); ++r) {
    const CornerCsvRow& c = rows[r];
    DRAPELAB_CHECK_INPUT(c.uv_m.allFinite() && c.px.allFinite(),
                         path.string() << ": corner " << r << " (" << c.i << "," << c.j
                                       << ") has non-finite uv or pixel position");
    out += std::to_string(c.i) + "," + std::to_string(c.j) + "," + FormatDouble(c.uv_m.x()) + "," +
           FormatDouble(c.uv_m.y()) + "," + FormatDouble(c.px.x()) + "," + FormatDouble(c.px.y());
    for (int a = 0; a < 3; ++a) {
      out += ',';
      out += std::isfinite(c.xyz_m[a]) ? FormatDouble(c.xyz_m[a]) : std::string("nan");
    }
    out += "\n";
  }
  WriteFileAtomically(path, out);
}

std::vector<CornerCsvRow> ReadCornersCsv(const std::filesystem::path& path) {
  const std::string file = path.string();
  const std::string data = ReadWholeFile(path, "corners CSV");
  std::vector<CornerCsvRow> corners;
  for (const auto& [line, f] : ReadCsv(path, data, kCornersHeader)) {
    CornerCsvRow c;
    for (int a = 0; a < 2; ++a) {
      long long index = 0;
      DRAPELAB_CHECK_INPUT(ParseInt(f[a], &index) && std::abs(index) < 1'000'000'000,
                           file << ": line " << line << ": " << (a == 0 ? "i" : "j") << " = '"
                                << f[a] << "' is not an integer");
      (a == 0 ? c.i : c.j) = static_cast<int>(index);
    }
    for (int a = 0; a < 2; ++a)
      c.uv_m[a] = CsvNumber(file, line, kCornersHeader, 2 + a, f[2 + a], false);
    for (int a = 0; a < 2; ++a)
      c.px[a] = CsvNumber(file, line, kCornersHeader, 4 + a, f[4 + a], false);
    for (int a = 0; a < 3; ++a) {
      c.xyz_m[a] = CsvNumber(file, line, kCornersHeader, 6 + a, f[6 + a], true);
    }
    corners.push_back(c);
  }
  return corners;
}

void WriteVerticesCsv(const std::filesystem::path& path, const ClothMesh& mesh) {
  CheckMeshShapes(mesh, path);
  std::string out = std::string(kVerticesHeader) + "\n";
  for (int k = 0; k < mesh.num_vertices(); ++k) {
    out += FormatDouble(mesh.uv(k, 0)) + "," + FormatDouble(mesh.uv(k, 1));
    for (int a = 0; a < 3; ++a) {
      out += ',';
      out += mesh.valid(k) ? FormatDouble(mesh.xyz(k, a)) : std::string("nan");
    }
    out += "\n";
  }
  WriteFileAtomically(path, out);
}

ClothMesh ReadVerticesCsv(const std::filesystem::path& path) {
  const std::string file = path.string();
  const std::string data = ReadWholeFile(path, "vertices CSV");
  const auto rows = ReadCsv(path, data, kVerticesHeader);
  ClothMesh mesh;
  const int n = static_cast<int>(rows.size());
  mesh.uv.resize(n, 2);
  mesh.xyz.resize(n, 3);
  mesh.valid.resize(n);
  mesh.ij.setConstant(n, 2, -1);
  mesh.triangles.resize(0, 3);
  for (int k = 0; k < n; ++k) {
    const auto& [line, f] = rows[k];
    for (int a = 0; a < 2; ++a)
      mesh.uv(k, a) = CsvNumber(file, line, kVerticesHeader, a, f[a], false);
    for (int a = 0; a < 3; ++a) {
      mesh.xyz(k, a) = CsvNumber(file, line, kVerticesHeader, 2 + a, f[2 + a], true);
    }
    const int nans = static_cast<int>(mesh.xyz.row(k).array().isNaN().count());
    DRAPELAB_CHECK_INPUT(nans == 0 || nans == 3, file << ": line " << line
                                                      << ": some but not all of x_m, y_m, z_m "
                                                         "are nan");
    mesh.valid(k) = nans == 0 ? 1 : 0;
  }
  return mesh;
}

}  // namespace drapelab
