// capture/image_io.h: our PNG/JPEG reading and PNG/TIFF writing against OpenCV's imgcodecs,
// bit for bit. OpenCV is the reference: every file is read both ways, for each read mode, and
// the results must be equal. The files come from cv::imwrite (the layouts OpenCV writes) and
// from libpng / libjpeg directly (palette, grey+alpha, low bit depths, tRNS, interlacing, EXIF
// orientation, CMYK), and from the repository's own JPEG data.
#include "capture/image_io.h"

#include <csetjmp>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <jpeglib.h>
#include <limits>
#include <png.h>
#include <random>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "capture/export.h"
#include "core/error.h"
#include "testing/test_utils.h"

namespace drapelab::capture {
namespace {

using ::testing::HasSubstr;

/// Exactly equal: same size, type and every byte of every row.
::testing::AssertionResult SameImage(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type())
    return ::testing::AssertionFailure()
           << "size/type " << a.cols << "×" << a.rows << " type " << a.type() << " vs " << b.cols
           << "×" << b.rows << " type " << b.type();
  const std::size_t row = a.cols * a.elemSize();
  for (int y = 0; y < a.rows; ++y) {
    if (std::memcmp(a.ptr(y), b.ptr(y), row) != 0) {
      int x = 0;
      while (std::memcmp(a.ptr(y) + x * a.elemSize(), b.ptr(y) + x * a.elemSize(), a.elemSize()) ==
             0)
        ++x;
      return ::testing::AssertionFailure() << "first difference at row " << y << ", column " << x;
    }
  }
  return ::testing::AssertionSuccess();
}

std::vector<std::uint8_t> ReadBytes(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

void WriteBytes(const std::filesystem::path& p, const std::vector<std::uint8_t>& bytes) {
  std::ofstream f(p, std::ios::binary);
  f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

/// A random image of `type` with some smooth structure (so that compression has work to do).
cv::Mat RandomImage(int rows, int cols, int type, unsigned seed) {
  cv::Mat m(rows, cols, type);
  std::mt19937 rng(seed);
  const std::size_t n = m.total() * m.channels();
  if (m.depth() == CV_8U) {
    auto* p = m.ptr<std::uint8_t>();
    for (std::size_t i = 0; i < n; ++i)
      p[i] = static_cast<std::uint8_t>((i / 7) % 256 ^ (rng() & 15));
  } else {
    auto* p = m.ptr<std::uint16_t>();
    for (std::size_t i = 0; i < n; ++i) p[i] = static_cast<std::uint16_t>(rng());
  }
  return m;
}

const int kModes[] = {cv::IMREAD_COLOR, cv::IMREAD_GRAYSCALE, cv::IMREAD_UNCHANGED};

ImageReadMode OurMode(int flags) {
  return flags == cv::IMREAD_COLOR       ? ImageReadMode::kColor
         : flags == cv::IMREAD_GRAYSCALE ? ImageReadMode::kGrayscale
                                         : ImageReadMode::kUnchanged;
}

/// ReadImage and cv::imread agree on `path` for every mode.
void ExpectReadsLikeOpenCv(const std::filesystem::path& path) {
  for (int flags : kModes) {
    SCOPED_TRACE(path.filename().string() + " flags " + std::to_string(flags));
    const cv::Mat theirs = cv::imread(path.string(), flags);
    ASSERT_FALSE(theirs.empty());
    EXPECT_TRUE(SameImage(ReadImage(path, OurMode(flags)), theirs));
  }
}

// ---------------------------------------------------------------------------------------------
// Crafting PNG and JPEG files that cv::imwrite cannot make.

struct RawPng {
  int width = 0, height = 0, bit_depth = 8, color_type = PNG_COLOR_TYPE_GRAY;
  int interlace = PNG_INTERLACE_NONE;
  std::vector<png_color> palette;
  std::vector<png_byte> trans_alpha;  ///< palette tRNS
  bool trans_color = false;           ///< grey/RGB tRNS of `trans_value`
  png_color_16 trans_value{};
  std::vector<std::uint8_t> exif;  ///< eXIf chunk (TIFF structure), empty: none
  std::vector<std::uint8_t> rows;  ///< packed rows as PNG stores them (big-endian 16-bit)
};

int PngChannels(int color_type) {
  switch (color_type) {
    case PNG_COLOR_TYPE_GRAY_ALPHA:
      return 2;
    case PNG_COLOR_TYPE_RGB:
      return 3;
    case PNG_COLOR_TYPE_RGB_ALPHA:
      return 4;
    default:
      return 1;
  }
}

std::size_t RowBytes(const RawPng& p) {
  return (static_cast<std::size_t>(p.width) * PngChannels(p.color_type) * p.bit_depth + 7) / 8;
}

void FillRandom(RawPng* p, unsigned seed) {
  std::mt19937 rng(seed);
  p->rows.resize(RowBytes(*p) * p->height);
  for (auto& b : p->rows) b = static_cast<std::uint8_t>(rng());
  if (p->color_type == PNG_COLOR_TYPE_PALETTE) {
    p->palette.resize(std::size_t{1} << p->bit_depth);
    for (auto& c : p->palette)
      c = {static_cast<png_byte>(rng()), static_cast<png_byte>(rng()),
           static_cast<png_byte>(rng())};
  }
}

bool WriteRawPngInner(png_structp png, png_infop info, FILE* f, const RawPng& p, png_bytepp rows) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_init_io(png, f);
  png_set_IHDR(png, info, p.width, p.height, p.bit_depth, p.color_type, p.interlace,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  if (!p.palette.empty())
    png_set_PLTE(png, info, p.palette.data(), static_cast<int>(p.palette.size()));
  if (!p.trans_alpha.empty())
    png_set_tRNS(png, info, p.trans_alpha.data(), static_cast<int>(p.trans_alpha.size()), nullptr);
  if (p.trans_color) png_set_tRNS(png, info, nullptr, 0, &p.trans_value);
  if (!p.exif.empty())
    png_set_eXIf_1(png, info, static_cast<png_uint_32>(p.exif.size()),
                   const_cast<png_bytep>(p.exif.data()));
  png_write_info(png, info);
  png_write_image(png, rows);
  png_write_end(png, info);
  return true;
}

void WriteRawPng(const std::filesystem::path& path, const RawPng& p) {
  FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png_create_info_struct(png);
  std::vector<png_bytep> rows(p.height);
  for (int y = 0; y < p.height; ++y)
    rows[y] = const_cast<png_bytep>(p.rows.data()) + y * RowBytes(p);
  const bool ok = WriteRawPngInner(png, info, f, p, rows.data());
  png_destroy_write_struct(&png, &info);
  std::fclose(f);
  ASSERT_TRUE(ok) << path;
}

/// A big-endian TIFF-structured EXIF block with one Orientation entry.
std::vector<std::uint8_t> ExifWithOrientation(int orientation) {
  return {'M',  'M',  0, 42, 0, 0, 0, 8,  // header, IFD at 8
          0,    1,                        // one entry
          0x01, 0x12, 0, 3,  0, 0, 0, 1, 0, static_cast<std::uint8_t>(orientation),
          0,    0,    0, 0,  0, 0};  // no next IFD
}

struct RawJpeg {
  int width = 0, height = 0, components = 3;
  J_COLOR_SPACE in_space = JCS_RGB;
  bool progressive = false;
  std::vector<std::uint8_t> app1;  ///< written as an APP1 marker when not empty
  std::vector<std::uint8_t> pixels;
};

bool WriteRawJpegInner(jpeg_compress_struct* c, std::jmp_buf* jump, FILE* f, const RawJpeg& j) {
  if (setjmp(*jump)) return false;
  jpeg_create_compress(c);
  jpeg_stdio_dest(c, f);
  c->image_width = j.width;
  c->image_height = j.height;
  c->input_components = j.components;
  c->in_color_space = j.in_space;
  jpeg_set_defaults(c);
  jpeg_set_quality(c, 90, TRUE);
  if (j.progressive) jpeg_simple_progression(c);
  jpeg_start_compress(c, TRUE);
  if (!j.app1.empty())
    jpeg_write_marker(c, JPEG_APP0 + 1, j.app1.data(), static_cast<unsigned>(j.app1.size()));
  for (int y = 0; y < j.height; ++y) {
    JSAMPROW row = const_cast<JSAMPROW>(j.pixels.data()) + y * j.width * j.components;
    jpeg_write_scanlines(c, &row, 1);
  }
  jpeg_finish_compress(c);
  return true;
}

struct JpegTestErrors {
  jpeg_error_mgr pub;
  std::jmp_buf jump;
};

void OnJpegTestError(j_common_ptr c) {
  std::longjmp(reinterpret_cast<JpegTestErrors*>(c->err)->jump, 1);
}

void WriteRawJpeg(const std::filesystem::path& path, const RawJpeg& j) {
  FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  jpeg_compress_struct c{};
  JpegTestErrors errors{};
  c.err = jpeg_std_error(&errors.pub);
  errors.pub.error_exit = OnJpegTestError;
  const bool ok = WriteRawJpegInner(&c, &errors.jump, f, j);
  jpeg_destroy_compress(&c);
  std::fclose(f);
  ASSERT_TRUE(ok) << path;
}

RawJpeg SmoothJpeg(int w, int h, int components, J_COLOR_SPACE space) {
  RawJpeg j;
  j.width = w;
  j.height = h;
  j.components = components;
  j.in_space = space;
  j.pixels.resize(std::size_t(w) * h * components);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < components; ++c)
        j.pixels[(std::size_t(y) * w + x) * components + c] =
            static_cast<std::uint8_t>((x * (3 + c) + y * (5 - c) + 40 * c) % 256);
  return j;
}

// ---------------------------------------------------------------------------------------------
// PNG writing and round trips.

struct Layout {
  int type;
  const char* name;
};
const Layout kLayouts[] = {{CV_8UC1, "grey8"},   {CV_8UC3, "bgr8"},   {CV_8UC4, "bgra8"},
                           {CV_16UC1, "grey16"}, {CV_16UC3, "bgr16"}, {CV_16UC4, "bgra16"}};

TEST(ImageIo, PngRoundTripIsBitExactForEveryLayout) {
  const auto dir = testing::TempDir();
  for (const Layout& l : kLayouts) {
    SCOPED_TRACE(l.name);
    const cv::Mat image = RandomImage(23, 37, l.type, 7);
    const std::filesystem::path path = dir / (std::string(l.name) + ".png");
    WritePng(path, image);
    EXPECT_TRUE(SameImage(ReadImage(path, ImageReadMode::kUnchanged), image));
    // And from memory.
    const std::vector<std::uint8_t> bytes = EncodePng(image, l.name);
    EXPECT_TRUE(SameImage(
        DecodeImage(bytes.data(), bytes.size(), ImageReadMode::kUnchanged, l.name), image));
  }
}

TEST(ImageIo, PngOfARegionOfInterestIsTheRegion) {
  const cv::Mat big = RandomImage(40, 50, CV_8UC3, 3);
  const cv::Mat roi = big(cv::Rect(5, 7, 31, 19));  // rows not contiguous
  ASSERT_FALSE(roi.isContinuous());
  const std::vector<std::uint8_t> bytes = EncodePng(roi, "roi");
  EXPECT_TRUE(SameImage(DecodeImage(bytes.data(), bytes.size(), ImageReadMode::kUnchanged, "roi"),
                        roi.clone()));
}

TEST(ImageIo, OurPngsReadByOpenCvAndSameBytesAsOpenCvWrites) {
  const auto dir = testing::TempDir();
  for (const Layout& l : kLayouts) {
    SCOPED_TRACE(l.name);
    const cv::Mat image = RandomImage(48, 64, l.type, 11);
    const std::filesystem::path path = dir / (std::string(l.name) + ".png");
    WritePng(path, image);
    EXPECT_TRUE(SameImage(cv::imread(path.string(), cv::IMREAD_UNCHANGED), image));
    // The same compression as cv::imwrite's default (level 1, Z_RLE, Sub filter): same bytes.
    std::vector<std::uint8_t> theirs;
    ASSERT_TRUE(cv::imencode(".png", image, theirs));
    EXPECT_EQ(EncodePng(image, l.name), theirs);
  }
}

TEST(ImageIo, PngsWrittenByOpenCvReadAsOpenCvReadsThem) {
  const auto dir = testing::TempDir();
  for (const Layout& l : kLayouts) {
    const std::filesystem::path path = dir / (std::string("cv_") + l.name + ".png");
    ASSERT_TRUE(cv::imwrite(path.string(), RandomImage(31, 45, l.type, 5)));
    ExpectReadsLikeOpenCv(path);
  }
  // Bilevel (1-bit grey) as OpenCV writes it.
  cv::Mat bits = RandomImage(17, 29, CV_8UC1, 9) > 128;
  const auto path = dir / "cv_bilevel.png";
  ASSERT_TRUE(cv::imwrite(path.string(), bits, {cv::IMWRITE_PNG_BILEVEL, 1}));
  ExpectReadsLikeOpenCv(path);
}

TEST(ImageIo, PngsOfEveryColourTypeAndDepthReadAsOpenCvReadsThem) {
  const auto dir = testing::TempDir();
  struct Case {
    const char* name;
    int color_type, bit_depth;
  };
  const Case cases[] = {
      {"grey1", PNG_COLOR_TYPE_GRAY, 1},
      {"grey2", PNG_COLOR_TYPE_GRAY, 2},
      {"grey4", PNG_COLOR_TYPE_GRAY, 4},
      {"grey8", PNG_COLOR_TYPE_GRAY, 8},
      {"grey16", PNG_COLOR_TYPE_GRAY, 16},
      {"greyalpha8", PNG_COLOR_TYPE_GRAY_ALPHA, 8},
      {"greyalpha16", PNG_COLOR_TYPE_GRAY_ALPHA, 16},
      {"rgb8", PNG_COLOR_TYPE_RGB, 8},
      {"rgb16", PNG_COLOR_TYPE_RGB, 16},
      {"rgba8", PNG_COLOR_TYPE_RGB_ALPHA, 8},
      {"rgba16", PNG_COLOR_TYPE_RGB_ALPHA, 16},
      {"palette1", PNG_COLOR_TYPE_PALETTE, 1},
      {"palette2", PNG_COLOR_TYPE_PALETTE, 2},
      {"palette4", PNG_COLOR_TYPE_PALETTE, 4},
      {"palette8", PNG_COLOR_TYPE_PALETTE, 8},
  };
  unsigned seed = 1;
  for (const Case& c : cases) {
    for (int interlace : {PNG_INTERLACE_NONE, PNG_INTERLACE_ADAM7}) {
      RawPng p;
      p.width = 33;
      p.height = 21;
      p.color_type = c.color_type;
      p.bit_depth = c.bit_depth;
      p.interlace = interlace;
      FillRandom(&p, seed++);
      const std::string name =
          std::string(c.name) + (interlace == PNG_INTERLACE_ADAM7 ? "_adam7" : "") + ".png";
      WriteRawPng(dir / name, p);
      ExpectReadsLikeOpenCv(dir / name);
    }
  }
}

TEST(ImageIo, PngTransparencyChunksReadAsOpenCvReadsThem) {
  const auto dir = testing::TempDir();
  {  // palette with per-entry alpha: BGRA when unchanged, alpha dropped otherwise
    RawPng p;
    p.width = 20;
    p.height = 12;
    p.color_type = PNG_COLOR_TYPE_PALETTE;
    FillRandom(&p, 21);
    for (int i = 0; i < 100; ++i) p.trans_alpha.push_back(static_cast<png_byte>(2 * i));
    WriteRawPng(dir / "palette_trns.png", p);
    ExpectReadsLikeOpenCv(dir / "palette_trns.png");
    EXPECT_EQ(ReadImage(dir / "palette_trns.png", ImageReadMode::kUnchanged).type(), CV_8UC4);
  }
  for (int depth : {8, 16}) {  // RGB with a transparent colour; grey with one
    for (int type : {PNG_COLOR_TYPE_RGB, PNG_COLOR_TYPE_GRAY}) {
      RawPng p;
      p.width = 18;
      p.height = 10;
      p.color_type = type;
      p.bit_depth = depth;
      FillRandom(&p, 30 + depth + type);
      p.trans_color = true;
      p.trans_value.red = p.trans_value.green = p.trans_value.blue = p.trans_value.gray =
          static_cast<png_uint_16>(p.rows[0] << (depth == 16 ? 8 : 0) |
                                   (depth == 16 ? p.rows[1] : 0));
      const std::string name =
          "trns_" + std::to_string(type) + "_" + std::to_string(depth) + ".png";
      WriteRawPng(dir / name, p);
      ExpectReadsLikeOpenCv(dir / name);
    }
  }
}

TEST(ImageIo, ExifOrientationAppliedAsOpenCvDoes) {
  const auto dir = testing::TempDir();
  for (int o = 1; o <= 8; ++o) {
    SCOPED_TRACE("orientation " + std::to_string(o));
    RawPng p;
    p.width = 9;
    p.height = 5;
    p.color_type = PNG_COLOR_TYPE_RGB;
    FillRandom(&p, 40 + o);
    p.exif = ExifWithOrientation(o);
    const auto png = dir / ("exif" + std::to_string(o) + ".png");
    WriteRawPng(png, p);
    ExpectReadsLikeOpenCv(png);

    RawJpeg j = SmoothJpeg(24, 16, 3, JCS_RGB);
    const std::vector<std::uint8_t> tiff = ExifWithOrientation(o);
    j.app1 = {'E', 'x', 'i', 'f', 0, 0};
    j.app1.insert(j.app1.end(), tiff.begin(), tiff.end());
    const auto jpg = dir / ("exif" + std::to_string(o) + ".jpg");
    WriteRawJpeg(jpg, j);
    ExpectReadsLikeOpenCv(jpg);
  }
  // Turned: the 9×5 PNG and the 24×16 JPEG with orientation 6 are 5×9 and 16×24.
  EXPECT_EQ(ReadImage(dir / "exif6.png", ImageReadMode::kGrayscale).size(), cv::Size(5, 9));
  EXPECT_EQ(ReadImage(dir / "exif6.jpg").size(), cv::Size(16, 24));
  EXPECT_EQ(ReadImage(dir / "exif6.jpg", ImageReadMode::kUnchanged).size(), cv::Size(24, 16));
}

// ---------------------------------------------------------------------------------------------
// JPEG reading.

TEST(ImageIo, JpegsReadAsOpenCvReadsThem) {
  const auto dir = testing::TempDir();
  const cv::Mat colour = RandomImage(61, 83, CV_8UC3, 13);
  const cv::Mat grey = RandomImage(61, 83, CV_8UC1, 14);
  ASSERT_TRUE(cv::imwrite((dir / "colour.jpg").string(), colour));
  ASSERT_TRUE(cv::imwrite((dir / "grey.jpg").string(), grey));
  ASSERT_TRUE(
      cv::imwrite((dir / "progressive.jpg").string(), colour, {cv::IMWRITE_JPEG_PROGRESSIVE, 1}));
  ASSERT_TRUE(cv::imwrite((dir / "q30.jpg").string(), colour, {cv::IMWRITE_JPEG_QUALITY, 30}));
  for (const char* name : {"colour.jpg", "grey.jpg", "progressive.jpg", "q30.jpg"})
    ExpectReadsLikeOpenCv(dir / name);
  // CMYK, through OpenCV's CMYK → BGR / grey formulas.
  WriteRawJpeg(dir / "cmyk.jpg", SmoothJpeg(40, 30, 4, JCS_CMYK));
  ExpectReadsLikeOpenCv(dir / "cmyk.jpg");
  // The repository's photographs: OpenCV's chessboard pairs and the Middlebury aloe.
  const auto real = testing::SourceDir() / "datasets/real";
  ExpectReadsLikeOpenCv(real / "opencv_stereo_calib_9x6/left01.jpg");
  ExpectReadsLikeOpenCv(real / "middlebury2006_aloe_opencv/aloeL.jpg");
}

TEST(ImageIo, RepositoryPngsReadAsOpenCvReadsThem) {
  const auto real = testing::SourceDir() / "datasets/real";
  for (const char* name :
       {"middlebury2001_tsukuba/left.png", "middlebury2001_tsukuba/groundtruth.png",
        "middlebury2003_cones/im2.png", "middlebury2003_cones/disp2.png"})
    ExpectReadsLikeOpenCv(real / name);
}

// ---------------------------------------------------------------------------------------------
// TIFF writing.

TEST(ImageIo, TiffReadBackByOpenCvBitForBit) {
  const auto dir = testing::TempDir();
  cv::Mat depth(300, 257, CV_32F);  // several strips
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.4f, 2.5f);
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x)
      depth.at<float>(y, x) = (x + y) % 11 == 0 ? std::numeric_limits<float>::quiet_NaN() : u(rng);
  const cv::Mat small = depth(cv::Rect(3, 4, 20, 10));  // one strip, not contiguous
  const cv::Mat grey8 = RandomImage(70, 90, CV_8UC1, 2), grey16 = RandomImage(70, 91, CV_16UC1, 3);
  struct Case {
    const char* name;
    cv::Mat image;
  };
  for (const Case& c : {Case{"depth.tiff", depth}, Case{"small.tif", small},
                        Case{"grey8.tiff", grey8}, Case{"grey16.tiff", grey16}}) {
    SCOPED_TRACE(c.name);
    WriteImageAtomic(dir / c.name, c.image);
    EXPECT_TRUE(
        SameImage(cv::imread((dir / c.name).string(), cv::IMREAD_UNCHANGED), c.image.clone()));
  }
}

