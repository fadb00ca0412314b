// HDF5 store (datasets/h5_store.h) on the HDF5 C API, with RAII handles for every hid_t.
// Layout and units of the files: datasets/SCHEMA.md.
#include "datasets/h5_store.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <utility>

#include <hdf5.h>
#include <opencv2/imgproc.hpp>

#include "core/atomic_file.h"
#include "core/error.h"

namespace drapelab::datasets {

namespace {

// ---------------------------------------------------------------------------------------------
// RAII handles. Each owns one hid_t and closes it with the matching H5*close function.

template <herr_t (*Close)(hid_t)>
class Handle {
 public:
  Handle() = default;
  explicit Handle(hid_t id) : id_(id) {}
  ~Handle() { Reset(); }
  Handle(Handle&& other) noexcept : id_(std::exchange(other.id_, H5I_INVALID_HID)) {}
  Handle& operator=(Handle&& other) noexcept {
    if (this != &other) {
      Reset();
      id_ = std::exchange(other.id_, H5I_INVALID_HID);
    }
    return *this;
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;

  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }
  /// Closes now; returns false when HDF5 reports an error on close (e.g. a failed flush).
  bool Reset() {
    bool ok = true;
    if (id_ >= 0) ok = Close(id_) >= 0;
    id_ = H5I_INVALID_HID;
    return ok;
  }

