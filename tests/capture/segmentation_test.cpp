// The cloth mask's hysteresis (SegmentationOptions::hysteresis_ratio): the cloth in its own
// shade stays cloth, a shaded patch of background apart from it does not, a grey backdrop stays
// background, and the silhouette does not grow by the anti-aliased rim.
#include "capture/segmentation.h"

#include <limits>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "core/error.h"

namespace drapelab::capture {
namespace {

// 200×200 grey: background 13 ± 2, the cloth [40, 160)² at 180, a shaded band on it
// x ∈ [100, 116), y ∈ [100, 160) at 60 (it reaches the cloth's lower edge, so it is no hole to
// fill), and a patch of background x ∈ [170, 190), y ∈ [20, 40) at 60.
struct Picture {
  cv::Mat image;
  cv::Rect cloth{40, 40, 120, 120}, band{100, 100, 16, 60}, patch{170, 20, 20, 20};
};

Picture MakePicture() {
  Picture p;
  p.image = cv::Mat(200, 200, CV_8UC1);
  cv::randu(p.image, cv::Scalar(11), cv::Scalar(16));
  p.image(p.cloth).setTo(180);
  p.image(p.band).setTo(60);
  p.image(p.patch).setTo(60);
  return p;
}

int Count(const cv::Mat& mask, const cv::Rect& r) {
  return cv::countNonZero(mask(r));
}

TEST(Segmentation, HysteresisKeepsTheClothInItsOwnShadeAndNothingElse) {
  const Picture p = MakePicture();
  const cv::Mat mask = SegmentCloth(p.image);
  // The band, but for its last row on the silhouette (a weak pixel joins only with four weak
  // neighbours).
  const cv::Rect band_inside(p.band.x, p.band.y, p.band.width, p.band.height - 1);
  EXPECT_EQ(Count(mask, band_inside), band_inside.area());
  EXPECT_EQ(Count(mask, p.patch), 0);
  // Nothing outside the cloth: the silhouette has not grown.
  EXPECT_EQ(cv::countNonZero(mask), Count(mask, p.cloth));
  // All of it but the corners the opening rounds (3 px).
  const cv::Rect inner(p.cloth.x + 3, p.cloth.y + 3, p.cloth.width - 6, p.cloth.height - 6);
  EXPECT_EQ(Count(mask, inner), inner.area());

  // Without it the band is background (it used to be: a fold turning away from the light), but
  // for the corners the closing fills.
  SegmentationOptions off;
  off.hysteresis_ratio = 0;
  const cv::Mat plain = SegmentCloth(p.image, cv::Mat(), off);
  const cv::Rect band_core(p.band.x + 3, p.band.y + 3, p.band.width - 6, p.band.height - 3);
  EXPECT_EQ(Count(plain, band_core), 0);
  EXPECT_LE(Count(plain, p.band), 8);
  const cv::Rect left_of_band(inner.x, inner.y, p.band.x - inner.x - 3, inner.height);
  EXPECT_EQ(Count(plain, left_of_band), left_of_band.area());
}

// A shaded band fenced off from the lit cloth by dark grid lines (2 px of grey 25, below the
// lower threshold): its weak pixels reach the strong ones only across the lines, which the
// closing of the weak pixels bridges as the closing of the strong ones does. The bundled Cusick
// drape seen from above, its walls turning away from the light, lost 5184 pixels of its
// silhouette through SGBM without it and 2184 with it (mask IoU 0.914 → 0.963).
TEST(Segmentation, HysteresisBridgesGridLinesAcrossTheShade) {
  Picture p = MakePicture();
  p.image(cv::Rect(98, 98, 2, 62)).setTo(25);   // left of the band
  p.image(cv::Rect(116, 98, 2, 62)).setTo(25);  // right of it
  p.image(cv::Rect(98, 98, 20, 2)).setTo(25);   // above it
  const cv::Mat mask = SegmentCloth(p.image);
  // All of the band but its last two rows: within the closing's radius (2 px) of the silhouette
  // the lines are not bridged, and the band's pixels beside them there stay out (4 of them).
  const cv::Rect band_core(p.band.x, p.band.y, p.band.width, p.band.height - 2);
  EXPECT_EQ(Count(mask, band_core), band_core.area());
  EXPECT_EQ(Count(mask, p.patch), 0);
  EXPECT_EQ(cv::countNonZero(mask), Count(mask, p.cloth));
}

// The lower threshold is measured from the background's level: on a grey backdrop (60, the
// threshold about 130) a fixed fraction of the threshold (0.4 × 130 = 52) would take the whole
// backdrop.
TEST(Segmentation, AGreyBackdropStaysBackground) {
  Picture p = MakePicture();
  p.image.setTo(60);
  p.image(p.cloth).setTo(200);
  p.image(p.band).setTo(110);
  const cv::Mat mask = SegmentCloth(p.image);
  EXPECT_EQ(cv::countNonZero(mask), Count(mask, p.cloth));
  const cv::Rect band_inside(p.band.x, p.band.y, p.band.width, p.band.height - 1);
  EXPECT_EQ(Count(mask, band_inside), band_inside.area());
}

// A blank frame (one grey level: a capped lens) has no cloth; Otsu's threshold alone put every
// pixel above it, and the whole image was cloth.
TEST(Segmentation, ABlankFrameHasNoCloth) {
  for (const int grey : {0, 10, 128, 255}) {
    const cv::Mat blank(120, 160, CV_8UC3, cv::Scalar(grey, grey, grey));
    EXPECT_EQ(cv::countNonZero(SegmentCloth(blank)), 0) << "grey " << grey;
  }
}

TEST(Segmentation, AHysteresisRatioOutsideZeroToOneIsRefused) {
  const Picture p = MakePicture();
  for (double ratio : {-0.1, 1.0, std::numeric_limits<double>::quiet_NaN()}) {
    SegmentationOptions o;
    o.hysteresis_ratio = ratio;
    try {
      SegmentCloth(p.image, cv::Mat(), o);
      ADD_FAILURE() << ratio << " accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("hysteresis_ratio must be in [0, 1)"), std::string::npos)
          << e.what();
    }
  }
}

}  // namespace
}  // namespace drapelab::capture