// ---------------------------------------------------------------------------------------------
// Errors: InputError naming the file and what is wrong; never a crash.

TEST(ImageIo, MissingEmptyAndOtherFormatsNameTheFile) {
  const auto dir = testing::TempDir();
  const auto missing = dir / "missing.png";
  EXPECT_EQ(testing::InputErrorMessage([&] { ReadImage(missing); }),
            missing.string() + ": image not found");
  WriteBytes(dir / "empty.png", {});
  EXPECT_EQ(testing::InputErrorMessage([&] { ReadImage(dir / "empty.png"); }),
            (dir / "empty.png").string() + ": empty file, not an image");
  // A BMP cut short: recognised, handed to OpenCV through the plugin, which cannot decode it.
  std::vector<std::uint8_t> bmp;
  ASSERT_TRUE(cv::imencode(".bmp", RandomImage(4, 4, CV_8UC3, 1), bmp));
  bmp.resize(20);
  WriteBytes(dir / "image.bmp", bmp);
  EXPECT_EQ(testing::InputErrorMessage([&] { ReadImage(dir / "image.bmp"); }),
            (dir / "image.bmp").string() +
                ": a BMP file that OpenCV cannot decode (corrupt, truncated or an unsupported "
                "variant)");
  WriteBytes(dir / "notes.png", {'h', 'e', 'l', 'l', 'o'});
  EXPECT_EQ(testing::InputErrorMessage([&] { ReadImage(dir / "notes.png"); }),
            (dir / "notes.png").string() +
                ": not a known image format: first bytes 68 65 6c 6c that OpenCV cannot decode "
                "(corrupt, truncated or an unsupported variant)");
  EXPECT_EQ(testing::InputErrorMessage([&] { ReadImage(dir); }),
            dir.string() + ": image is not a regular file");
}

