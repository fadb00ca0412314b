#include "capture/image_io.h"

#include <algorithm>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <jpeglib.h>
#include <new>
#include <png.h>
#include <zlib.h>
// jerror.h after jpeglib.h (it uses its types).
#include <jerror.h>

#include <opencv2/imgcodecs.hpp>  // the cv::IMREAD_* flags only (no imgcodecs call here)

#include "capture/video_plugin.h"
#include "core/atomic_file.h"
#include "core/error.h"

// libpng and libjpeg report errors with longjmp. No C++ object may be live in a frame that a
// longjmp skips (its destructor would not run), so every libpng/libjpeg call that can fail is
// made from a small function below that calls setjmp itself and holds only plain pointers and
// integers; the C++ objects (the cv::Mat, the owners of the libpng/libjpeg state) live in the
// callers, whose frames the longjmp never leaves.

namespace drapelab::capture {

namespace {

constexpr bool kLittleEndianHost = __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__;

// cv::imread's limits (CV_IO_MAX_IMAGE_WIDTH/HEIGHT/PIXELS): a corrupt header must not make us
// allocate gigabytes.
constexpr long long kMaxSide = 1 << 20;
constexpr long long kMaxPixels = 1LL << 30;

void CheckSize(long long width, long long height, const std::string& name, const char* format) {
  DRAPELAB_CHECK_INPUT(width > 0 && height > 0, name << ": " << format
                                                     << " header gives an empty image (" << width
                                                     << "×" << height << ")");
  DRAPELAB_CHECK_INPUT(width <= kMaxSide && height <= kMaxSide && width * height <= kMaxPixels,
                       name << ": " << format << " image is " << width << "×" << height
                            << " px, more than the 2^20 px a side and 2^30 px in all that are "
                               "read (corrupt header?)");
}

// ---------------------------------------------------------------------------------------------
// EXIF orientation, as OpenCV's ExifReader and ApplyExifOrientation do it.

/// The Orientation tag (0x0112) of the first IFD of a TIFF-structured EXIF block at `d`
/// (starting at its "II*\0" / "MM\0*" header), or 0 when absent or unreadable.
int ExifOrientation(const std::uint8_t* d, std::size_t n) {
  if (n < 8) return 0;
  bool little;
  if (d[0] == 'I' && d[1] == 'I') {
    little = true;
  } else if (d[0] == 'M' && d[1] == 'M') {
    little = false;
  } else {
    return 0;
  }
  auto u16 = [&](std::size_t o) -> unsigned {
    return little ? d[o] | d[o + 1] << 8 : d[o] << 8 | d[o + 1];
  };
  auto u32 = [&](std::size_t o) -> std::size_t {
    return little ? std::size_t{d[o]} | std::size_t{d[o + 1]} << 8 | std::size_t{d[o + 2]} << 16 |
                        std::size_t{d[o + 3]} << 24
                  : std::size_t{d[o]} << 24 | std::size_t{d[o + 1]} << 16 |
                        std::size_t{d[o + 2]} << 8 | std::size_t{d[o + 3]};
  };
  if (u16(2) != 42) return 0;
  const std::size_t ifd = u32(4);
  if (ifd > n || n - ifd < 2) return 0;
  const unsigned entries = u16(ifd);
  for (unsigned i = 0; i < entries; ++i) {
    const std::size_t e = ifd + 2 + 12 * std::size_t{i};
    if (e + 10 > n) return 0;
    if (u16(e) == 0x0112) return static_cast<int>(u16(e + 8));
  }
  return 0;
}

/// Turns `image` as EXIF orientation `o` (1–8; anything else: unchanged) asks.
void ApplyOrientation(int o, cv::Mat* image) {
  switch (o) {
    case 2:
      cv::flip(*image, *image, 1);
      break;
    case 3:
      cv::flip(*image, *image, -1);
      break;
    case 4:
      cv::flip(*image, *image, 0);
      break;
    case 5:
      cv::transpose(*image, *image);
      break;
    case 6:
      cv::transpose(*image, *image);
      cv::flip(*image, *image, 1);
      break;
    case 7:
      cv::transpose(*image, *image);
      cv::flip(*image, *image, -1);
      break;
    case 8:
      cv::transpose(*image, *image);
      cv::flip(*image, *image, 0);
      break;
    default:
      break;
  }
}

// ---------------------------------------------------------------------------------------------
// PNG reading.

/// libpng's I/O and error state for one read (plain data only).
struct PngSource {
  const std::uint8_t* data;
  std::size_t size;
  std::size_t pos;
  char message[256];
};

void PngReadBytes(png_structp png, png_bytep out, std::size_t n) {
  auto* s = static_cast<PngSource*>(png_get_io_ptr(png));
  if (n > s->size - s->pos) png_error(png, "the file ends early (truncated)");
  std::memcpy(out, s->data + s->pos, n);
  s->pos += n;
}

void PngOnError(png_structp png, png_const_charp message) {
  auto* s = static_cast<PngSource*>(png_get_error_ptr(png));
  std::snprintf(s->message, sizeof(s->message), "%s", message);
  png_longjmp(png, 1);
}

// Warnings (an ancillary chunk with a bad CRC, an unknown sRGB profile, ...) leave the pixels
// intact; cv::imread prints them and goes on, we go on silently.
void PngOnWarning(png_structp, png_const_charp) {}

/// Owns libpng's read state.
class PngReadState {
 public:
  explicit PngReadState(PngSource* source) {
    png_ = png_create_read_struct(PNG_LIBPNG_VER_STRING, source, PngOnError, PngOnWarning);
    if (png_) {
      info_ = png_create_info_struct(png_);
      end_ = png_create_info_struct(png_);
    }
    if (!png_ || !info_ || !end_) throw std::bad_alloc();
    png_set_read_fn(png_, source, PngReadBytes);
  }
  ~PngReadState() { png_destroy_read_struct(&png_, &info_, &end_); }
  PngReadState(const PngReadState&) = delete;
  PngReadState& operator=(const PngReadState&) = delete;
  png_structp png() const { return png_; }
  png_infop info() const { return info_; }
  png_infop end() const { return end_; }

