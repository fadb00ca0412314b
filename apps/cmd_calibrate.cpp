// drapelab calibrate — stereo calibration from chessboard image pairs → calib.yaml.
#include <cstdio>
#include <iostream>
#include <regex>

#include "apps/command.h"
#include "capture/calibrate.h"
#include "capture/calibration_io.h"
#include "core/atomic_file.h"
#include "core/error.h"

namespace drapelab::apps {

namespace {
struct CalibrateArgs {
  std::string left, right, board = "9x6", out = "calib.yaml";
  double square_mm = 25.0;
  double outlier_factor = 3.0, outlier_min_px = 1.0;
  int min_views = 3;
};

int RunCalibrate(const CalibrateArgs& a) {
  // Before the calibration, not after it; calib.yaml may not be one of the images.
  RequireSeparateOutputs(InputFiles({{a.left, "--left"}, {a.right, "--right"}}),
                         {{a.out, "--out"}});
  RequireWritableOutput(a.out, "--out");
  capture::CalibrationOptions options;
  std::smatch m;
  static const std::regex kBoard("^(\\d{1,4})[xX](\\d{1,4})$");  // std::stoi cannot throw
  DRAPELAB_CHECK_INPUT(std::regex_match(a.board, m, kBoard),
                       "--board '" << a.board << "': expected COLSxROWS inner corners, e.g. 9x6");
  options.board_cols = std::stoi(m[1]);
  options.board_rows = std::stoi(m[2]);
  DRAPELAB_CHECK_INPUT(a.square_mm > 0, "--square-mm must be > 0, got " << a.square_mm);
  options.square_size_m = a.square_mm * 1e-3;
  options.outlier_factor = a.outlier_factor;
  options.outlier_min_px = a.outlier_min_px;
  options.min_views = a.min_views;
  const auto pairs = capture::PairFiles(capture::ExpandGlob(a.left), capture::ExpandGlob(a.right));
  std::cerr << "calibrate: " << pairs.size() << " image pairs, board " << a.board << ", "
            << a.square_mm << " mm squares\n";
  capture::CalibrationSummary summary;
  const StereoCalibration c = capture::CalibrateStereo(pairs, options, &summary);
  std::printf("%-28s %-28s %10s %10s  %s\n", "left", "right", "left_px", "right_px", "status");
  for (const auto& v : summary.views) {
    std::printf("%-28s %-28s %10.4f %10.4f  %s\n", v.left_name.c_str(), v.right_name.c_str(),
                v.left_error_px, v.right_error_px,
                v.used ? "used" : ("REFUSED: " + v.refused_reason).c_str());
  }
  std::printf("%s\n", summary.BriefReport().c_str());
  std::printf("left  fx=%.3f fy=%.3f cx=%.3f cy=%.3f px\n", c.left.K(0, 0), c.left.K(1, 1),
              c.left.K(0, 2), c.left.K(1, 2));
  std::printf("right fx=%.3f fy=%.3f cx=%.3f cy=%.3f px\n", c.right.K(0, 0), c.right.K(1, 1),
              c.right.K(0, 2), c.right.K(1, 2));
  std::printf("T = (%.5f, %.5f, %.5f) m, baseline %.2f mm\n", c.T.x(), c.T.y(), c.T.z(),
              c.baseline_m() * 1e3);
  capture::WriteCalibrationYaml(a.out, c, summary.YamlReport(options));
  std::printf("wrote %s\n", a.out.c_str());
  return 0;
}
}  // namespace

void RegisterCalibrate(CLI::App& app, Action& action) {
  auto args = std::make_shared<CalibrateArgs>();
  CLI::App* sub = app.add_subcommand("calibrate",
                                     "stereo calibration from chessboard image pairs → calib.yaml");
  sub->add_option("--left", args->left, "glob pattern of the left images, e.g. 'calib/left*.png'")
      ->required();
  sub->add_option("--right", args->right, "glob pattern of the right images")->required();
  sub->add_option("--board", args->board, "inner corners COLSxROWS")->capture_default_str();
  sub->add_option("--square-mm", args->square_mm, "chessboard square side, mm")
      ->capture_default_str();
  sub->add_option("--out", args->out, "output calib.yaml")->capture_default_str();
  sub->add_option("--outlier-factor", args->outlier_factor,
                  "refuse views whose error exceeds this × the median (and --outlier-min-px)")
      ->capture_default_str();
  sub->add_option("--outlier-min-px", args->outlier_min_px, "px")->capture_default_str();
  sub->add_option("--min-views", args->min_views, "minimum usable pairs")->capture_default_str();
  sub->callback([&action, args] { action = [args]() { return RunCalibrate(*args); }; });
}

}  // namespace drapelab::apps