// Formats other than PNG and JPEG (Middlebury's PPM/PGM, BMP, TIFF from scientific cameras)
// are decoded by OpenCV's imgcodecs inside the video plugin: the same pixels as cv::imread.
TEST(ImageIo, OtherFormatsAreReadThroughThePluginAsCvImreadReadsThem) {
  const auto dir = testing::TempDir();
  struct Case {
    std::string file;
    cv::Mat image;
  };
  const std::vector<Case> cases = {
      {"grey.pgm", RandomImage(9, 7, CV_8UC1, 3)},
      {"colour.ppm", RandomImage(9, 7, CV_8UC3, 4)},
      {"colour.bmp", RandomImage(9, 7, CV_8UC3, 5)},
      {"grey16.tiff", RandomImage(9, 7, CV_16UC1, 6)},
      {"depth.tiff",
       [] {
         cv::Mat depth(9, 7, CV_32FC1);
         cv::randu(depth, 0.5, 2.0);  // metres
         depth.at<float>(2, 3) = std::numeric_limits<float>::quiet_NaN();
         return depth;
       }()},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file);
    ASSERT_TRUE(cv::imwrite((dir / c.file).string(), c.image));
    for (const auto& [mode, flags] : {std::pair{ImageReadMode::kColor, cv::IMREAD_COLOR},
                                      std::pair{ImageReadMode::kGrayscale, cv::IMREAD_GRAYSCALE},
                                      std::pair{ImageReadMode::kUnchanged, cv::IMREAD_UNCHANGED}}) {
      const cv::Mat expected = cv::imread((dir / c.file).string(), flags);
      if (expected.empty()) {  // float TIFF in colour or grey: OpenCV reads it unchanged only
        EXPECT_THAT(testing::InputErrorMessage([&] { ReadImage(dir / c.file, mode); }),
                    HasSubstr(c.file + ": a TIFF file that OpenCV cannot decode"));
        continue;
      }
      EXPECT_TRUE(SameImage(ReadImage(dir / c.file, mode), expected));
    }
  }
  // The bundled Middlebury teddy pair and its ground truth.
  const auto teddy = testing::SourceDir() / "datasets" / "real" / "middlebury2003_teddy";
  for (const char* file : {"im2.ppm", "disp2.pgm"})
    EXPECT_TRUE(SameImage(ReadImage(teddy / file, ImageReadMode::kUnchanged),
                          cv::imread((teddy / file).string(), cv::IMREAD_UNCHANGED)))
        << file;
}