 private:
  png_structp png_ = nullptr;
  png_infop info_ = nullptr;
  png_infop end_ = nullptr;
};

bool PngReadInfo(png_structp png, png_infop info) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_read_info(png, info);
  return true;
}

/// The transformations OpenCV 4.6's PngDecoder::readData asks of libpng for an output of
/// `channels` channels and 8-bit (`to_8bit`) or 16-bit samples.
bool PngSetTransforms(png_structp png, png_infop info, int color_type, int bit_depth, int channels,
                      bool to_8bit) {
  if (setjmp(png_jmpbuf(png))) return false;
  if (to_8bit && bit_depth == 16) {
    png_set_strip_16(png);
  } else if (kLittleEndianHost) {
    png_set_swap(png);
  }
  if (channels < 4) {
    png_set_strip_alpha(png);
  } else {
    png_set_tRNS_to_alpha(png);
  }
  if (color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if ((color_type & PNG_COLOR_MASK_COLOR) == 0 && bit_depth < 8)
    png_set_expand_gray_1_2_4_to_8(png);
  if ((color_type & PNG_COLOR_MASK_COLOR) && channels > 1) {
    png_set_bgr(png);
  } else if (channels > 1) {
    png_set_gray_to_rgb(png);
  } else {
    png_set_rgb_to_gray(png, PNG_ERROR_ACTION_NONE, 0.299, 0.587);
  }
  png_set_interlace_handling(png);
  png_read_update_info(png, info);
  return true;
}

bool PngReadRows(png_structp png, png_infop end, png_bytepp rows) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_read_image(png, rows);
  png_read_end(png, end);
  return true;
}

cv::Mat DecodePng(const std::uint8_t* data, std::size_t size, ImageReadMode mode,
                  const std::string& name) {
  PngSource source{data, size, 0, {}};
  PngReadState state(&source);
  png_structp png = state.png();
  DRAPELAB_CHECK_INPUT(PngReadInfo(png, state.info()),
                       name << ": corrupt or truncated PNG: " << source.message);
  png_uint_32 width = 0, height = 0;
  int bit_depth = 0, color_type = 0;
  png_get_IHDR(png, state.info(), &width, &height, &bit_depth, &color_type, nullptr, nullptr,
               nullptr);
  CheckSize(width, height, name, "PNG");

  // The stored layout, as OpenCV's PngDecoder::readHeader classifies it.
  int stored_channels = 1;
  if (color_type == PNG_COLOR_TYPE_RGB || color_type == PNG_COLOR_TYPE_PALETTE) {
    png_bytep trans = nullptr;
    int num_trans = 0;
    png_color_16p trans_values = nullptr;
    png_get_tRNS(png, state.info(), &trans, &num_trans, &trans_values);
    stored_channels = num_trans > 0 ? 4 : 3;
  } else if (color_type == PNG_COLOR_TYPE_GRAY_ALPHA || color_type == PNG_COLOR_TYPE_RGB_ALPHA) {
    stored_channels = 4;
  }
  int channels = stored_channels, depth = bit_depth == 16 ? CV_16U : CV_8U;
  if (mode == ImageReadMode::kColor) {
    channels = 3;
    depth = CV_8U;
  } else if (mode == ImageReadMode::kGrayscale) {
    channels = 1;
    depth = CV_8U;
  }
  DRAPELAB_CHECK_INPUT(
      PngSetTransforms(png, state.info(), color_type, bit_depth, channels, depth == CV_8U),
      name << ": corrupt PNG: " << source.message);
  cv::Mat image(static_cast<int>(height), static_cast<int>(width), CV_MAKETYPE(depth, channels));
  // libpng now delivers rows of exactly this size; anything else is a bug in the lines above.
  DRAPELAB_CHECK(png_get_rowbytes(png, state.info()) == image.cols * image.elemSize(),
                 name << ": libpng row of " << png_get_rowbytes(png, state.info())
                      << " bytes for a " << image.cols << "-pixel row of " << image.elemSize()
                      << "-byte pixels");
  std::vector<png_bytep> rows(image.rows);
  for (int y = 0; y < image.rows; ++y) rows[y] = image.ptr(y);
  DRAPELAB_CHECK_INPUT(PngReadRows(png, state.end(), rows.data()),
                       name << ": corrupt or truncated PNG: " << source.message);

  if (mode != ImageReadMode::kUnchanged) {
    png_uint_32 exif_size = 0;
    png_bytep exif = nullptr;
    if (png_get_valid(png, state.info(), PNG_INFO_eXIf)) {
      png_get_eXIf_1(png, state.info(), &exif_size, &exif);
    } else if (png_get_valid(png, state.end(), PNG_INFO_eXIf)) {
      png_get_eXIf_1(png, state.end(), &exif_size, &exif);
    }
    if (exif && exif_size > 0) ApplyOrientation(ExifOrientation(exif, exif_size), &image);
  }
  return image;
}

// ---------------------------------------------------------------------------------------------
// JPEG reading.

/// libjpeg's error manager for one read (plain data only; `pub` first, as libjpeg requires).
struct JpegErrors {
  jpeg_error_mgr pub;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
  char damage[JMSG_LENGTH_MAX];  ///< the first warning that means missing or lost data
};

void JpegOnError(j_common_ptr cinfo) {
  auto* e = reinterpret_cast<JpegErrors*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, e->message);
  std::longjmp(e->jump, 1);
}

