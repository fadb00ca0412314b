// drapelab inspect FILE.h5 — prints the tree of an HDF5 file (any HDF5 file, e.g. one written by
// h5py): every group and dataset with its shape, dtype, units and other attributes.
#include <algorithm>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>

#include "apps/command.h"
#include "core/error.h"
#include "datasets/h5_store.h"

namespace drapelab::apps {

namespace {

std::string ShapeText(const std::vector<uint64_t>& shape) {
  std::ostringstream s;
  s << "(";
  for (size_t k = 0; k < shape.size(); ++k) s << (k ? ", " : "") << shape[k];
  if (shape.size() == 1) s << ",";
  s << ")";
  return s.str();
}

std::string Pad(const std::string& text, size_t width) {
  return text.size() >= width ? text + " " : text + std::string(width - text.size(), ' ');
}

int Inspect(const std::string& path, bool full) {
  const datasets::H5File file = datasets::H5File::OpenRead(path, /*require_drapelab_format=*/false);
  const std::vector<datasets::H5Entry> entries = file.List();

  std::string header = path + ": HDF5 file";
  if (file.HasAttribute("/", "format")) {
    try {
      const std::string format = file.GetAttributeString("/", "format");
      header += format == "drapelab" ? ", drapelab schema" : ", format '" + format + "'";
      if (format == "drapelab" && file.HasAttribute("/", "version")) {
        std::ostringstream v;
        v << " version " << file.GetAttributeDouble("/", "version");
        header += v.str();
      }
    } catch (const InputError&) {
      // A non-string 'format' attribute: shown with the root's attributes below.
    }
  }
  std::ostringstream out;
  out << header << "\n";

  size_t path_width = 0, type_width = 0;
  std::vector<std::string> kinds(entries.size());
  for (size_t k = 0; k < entries.size(); ++k) {
    const auto& e = entries[k];
    kinds[k] = e.is_group
                   ? "group"
                   : e.dtype + " " + (e.dtype == "unresolved link" ? "" : ShapeText(e.shape));
    path_width = std::max(path_width, e.path.size());
    type_width = std::max(type_width, kinds[k].size());
  }
  for (size_t k = 0; k < entries.size(); ++k) {
    const auto& e = entries[k];
    std::string line = Pad(e.path, path_width + 1) + Pad(kinds[k], type_width + 1);
    if (!e.units.empty()) line += "units=" + e.units + "  ";
    for (const auto& [name, value] : e.attributes) {
      // Long values (JSON of a scene, a pattern) are cut to one line unless --full.
      std::string shown = value;
      for (char& c : shown) {
        if (c == '\n') c = ' ';
      }
      if (!full && shown.size() > 60) shown = shown.substr(0, 57) + "...";
      line += name + "=" + shown + "  ";
    }
    while (!line.empty() && line.back() == ' ') line.pop_back();
    out << line << "\n";
  }
  std::cout << out.str() << std::flush;
  return 0;
}

}  // namespace

void RegisterInspect(CLI::App& app, Action& action) {
  CLI::App* sub = app.add_subcommand(
      "inspect",
      "Print the tree of an HDF5 file: every group and dataset with shape, dtype, units and "
      "attributes (works on any HDF5 file, e.g. one written by h5py)");
  auto path = std::make_shared<std::string>();
  sub->add_option("file", *path, "HDF5 file (cap.h5, mesh.h5, result.h5, truth.h5, maps.h5, ...)")
      ->required();
  auto full = std::make_shared<bool>(false);
  sub->add_flag("--full", *full, "print long attribute values (scene, pattern JSON) in full");
  sub->callback([&action, path, full] { action = [path, full] { return Inspect(*path, *full); }; });
}

}  // namespace drapelab::apps
