#include "capture/sources.h"

#include <filesystem>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include "capture/calibrate.h"
#include "capture/image_io.h"
#include "capture/video_plugin.h"
#include "core/atomic_file.h"
#include "core/error.h"

namespace drapelab::capture {

namespace {

cv::Mat ToBgr(const cv::Mat& m) {
  if (m.channels() == 3) return m;
  cv::Mat out;
  cv::cvtColor(m, out, m.channels() == 4 ? cv::COLOR_BGRA2BGR : cv::COLOR_GRAY2BGR);
  return out;
}

std::vector<std::filesystem::path> Expand(const std::string& pattern) {
  if (pattern.find_first_of("*?[") == std::string::npos) {
    RequireReadableFile(pattern, "image");
    return {pattern};
  }
  return ExpandGlob(pattern);
}

class ImagePairSource : public FrameSource {
 public:
  ImagePairSource(const std::string& l, const std::string& r, const std::string& t) {
    pairs_ = PairFiles(Expand(l), Expand(r));
    if (!t.empty()) {
      std::vector<std::filesystem::path> lefts;
      for (const auto& p : pairs_) lefts.push_back(p.first);
      const auto lt = PairFiles(lefts, Expand(t));
      for (const auto& p : lt) third_.push_back(p.second);
    }
  }
  bool Next(StereoFrame* f) override {
    if (next_ >= pairs_.size()) return false;
    const auto& [lp, rp] = pairs_[next_];
    f->left = ReadImage(lp, ImageReadMode::kColor);
    f->right = ReadImage(rp, ImageReadMode::kColor);
    DRAPELAB_CHECK_INPUT(f->left.size() == f->right.size(),
                         rp.string() << ": size " << f->right.cols << "×" << f->right.rows
                                     << " differs from " << lp.string() << " (" << f->left.cols
                                     << "×" << f->left.rows << ")");
    f->third = third_.empty() ? cv::Mat() : ReadImage(third_[next_], ImageReadMode::kColor);
    DRAPELAB_CHECK_INPUT(f->third.empty() || f->third.size() == f->left.size(),
                         third_[next_].string() << ": third view size differs from the left image");
    f->index = static_cast<int>(next_);
    f->name = lp.filename().string();
    ++next_;
    return true;
  }
  int FrameCount() const override { return static_cast<int>(pairs_.size()); }
  std::string Describe() const override {
    return std::to_string(pairs_.size()) + " image pair(s)" +
           (third_.empty() ? "" : " with a third view");
  }

 private:
  std::vector<std::pair<std::filesystem::path, std::filesystem::path>> pairs_;
  std::vector<std::filesystem::path> third_;
  size_t next_ = 0;
};

using StreamPtr = std::unique_ptr<VideoStream>;

StreamPtr OpenVideoOrThrow(const std::string& path) {
  RequireReadableFile(path, "video");
  StreamPtr stream(LoadVideoPlugin().open_file(path.c_str()));
  DRAPELAB_CHECK_INPUT(stream, path << ": cannot open video (unsupported container/codec?)");
  return stream;
}

class VideoPairSource : public FrameSource {
 public:
  VideoPairSource(const std::string& l, const std::string& r)
      : left_path_(l), right_path_(r), left_(OpenVideoOrThrow(l)), right_(OpenVideoOrThrow(r)) {
    const int nl = left_->FrameCount();
    const int nr = right_->FrameCount();
    count_ = nl > 0 && nr > 0 ? std::min(nl, nr) : -1;
  }
  bool Next(StereoFrame* f) override {
    cv::Mat l, r;
    const bool ok_l = left_->Read(&l), ok_r = right_->Read(&r);
    if (!ok_l || !ok_r || l.empty() || r.empty()) return false;
    DRAPELAB_CHECK_INPUT(l.size() == r.size(), right_path_ << ": frame " << index_
                                                           << " size differs from " << left_path_);
    f->left = ToBgr(l);
    f->right = ToBgr(r);
    f->third.release();
    f->index = index_;
    f->name = "frame " + std::to_string(index_);
    ++index_;
    return true;
  }
  int FrameCount() const override { return count_; }
  std::string Describe() const override { return "videos " + left_path_ + " + " + right_path_; }

 private:
  std::string left_path_, right_path_;
  StreamPtr left_, right_;
  int count_ = -1;
  int index_ = 0;
};

class SideBySideSource : public FrameSource {
 public:
  SideBySideSource(StreamPtr stream, std::string what, int count, int max_frames)
      : stream_(std::move(stream)),
        what_(std::move(what)),
        count_(count),
        max_frames_(max_frames) {}
  bool Next(StereoFrame* f) override {
    if (max_frames_ > 0 && index_ >= max_frames_) return false;
    cv::Mat frame;
    if (!stream_->Read(&frame) || frame.empty()) return false;
    SplitSideBySide(ToBgr(frame), &f->left, &f->right);
    f->third.release();
    f->index = index_;
    f->name = "frame " + std::to_string(index_);
    ++index_;
    return true;
  }
  int FrameCount() const override {
    return max_frames_ > 0 && count_ > 0 ? std::min(count_, max_frames_)
                                         : (max_frames_ > 0 ? max_frames_ : count_);
  }
  std::string Describe() const override { return what_; }