// Warnings: libjpeg decodes on and fills what it could not read with grey. A file that ends
// early or whose entropy-coded data is damaged gives a picture that is partly made up, so those
// become an InputError after the decode (cv::imread prints the warning and returns the picture);
// the others (extraneous bytes before a marker, odd progression) leave the pixels intact.
void JpegOnMessage(j_common_ptr cinfo, int level) {
  if (level >= 0) return;  // trace messages
  auto* e = reinterpret_cast<JpegErrors*>(cinfo->err);
  const int code = cinfo->err->msg_code;
  if ((code == JWRN_JPEG_EOF || code == JWRN_HIT_MARKER || code == JWRN_MUST_RESYNC) &&
      e->damage[0] == '\0') {
    (*cinfo->err->format_message)(cinfo, e->damage);
  }
  cinfo->err->num_warnings++;
}

/// Owns libjpeg's decompressor.
class JpegReadState {
 public:
  JpegReadState() {
    std::memset(&cinfo_, 0, sizeof(cinfo_));
    std::memset(&errors_, 0, sizeof(errors_));
    cinfo_.err = jpeg_std_error(&errors_.pub);
    errors_.pub.error_exit = JpegOnError;
    errors_.pub.emit_message = JpegOnMessage;
  }
  ~JpegReadState() {
    if (created_) jpeg_destroy_decompress(&cinfo_);
  }
  JpegReadState(const JpegReadState&) = delete;
  JpegReadState& operator=(const JpegReadState&) = delete;
  jpeg_decompress_struct* cinfo() { return &cinfo_; }
  JpegErrors* errors() { return &errors_; }
  void set_created() { created_ = true; }