 private:
  hid_t id_ = H5I_INVALID_HID;
};

using FileHandle = Handle<H5Fclose>;
using GroupHandle = Handle<H5Gclose>;
using DatasetHandle = Handle<H5Dclose>;
using DataspaceHandle = Handle<H5Sclose>;
using DatatypeHandle = Handle<H5Tclose>;
using PropertyListHandle = Handle<H5Pclose>;
using AttributeHandle = Handle<H5Aclose>;
using ObjectHandle = Handle<H5Oclose>;  // a group or dataset opened by path

// HDF5 prints its error stack to stderr by default; drapelab turns errors into exceptions with
// messages instead. Done once, before the first HDF5 call made through this file.
// The library's own clean-up at exit is switched off: every file is closed by its H5File, and
// one whose close failed (a full disk) was left open inside the library, whose exit handler then
// crashed flushing it again (a segfault after the error message, exit 139). Its temporary file
// has been removed by then, and the process's memory goes with it.
void InitializeHdf5() {
  static const bool initialized = [] {
    H5dont_atexit();
    H5open();
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    return true;
  }();
  (void)initialized;
}

// The most specific message of HDF5's current error stack (the innermost entry), then clears it.
std::string Hdf5ErrorMessage() {
  std::string message;
  auto walk = [](unsigned n, const H5E_error2_t* err, void* data) -> herr_t {
    auto* out = static_cast<std::string*>(data);
    if (n == 0 && err != nullptr) {
      char minor[256] = {0};
      if (H5Eget_msg(err->min_num, nullptr, minor, sizeof(minor)) < 0) minor[0] = 0;
      std::string desc = err->desc ? err->desc : "";
      *out = minor;
      if (!desc.empty()) *out += (out->empty() ? "" : ": ") + desc;
    }
    return 0;
  };
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, walk, &message);
  H5Eclear2(H5E_DEFAULT);
  std::replace(message.begin(), message.end(), '\n', ' ');
  return message;
}

std::string WithReason(const std::string& what) {
  const std::string reason = Hdf5ErrorMessage();
  return reason.empty() ? what : what + " (HDF5: " + reason + ")";
}

// The whole path split into components: "/a/b" → {"a", "b"}.
std::vector<std::string> SplitPath(const std::string& path) {
  std::vector<std::string> parts;
  std::string part;
  for (char c : path) {
    if (c == '/') {
      if (!part.empty()) parts.push_back(std::move(part));
      part.clear();
    } else {
      part.push_back(c);
    }
  }
  if (!part.empty()) parts.push_back(std::move(part));
  return parts;
}

std::string NormalizePath(const std::string& path) {
  std::string out;
  for (const auto& part : SplitPath(path)) out += "/" + part;
  return out.empty() ? "/" : out;
}

// numpy-style dtype name of an HDF5 datatype.
std::string DtypeName(hid_t type) {
  const H5T_class_t type_class = H5Tget_class(type);
  const size_t size = H5Tget_size(type);
  switch (type_class) {
    case H5T_INTEGER: {
      const bool is_signed = H5Tget_sign(type) == H5T_SGN_2;
      return std::string(is_signed ? "int" : "uint") + std::to_string(8 * size);
    }
    case H5T_FLOAT:
      return "float" + std::to_string(8 * size);
    case H5T_STRING:
      return "string";
    case H5T_COMPOUND:
      return "compound";
    case H5T_ENUM:
      return "enum";
    case H5T_ARRAY:
      return "array";
    case H5T_VLEN:
      return "vlen";
    case H5T_REFERENCE:
      return "reference";
    case H5T_OPAQUE:
      return "opaque";
    case H5T_BITFIELD:
      return "bitfield";
    case H5T_TIME:
      return "time";
    default:
      return "unknown";
  }
}

bool IsNumeric(hid_t type) {
  const H5T_class_t c = H5Tget_class(type);
  return c == H5T_INTEGER || c == H5T_FLOAT;
}

std::vector<hsize_t> SpaceDims(hid_t space) {
  const int rank = H5Sget_simple_extent_ndims(space);
  std::vector<hsize_t> dims(std::max(rank, 0));
  if (rank > 0) H5Sget_simple_extent_dims(space, dims.data(), nullptr);
  return dims;
}

std::string ShapeText(const std::vector<hsize_t>& dims) {
  std::ostringstream s;
  s << "(";
  for (size_t k = 0; k < dims.size(); ++k) s << (k ? ", " : "") << dims[k];
  if (dims.size() == 1) s << ",";
  s << ")";
  return s.str();
}

DatatypeHandle Utf8StringType() {
  DatatypeHandle type(H5Tcopy(H5T_C_S1));
  H5Tset_size(type.get(), H5T_VARIABLE);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  return type;
}

// Reads every element of a string attribute (fixed- or variable-length, scalar or array).
std::vector<std::string> ReadStringAttribute(hid_t attr) {
  DatatypeHandle file_type(H5Aget_type(attr));
  DataspaceHandle space(H5Aget_space(attr));
  const hssize_t n = H5Sget_simple_extent_npoints(space.get());
  if (!file_type.valid() || !space.valid() || n < 0) return {};
  std::vector<std::string> values;
  if (H5Tis_variable_str(file_type.get()) > 0) {
    DatatypeHandle mem_type(H5Tcopy(H5T_C_S1));
    H5Tset_size(mem_type.get(), H5T_VARIABLE);
    H5Tset_cset(mem_type.get(), H5Tget_cset(file_type.get()));
    std::vector<char*> buffer(static_cast<size_t>(n), nullptr);
    if (n > 0 && H5Aread(attr, mem_type.get(), buffer.data()) < 0) {
      throw InputError(WithReason("cannot read string attribute"));
    }
    for (char* s : buffer) {
      values.emplace_back(s ? s : "");
      if (s) H5free_memory(s);
    }
  } else {
    const size_t size = H5Tget_size(file_type.get());
    DatatypeHandle mem_type(H5Tcopy(H5T_C_S1));
    H5Tset_size(mem_type.get(), size);
    H5Tset_cset(mem_type.get(), H5Tget_cset(file_type.get()));
    H5Tset_strpad(mem_type.get(), H5Tget_strpad(file_type.get()));
    std::vector<char> buffer(static_cast<size_t>(n) * size + 1, 0);
    if (n > 0 && H5Aread(attr, mem_type.get(), buffer.data()) < 0) {
      throw InputError(WithReason("cannot read string attribute"));
    }
    for (hssize_t k = 0; k < n; ++k) {
      std::string s(buffer.data() + k * size, size);
      s.erase(std::find(s.begin(), s.end(), '\0'), s.end());
      while (!s.empty() && s.back() == ' ') s.pop_back();
      values.push_back(std::move(s));
    }
  }
  return values;
}

std::vector<double> ReadNumericAttribute(hid_t attr) {
  DataspaceHandle space(H5Aget_space(attr));
  const hssize_t n = H5Sget_simple_extent_npoints(space.get());
  std::vector<double> values(std::max<hssize_t>(n, 0));
  if (n > 0 && H5Aread(attr, H5T_NATIVE_DOUBLE, values.data()) < 0) {
    throw InputError(WithReason("cannot read numeric attribute"));
  }
  return values;
}

std::string FormatNumber(double x) {
  std::ostringstream s;
  s.precision(10);
  s << x;
  return s.str();
}

// An attribute's value as one line of text, for `drapelab inspect`.
std::string AttributeText(hid_t attr) {
  DatatypeHandle type(H5Aget_type(attr));
  DataspaceHandle space(H5Aget_space(attr));
  const bool scalar = H5Sget_simple_extent_type(space.get()) == H5S_SCALAR;
  constexpr size_t kMaxShown = 8;
  auto join = [&](const auto& values, auto format) {
    if (scalar && values.size() == 1) return format(values[0]);
    std::string text = "[";
    for (size_t k = 0; k < values.size() && k < kMaxShown; ++k) {
      text += (k ? ", " : "") + format(values[k]);
    }
    if (values.size() > kMaxShown) text += ", ... (" + std::to_string(values.size()) + " values)";
    return text + "]";
  };
  try {
    if (H5Tget_class(type.get()) == H5T_STRING) {
      auto values = ReadStringAttribute(attr);
      for (auto& v : values) std::replace(v.begin(), v.end(), '\n', ' ');
      return join(values, [](const std::string& s) { return s; });
    }
    if (IsNumeric(type.get())) {
      return join(ReadNumericAttribute(attr), FormatNumber);
    }
  } catch (const InputError&) {
    return "<unreadable " + DtypeName(type.get()) + ">";
  }
  return "<" + DtypeName(type.get()) + " " + ShapeText(SpaceDims(space.get())) + ">";
}

struct AttributeCollector {
  std::vector<std::pair<std::string, std::string>> attributes;
  std::string units;
};

herr_t CollectAttribute(hid_t location, const char* name, const H5A_info_t*, void* data) {
  auto* out = static_cast<AttributeCollector*>(data);
  AttributeHandle attr(H5Aopen(location, name, H5P_DEFAULT));
  if (!attr.valid()) {
    H5Eclear2(H5E_DEFAULT);
    out->attributes.emplace_back(name, "<unreadable>");
    return 0;
  }
  std::string text = AttributeText(attr.get());
  if (std::strcmp(name, "units") == 0) {
    out->units = std::move(text);
  } else {
    out->attributes.emplace_back(name, std::move(text));
  }
  return 0;
}

template <typename T>
hid_t NativeType();
template <>
hid_t NativeType<double>() {
  return H5T_NATIVE_DOUBLE;
}
template <>
hid_t NativeType<float>() {
  return H5T_NATIVE_FLOAT;
}
template <>
hid_t NativeType<int32_t>() {
  return H5T_NATIVE_INT32;
}
template <>
hid_t NativeType<uint8_t>() {
  return H5T_NATIVE_UINT8;
}

// Little-endian file type for each stored element type (the same on every machine).
template <typename T>
hid_t FileType();
template <>
hid_t FileType<double>() {
  return H5T_IEEE_F64LE;
}
template <>
hid_t FileType<float>() {
  return H5T_IEEE_F32LE;
}
template <>
hid_t FileType<int32_t>() {
  return H5T_STD_I32LE;
}
template <>
hid_t FileType<uint8_t>() {
  return H5T_STD_U8LE;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

struct H5File::Impl {
  std::filesystem::path final_path;
  std::unique_ptr<AtomicOutput> output;  // set for created files until Commit()
  FileHandle file;
  bool writable = false;

  std::string Name() const { return final_path.string(); }

  // Throws InputError "<file>: <what> (HDF5: <reason>)".
  [[noreturn]] void Fail(const std::string& what) const {
    throw InputError(WithReason(Name() + ": " + what));
  }

  hid_t id() const {
    DRAPELAB_CHECK(file.valid(), final_path.string()
                                     << ": HDF5 file is not open (used after Commit()?)");
    return file.get();
  }

  void RequireWritable() const {
    DRAPELAB_CHECK(writable, Name() << ": file was opened read-only");
    (void)id();
  }

  bool LinkExists(const std::string& path) const {
    std::string prefix;
    for (const auto& part : SplitPath(path)) {
      prefix += "/" + part;
      const htri_t exists = H5Lexists(id(), prefix.c_str(), H5P_DEFAULT);
      if (exists <= 0) {
        H5Eclear2(H5E_DEFAULT);
        return false;
      }
    }
    return true;
  }

  ObjectHandle OpenObject(const std::string& path) const {
    const std::string normalized = NormalizePath(path);
    if (normalized != "/" && !LinkExists(normalized)) Fail("'" + normalized + "' not found");
    ObjectHandle object(H5Oopen(id(), normalized.c_str(), H5P_DEFAULT));
    if (!object.valid()) Fail("cannot open '" + normalized + "'");
    return object;
  }

  DatasetHandle OpenDataset(const std::string& path) const {
    const std::string normalized = NormalizePath(path);
    if (!LinkExists(normalized)) Fail("dataset '" + normalized + "' not found");
    DatasetHandle dataset(H5Dopen2(id(), normalized.c_str(), H5P_DEFAULT));
    if (!dataset.valid()) Fail("cannot open dataset '" + normalized + "'");
    CheckChunks(dataset.get(), normalized);
    return dataset;
  }

  // A chunked dataset's chunks must fit its fixed dimensions (HDF5 refuses to create any other):
  // a corrupt file with a chunk larger than the dataset made H5Dread write past its buffer (a
  // segfault inside libhdf5; one flipped bit in /capture/color's chunk rows, 85 → 8277).
  void CheckChunks(hid_t dataset, const std::string& path) const {
    PropertyListHandle dcpl(H5Dget_create_plist(dataset));
    if (!dcpl.valid()) Fail("cannot read the layout of dataset '" + path + "' (corrupt file?)");
    if (H5Pget_layout(dcpl.get()) != H5D_CHUNKED) return;
    DataspaceHandle space(H5Dget_space(dataset));
    const int rank = space.valid() ? H5Sget_simple_extent_ndims(space.get()) : -1;
    if (rank < 0 || rank > 32) Fail("dataset '" + path + "' has no valid shape (corrupt file?)");
    std::vector<hsize_t> dims(rank), max_dims(rank), chunk(rank);
    if (rank > 0) H5Sget_simple_extent_dims(space.get(), dims.data(), max_dims.data());
    if (H5Pget_chunk(dcpl.get(), rank, chunk.data()) != rank)
      Fail("dataset '" + path + "' has chunks of another rank than its shape (corrupt file?)");
    for (int k = 0; k < rank; ++k) {
      if (chunk[k] == 0 || (max_dims[k] != H5S_UNLIMITED && chunk[k] > max_dims[k]))
        Fail("dataset '" + path + "' has shape " + ShapeText(dims) + " but chunks " +
             ShapeText(chunk) + " (corrupt file?)");
    }
  }

  // Link-creation property list that creates missing parent groups.
  static PropertyListHandle IntermediateGroups() {
    PropertyListHandle lcpl(H5Pcreate(H5P_LINK_CREATE));
    H5Pset_create_intermediate_group(lcpl.get(), 1);
    return lcpl;
  }

  // Removes an existing dataset at `path` so it can be rewritten.
  void RemoveIfExists(const std::string& path) const {
    if (LinkExists(path) && H5Ldelete(id(), path.c_str(), H5P_DEFAULT) < 0) {
      Fail("cannot replace '" + path + "'");
    }
  }

  void WriteStringAttribute(hid_t object, const std::string& name, const std::string& value,
                            const std::string& object_path) const {
    if (H5Aexists(object, name.c_str()) > 0) H5Adelete(object, name.c_str());
    DatatypeHandle type = Utf8StringType();
    DataspaceHandle space(H5Screate(H5S_SCALAR));
    AttributeHandle attr(
        H5Acreate2(object, name.c_str(), type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT));
    const char* data = value.c_str();
    if (!attr.valid() || H5Awrite(attr.get(), type.get(), &data) < 0) {
      Fail("cannot write attribute '" + name + "' on '" + object_path + "'");
    }
  }

  void WriteNumericAttribute(hid_t object, const std::string& name, hid_t file_type, hid_t mem_type,
                             const void* data, hsize_t count, bool scalar,
                             const std::string& object_path) const {
    if (H5Aexists(object, name.c_str()) > 0) H5Adelete(object, name.c_str());
    DataspaceHandle space(scalar ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &count, nullptr));
    AttributeHandle attr(
        H5Acreate2(object, name.c_str(), file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT));
    if (!attr.valid() || (count > 0 && H5Awrite(attr.get(), mem_type, data) < 0)) {
      Fail("cannot write attribute '" + name + "' on '" + object_path + "'");
    }
  }

  // Creates a dataset of `dims` and writes `data` (row-major, element type T) to it.
  template <typename T>
  void WriteArray(const std::string& object_path, const std::vector<hsize_t>& dims, const T* data,
                  hid_t file_type, const std::string& units, bool compress) const {
    RequireWritable();
    const std::string path = NormalizePath(object_path);
    DRAPELAB_CHECK(path != "/", Name() << ": cannot write a dataset at the root path");
    RemoveIfExists(path);
    DataspaceHandle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr));
    PropertyListHandle dcpl(H5Pcreate(H5P_DATASET_CREATE));
    hsize_t total = 1;
    for (hsize_t d : dims) total *= d;
    if (compress && total > 0) {
      // Chunks of whole rows (all columns and channels), about 256 KiB each.
      std::vector<hsize_t> chunk = dims;
      const hsize_t row_bytes = std::max<hsize_t>(1, total / dims[0] * sizeof(T));
      chunk[0] = std::clamp<hsize_t>((256u << 10) / row_bytes, 1, dims[0]);
      H5Pset_chunk(dcpl.get(), static_cast<int>(chunk.size()), chunk.data());
      H5Pset_shuffle(dcpl.get());
      H5Pset_deflate(dcpl.get(), 4);
    }
    PropertyListHandle lcpl = IntermediateGroups();
    DatasetHandle dataset(H5Dcreate2(id(), path.c_str(), file_type, space.get(), lcpl.get(),
                                     dcpl.get(), H5P_DEFAULT));
    if (!dataset.valid()) Fail("cannot create dataset '" + path + "'");
    if (total > 0 &&
        H5Dwrite(dataset.get(), NativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0) {
      Fail("cannot write dataset '" + path + "'");
    }
    WriteStringAttribute(dataset.get(), "units", units, path);
  }

