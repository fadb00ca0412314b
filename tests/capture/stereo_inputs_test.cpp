// Stereo input that cannot give depth is refused with a message saying why (capture/stereo.h):
// the same image twice, a rig with its cameras one above the other, and a calibration whose
// baseline is in millimetres. Each used to give a capture with exit 0: 29 % "valid" depth, a
// median depth of 13 m for a 1 m scene, and an integer overflow in the matcher's options.
#include <string>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "capture/stereo.h"
#include "core/error.h"
#include "core/stereo_calibration.h"
#include "testing/test_utils.h"

namespace drapelab::capture {
namespace {

StereoCalibration Rig(const Vector3d& T_m) {
  StereoCalibration c;
  c.image_width = 320;
  c.image_height = 240;
  c.left.K << 300, 0, 160, 0, 300, 120, 0, 0, 1;
  c.right.K = c.left.K;
  c.R = Matrix3d::Identity();
  c.T = T_m;
  return c;
}

StereoMatcherOptions DepthRange() {
  StereoMatcherOptions o;
  o.min_depth_m = 0.6;
  o.max_depth_m = 2.0;
  return o;
}

TEST(StereoInputs, WhatCannotGiveDepthIsRefusedSayingWhy) {
  cv::Mat left(240, 320, CV_8UC3), right(240, 320, CV_8UC3);
  cv::randu(left, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::randu(right, cv::Scalar::all(0), cv::Scalar::all(255));
  using drapelab::testing::InputErrorMessage;
  const StereoCalibration side_by_side = Rig(Vector3d(-0.12, 0, 0));
  EXPECT_NE(InputErrorMessage([&] {
              ComputeCapture(left, left, side_by_side, DepthRange());
            }).find("identical"),
            std::string::npos);
  EXPECT_NE(InputErrorMessage([&] {
              ComputeCapture(left, right, Rig(Vector3d(0, -0.12, 0)), DepthRange());
            }).find("above or below"),
            std::string::npos);
  // T in millimetres: 0.6–2 m would need disparities of 18 000–60 000 px.
  EXPECT_NE(InputErrorMessage([&] {
              ComputeCapture(left, right, Rig(Vector3d(-120, 0, 0)), DepthRange());
            }).find("is T in metres"),
            std::string::npos);
  StereoCalibration huge = side_by_side;
  huge.image_width = 1215752191;  // what a width of 99999999999 in calib.yaml wrapped to
  EXPECT_NE(InputErrorMessage([&] { huge.Validate("calib.yaml"); }).find("1–65536 pixels"),
            std::string::npos);
  // A plain side-by-side pair is measured.
  EXPECT_NO_THROW(ComputeCapture(left, right, side_by_side, DepthRange()));
}

}  // namespace
}  // namespace drapelab::capture