 private:
  jpeg_decompress_struct cinfo_;
  JpegErrors errors_;
  bool created_ = false;
};

bool JpegCreate(jpeg_decompress_struct* cinfo, JpegErrors* e) {
  if (setjmp(e->jump)) return false;
  jpeg_create_decompress(cinfo);
  return true;
}

bool JpegReadHeader(jpeg_decompress_struct* cinfo, JpegErrors* e, const std::uint8_t* data,
                    std::size_t size) {
  if (setjmp(e->jump)) return false;
  jpeg_mem_src(cinfo, data, static_cast<unsigned long>(size));
  jpeg_save_markers(cinfo, JPEG_APP0 + 1, 0xffff);
  jpeg_read_header(cinfo, TRUE);
  cinfo->scale_num = 1;
  cinfo->scale_denom = 1;
  jpeg_calc_output_dimensions(cinfo);
  return true;
}

/// OpenCV's icvCvt_CMYK2BGR_8u_C4C3R / icvCvt_CMYK2Gray_8u_C4C1R on one row.
void CmykRow(const std::uint8_t* cmyk, int width, int channels, std::uint8_t* out) {
  constexpr int kShift = 14;
  constexpr int kR = static_cast<int>(0.299 * (1 << kShift) + 0.5);
  constexpr int kG = static_cast<int>(0.587 * (1 << kShift) + 0.5);
  constexpr int kB = (1 << kShift) - kR - kG;
  for (int x = 0; x < width; ++x, cmyk += 4) {
    const int k = cmyk[3];
    const int c = k - ((255 - cmyk[0]) * k >> 8);
    const int m = k - ((255 - cmyk[1]) * k >> 8);
    const int y = k - ((255 - cmyk[2]) * k >> 8);
    if (channels == 3) {
      out[3 * x] = static_cast<std::uint8_t>(y);
      out[3 * x + 1] = static_cast<std::uint8_t>(m);
      out[3 * x + 2] = static_cast<std::uint8_t>(c);
    } else {
      out[x] =
          static_cast<std::uint8_t>((y * kB + m * kG + c * kR + (1 << (kShift - 1))) >> kShift);
    }
  }
}

/// Decodes every scanline into rows of `image_data` (`step` bytes apart); CMYK through
/// `cmyk_row` (4 × width bytes) and CmykRow.
bool JpegReadRows(jpeg_decompress_struct* cinfo, JpegErrors* e, std::uint8_t* image_data,
                  std::size_t step, int channels, std::uint8_t* cmyk_row) {
  if (setjmp(e->jump)) return false;
  jpeg_start_decompress(cinfo);
  const int height = static_cast<int>(cinfo->output_height);
  for (int y = 0; y < height; ++y) {
    std::uint8_t* row = image_data + y * step;
    JSAMPROW target = cmyk_row ? cmyk_row : row;
    if (jpeg_read_scanlines(cinfo, &target, 1) != 1) {
      std::snprintf(e->message, sizeof(e->message), "no data for row %d of %d", y, height);
      return false;
    }
    if (cmyk_row) CmykRow(cmyk_row, static_cast<int>(cinfo->output_width), channels, row);
  }
  jpeg_finish_decompress(cinfo);
  return true;
}