  // Reads a 1-D or 2-D numeric dataset as doubles (row-major) with its dimensions.
  std::vector<double> ReadNumeric(const std::string& object_path, int expected_cols, hsize_t* rows,
                                  hsize_t* cols) const {
    const std::string path = NormalizePath(object_path);
    DatasetHandle dataset = OpenDataset(path);
    DatatypeHandle type(H5Dget_type(dataset.get()));
    DataspaceHandle space(H5Dget_space(dataset.get()));
    if (!type.valid() || !space.valid()) Fail("cannot read dataset '" + path + "'");
    if (!IsNumeric(type.get())) {
      Fail("dataset '" + path + "' has dtype " + DtypeName(type.get()) +
           ", expected a number type (integer or float)");
    }
    const std::vector<hsize_t> dims = SpaceDims(space.get());
    if (dims.size() != 1 && dims.size() != 2) {
      Fail("dataset '" + path + "' has shape " + ShapeText(dims) + ", expected 1-D or 2-D");
    }
    *rows = dims[0];
    *cols = dims.size() == 2 ? dims[1] : 1;
    if (expected_cols >= 0 && *cols != static_cast<hsize_t>(expected_cols)) {
      Fail("dataset '" + path + "' has shape " + ShapeText(dims) + ", expected " +
           std::to_string(expected_cols) + " columns");
    }
    std::vector<double> values(*rows * *cols);
    if (!values.empty() && H5Dread(dataset.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT,
                                   values.data()) < 0) {
      Fail("cannot read dataset '" + path + "' (corrupt or truncated file?)");
    }
    return values;
  }

