// drapelab capture — stereo frames (+ calib.yaml) → cap.h5 [and --export DIR].
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <regex>
#include <sstream>
#include <vector>

#include "apps/command.h"
#include "capture/calibration_io.h"
#include "capture/export.h"
#include "capture/segmentation.h"
#include "capture/sources.h"
#include "capture/stereo.h"
#include "core/atomic_file.h"
#include "core/error.h"
#include "datasets/h5_store.h"

namespace drapelab::apps {

namespace {

struct CaptureArgs {
  std::string left, right, third, left_video, right_video, sbs_video, camera;
  int frames = 1;
  std::string calib, out = "cap.h5", export_dir, mask, preset = "sgbm", lr_check = "cost";
  bool rectified = false, no_refine = false;
  int num_disparities = 0, min_disparity = 0, block_size = 0;
  std::string depth_range = "0.6,2.0";
  double texture_threshold = -1;
  double mask_hysteresis = capture::SegmentationOptions().hysteresis_ratio;
  // Whether the option was given: a given value is checked, not taken for "unset".
  bool num_disparities_given = false, block_size_given = false, texture_threshold_given = false;
};

/// A number of a MIN,MAX option: the whole text, finite (std::stod threw out of the command on
/// "e" or "1e999").
bool ParseFiniteNumber(const std::string& text, double* value) {
  char* end = nullptr;
  errno = 0;
  *value = std::strtod(text.c_str(), &end);
  return !text.empty() && end == text.c_str() + text.size() && errno == 0 && std::isfinite(*value);
}

/// Progress bar on stderr: "[=====>    ] 12/40 frame name".
void Progress(int done, int total, const std::string& what) {
  const int width = 30;
  std::ostringstream s;
  s << "\r[";
  if (total > 0) {
    const int filled = width * done / total;
    for (int i = 0; i < width; ++i) s << (i < filled ? '=' : i == filled ? '>' : ' ');
    s << "] " << done << "/" << total;
  } else {
    s << std::string(width, '?') << "] " << done;
  }
  s << " " << what << "   ";
  std::cerr << s.str() << std::flush;
}

std::string NumberedPath(const std::string& pattern, int index, bool sequence,
                         const std::string& default_ext) {
  const std::string tag = "{frame}";
  char num[16];
  std::snprintf(num, sizeof(num), "%06d", index);
  const auto pos = pattern.find(tag);
  if (pos != std::string::npos)
    return pattern.substr(0, pos) + num + pattern.substr(pos + tag.size());
  if (!sequence) return pattern;
  std::filesystem::path p(pattern);
  const std::string ext = p.has_extension() ? p.extension().string() : default_ext;
  return (p.parent_path() / (p.stem().string() + "_" + num + ext)).string();
}

std::unique_ptr<capture::FrameSource> OpenSource(const CaptureArgs& a) {
  const int kinds = (!a.left.empty() || !a.right.empty()) +
                    (!a.left_video.empty() || !a.right_video.empty()) + !a.sbs_video.empty() +
                    !a.camera.empty();
  DRAPELAB_CHECK_INPUT(kinds == 1,
                       "give exactly one input: --left/--right images, --left-video/--right-video, "
                       "--sbs-video or --camera");
  if (!a.left.empty() || !a.right.empty()) {
    DRAPELAB_CHECK_INPUT(!a.left.empty() && !a.right.empty(),
                         "--left and --right must both be given");
    return capture::OpenImagePairs(a.left, a.right, a.third);
  }
  if (!a.left_video.empty() || !a.right_video.empty()) {
    DRAPELAB_CHECK_INPUT(!a.left_video.empty() && !a.right_video.empty(),
                         "--left-video and --right-video must both be given");
    return capture::OpenVideoPair(a.left_video, a.right_video);
  }
  if (!a.sbs_video.empty()) return capture::OpenSideBySideVideo(a.sbs_video);
  capture::CameraSourceOptions o;
  std::smatch m;
  static const std::regex kCam("^(\\d{1,9})(,(\\d{1,9}))?$");  // std::stoi cannot throw
  DRAPELAB_CHECK_INPUT(std::regex_match(a.camera, m, kCam),
                       "--camera '" << a.camera
                                    << "': expected L,R device numbers (e.g. 0,1) or one number "
                                       "for a side-by-side camera");
  o.left_index = std::stoi(m[1]);
  o.right_index = m[3].matched ? std::stoi(m[3]) : -1;
  o.max_frames = a.frames;
  return capture::OpenCameras(o);
}

int RunCapture(const CaptureArgs& a) {
  // The outputs are checked before the matching (see RequireWritableOutput), and may not be an
  // input or each other (RequireSeparateOutputs).
  RequireSeparateOutputs(InputFiles({{a.left, "--left"},
                                     {a.right, "--right"},
                                     {a.third, "--third"},
                                     {a.left_video, "--left-video"},
                                     {a.right_video, "--right-video"},
                                     {a.sbs_video, "--sbs-video"},
                                     {a.calib, "--calib"},
                                     {a.mask, "--mask"}}),
                         {{a.out, "--out"}}, {{a.export_dir, "--export"}});
  RequireWritableOutput(a.out, "--out");
  if (!a.export_dir.empty()) RequireWritableFolder(a.export_dir, "--export");
  capture::StereoMatcherOptions options = capture::StereoMatcherOptions::FromPreset(
      capture::MatcherPresetFromString(a.preset, "--preset"));
  if (a.block_size_given) options.block_size = a.block_size;  // checked by options.Check()
  if (a.texture_threshold_given) {
    DRAPELAB_CHECK_INPUT(
        std::isfinite(a.texture_threshold) && a.texture_threshold >= 0,
        "--texture-threshold: expected grey levels/px ≥ 0 (0 off), got " << a.texture_threshold);
    options.texture_threshold = a.texture_threshold;
  }
  DRAPELAB_CHECK_INPUT(
      a.mask_hysteresis >= 0 && a.mask_hysteresis < 1,
      "--mask-hysteresis: expected a fraction in [0, 1) (0 off), got " << a.mask_hysteresis);
  options.segmentation.hysteresis_ratio = a.mask_hysteresis;
  if (a.no_refine) {
    options.refine_subpixel = false;
    options.plane_fit_window_px = 0;
  }
  if (a.lr_check == "none")
    options.left_right_check = capture::LeftRightCheck::kNone;
  else if (a.lr_check == "cost")
    options.left_right_check = capture::LeftRightCheck::kCostVolume;
  else if (a.lr_check == "right")
    options.left_right_check = capture::LeftRightCheck::kRightMatcher;
  else
    throw InputError("--lr-check '" + a.lr_check + "': expected none, cost or right");
  if (a.num_disparities_given || a.rectified) {   // --rectified: 64 unless given
    options.num_disparities = a.num_disparities;  // checked by options.Check()
    options.min_disparity = a.min_disparity;
  } else {
    std::smatch m;
    static const std::regex kRange("^\\s*([0-9.eE+-]+)\\s*,\\s*([0-9.eE+-]+)\\s*$");
    double min_m = 0, max_m = 0;
    DRAPELAB_CHECK_INPUT(std::regex_match(a.depth_range, m, kRange) &&
                             ParseFiniteNumber(m[1], &min_m) && ParseFiniteNumber(m[2], &max_m),
                         "--depth-range '" << a.depth_range << "': expected MIN,MAX in metres");
    // (0 is "unset" to the matcher options, which would search their default range instead.)
    DRAPELAB_CHECK_INPUT(min_m > 0 && max_m > min_m, "--depth-range '"
                                                         << a.depth_range
                                                         << "': expected 0 < MIN < MAX in metres");
    options.min_depth_m = min_m;
    options.max_depth_m = max_m;
  }
  const std::string problem = options.Check();
  DRAPELAB_CHECK_INPUT(problem.empty(), "matcher options: " << problem);

  StereoCalibration calibration;
  if (!a.rectified) {
    DRAPELAB_CHECK_INPUT(!a.calib.empty(),
                         "--calib calib.yaml is required (or --rectified for pre-rectified pairs)");
    calibration = capture::ReadCalibrationYaml(a.calib);
  }
  auto source = OpenSource(a);
  const int total = source->FrameCount();
  const bool sequence = total != 1;
  std::cerr << "capture: " << source->Describe() << ", preset " << a.preset << "\n";
  capture::StereoFrame frame;
  int done = 0;
  while (source->Next(&frame)) {
    if (sequence) Progress(done, total, frame.name);
    cv::Mat manual_mask;
    if (!a.mask.empty())
      manual_mask = capture::ReadManualMask(a.mask, frame.left.cols, frame.left.rows);
    capture::StereoSummary summary;
    capture::Capture cap = a.rectified
                               ? capture::ComputeCaptureRectified(frame.left, frame.right, options,
                                                                  &summary, manual_mask)
                               : capture::ComputeCapture(frame.left, frame.right, calibration,
                                                         options, &summary, manual_mask);
    const std::string out = NumberedPath(a.out, frame.index, sequence, ".h5");
    datasets::H5File file = datasets::H5File::Create(out);
    datasets::WriteCapture(file, cap);
    file.SetAttribute("/capture", "matcher_preset", capture::ToString(options.preset));
    file.SetAttribute("/capture", "valid_fraction_rectified", summary.valid_fraction);
    if (!a.rectified)
      file.SetAttribute("/capture", "depth_valid_fraction", summary.depth_valid_fraction);
    file.SetAttribute("/capture", "source", frame.name);
    file.Commit();
    if (!a.export_dir.empty()) {
      const std::string dir =
          sequence ? NumberedPath(a.export_dir + "/frame_{frame}", frame.index, true, "")
                   : a.export_dir;
      capture::ExportCapture(dir, cap);
    }
    ++done;
    if (sequence) {
      Progress(done, total, frame.name);
    } else {
      std::printf("%s\n", summary.BriefReport().c_str());
      long cloth = 0;
      // The depth on the cloth, so that a depth range that misses it shows (the printed grid
      // then matches one or more periods off, at depths within the range searched).
      const bool has_depth = !cap.depth.empty();  // none for a --rectified pair (disparity only)
      std::vector<float> z_m;
      for (int y = 0; y < cap.mask.rows; ++y)
        for (int x = 0; x < cap.mask.cols; ++x) {
          if (!cap.mask.at<uchar>(y, x)) continue;
          ++cloth;
          const float z = has_depth ? cap.depth.at<float>(y, x) : NAN;
          if (std::isfinite(z)) z_m.push_back(z);
        }
      std::printf("cloth mask: %ld pixels (%.1f%% of the image)", cloth,
                  100.0 * cloth / (cap.mask.rows * cap.mask.cols));
      if (!z_m.empty()) {
        auto percentile = [&](double p) {
          const size_t k = static_cast<size_t>(p * (z_m.size() - 1));
          std::nth_element(z_m.begin(), z_m.begin() + k, z_m.end());
          return z_m[k];
        };
        const float p5 = percentile(0.05), p50 = percentile(0.5), p95 = percentile(0.95);
        std::printf(", its depth %.3f m (median; 5–95 %%: %.3f–%.3f m)", p50, p5, p95);
      }
      std::printf("\n");
      if (cloth == 0)
        std::fprintf(stderr,
                     "warning: the cloth mask is empty: nothing brighter than the background was "
                     "found as cloth (measure and cusick will have nothing to measure; is the "
                     "cloth lit and the background dark, or give --mask)\n");
      std::printf("wrote %s%s%s\n", out.c_str(), a.export_dir.empty() ? "" : " and ",
                  a.export_dir.c_str());
    }
  }
  if (sequence) std::cerr << "\n";
  if (done == 0) throw FailureError(source->Describe() + ": no frame could be read");
  if (sequence) std::printf("wrote %d capture(s)\n", done);
  return 0;
}

}  // namespace

void RegisterCapture(CLI::App& app, Action& action) {
  auto a = std::make_shared<CaptureArgs>();
  CLI::App* sub = app.add_subcommand(
      "capture", "stereo frames + calib.yaml → cap.h5 (colour, depth, cloth mask)");
  sub->add_option("--left", a->left, "left image (or glob pattern for a sequence)");
  sub->add_option("--right", a->right, "right image (or glob pattern)");
  sub->add_option("--third", a->third,
                  "optional third view (trinocular rig); read and size-checked, not matched");
  sub->add_option("--left-video", a->left_video, "left video file");
  sub->add_option("--right-video", a->right_video, "right video file");
  sub->add_option("--sbs-video", a->sbs_video, "one side-by-side video (left half | right half)");
  sub->add_option("--camera", a->camera,
                  "live UVC cameras: L,R device numbers, or one number (side-by-side)");
  sub->add_option("--frames", a->frames, "frames to grab from --camera (0: until stopped)")
      ->capture_default_str();
  sub->add_option("--calib", a->calib, "calib.yaml (drapelab calibrate)");
  sub->add_flag("--rectified", a->rectified,
                "input is already rectified (e.g. Middlebury): writes /capture/disparity");
  sub->add_option("--out", a->out,
                  "output cap.h5 (sequences: '{frame}' is replaced, else _NNNNNN is appended)")
      ->capture_default_str();
  sub->add_option(
      "--export", a->export_dir,
      "also write color.png, depth.tiff (float32 m), mask.png, points.ply, depth_color.png here");
  sub->add_option("--mask", a->mask,
                  "manual cloth mask image (nonzero = cloth), overrides the segmentation");
  sub->add_option("--mask-hysteresis", a->mask_hysteresis,
                  "the segmentation also takes pixels this fraction of the way from the "
                  "background's brightness up to its threshold where they connect to the cloth "
                  "(a fold in its own shade); 0 off, for a backdrop that is not dark throughout")
      ->capture_default_str();
  sub->add_option("--preset", a->preset,
                  "matcher: sgbm (default), triclops (seed report Table 1), opencv-sgbm")
      ->capture_default_str();
  sub->add_option("--depth-range", a->depth_range,
                  "MIN,MAX depth searched, metres (sets the disparity range)")
      ->capture_default_str();
  CLI::Option* num_disparities =
      sub->add_option("--num-disparities", a->num_disparities,
                      "disparity range width, px (overrides --depth-range)");
  sub->add_option("--min-disparity", a->min_disparity,
                  "smallest disparity, px (with --num-disparities)");
  CLI::Option* block_size =
      sub->add_option("--block-size", a->block_size, "matching window, px (odd)");
  sub->add_option("--lr-check", a->lr_check,
                  "left-right check: cost (SGM cost volume), right (second matcher), none")
      ->capture_default_str();
  CLI::Option* texture_threshold =
      sub->add_option("--texture-threshold", a->texture_threshold,
                      "texture validation, mean |dI/dx| grey levels/px (0 off)");
  sub->add_flag("--no-refine", a->no_refine, "disable the subpixel ridge suppression");
  sub->callback([&action, a, num_disparities, block_size, texture_threshold] {
    a->num_disparities_given = num_disparities->count() > 0;
    a->block_size_given = block_size->count() > 0;
    a->texture_threshold_given = texture_threshold->count() > 0;
    if (a->rectified && !a->num_disparities_given) a->num_disparities = 64;
    action = [a]() { return RunCapture(*a); };
  });
}

}  // namespace drapelab::apps