/// The orientation in the first APP1 marker (OpenCV takes the first APP1 for EXIF, skipping the
/// 6 bytes "Exif\0\0"), or 0.
int JpegExifOrientation(const jpeg_decompress_struct* cinfo) {
  for (jpeg_saved_marker_ptr m = cinfo->marker_list; m; m = m->next) {
    if (m->marker != JPEG_APP0 + 1) continue;
    return m->data_length > 6 ? ExifOrientation(m->data + 6, m->data_length - 6) : 0;
  }
  return 0;
}

cv::Mat DecodeJpeg(const std::uint8_t* data, std::size_t size, ImageReadMode mode,
                   const std::string& name) {
  JpegReadState state;
  jpeg_decompress_struct* cinfo = state.cinfo();
  JpegErrors* e = state.errors();
  DRAPELAB_CHECK_INPUT(JpegCreate(cinfo, e), name << ": cannot start libjpeg: " << e->message);
  state.set_created();
  DRAPELAB_CHECK_INPUT(JpegReadHeader(cinfo, e, data, size),
                       name << ": corrupt JPEG: " << e->message);
  CheckSize(cinfo->output_width, cinfo->output_height, name, "JPEG");
  // Now: the saved markers are freed with the image memory by jpeg_finish_decompress.
  const int orientation = JpegExifOrientation(cinfo);
  const bool four = cinfo->num_components == 4;  // CMYK or YCCK
  int channels = 1;
  if (mode == ImageReadMode::kColor) {
    channels = 3;
  } else if (mode == ImageReadMode::kUnchanged) {
    channels = cinfo->num_components > 1 ? 3 : 1;
  }
  if (four) {
    cinfo->out_color_space = JCS_CMYK;
    cinfo->out_color_components = 4;
  } else {
    cinfo->out_color_space = channels == 3 ? JCS_EXT_BGR : JCS_GRAYSCALE;
    cinfo->out_color_components = channels;
  }
  cv::Mat image(static_cast<int>(cinfo->output_height), static_cast<int>(cinfo->output_width),
                CV_MAKETYPE(CV_8U, channels));
  std::vector<std::uint8_t> cmyk(four ? 4 * std::size_t{cinfo->output_width} : 0);
  DRAPELAB_CHECK_INPUT(
      JpegReadRows(cinfo, e, image.data, image.step, channels, four ? cmyk.data() : nullptr),
      name << ": corrupt JPEG: " << e->message);
  DRAPELAB_CHECK_INPUT(e->damage[0] == '\0', name << ": truncated or corrupt JPEG: " << e->damage);
  if (mode != ImageReadMode::kUnchanged) ApplyOrientation(orientation, &image);
  return image;
}

/// What a file that is neither PNG nor JPEG seems to be, from its first bytes.
std::string DescribeOtherFormat(const std::uint8_t* d, std::size_t n) {
  auto starts = [&](const char* magic) {
    const std::size_t m = std::strlen(magic);
    return n >= m && std::memcmp(d, magic, m) == 0;
  };
  if (starts("II*") || starts("MM")) return "a TIFF file";
  if (starts("BM")) return "a BMP file";
  if (starts("GIF8")) return "a GIF file";
  if (n >= 12 && starts("RIFF") && std::memcmp(d + 8, "WEBP", 4) == 0) return "a WebP file";
  if (n >= 2 && d[0] == 'P' && d[1] >= '1' && d[1] <= '7') return "a PNM (PBM/PGM/PPM) file";
  if (n >= 12 && std::memcmp(d + 4, "ftyp", 4) == 0) return "an ISO media (HEIF/AVIF/MP4) file";
  char hex[64];
  std::snprintf(hex, sizeof(hex), "first bytes %02x %02x %02x %02x", n > 0 ? d[0] : 0,
                n > 1 ? d[1] : 0, n > 2 ? d[2] : 0, n > 3 ? d[3] : 0);
  return std::string("not a known image format: ") + hex;
}

// ---------------------------------------------------------------------------------------------
// PNG writing.

struct PngSink {
  std::vector<std::uint8_t>* bytes;
  char message[256];
};