  // ReadNumeric, converted to an integer type; every value must be an integer in range.
  template <typename Int>
  Eigen::Matrix<Int, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> ReadInteger(
      const std::string& object_path, int expected_cols) const {
    hsize_t rows = 0, cols = 0;
    const std::vector<double> values = ReadNumeric(object_path, expected_cols, &rows, &cols);
    Eigen::Matrix<Int, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> out(rows, cols);
    for (size_t k = 0; k < values.size(); ++k) {
      const double v = values[k];
      if (!(v == std::floor(v) && v >= std::numeric_limits<Int>::min() &&
            v <= std::numeric_limits<Int>::max())) {
        Fail("dataset '" + NormalizePath(object_path) + "' element " + std::to_string(k) + " = " +
             FormatNumber(v) + " is not an integer in the range of " +
             (sizeof(Int) == 1 ? "uint8" : "int32"));
      }
      out.data()[k] = static_cast<Int>(v);
    }
    return out;
  }

  AttributeHandle OpenAttribute(const std::string& object_path, const std::string& name) const {
    ObjectHandle object = OpenObject(object_path);
    if (H5Aexists(object.get(), name.c_str()) <= 0) {
      H5Eclear2(H5E_DEFAULT);
      Fail("attribute '" + name + "' not found on '" + NormalizePath(object_path) + "'");
    }
    AttributeHandle attr(H5Aopen(object.get(), name.c_str(), H5P_DEFAULT));
    if (!attr.valid()) {
      Fail("cannot open attribute '" + name + "' on '" + NormalizePath(object_path) + "'");
    }
    return attr;
  }

  void ListGroup(hid_t group, const std::string& prefix, int depth,
                 std::vector<H5Entry>* entries) const {
    H5G_info_t info;
    if (H5Gget_info(group, &info) < 0) Fail("cannot list group '" + prefix + "'");
    for (hsize_t k = 0; k < info.nlinks; ++k) {
      const ssize_t length =
          H5Lget_name_by_idx(group, ".", H5_INDEX_NAME, H5_ITER_INC, k, nullptr, 0, H5P_DEFAULT);
      if (length < 0) Fail("cannot list group '" + prefix + "'");
      std::string name(static_cast<size_t>(length) + 1, '\0');
      H5Lget_name_by_idx(group, ".", H5_INDEX_NAME, H5_ITER_INC, k, name.data(), name.size(),
                         H5P_DEFAULT);
      name.resize(static_cast<size_t>(length));
      H5Entry entry;
      entry.path = (prefix == "/" ? "" : prefix) + "/" + name;
      ObjectHandle object(H5Oopen(group, name.c_str(), H5P_DEFAULT));
      if (!object.valid()) {
        H5Eclear2(H5E_DEFAULT);
        entry.dtype = "unresolved link";
        entries->push_back(std::move(entry));
        continue;
      }
      AttributeCollector collector;
      hsize_t attr_index = 0;
      if (H5Aiterate2(object.get(), H5_INDEX_NAME, H5_ITER_INC, &attr_index, CollectAttribute,
                      &collector) < 0) {
        H5Eclear2(H5E_DEFAULT);
      }
      entry.attributes = std::move(collector.attributes);
      entry.units = std::move(collector.units);
      const H5I_type_t kind = H5Iget_type(object.get());
      if (kind == H5I_GROUP) {
        entry.is_group = true;
        const std::string group_path = entry.path;
        entries->push_back(std::move(entry));
        // Hard links can form cycles; no drapelab file nests this deep.
        if (depth < 32) ListGroup(object.get(), group_path, depth + 1, entries);
      } else if (kind == H5I_DATASET) {
        DatatypeHandle type(H5Dget_type(object.get()));
        DataspaceHandle space(H5Dget_space(object.get()));
        entry.dtype = type.valid() ? DtypeName(type.get()) : "unknown";
        for (hsize_t d : SpaceDims(space.get())) entry.shape.push_back(d);
        entries->push_back(std::move(entry));
      } else {
        entry.dtype = kind == H5I_DATATYPE ? "named datatype" : "unknown object";
        entries->push_back(std::move(entry));
      }
    }
  }
};