TEST(ImageIo, TruncatedOrCorruptPngIsAnInputErrorNamingTheFile) {
  const auto dir = testing::TempDir();
  const std::vector<std::uint8_t> good = EncodePng(RandomImage(40, 50, CV_8UC3, 17), "good");
  // Cut inside the signature's aftermath, the IHDR, the IDAT, and just before IEND.
  for (std::size_t keep : {std::size_t{10}, std::size_t{20}, std::size_t{40}, good.size() / 2,
                           good.size() - 12, good.size() - 1}) {
    SCOPED_TRACE("kept " + std::to_string(keep) + " of " + std::to_string(good.size()));
    const auto path = dir / ("cut" + std::to_string(keep) + ".png");
    WriteBytes(path, std::vector<std::uint8_t>(good.begin(), good.begin() + keep));
    const std::string message = testing::InputErrorMessage([&] { ReadImage(path); });
    EXPECT_THAT(message, HasSubstr(path.string() + ": corrupt or truncated PNG: "));
    EXPECT_TRUE(cv::imread(path.string()).empty());  // OpenCV refuses them too
  }
  // A flipped byte in the image data: libpng's CRC check.
  std::vector<std::uint8_t> bad = good;
  bad[good.size() / 2] ^= 0x55;
  WriteBytes(dir / "flipped.png", bad);
  EXPECT_EQ(
      testing::InputErrorMessage([&] { ReadImage(dir / "flipped.png"); }),
      (dir / "flipped.png").string() + ": corrupt or truncated PNG: IDAT: incorrect data check");
  // A header claiming a width beyond libpng's limit.
  std::vector<std::uint8_t> wide = good;
  wide[16] = 0x7f;  // IHDR width, most significant byte
  WriteBytes(dir / "wide.png", wide);
  EXPECT_THAT(testing::InputErrorMessage([&] { ReadImage(dir / "wide.png"); }),
              HasSubstr((dir / "wide.png").string() + ": corrupt or truncated PNG: "));
}