void PngWriteBytes(png_structp png, png_bytep data, std::size_t n) {
  auto* sink = static_cast<PngSink*>(png_get_io_ptr(png));
  bool ok = true;
  try {
    sink->bytes->insert(sink->bytes->end(), data, data + n);
  } catch (const std::bad_alloc&) {
    ok = false;
  }
  if (!ok) png_error(png, "out of memory");
}

void PngFlush(png_structp) {}

void PngOnWriteError(png_structp png, png_const_charp message) {
  auto* sink = static_cast<PngSink*>(png_get_error_ptr(png));
  std::snprintf(sink->message, sizeof(sink->message), "%s", message);
  png_longjmp(png, 1);
}

/// Owns libpng's write state.
class PngWriteState {
 public:
  explicit PngWriteState(PngSink* sink) {
    png_ = png_create_write_struct(PNG_LIBPNG_VER_STRING, sink, PngOnWriteError, PngOnWarning);
    if (png_) info_ = png_create_info_struct(png_);
    if (!png_ || !info_) throw std::bad_alloc();
  }
  ~PngWriteState() { png_destroy_write_struct(&png_, &info_); }
  PngWriteState(const PngWriteState&) = delete;
  PngWriteState& operator=(const PngWriteState&) = delete;
  png_structp png() const { return png_; }
  png_infop info() const { return info_; }

 private:
  png_structp png_ = nullptr;
  png_infop info_ = nullptr;
};

/// What OpenCV 4.6's PngEncoder::write does without parameters.
bool PngWriteAll(png_structp png, png_infop info, PngSink* sink, png_uint_32 width,
                 png_uint_32 height, int bit_depth, int color_type, png_bytepp rows) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_set_write_fn(png, sink, PngWriteBytes, PngFlush);
  png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
  png_set_compression_level(png, Z_BEST_SPEED);
  png_set_compression_strategy(png, Z_RLE);
  png_set_IHDR(png, info, width, height, bit_depth, color_type, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  png_set_bgr(png);
  if (kLittleEndianHost) png_set_swap(png);
  png_write_image(png, rows);
  png_write_end(png, info);
  return true;
}

std::string TypeName(const cv::Mat& image) {
  static const char* const kDepths[] = {"8U", "8S", "16U", "16S", "32S", "32F", "64F", "16F"};
  return std::string("CV_") + kDepths[image.depth() & 7] + "C" + std::to_string(image.channels());
}

// ---------------------------------------------------------------------------------------------
// TIFF writing.

/// Fills a buffer of known size front to back.
class ByteWriter {
 public:
  explicit ByteWriter(std::vector<std::uint8_t>* out) : out_(out) {}
  void Bytes(const void* data, std::size_t n) {
    DRAPELAB_CHECK(pos_ + n <= out_->size(), "TIFF layout: " << pos_ + n << " > " << out_->size());
    std::memcpy(out_->data() + pos_, data, n);
    pos_ += n;
  }
  template <typename T>
  void Value(T value) {
    Bytes(&value, sizeof(T));
  }
  std::size_t pos() const { return pos_; }

 private:
  std::vector<std::uint8_t>* out_;
  std::size_t pos_ = 0;
};

}  // namespace

cv::Mat DecodeImage(const std::uint8_t* data, std::size_t size, ImageReadMode mode,
                    const std::string& name) {
  DRAPELAB_CHECK_INPUT(size > 0, name << ": empty file, not an image");
  static const std::uint8_t kPngSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (size >= 8 && std::memcmp(data, kPngSignature, 8) == 0)
    return DecodePng(data, size, mode, name);
  if (size >= 3 && data[0] == 0xff && data[1] == 0xd8 && data[2] == 0xff)
    return DecodeJpeg(data, size, mode, name);
  // Other formats through OpenCV's imgcodecs in the video plugin (loaded only now).
  const std::string format = DescribeOtherFormat(data, size);
  const VideoPluginApi* api = nullptr;
  try {
    api = &LoadVideoPlugin();
  } catch (const FailureError& e) {
    throw InputError(name + ": " + format + "; drapelab reads PNG and JPEG itself and other " +
                     "formats through its plugin, which is not available (convert the file to " +
                     "PNG): " + e.what());
  }
  const int flags = mode == ImageReadMode::kColor       ? cv::IMREAD_COLOR
                    : mode == ImageReadMode::kGrayscale ? cv::IMREAD_GRAYSCALE
                                                        : cv::IMREAD_UNCHANGED;
  cv::Mat image;
  DRAPELAB_CHECK_INPUT(api->decode_image(data, size, flags, &image),
                       name << ": " << format << " that OpenCV cannot decode (corrupt, truncated "
                            << "or an unsupported variant)");
  return image;
}