H5File::H5File(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
H5File::H5File(H5File&&) noexcept = default;
H5File& H5File::operator=(H5File&&) noexcept = default;
H5File::~H5File() {
  if (impl_) {
    impl_->file.Reset();
    impl_->output.reset();  // deletes the temporary file of an uncommitted Create()
  }
}

H5File H5File::OpenRead(const std::filesystem::path& path, bool require_drapelab_format) {
  InitializeHdf5();
  RequireReadableFile(path, "HDF5 file");
  auto impl = std::make_unique<Impl>();
  impl->final_path = path;
  const htri_t is_hdf5 = H5Fis_hdf5(path.c_str());
  if (is_hdf5 <= 0) {
    H5Eclear2(H5E_DEFAULT);
    throw InputError(path.string() + ": not an HDF5 file (no HDF5 signature found)");
  }
  impl->file = FileHandle(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT));
  if (!impl->file.valid()) impl->Fail("cannot open HDF5 file (corrupt or truncated?)");
  H5File file(std::move(impl));
  if (require_drapelab_format) {
    const std::string name = path.string();
    DRAPELAB_CHECK_INPUT(file.HasAttribute("/", "format"),
                         name << ": not a drapelab file (no root attribute 'format'; see "
                                 "datasets/SCHEMA.md)");
    std::string format;
    try {
      format = file.GetAttributeString("/", "format");
    } catch (const InputError&) {
    }
    DRAPELAB_CHECK_INPUT(format == "drapelab", name << ": not a drapelab file (root attribute "
                                                       "'format' is '"
                                                    << format << "', expected 'drapelab')");
    DRAPELAB_CHECK_INPUT(file.HasAttribute("/", "version"),
                         name << ": drapelab file without a root 'version' attribute");
    const double version = file.GetAttributeDouble("/", "version");
    DRAPELAB_CHECK_INPUT(
        version >= 1 && version <= kSchemaVersion && version == std::floor(version),
        name << ": drapelab schema version " << version
             << " is not supported (this build reads versions 1.." << kSchemaVersion << ")");
  }
  return file;
}

H5File H5File::Create(const std::filesystem::path& path) {
  InitializeHdf5();
  auto impl = std::make_unique<Impl>();
  impl->final_path = path;
  impl->output = std::make_unique<AtomicOutput>(path);
  impl->writable = true;
  PropertyListHandle fapl(H5Pcreate(H5P_FILE_ACCESS));
  // Closing the file closes every object still open in it, so Commit() never renames a file
  // with unflushed objects.
  H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG);
  impl->file = FileHandle(
      H5Fcreate(impl->output->temp_path().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl.get()));
  if (!impl->file.valid()) impl->Fail("cannot create HDF5 file");
  H5File file(std::move(impl));
  file.SetAttribute("/", "format", std::string("drapelab"));
  file.SetAttribute("/", "version", static_cast<int64_t>(kSchemaVersion));
  return file;
}

void H5File::Commit() {
  impl_->RequireWritable();
  DRAPELAB_CHECK(impl_->output != nullptr, impl_->Name() << ": Commit() called twice");
  if (H5Fflush(impl_->id(), H5F_SCOPE_GLOBAL) < 0) impl_->Fail("cannot flush HDF5 file");
  if (!impl_->file.Reset()) impl_->Fail("cannot close HDF5 file");
  impl_->writable = false;
  impl_->output->Commit();
  impl_->output.reset();
}

const std::filesystem::path& H5File::path() const {
  return impl_->final_path;
}

bool H5File::Exists(const std::string& object_path) const {
  const std::string path = NormalizePath(object_path);
  if (path == "/") return true;
  if (!impl_->LinkExists(path)) return false;
  const htri_t exists = H5Oexists_by_name(impl_->id(), path.c_str(), H5P_DEFAULT);
  H5Eclear2(H5E_DEFAULT);
  return exists > 0;
}

std::vector<H5Entry> H5File::List() const {
  std::vector<H5Entry> entries;
  H5Entry root;
  root.path = "/";
  root.is_group = true;
  {
    ObjectHandle object = impl_->OpenObject("/");
    AttributeCollector collector;
    hsize_t attr_index = 0;
    if (H5Aiterate2(object.get(), H5_INDEX_NAME, H5_ITER_INC, &attr_index, CollectAttribute,
                    &collector) < 0) {
      H5Eclear2(H5E_DEFAULT);
    }
    root.attributes = std::move(collector.attributes);
    root.units = std::move(collector.units);
  }
  entries.push_back(std::move(root));
  GroupHandle group(H5Gopen2(impl_->id(), "/", H5P_DEFAULT));
  if (!group.valid()) impl_->Fail("cannot open the root group");
  impl_->ListGroup(group.get(), "/", 0, &entries);
  return entries;
}

void H5File::WriteMatrix(const std::string& object_path, const MatrixXdRow& data,
                         const std::string& units) {
  impl_->WriteArray<double>(object_path,
                            {static_cast<hsize_t>(data.rows()), static_cast<hsize_t>(data.cols())},
                            data.data(), FileType<double>(), units, false);
}

void H5File::WriteMatrixF32(const std::string& object_path, const MatrixXdRow& data,
                            const std::string& units) {
  const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> f =
      data.cast<float>();
  impl_->WriteArray<float>(object_path,
                           {static_cast<hsize_t>(f.rows()), static_cast<hsize_t>(f.cols())},
                           f.data(), FileType<float>(), units, false);
}