TEST(ImageIo, TruncatedOrCorruptJpegIsAnInputErrorNamingTheFile) {
  const auto dir = testing::TempDir();
  ASSERT_TRUE(cv::imwrite((dir / "good.jpg").string(), RandomImage(64, 64, CV_8UC3, 19)));
  const std::vector<std::uint8_t> good = ReadBytes(dir / "good.jpg");
  WriteBytes(dir / "cut.jpg",
             std::vector<std::uint8_t>(good.begin(), good.begin() + good.size() / 2));
  EXPECT_EQ(testing::InputErrorMessage([&] { ReadImage(dir / "cut.jpg"); }),
            (dir / "cut.jpg").string() + ": truncated or corrupt JPEG: Premature end of JPEG file");
  WriteBytes(dir / "header.jpg", std::vector<std::uint8_t>(good.begin(), good.begin() + 30));
  EXPECT_THAT(testing::InputErrorMessage([&] { ReadImage(dir / "header.jpg"); }),
              HasSubstr((dir / "header.jpg").string() + ": corrupt JPEG: "));
  std::vector<std::uint8_t> no_frame = {0xff, 0xd8, 0xff, 0xd9};  // SOI then EOI
  WriteBytes(dir / "noframe.jpg", no_frame);
  EXPECT_EQ(testing::InputErrorMessage([&] { ReadImage(dir / "noframe.jpg"); }),
            (dir / "noframe.jpg").string() + ": corrupt JPEG: JPEG datastream contains no image");
}