cv::Mat ReadImage(const std::filesystem::path& path, ImageReadMode mode) {
  RequireReadableFile(path, "image");
  std::ifstream f(path, std::ios::binary);
  const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(f)),
                                        std::istreambuf_iterator<char>());
  DRAPELAB_CHECK_INPUT(!f.bad(), path.string() << ": read error");
  return DecodeImage(bytes.data(), bytes.size(), mode, path.string());
}

std::vector<std::uint8_t> EncodePng(const cv::Mat& image, const std::string& name) {
  DRAPELAB_CHECK_INPUT(!image.empty(), name << ": cannot write an empty image as PNG");
  const int channels = image.channels();
  DRAPELAB_CHECK_INPUT(
      (image.depth() == CV_8U || image.depth() == CV_16U) &&
          (channels == 1 || channels == 3 || channels == 4),
      name << ": PNG holds 8- or 16-bit grey, BGR or BGRA (CV_8UC1/3/4, CV_16UC1/3/4), not "
           << TypeName(image));
  std::vector<std::uint8_t> bytes;
  bytes.reserve(image.total() * image.elemSize() / 2 + 1024);
  PngSink sink{&bytes, {}};
  PngWriteState state(&sink);
  std::vector<png_bytep> rows(image.rows);
  // libpng copies each row before its transformations (BGR order, byte swap) touch it.
  for (int y = 0; y < image.rows; ++y) rows[y] = const_cast<png_bytep>(image.ptr(y));
  const int color_type = channels == 1   ? PNG_COLOR_TYPE_GRAY
                         : channels == 3 ? PNG_COLOR_TYPE_RGB
                                         : PNG_COLOR_TYPE_RGB_ALPHA;
  DRAPELAB_CHECK_INPUT(PngWriteAll(state.png(), state.info(), &sink, image.cols, image.rows,
                                   image.depth() == CV_8U ? 8 : 16, color_type, rows.data()),
                       name << ": cannot encode PNG: " << sink.message);
  return bytes;
}