 private:
  StreamPtr stream_;
  std::string what_;
  int count_ = -1;
  int max_frames_ = 0;
  int index_ = 0;
};

StreamPtr OpenCameraOrThrow(int index, int width, int height) {
  const std::string node = "/dev/video" + std::to_string(index);
  std::error_code ec;
  DRAPELAB_CHECK_INPUT(std::filesystem::exists(node, ec),
                       "no camera at " << node
                                       << " (no such device node; 'drapelab devices' lists the "
                                          "cameras found)");
  StreamPtr stream(LoadVideoPlugin().open_device(index, width, height));
  DRAPELAB_CHECK_INPUT(stream, node << ": cannot open camera (busy, not a capture device, or no "
                                       "permission — see 'drapelab devices')");
  return stream;
}

StreamPtr OpenCaptureOrThrow(const std::string& source, const std::string& name) {
  DRAPELAB_CHECK_INPUT(!source.empty(), name << ": no capture source given");
  StreamPtr stream(LoadVideoPlugin().open_file(source.c_str()));
  DRAPELAB_CHECK_INPUT(stream, name << ": cannot open '" << source << "' as a capture");
  return stream;
}

/// Two live captures read as a pair (the camera path; see OpenCapturePair).
class CapturePairSource : public FrameSource {
 public:
  CapturePairSource(StreamPtr left, StreamPtr right, std::string left_name, std::string right_name,
                    int max_frames)
      : left_(std::move(left)),
        right_(std::move(right)),
        left_name_(std::move(left_name)),
        right_name_(std::move(right_name)),
        max_frames_(max_frames) {}
  bool Next(StereoFrame* f) override {
    if (max_frames_ > 0 && index_ >= max_frames_) return false;
    // Grab() both first, then Retrieve(): the two exposures are as close in time as V4L2 allows.
    if (!left_->Grab() || !right_->Grab()) return false;
    cv::Mat l, r;
    if (!left_->Retrieve(&l) || !right_->Retrieve(&r) || l.empty() || r.empty()) return false;
    DRAPELAB_CHECK_INPUT(l.size() == r.size(), left_name_ << " (" << l.cols << "×" << l.rows
                                                          << ") and " << right_name_ << " ("
                                                          << r.cols << "×" << r.rows
                                                          << ") deliver different frame sizes");
    f->left = ToBgr(l);
    f->right = ToBgr(r);
    f->third.release();
    f->index = index_;
    f->name = "frame " + std::to_string(index_);
    ++index_;
    return true;
  }
  int FrameCount() const override { return max_frames_ > 0 ? max_frames_ : -1; }
  std::string Describe() const override { return "cameras " + left_name_ + " + " + right_name_; }

 private:
  StreamPtr left_, right_;
  std::string left_name_, right_name_;
  int max_frames_ = 0;
  int index_ = 0;
};

}  // namespace

void SplitSideBySide(const cv::Mat& frame, cv::Mat* left, cv::Mat* right) {
  DRAPELAB_CHECK_INPUT(!frame.empty() && frame.cols % 2 == 0,
                       "side-by-side frame must have an even width, got " << frame.cols);
  const int w = frame.cols / 2;
  *left = frame(cv::Rect(0, 0, w, frame.rows)).clone();
  *right = frame(cv::Rect(w, 0, w, frame.rows)).clone();
}

std::unique_ptr<FrameSource> OpenImagePairs(const std::string& l, const std::string& r,
                                            const std::string& t) {
  return std::make_unique<ImagePairSource>(l, r, t);
}

std::unique_ptr<FrameSource> OpenVideoPair(const std::string& l, const std::string& r) {
  return std::make_unique<VideoPairSource>(l, r);
}

std::unique_ptr<FrameSource> OpenSideBySideVideo(const std::string& video) {
  StreamPtr stream = OpenVideoOrThrow(video);
  const int n = stream->FrameCount();
  return std::make_unique<SideBySideSource>(std::move(stream), "side-by-side video " + video,
                                            n > 0 ? n : -1, 0);
}

std::unique_ptr<FrameSource> OpenCameras(const CameraSourceOptions& o) {
  DRAPELAB_CHECK_INPUT(o.left_index >= 0, "camera index must be ≥ 0, got " << o.left_index);
  const std::string left_name = "/dev/video" + std::to_string(o.left_index);
  if (o.right_index < 0) {
    return std::make_unique<SideBySideSource>(
        OpenCameraOrThrow(o.left_index, o.width_px, o.height_px),
        "side-by-side camera " + left_name, -1, o.max_frames);
  }
  DRAPELAB_CHECK_INPUT(o.right_index != o.left_index,
                       "left and right camera indices are both " << o.left_index);
  StreamPtr left = OpenCameraOrThrow(o.left_index, o.width_px, o.height_px);
  StreamPtr right = OpenCameraOrThrow(o.right_index, o.width_px, o.height_px);
  return std::make_unique<CapturePairSource>(std::move(left), std::move(right), left_name,
                                             "/dev/video" + std::to_string(o.right_index),
                                             o.max_frames);
}

std::unique_ptr<FrameSource> OpenCapturePair(const std::string& left_source,
                                             const std::string& right_source,
                                             const std::string& left_name,
                                             const std::string& right_name, int max_frames) {
  StreamPtr left = OpenCaptureOrThrow(left_source, left_name);
  StreamPtr right = OpenCaptureOrThrow(right_source, right_name);
  return std::make_unique<CapturePairSource>(std::move(left), std::move(right), left_name,
                                             right_name, max_frames);
}

std::unique_ptr<FrameSource> OpenCaptureSideBySide(const std::string& source,
                                                   const std::string& name, int max_frames) {
  return std::make_unique<SideBySideSource>(OpenCaptureOrThrow(source, name),
                                            "side-by-side camera " + name, -1, max_frames);
}

}  // namespace drapelab::capture