TEST(ImageIo, WritingWhatAFormatCannotHoldNamesTheFile) {
  const auto dir = testing::TempDir();
  EXPECT_EQ(testing::InputErrorMessage(
                [&] { WritePng(dir / "f.png", cv::Mat(4, 4, CV_32FC1, cv::Scalar(0))); }),
            (dir / "f.png").string() +
                ": PNG holds 8- or 16-bit grey, BGR or BGRA (CV_8UC1/3/4, CV_16UC1/3/4), not "
                "CV_32FC1");
  EXPECT_EQ(testing::InputErrorMessage([&] { WritePng(dir / "e.png", cv::Mat()); }),
            (dir / "e.png").string() + ": cannot write an empty image as PNG");
  EXPECT_EQ(testing::InputErrorMessage(
                [&] { WriteImageAtomic(dir / "c.tiff", cv::Mat(2, 2, CV_8UC3, cv::Scalar(0))); }),
            (dir / "c.tiff").string() +
                ": TIFF is written for one channel of 8-bit, 16-bit or 32-bit float samples "
                "(CV_8UC1, CV_16UC1, CV_32FC1), not CV_8UC3");
  EXPECT_EQ(testing::InputErrorMessage(
                [&] { WriteImageAtomic(dir / "x.jpg", cv::Mat(2, 2, CV_8UC3, cv::Scalar(0))); }),
            (dir / "x.jpg").string() +
                ": images are written as PNG (.png) or TIFF (.tif, .tiff), not '.jpg'");
  EXPECT_EQ(testing::InputErrorMessage([&] {
              WritePng(dir / "no_such_folder" / "a.png", cv::Mat(2, 2, CV_8UC1, cv::Scalar(0)));
            }),
            (dir / "no_such_folder" / "a.png").string() +
                ": cannot write the file (folder missing or not writable, or disk full?)");
  EXPECT_TRUE(std::filesystem::is_empty(dir));  // nothing half-written, no temporary left
}

}  // namespace
}  // namespace drapelab::capture