void H5File::WriteMatrix(const std::string& object_path, const MatrixXiRow& data,
                         const std::string& units) {
  impl_->WriteArray<int32_t>(object_path,
                             {static_cast<hsize_t>(data.rows()), static_cast<hsize_t>(data.cols())},
                             data.data(), FileType<int32_t>(), units, false);
}

void H5File::WriteMatrix(const std::string& object_path, const MatrixXu8Row& data,
                         const std::string& units) {
  impl_->WriteArray<uint8_t>(object_path,
                             {static_cast<hsize_t>(data.rows()), static_cast<hsize_t>(data.cols())},
                             data.data(), FileType<uint8_t>(), units, false);
}

void H5File::WriteVector(const std::string& object_path, const Eigen::VectorXd& data,
                         const std::string& units) {
  impl_->WriteArray<double>(object_path, {static_cast<hsize_t>(data.size())}, data.data(),
                            FileType<double>(), units, false);
}

void H5File::WriteVector(const std::string& object_path, const Eigen::Matrix<uint8_t, -1, 1>& data,
                         const std::string& units) {
  impl_->WriteArray<uint8_t>(object_path, {static_cast<hsize_t>(data.size())}, data.data(),
                             FileType<uint8_t>(), units, false);
}

MatrixXdRow H5File::ReadMatrixD(const std::string& object_path, int expected_cols) const {
  hsize_t rows = 0, cols = 0;
  const std::vector<double> values = impl_->ReadNumeric(object_path, expected_cols, &rows, &cols);
  return Eigen::Map<const MatrixXdRow>(values.data(), static_cast<Eigen::Index>(rows),
                                       static_cast<Eigen::Index>(cols));
}

MatrixXiRow H5File::ReadMatrixI(const std::string& object_path, int expected_cols) const {
  return impl_->ReadInteger<int32_t>(object_path, expected_cols);
}

MatrixXu8Row H5File::ReadMatrixU8(const std::string& object_path, int expected_cols) const {
  return impl_->ReadInteger<uint8_t>(object_path, expected_cols);
}

void H5File::WriteImage(const std::string& object_path, const cv::Mat& image,
                        const std::string& units) {
  const std::string path = NormalizePath(object_path);
  DRAPELAB_CHECK_INPUT(!image.empty() && image.dims == 2,
                       impl_->Name() << ": image '" << path << "' is empty or not 2-D");
  const cv::Mat continuous = image.isContinuous() ? image : image.clone();
  std::vector<hsize_t> dims = {static_cast<hsize_t>(image.rows), static_cast<hsize_t>(image.cols)};
  if (image.channels() > 1) dims.push_back(static_cast<hsize_t>(image.channels()));
  switch (image.type()) {
    case CV_8UC1:
    case CV_8UC3:
      impl_->WriteArray<uint8_t>(path, dims, continuous.ptr<uint8_t>(), FileType<uint8_t>(), units,
                                 true);
      break;
    case CV_32FC1:
    case CV_32FC3:
      impl_->WriteArray<float>(path, dims, continuous.ptr<float>(), FileType<float>(), units, true);
      break;
    case CV_64FC1:
      impl_->WriteArray<double>(path, dims, continuous.ptr<double>(), FileType<double>(), units,
                                true);
      break;
    default:
      throw InputError(impl_->Name() + ": image '" + path + "' has unsupported OpenCV type " +
                       std::to_string(image.type()) +
                       " (supported: CV_8UC1, CV_8UC3, CV_32FC1, CV_32FC3, CV_64FC1)");
  }
}

cv::Mat H5File::ReadImage(const std::string& object_path) const {
  const std::string path = NormalizePath(object_path);
  DatasetHandle dataset = impl_->OpenDataset(path);
  DatatypeHandle type(H5Dget_type(dataset.get()));
  DataspaceHandle space(H5Dget_space(dataset.get()));
  if (!type.valid() || !space.valid()) impl_->Fail("cannot read image '" + path + "'");
  const std::vector<hsize_t> dims = SpaceDims(space.get());
  if (dims.size() != 2 && dims.size() != 3) {
    impl_->Fail("image '" + path + "' has shape " + ShapeText(dims) + ", expected H×W or H×W×C");
  }
  const hsize_t channels = dims.size() == 3 ? dims[2] : 1;
  if (channels < 1 || channels > 4 || dims[0] == 0 || dims[1] == 0 ||
      dims[0] > static_cast<hsize_t>(std::numeric_limits<int>::max()) ||
      dims[1] > static_cast<hsize_t>(std::numeric_limits<int>::max())) {
    impl_->Fail("image '" + path + "' has shape " + ShapeText(dims) +
                ", expected H, W ≥ 1 and 1 to 4 channels");
  }
  const std::string dtype = DtypeName(type.get());
  int depth = -1;
  hid_t mem_type = -1;
  if (dtype == "uint8") {
    depth = CV_8U, mem_type = H5T_NATIVE_UINT8;
  } else if (dtype == "int8") {
    depth = CV_8S, mem_type = H5T_NATIVE_INT8;
  } else if (dtype == "uint16") {
    depth = CV_16U, mem_type = H5T_NATIVE_UINT16;
  } else if (dtype == "int16") {
    depth = CV_16S, mem_type = H5T_NATIVE_INT16;
  } else if (dtype == "int32") {
    depth = CV_32S, mem_type = H5T_NATIVE_INT32;
  } else if (dtype == "float32") {
    depth = CV_32F, mem_type = H5T_NATIVE_FLOAT;
  } else if (dtype == "float64") {
    depth = CV_64F, mem_type = H5T_NATIVE_DOUBLE;
  } else {
    impl_->Fail("image '" + path + "' has dtype " + dtype +
                ", expected uint8, int8, uint16, int16, int32, float32 or float64");
  }
  cv::Mat image(static_cast<int>(dims[0]), static_cast<int>(dims[1]),
                CV_MAKETYPE(depth, static_cast<int>(channels)));
  if (H5Dread(dataset.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, image.data) < 0) {
    impl_->Fail("cannot read image '" + path + "' (corrupt or truncated file?)");
  }
  return image;
}