std::vector<std::uint8_t> EncodeTiff(const cv::Mat& image, const std::string& name) {
  DRAPELAB_CHECK_INPUT(!image.empty(), name << ": cannot write an empty image as TIFF");
  DRAPELAB_CHECK_INPUT(
      image.channels() == 1 &&
          (image.depth() == CV_8U || image.depth() == CV_16U || image.depth() == CV_32F),
      name << ": TIFF is written for one channel of 8-bit, 16-bit or 32-bit "
              "float samples (CV_8UC1, CV_16UC1, CV_32FC1), not "
           << TypeName(image));
  const std::size_t row_bytes = image.cols * image.elemSize();
  const std::uint32_t rows_per_strip =
      static_cast<std::uint32_t>(std::max<std::size_t>(1, (64 * 1024) / row_bytes));
  const std::uint32_t strips = (image.rows + rows_per_strip - 1) / rows_per_strip;
  const std::size_t data_bytes = row_bytes * image.rows;
  constexpr int kEntries = 14;
  const std::size_t ifd_offset = 8 + data_bytes + (data_bytes & 1);  // word-aligned
  const std::size_t ifd_bytes = 2 + 12 * kEntries + 4;
  const std::size_t resolution_offset = ifd_offset + ifd_bytes;  // two RATIONALs, 16 bytes
  const std::size_t offsets_offset = resolution_offset + 16;     // when strips > 1
  const std::size_t counts_offset = offsets_offset + 4 * strips;
  DRAPELAB_CHECK_INPUT(counts_offset + 4 * strips < (std::size_t{1} << 32),
                       name << ": " << image.cols << "×" << image.rows
                            << " image is too large for a TIFF file (4 GiB)");

  std::vector<std::uint8_t> out(strips > 1 ? counts_offset + 4 * strips : offsets_offset, 0);
  ByteWriter w(&out);
  w.Bytes(kLittleEndianHost ? "II" : "MM", 2);  // the values below are in this machine's order
  w.Value<std::uint16_t>(42);
  w.Value<std::uint32_t>(static_cast<std::uint32_t>(ifd_offset));
  for (int y = 0; y < image.rows; ++y) w.Bytes(image.ptr(y), row_bytes);
  if (data_bytes & 1) w.Value<std::uint8_t>(0);

  constexpr std::uint16_t kShort = 3, kLong = 4, kRational = 5;
  auto entry = [&](std::uint16_t tag, std::uint16_t type, std::uint32_t count,
                   std::uint32_t value) {
    w.Value(tag);
    w.Value(type);
    w.Value(count);
    if (type == kShort && count == 1) {  // left-justified in the 4-byte field
      w.Value<std::uint16_t>(static_cast<std::uint16_t>(value));
      w.Value<std::uint16_t>(0);
    } else {
      w.Value(value);
    }
  };
  const auto bits = static_cast<std::uint32_t>(8 * image.elemSize());
  w.Value<std::uint16_t>(kEntries);
  entry(256, kLong, 1, image.cols);  // ImageWidth
  entry(257, kLong, 1, image.rows);  // ImageLength
  entry(258, kShort, 1, bits);       // BitsPerSample
  entry(259, kShort, 1, 1);          // Compression: none
  entry(262, kShort, 1, 1);          // PhotometricInterpretation: BlackIsZero
  entry(273, kLong, strips,          // StripOffsets (the value itself when there is one)
        strips == 1 ? 8 : static_cast<std::uint32_t>(offsets_offset));
  entry(277, kShort, 1, 1);              // SamplesPerPixel
  entry(278, kLong, 1, rows_per_strip);  // RowsPerStrip
  entry(279, kLong, strips,              // StripByteCounts
        static_cast<std::uint32_t>(strips == 1 ? data_bytes : counts_offset));
  entry(282, kRational, 1, static_cast<std::uint32_t>(resolution_offset));      // XResolution
  entry(283, kRational, 1, static_cast<std::uint32_t>(resolution_offset + 8));  // YResolution
  entry(284, kShort, 1, 1);                                // PlanarConfiguration: chunky
  entry(296, kShort, 1, 1);                                // ResolutionUnit: none
  entry(339, kShort, 1, image.depth() == CV_32F ? 3 : 1);  // SampleFormat: IEEE float / uint
  w.Value<std::uint32_t>(0);                               // no next IFD
  for (int i = 0; i < 4; ++i) w.Value<std::uint32_t>(1);   // X and Y: 1/1 pixel per unit
  if (strips > 1) {
    for (std::uint32_t s = 0; s < strips; ++s)
      w.Value(static_cast<std::uint32_t>(8 + s * rows_per_strip * row_bytes));
    for (std::uint32_t s = 0; s < strips; ++s) {
      const std::uint32_t n =
          std::min<std::uint32_t>(rows_per_strip, image.rows - s * rows_per_strip);
      w.Value(static_cast<std::uint32_t>(n * row_bytes));
    }
  }
  DRAPELAB_CHECK(w.pos() == out.size(), "TIFF layout: wrote " << w.pos() << " of " << out.size());
  return out;
}

void WriteFileBytes(const std::filesystem::path& path, const std::vector<std::uint8_t>& bytes) {
  bool ok;
  {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    ok = f.good();
    if (ok) {
      f.write(reinterpret_cast<const char*>(bytes.data()),
              static_cast<std::streamsize>(bytes.size()));
      f.close();
      ok = f.good();
    }
  }
  if (!ok) {
    std::error_code ec;
    std::filesystem::remove(path, ec);
    throw InputError(path.string() +
                     ": cannot write the file (folder missing or not writable, "
                     "or disk full?)");
  }
}

void WritePng(const std::filesystem::path& path, const cv::Mat& image) {
  WriteFileBytes(path, EncodePng(image, path.string()));
}

}  // namespace drapelab::capture
