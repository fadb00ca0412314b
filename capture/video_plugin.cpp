#include "capture/video_plugin.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <dlfcn.h>
#include <mutex>
#include <sstream>
#include <system_error>

#include "core/error.h"

// Where the build puts and the install rule puts the plugin (capture/CMakeLists.txt).
#ifndef DRAPELAB_VIDEO_PLUGIN_FROM_BINDIR
#error "DRAPELAB_VIDEO_PLUGIN_FROM_BINDIR (plugin folder relative to the installed executable)"
#endif
#ifndef DRAPELAB_VIDEO_PLUGIN_INSTALLED
#error "DRAPELAB_VIDEO_PLUGIN_INSTALLED (the plugin's installed path)"
#endif
#ifndef DRAPELAB_VIDEO_PLUGIN_BUILT
#error "DRAPELAB_VIDEO_PLUGIN_BUILT (the plugin's path in the build tree)"
#endif

namespace drapelab::capture {

namespace {

std::mutex g_mutex;
const VideoPluginApi* g_api = nullptr;  // guarded by g_mutex until set, then read-only
std::filesystem::path g_path;

std::filesystem::path ExecutableFolder() {
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::filesystem::path() : exe.parent_path();
}

}  // namespace

std::vector<std::filesystem::path> VideoPluginCandidates() {
  // Made absolute: dlopen would look a bare file name up in the library path, not here.
  if (const char* env = std::getenv("DRAPELAB_VIDEO_PLUGIN"); env && *env)
    return {std::filesystem::absolute(env)};
  std::vector<std::filesystem::path> all;
  const std::filesystem::path exe_folder = ExecutableFolder();
  if (!exe_folder.empty()) {
    all.push_back(exe_folder / kVideoPluginFileName);
    all.push_back(
        (exe_folder / DRAPELAB_VIDEO_PLUGIN_FROM_BINDIR / kVideoPluginFileName).lexically_normal());
  }
  all.emplace_back(DRAPELAB_VIDEO_PLUGIN_BUILT);
  all.emplace_back(DRAPELAB_VIDEO_PLUGIN_INSTALLED);
  std::vector<std::filesystem::path> unique;
  for (const auto& p : all)
    if (std::find(unique.begin(), unique.end(), p) == unique.end()) unique.push_back(p);
  return unique;
}

const VideoPluginApi& LoadVideoPlugin() {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (g_api) return *g_api;
  std::ostringstream tried;
  for (const std::filesystem::path& path : VideoPluginCandidates()) {
    tried << "\n  " << path.string() << ": ";
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      tried << "no such file";
      continue;
    }
    void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
      const char* why = dlerror();
      tried << "cannot be loaded: " << (why ? why : "unknown dlopen error");
      continue;
    }
    using Entry = const VideoPluginApi* (*)();
    const auto entry = reinterpret_cast<Entry>(dlsym(handle, kVideoPluginEntry));
    const VideoPluginApi* api = entry ? entry() : nullptr;
    if (!api) {
      tried << "has no " << kVideoPluginEntry << " (not drapelab's video plugin)";
      dlclose(handle);
      continue;
    }
    if (api->abi_version != kVideoPluginAbiVersion ||
        std::strcmp(api->opencv_version, CV_VERSION) != 0) {
      tried << "plugin interface " << api->abi_version << " built with OpenCV "
            << api->opencv_version << ", this program needs interface " << kVideoPluginAbiVersion
            << " with OpenCV " CV_VERSION " (from another drapelab build?)";
      dlclose(handle);
      continue;
    }
    // Never closed: the streams the plugin makes run its code for as long as they live.
    g_api = api;
    g_path = path;
    return *g_api;
  }
  throw FailureError(
      std::string("video files, cameras and images in formats other than PNG and JPEG are read "
                  "through drapelab's video plugin ") +
      kVideoPluginFileName +
      " (OpenCV's videoio and imgcodecs, loaded only when they are asked for); it could not be "
      "loaded from:" +
      tried.str() +
      "\nReinstall drapelab with its plugin, or set DRAPELAB_VIDEO_PLUGIN to the plugin's path.");
}

std::filesystem::path LoadedVideoPluginPath() {
  std::lock_guard<std::mutex> lock(g_mutex);
  return g_path;
}

}  // namespace drapelab::capture