void H5File::SetAttribute(const std::string& object_path, const std::string& name,
                          const std::string& value) {
  impl_->RequireWritable();
  ObjectHandle object = impl_->OpenObject(object_path);
  impl_->WriteStringAttribute(object.get(), name, value, NormalizePath(object_path));
}

void H5File::SetAttribute(const std::string& object_path, const std::string& name, double value) {
  impl_->RequireWritable();
  ObjectHandle object = impl_->OpenObject(object_path);
  impl_->WriteNumericAttribute(object.get(), name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &value, 1,
                               true, NormalizePath(object_path));
}

void H5File::SetAttribute(const std::string& object_path, const std::string& name, int64_t value) {
  impl_->RequireWritable();
  ObjectHandle object = impl_->OpenObject(object_path);
  impl_->WriteNumericAttribute(object.get(), name, H5T_STD_I64LE, H5T_NATIVE_INT64, &value, 1, true,
                               NormalizePath(object_path));
}

void H5File::SetAttribute(const std::string& object_path, const std::string& name,
                          const std::vector<double>& value) {
  impl_->RequireWritable();
  ObjectHandle object = impl_->OpenObject(object_path);
  impl_->WriteNumericAttribute(object.get(), name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, value.data(),
                               value.size(), false, NormalizePath(object_path));
}

bool H5File::HasAttribute(const std::string& object_path, const std::string& name) const {
  if (!Exists(object_path)) return false;
  ObjectHandle object = impl_->OpenObject(object_path);
  const htri_t exists = H5Aexists(object.get(), name.c_str());
  H5Eclear2(H5E_DEFAULT);
  return exists > 0;
}

std::string H5File::GetAttributeString(const std::string& object_path,
                                       const std::string& name) const {
  AttributeHandle attr = impl_->OpenAttribute(object_path, name);
  DatatypeHandle type(H5Aget_type(attr.get()));
  const std::string where = "attribute '" + name + "' on '" + NormalizePath(object_path) + "'";
  if (H5Tget_class(type.get()) != H5T_STRING) {
    impl_->Fail(where + " is " + DtypeName(type.get()) + ", expected a string");
  }
  std::vector<std::string> values;
  try {
    values = ReadStringAttribute(attr.get());
  } catch (const InputError& e) {
    impl_->Fail(where + ": " + e.what());
  }
  if (values.size() != 1) {
    impl_->Fail(where + " holds " + std::to_string(values.size()) + " strings, expected one");
  }
  return values[0];
}

double H5File::GetAttributeDouble(const std::string& object_path, const std::string& name) const {
  const std::vector<double> values = GetAttributeDoubles(object_path, name);
  if (values.size() != 1) {
    impl_->Fail("attribute '" + name + "' on '" + NormalizePath(object_path) + "' holds " +
                std::to_string(values.size()) + " values, expected one");
  }
  return values[0];
}

std::vector<double> H5File::GetAttributeDoubles(const std::string& object_path,
                                                const std::string& name) const {
  AttributeHandle attr = impl_->OpenAttribute(object_path, name);
  DatatypeHandle type(H5Aget_type(attr.get()));
  const std::string where = "attribute '" + name + "' on '" + NormalizePath(object_path) + "'";
  if (!IsNumeric(type.get())) {
    impl_->Fail(where + " is " + DtypeName(type.get()) + ", expected a number");
  }
  try {
    return ReadNumericAttribute(attr.get());
  } catch (const InputError& e) {
    impl_->Fail(where + ": " + e.what());
  }
}

// ---------------------------------------------------------------------------------------------
// Meshes and captures.

void WriteMesh(H5File& file, const ClothMesh& mesh, const std::string& group) {
  const std::string name = file.path().string();
  const int n = mesh.num_vertices();
  DRAPELAB_CHECK_INPUT(mesh.xyz.rows() == n && mesh.valid.size() == n && mesh.ij.rows() == n,
                       name << ": cannot write mesh with inconsistent sizes (uv " << n << ", xyz "
                            << mesh.xyz.rows() << ", valid " << mesh.valid.size() << ", ij "
                            << mesh.ij.rows() << " rows)");
  const std::string g = NormalizePath(group);
  file.WriteMatrix(g + "/uv", MatrixXdRow(mesh.uv), "m");
  file.WriteMatrix(g + "/xyz", MatrixXdRow(mesh.xyz), "m");
  file.WriteVector(g + "/valid", mesh.valid, "1");
  file.WriteMatrix(g + "/ij", MatrixXiRow(mesh.ij), "1");
  file.WriteMatrix(g + "/triangles", MatrixXiRow(mesh.triangles), "1");
  file.SetAttribute(g, "num_vertices", static_cast<int64_t>(n));
  file.SetAttribute(g, "num_triangles", static_cast<int64_t>(mesh.num_triangles()));
}

ClothMesh ReadMesh(const H5File& file, const std::string& group) {
  const std::string g = NormalizePath(group);
  const std::string name = file.path().string();
  DRAPELAB_CHECK_INPUT(file.Exists(g), name << ": mesh group '" << g << "' not found");
  ClothMesh mesh;
  mesh.uv = file.ReadMatrixD(g + "/uv", 2);
  const int n = mesh.num_vertices();
  mesh.xyz = file.ReadMatrixD(g + "/xyz", 3);
  DRAPELAB_CHECK_INPUT(mesh.xyz.rows() == n, name << ": '" << g << "/xyz' has " << mesh.xyz.rows()
                                                  << " rows but '" << g << "/uv' has " << n);
  // valid and ij are always written; files from other tools may omit them.
  if (file.Exists(g + "/valid")) {
    const MatrixXu8Row valid = file.ReadMatrixU8(g + "/valid", 1);
    DRAPELAB_CHECK_INPUT(valid.rows() == n, name << ": '" << g << "/valid' has " << valid.rows()
                                                 << " entries but '" << g << "/uv' has " << n);
    mesh.valid = Eigen::Map<const VectorXu8>(valid.data(), n);
    for (int k = 0; k < n; ++k) {
      DRAPELAB_CHECK_INPUT(mesh.valid(k) <= 1, name << ": '" << g << "/valid' entry " << k << " is "
                                                    << int(mesh.valid(k)) << ", expected 0 or 1");
    }
  } else {
    mesh.valid = VectorXu8::Ones(n);
  }
  if (file.Exists(g + "/ij")) {
    mesh.ij = file.ReadMatrixI(g + "/ij", 2);
    DRAPELAB_CHECK_INPUT(mesh.ij.rows() == n, name << ": '" << g << "/ij' has " << mesh.ij.rows()
                                                   << " rows but '" << g << "/uv' has " << n);
  } else {
    mesh.ij = MatrixX2i::Constant(n, 2, -1);
  }
  mesh.triangles = file.ReadMatrixI(g + "/triangles", 3);
  mesh.Validate(name + ": " + g);
  return mesh;
}

void WriteMeshFile(const std::filesystem::path& path, const ClothMesh& mesh) {
  H5File file = H5File::Create(path);
  WriteMesh(file, mesh);
  file.Commit();
}

ClothMesh ReadMeshFile(const std::filesystem::path& path) {
  return ReadMesh(H5File::OpenRead(path));
}

namespace {

struct CaptureImageSpec {
  const char* name;
  int type;
  const char* units;
};
constexpr CaptureImageSpec kColor{"color", CV_8UC3, "1"};
constexpr CaptureImageSpec kDepth{"depth", CV_32FC1, "m"};
constexpr CaptureImageSpec kMask{"mask", CV_8UC1, "1"};
constexpr CaptureImageSpec kPoints{"points", CV_32FC3, "m"};
constexpr CaptureImageSpec kDisparity{"disparity", CV_32FC1, "px"};

const char* TypeName(int type) {
  switch (type) {
    case CV_8UC1:
      return "CV_8UC1 (H×W uint8)";
    case CV_8UC3:
      return "CV_8UC3 (H×W×3 uint8)";
    case CV_32FC1:
      return "CV_32FC1 (H×W float32)";
    case CV_32FC3:
      return "CV_32FC3 (H×W×3 float32)";
    default:
      return "another type";
  }
}

}  // namespace

void WriteCapture(H5File& file, const capture::Capture& capture) {
  const std::string name = file.path().string();
  cv::Size size;
  int count = 0;
  for (const auto& [spec, image] :
       {std::pair{kColor, &capture.color}, std::pair{kDepth, &capture.depth},
        std::pair{kMask, &capture.mask}, std::pair{kPoints, &capture.points},
        std::pair{kDisparity, &capture.disparity}}) {
    if (image->empty()) continue;
    DRAPELAB_CHECK_INPUT(image->type() == spec.type, name << ": capture " << spec.name
                                                          << " must be " << TypeName(spec.type)
                                                          << ", got " << TypeName(image->type()));
    if (count++ == 0) size = image->size();
    DRAPELAB_CHECK_INPUT(image->size() == size, name << ": capture " << spec.name << " is "
                                                     << image->cols << "×" << image->rows
                                                     << " but the other images are " << size.width
                                                     << "×" << size.height);
  }
  DRAPELAB_CHECK_INPUT(count > 0, name << ": capture has no images to write");
  if (!capture.color.empty()) {
    cv::Mat rgb;
    cv::cvtColor(capture.color, rgb, cv::COLOR_BGR2RGB);
    file.WriteImage("/capture/color", rgb, kColor.units);
    file.SetAttribute("/capture/color", "channel_order", std::string("RGB"));
  }
  if (!capture.depth.empty()) file.WriteImage("/capture/depth", capture.depth, kDepth.units);
  if (!capture.mask.empty()) file.WriteImage("/capture/mask", capture.mask, kMask.units);
  if (!capture.points.empty()) file.WriteImage("/capture/points", capture.points, kPoints.units);
  if (!capture.disparity.empty()) {
    file.WriteImage("/capture/disparity", capture.disparity, kDisparity.units);
  }
  file.SetAttribute("/capture", "width_px", static_cast<int64_t>(size.width));
  file.SetAttribute("/capture", "height_px", static_cast<int64_t>(size.height));
}

capture::Capture ReadCapture(const H5File& file) {
  const std::string name = file.path().string();
  DRAPELAB_CHECK_INPUT(file.Exists("/capture"), name << ": no '/capture' group (not a cap.h5?)");
  capture::Capture capture;
  cv::Size size;
  int count = 0;
  auto read = [&](const CaptureImageSpec& spec) -> cv::Mat {
    const std::string path = std::string("/capture/") + spec.name;
    if (!file.Exists(path)) return {};
    cv::Mat image = file.ReadImage(path);
    const int channels = CV_MAT_CN(spec.type);
    DRAPELAB_CHECK_INPUT(image.channels() == channels, name << ": '" << path << "' has "
                                                            << image.channels()
                                                            << " channels, expected " << channels);
    if (image.type() != spec.type) {
      // Files written by other tools may store e.g. float64 depth or a bool-like mask as
      // another integer type; convert (values are kept, not rescaled).
      DRAPELAB_CHECK_INPUT(CV_MAT_DEPTH(spec.type) != CV_8U || image.depth() <= CV_32S,
                           name << ": '" << path
                                << "' holds floating-point values, expected "
                                   "uint8");
      cv::Mat converted;
      image.convertTo(converted, spec.type);
      image = converted;
    }
    if (count++ == 0) size = image.size();
    DRAPELAB_CHECK_INPUT(image.size() == size, name << ": '" << path << "' is " << image.cols << "×"
                                                    << image.rows << " but other capture "
                                                    << "images are " << size.width << "×"
                                                    << size.height);
    return image;
  };
  cv::Mat rgb = read(kColor);
  if (!rgb.empty()) cv::cvtColor(rgb, capture.color, cv::COLOR_RGB2BGR);
  capture.depth = read(kDepth);
  capture.mask = read(kMask);
  capture.points = read(kPoints);
  capture.disparity = read(kDisparity);
  DRAPELAB_CHECK_INPUT(count > 0, name << ": '/capture' holds none of color, depth, mask, "
                                          "points, disparity");
  return capture;
}

}  // namespace drapelab::datasets
