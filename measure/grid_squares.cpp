// Stages 1 and 2 of the grid detection: squares (watershed) and neighbourhoods.
#include <algorithm>
#include <climits>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "measure/chamfer.h"
#include "measure/grid_detection.h"

namespace drapelab::measure {

std::string_view ToString(LineChannel channel) {
  switch (channel) {
    case LineChannel::kAuto:
      return "auto";
    case LineChannel::kRed:
      return "red";
    case LineChannel::kGreen:
      return "green";
    case LineChannel::kBlue:
      return "blue";
    case LineChannel::kGray:
      return "gray";
  }
  return "auto";
}

LineChannel LineChannelFromString(std::string_view name, const std::string& what) {
  for (LineChannel c : {LineChannel::kAuto, LineChannel::kRed, LineChannel::kGreen,
                        LineChannel::kBlue, LineChannel::kGray}) {
    if (name == ToString(c)) return c;
  }
  throw InputError(what + ": unknown channel '" + std::string(name) +
                   "' (expected auto, red, green, blue or gray)");
}

void SquareDetectionOptions::Check() const {
  DRAPELAB_CHECK_INPUT(pitch_px >= 0 && std::isfinite(pitch_px), "squares.pitch_px must be ≥ 0");
  DRAPELAB_CHECK_INPUT(h_minima >= 1 && h_minima <= 254, "squares.h_minima must be in [1, 254]");
  for (int h : retry_h_minima)
    DRAPELAB_CHECK_INPUT(h >= 1 && h <= 254, "squares.retry_h_minima must be in [1, 254]");
  DRAPELAB_CHECK_INPUT(retry_h_minima_every_basin >= 0 && retry_h_minima_every_basin <= 254,
                       "squares.retry_h_minima_every_basin must be in [0, 254]");
  DRAPELAB_CHECK_INPUT(line_threshold >= 1 && line_threshold <= 254,
                       "squares.line_threshold must be in [1, 254]");
  DRAPELAB_CHECK_INPUT(min_contrast >= 0 && min_contrast < 255,
                       "squares.min_contrast out of range");
  DRAPELAB_CHECK_INPUT(min_area_ratio > 0 && min_area_ratio < 1,
                       "squares.min_area_ratio must be in (0,1)");
  DRAPELAB_CHECK_INPUT(max_area_ratio > 1, "squares.max_area_ratio must be > 1");
  DRAPELAB_CHECK_INPUT(max_elongation > 1, "squares.max_elongation must be > 1");
  DRAPELAB_CHECK_INPUT(mask_dilation_px >= 0, "squares.mask_dilation_px must be ≥ 0");
  DRAPELAB_CHECK_INPUT(min_inside_mask > 0 && min_inside_mask <= 1,
                       "squares.min_inside_mask must be in (0,1]");
}

void NeighbourhoodOptions::Check() const {
  DRAPELAB_CHECK_INPUT(edge_margin_px > 0 && corner_margin_px > edge_margin_px,
                       "neighbourhoods: need 0 < edge_margin_px < corner_margin_px");
  DRAPELAB_CHECK_INPUT(min_edge_overlap > 0 && min_edge_overlap < 1,
                       "neighbourhoods.min_edge_overlap must be in (0,1)");
}

int SquareSet::SquareAt(const Vector2d& px) const {
  if (!(px.x() > -0.5 && px.y() > -0.5 && px.x() < labels.cols - 0.5 && px.y() < labels.rows - 0.5))
    return -1;
  return labels.at<int>(static_cast<int>(std::lround(px.y())),
                        static_cast<int>(std::lround(px.x()))) -
         1;
}

std::string SquareSet::BriefReport() const {
  std::ostringstream s;
  s << squares.size() << " squares (channel " << ToString(channel_used) << ", pitch ≈ "
    << std::round(pitch_px * 10) / 10 << " px, " << num_markers << " markers; rejected "
    << num_rejected_small << " small, " << num_rejected_mask << " off the cloth, "
    << num_rejected_large << " merged/elongated; " << num_split << " split)";
  // Most of the grid's basins outside the mask: the mask, not the image, lacks the grid.
  if (num_rejected_mask > static_cast<int>(squares.size()))
    s << "; most squares lie off the cloth mask (check the capture's --depth-range, or give "
         "capture the mask with --mask)";
  return s.str();
}

namespace {

// Morphological reconstruction by erosion of `marker` (≥ mask pointwise) above `mask`, 8-bit,
// 8-connectivity: Vincent's hybrid algorithm (IEEE TIP 2(2), 1993) — a forward and a backward
// raster scan, then a FIFO propagation. Both images are padded by one pixel of 255.
cv::Mat ReconstructByErosion(const cv::Mat& marker, const cv::Mat& mask) {
  cv::Mat J, I;
  cv::copyMakeBorder(marker, J, 1, 1, 1, 1, cv::BORDER_CONSTANT, cv::Scalar(255));
  cv::copyMakeBorder(mask, I, 1, 1, 1, 1, cv::BORDER_CONSTANT, cv::Scalar(255));
  const int W = J.cols, H = J.rows;
  uint8_t* j = J.ptr<uint8_t>();
  const uint8_t* m = I.ptr<uint8_t>();
  const int off_next[4] = {1, W + 1, W, W - 1};  // anti-raster predecessors
  const int off_all[8] = {-W - 1, -W, -W + 1, -1, 1, W - 1, W, W + 1};
  // Forward scan. The three predecessors in the row above are final: their minimum with the
  // pixel itself is taken for the whole row first (vectorisable), the left one in sequence.
  std::vector<uint8_t> row_min(W);
  for (int y = 1; y < H - 1; ++y) {
    uint8_t* r = j + y * W;
    const uint8_t* up = r - W;
    const uint8_t* mr = m + y * W;
    for (int x = 1; x < W - 1; ++x)
      row_min[x] = std::min(std::min(up[x - 1], up[x]), std::min(up[x + 1], r[x]));
    for (int x = 1; x < W - 1; ++x) r[x] = std::max(std::min(row_min[x], r[x - 1]), mr[x]);
  }
  // The FIFO: a vector read from `head` (no allocation per block, as a deque makes).
  std::vector<int> queue;
  queue.reserve(static_cast<size_t>(W) * 4);
  for (int y = H - 2; y >= 1; --y) {
    uint8_t* r = j + y * W;
    const uint8_t* down = r + W;
    const uint8_t* mr = m + y * W;
    for (int x = 1; x < W - 1; ++x)
      row_min[x] = std::min(std::min(down[x - 1], down[x]), std::min(down[x + 1], r[x]));
    for (int x = W - 2; x >= 1; --x) {
      const int p = y * W + x;
      const uint8_t v = std::max(std::min(row_min[x], r[x + 1]), mr[x]);
      r[x] = v;
      for (int o : off_next) {
        const int q = p + o;
        if (j[q] > v && j[q] > m[q]) {
          queue.push_back(p);
          break;
        }
      }
    }
  }
  for (size_t head = 0; head < queue.size(); ++head) {
    const int p = queue[head];
    for (int o : off_all) {
      const int q = p + o;
      if (j[q] > j[p] && m[q] != j[q]) {
        j[q] = std::max(j[p], m[q]);
        queue.push_back(q);
      }
    }
  }
  return J(cv::Rect(1, 1, W - 2, H - 2)).clone();
}

// Extended minima of depth h (Soille, Morphological Image Analysis, 6.3.5): regional minima of
// the h-minima transform HMIN_h(f) = R^ε_f(f + h). Returns a CV_8UC1 0/255 mask.
cv::Mat ExtendedMinima(const cv::Mat& f, int h) {
  cv::Mat fh;
  cv::add(f, cv::Scalar(h), fh);  // saturating
  const cv::Mat hmin = ReconstructByErosion(fh, f);
  cv::Mat hmin1;
  cv::add(hmin, cv::Scalar(1), hmin1);
  const cv::Mat rec = ReconstructByErosion(hmin1, hmin);
  cv::Mat minima;
  cv::compare(rec, hmin, minima, cv::CMP_GT);
  return minima;
}

cv::Mat ExtractChannel(const cv::Mat& bgr, LineChannel channel) {
  cv::Mat out;
  switch (channel) {
    case LineChannel::kBlue:
      cv::extractChannel(bgr, out, 0);
      break;
    case LineChannel::kGreen:
      cv::extractChannel(bgr, out, 1);
      break;
    case LineChannel::kRed:
      cv::extractChannel(bgr, out, 2);
      break;
    case LineChannel::kGray:
    case LineChannel::kAuto:
      cv::cvtColor(bgr, out, cv::COLOR_BGR2GRAY);
      break;
  }
  return out;
}

// Local contrast range (max − min over a k×k window) and the local max, for one channel.
void LocalRange(const cv::Mat& c, int k, cv::Mat* local_max, cv::Mat* local_min) {
  const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(k, k));
  cv::dilate(c, *local_max, kernel);
  cv::erode(c, *local_min, kernel);
  // Smooth the piecewise-constant max/min so the response has no blocky steps.
  cv::blur(*local_max, *local_max, cv::Size(k, k));
  cv::blur(*local_min, *local_min, cv::Size(k, k));
}

LineChannel ChooseChannel(const cv::Mat& bgr, const cv::Mat& mask, double pitch_px) {
  // On a 1/2-resolution copy: the channel with the largest mean local range on the cloth.
  cv::Mat small, small_mask;
  cv::resize(bgr, small, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  cv::resize(mask, small_mask, small.size(), 0, 0, cv::INTER_NEAREST);
  const int k = std::max(3, static_cast<int>(std::lround(0.75 * pitch_px)) | 1);
  LineChannel best = LineChannel::kRed;
  double best_range = -1;
  for (LineChannel c : {LineChannel::kRed, LineChannel::kGreen, LineChannel::kBlue}) {
    cv::Mat ch = ExtractChannel(small, c), mx, mn;
    const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(k, k));
    cv::dilate(ch, mx, kernel);
    cv::erode(ch, mn, kernel);
    cv::Mat range;
    cv::subtract(mx, mn, range);
    const double r = cv::mean(range, small_mask)[0];
    if (r > best_range) {
      best_range = r;
      best = c;
    }
  }
  return best;
}

struct BasinStats {
  int64_t area = 0, inside = 0;
  double sx = 0, sy = 0, sxx = 0, syy = 0, sxy = 0;
  int x0 = INT_MAX, y0 = INT_MAX, x1 = -1, y1 = -1;
  bool touches_border = false;  // touches the edge of the worked box (DetectSquares)
  double Elongation() const {
    if (area < 3) return 1e9;
    const double mx = sx / area, my = sy / area;
    const double cxx = sxx / area - mx * mx, cyy = syy / area - my * my, cxy = sxy / area - mx * my;
    const double tr = cxx + cyy, det = cxx * cyy - cxy * cxy;
    const double disc = std::sqrt(std::max(0.0, tr * tr / 4 - det));
    const double l1 = tr / 2 + disc, l2 = tr / 2 - disc;
    return l2 <= 1e-9 ? 1e9 : std::sqrt(l1 / l2);
  }
};

std::vector<BasinStats> ComputeBasinStats(const cv::Mat& basins, int num_basins,
                                          const cv::Mat& response, int line_threshold,
                                          const cv::Mat& dilated_mask) {
  std::vector<BasinStats> stats(num_basins + 1);
  for (int y = 0; y < basins.rows; ++y) {
    const int* b = basins.ptr<int>(y);
    const uint8_t* r = response.ptr<uint8_t>(y);
    const uint8_t* m = dilated_mask.ptr<uint8_t>(y);
    for (int x = 0; x < basins.cols; ++x) {
      const int id = b[x];
      if (id <= 0 || id > num_basins || r[x] >= line_threshold) continue;
      BasinStats& s = stats[id];
      ++s.area;
      if (m[x]) ++s.inside;
      s.sx += x;
      s.sy += y;
      s.sxx += double(x) * x;
      s.syy += double(y) * y;
      s.sxy += double(x) * y;
      s.x0 = std::min(s.x0, x);
      s.y0 = std::min(s.y0, y);
      s.x1 = std::max(s.x1, x);
      s.y1 = std::max(s.y1, y);
      if (x == 0 || y == 0 || x == basins.cols - 1 || y == basins.rows - 1) s.touches_border = true;
    }
  }
  return stats;
}

}  // namespace

namespace {

// The median distance from each square's centroid to the nearest other's, pixels (0 for fewer
// than two squares): the pitch, on a lattice of squares.
double MedianNearestCentroidDistance(const std::vector<Square>& squares) {
  std::vector<double> nearest;
  for (size_t a = 0; a < squares.size(); ++a) {
    double best = std::numeric_limits<double>::infinity();
    for (size_t b = 0; b < squares.size(); ++b)
      if (a != b) best = std::min(best, (squares[a].centroid_px - squares[b].centroid_px).norm());
    if (std::isfinite(best)) nearest.push_back(best);
  }
  if (nearest.empty()) return 0;
  std::nth_element(nearest.begin(), nearest.begin() + nearest.size() / 2, nearest.end());
  return nearest[nearest.size() / 2];
}

SquareSet DetectSquaresOnce(const cv::Mat& color_bgr, const cv::Mat& mask_in, const GridSpec& grid,
                            const SquareDetectionOptions& options);

}  // namespace

SquareSet DetectSquares(const cv::Mat& color_bgr, const cv::Mat& mask_in, const GridSpec& grid,
                        const SquareDetectionOptions& options) {
  SquareSet out = DetectSquaresOnce(color_bgr, mask_in, grid, options);
  if (options.pitch_px > 0 || out.squares.size() < 9) return out;
  // The pitch estimate from the mask's area assumes the whole grid on the mask. Where the mask
  // shows part of it (a cloth cut by the image or the mask, a disc specimen), the squares' own
  // spacing says otherwise, and the line width and the neighbourhoods' dilations that follow
  // from the pitch are wrong: a synthetic grid cut to a disc of 6 pitches was estimated at
  // 10.7 px for 25 px, and no square had four neighbours. Detected again at the squares' spacing,
  // kept where that detection agrees with itself.
  const double spacing = MedianNearestCentroidDistance(out.squares);
  if (spacing > 1.25 * out.pitch_px || spacing < 0.8 * out.pitch_px) {
    SquareDetectionOptions again = options;
    again.pitch_px = spacing;
    SquareSet second = DetectSquaresOnce(color_bgr, mask_in, grid, again);
    const double spacing2 = MedianNearestCentroidDistance(second.squares);
    if (second.squares.size() >= 9 && spacing2 <= 1.25 * second.pitch_px &&
        spacing2 >= 0.8 * second.pitch_px)
      return second;
  }
  return out;
}

namespace {

SquareSet DetectSquaresOnce(const cv::Mat& color_bgr, const cv::Mat& mask_in, const GridSpec& grid,
                            const SquareDetectionOptions& options) {
  options.Check();
  grid.Validate("grid");
  DRAPELAB_CHECK_INPUT(!color_bgr.empty() && color_bgr.type() == CV_8UC3,
                       "colour image must be a non-empty 8-bit 3-channel image");
  cv::Mat mask;
  if (mask_in.empty()) {
    mask = cv::Mat(color_bgr.size(), CV_8UC1, cv::Scalar(255));
  } else {
    DRAPELAB_CHECK_INPUT(mask_in.type() == CV_8UC1 && mask_in.size() == color_bgr.size(),
                         "mask must be 8-bit single-channel and the size of the colour image");
    mask = mask_in != 0;
  }
  const int mask_area = cv::countNonZero(mask);
  if (mask_area == 0) throw FailureError("no grid found: the cloth mask is empty (0 pixels)");

  SquareSet out;
  out.mask = mask;
  // Pitch estimate: the grid covers most of the cloth (margins ≈ half a pitch on each side).
  out.pitch_px =
      options.pitch_px > 0
          ? options.pitch_px
          : std::sqrt(0.85 * mask_area / (double(grid.num_u - 1) * double(grid.num_v - 1)));
  out.pitch_px = std::clamp(out.pitch_px, 6.0, 0.5 * std::min(color_bgr.cols, color_bgr.rows));
  out.channel_used = options.channel == LineChannel::kAuto
                         ? ChooseChannel(color_bgr, mask, out.pitch_px)
                         : options.channel;
  out.channel = ExtractChannel(color_bgr, out.channel_used);

  // The pixel work runs on the cloth's bounding box, widened by twice the response window's
  // reach (k) and the mask dilation: every basin beyond lies off the dilated mask and would be
  // rejected, and the response inside does not see the crop (its window reaches k). On the
  // benchmark frame this is about half the image (DetectSquares 40.6 → 30.4 ms). The watershed
  // breaks ties in the order it floods, so the background's basins, cut at the box, move a few
  // pixels of the basins along the cloth's outline (measured on the bundled scenes: one corner
  // fewer on rotated, 521 → 520 of 525; every other scene the same count, RMS within ±0.002 px).
  const int k = std::max(5, static_cast<int>(std::lround(1.5 * out.pitch_px)) | 1);
  const cv::Rect full(0, 0, color_bgr.cols, color_bgr.rows);
  cv::Rect work = full;
  if (!mask_in.empty()) {
    const cv::Rect box = cv::boundingRect(mask);
    const int pad = 2 * k + options.mask_dilation_px + 8;
    work = cv::Rect(box.x - pad, box.y - pad, box.width + 2 * pad, box.height + 2 * pad) & full;
  }
  const cv::Mat c = out.channel(work);
  const cv::Mat mask_work = mask(work);

  // Contrast-enhanced, inverted line response.
  cv::Mat cs;
  cv::GaussianBlur(c, cs, cv::Size(0, 0), 0.8);
  cv::Mat local_max, local_min;
  LocalRange(cs, k, &local_max, &local_min);
  out.response.create(c.size(), CV_8UC1);
  for (int y = 0; y < c.rows; ++y) {
    const uint8_t* v = cs.ptr<uint8_t>(y);
    const uint8_t* hi = local_max.ptr<uint8_t>(y);
    const uint8_t* lo = local_min.ptr<uint8_t>(y);
    uint8_t* r = out.response.ptr<uint8_t>(y);
    for (int x = 0; x < c.cols; ++x) {
      const int range = int(hi[x]) - int(lo[x]);
      if (range < options.min_contrast) {
        r[x] = 0;
        continue;
      }
      const double t = double(int(hi[x]) - int(v[x])) / range;
      r[x] = cv::saturate_cast<uint8_t>(255.0 * t);
    }
  }
  cv::Mat dilated_mask;
  if (options.mask_dilation_px > 0) {
    const int d = 2 * options.mask_dilation_px + 1;
    cv::dilate(mask_work, dilated_mask,
               cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(d, d)));
  } else {
    dilated_mask = mask_work;
  }
  {
    cv::Mat line_pixels = (out.response >= options.line_threshold) & mask_work;
    const double frac = double(cv::countNonZero(line_pixels)) / mask_area;
    // Fraction of a pitch×pitch cell covered by two lines of width w: (2w·p − w²)/p².
    out.line_width_px = out.pitch_px * (1.0 - std::sqrt(std::max(0.0, 1.0 - frac)));
  }

  // Markers: extended minima of the response.
  cv::Mat minima = ExtendedMinima(out.response, options.h_minima);
  cv::Mat markers;
  out.num_markers = cv::connectedComponents(minima, markers, 8, CV_32S) - 1;
  cv::Mat three;
  cv::merge(std::vector<cv::Mat>{out.response, out.response, out.response}, three);

  auto run_watershed = [&](cv::Mat m) {
    cv::watershed(three, m);
    return m;
  };
  cv::Mat basins = run_watershed(markers.clone());
  int num_basins = out.num_markers;
  std::vector<BasinStats> stats =
      ComputeBasinStats(basins, num_basins, out.response, options.line_threshold, dilated_mask);

  auto median_area = [&](const std::vector<BasinStats>& st) {
    const double expected = std::pow(std::max(2.0, out.pitch_px - out.line_width_px), 2);
    std::vector<double> areas;
    for (size_t b = 1; b < st.size(); ++b) {
      const auto& s = st[b];
      if (s.area == 0 || s.touches_border) continue;
      if (s.inside < options.min_inside_mask * s.area) continue;
      if (s.area < 0.15 * expected || s.area > 6.0 * expected) continue;
      areas.push_back(double(s.area));
    }
    if (areas.empty()) return 0.0;
    std::nth_element(areas.begin(), areas.begin() + areas.size() / 2, areas.end());
    return areas[areas.size() / 2];
  };
  double median = median_area(stats);

  // Prefer splitting to merging. A square without a marker of its own (its minimum shallower
  // than h: squeezed beside a fold or the cloth's edge, in shadow) is flooded from a neighbour's
  // marker across the grid line between them, which stays in the basin as line pixels: the
  // basin's interior falls apart into pieces. Every piece of square size becomes a marker.
  int next_label = num_basins + 1;
  bool changed = false;
  std::vector<char> split(num_basins + 1, 0);
  if (median > 0 && options.split_disconnected_interiors) {
    const cv::Mat interior = (out.response < options.line_threshold) & (basins > 0);
    cv::Mat piece, piece_stats, piece_centroids;
    const int num_pieces =
        cv::connectedComponentsWithStats(interior, piece, piece_stats, piece_centroids, 8, CV_32S);
    // Basin of every piece of square size (pieces never cross a watershed line), and the count
    // per basin.
    std::vector<int> basin_of(num_pieces, 0);
    std::vector<int> pieces_in(num_basins + 1, 0);
    for (int l = 1; l < num_pieces; ++l) {
      if (piece_stats.at<int>(l, cv::CC_STAT_AREA) < options.min_area_ratio * median) continue;
      const int x0 = piece_stats.at<int>(l, cv::CC_STAT_LEFT),
                y0 = piece_stats.at<int>(l, cv::CC_STAT_TOP);
      // The piece's topmost row holds one of its pixels.
      for (int x = x0; x < x0 + piece_stats.at<int>(l, cv::CC_STAT_WIDTH); ++x)
        if (piece.at<int>(y0, x) == l) {
          basin_of[l] = basins.at<int>(y0, x);
          break;
        }
      if (basin_of[l] > 0 && basin_of[l] <= num_basins) ++pieces_in[basin_of[l]];
    }
    for (int b = 1; b <= num_basins; ++b) {
      const auto& s = stats[b];
      if (pieces_in[b] < 2 || s.touches_border || s.inside < options.min_inside_mask * s.area)
        continue;
      const cv::Rect box(s.x0, s.y0, s.x1 - s.x0 + 1, s.y1 - s.y0 + 1);
      cv::Mat roi = markers(box);
      roi.setTo(0, roi == b);
      const cv::Mat piece_roi = piece(box);
      for (int y = 0; y < box.height; ++y)
        for (int x = 0; x < box.width; ++x) {
          const int l = piece_roi.at<int>(y, x);
          if (l > 0 && basin_of[l] == b) roi.at<int>(y, x) = next_label + l;
        }
      split[b] = 1;
      ++out.num_split;
      changed = true;
    }
    if (changed) next_label += num_pieces;
  }

  // Retry with lower h inside merged basins: split where the lower depth separates them. Every
  // other basin is tried at retry_h_minima_every_basin, down to which a faint line between a
  // square and a sliver of a cell flooded from it still separates them.
  if (median > 0 && (!options.retry_h_minima.empty() || options.retry_h_minima_every_basin > 0)) {
    for (size_t b = 1; b < stats.size(); ++b) {
      const auto& s = stats[b];
      if (split[b]) continue;
      if (s.area == 0 || s.touches_border || s.inside < options.min_inside_mask * s.area) continue;
      const bool large = s.area > options.max_area_ratio * median;
      if (s.area > 6.0 * median || (!large && options.retry_h_minima_every_basin <= 0)) continue;
      if (s.Elongation() > 2.0 * options.max_elongation) continue;
      const cv::Rect box =
          cv::Rect(s.x0, s.y0, s.x1 - s.x0 + 1, s.y1 - s.y0 + 1) & cv::Rect(0, 0, c.cols, c.rows);
      const cv::Rect padded = cv::Rect(box.x - 2, box.y - 2, box.width + 4, box.height + 4) &
                              cv::Rect(0, 0, c.cols, c.rows);
      cv::Mat region = basins(padded) == int(b);
      cv::Mat crop = out.response(padded).clone();
      crop.setTo(255, ~region);
      const std::vector<int> depths =
          large ? options.retry_h_minima : std::vector<int>{options.retry_h_minima_every_basin};
      for (int h : depths) {
        if (h >= options.h_minima) continue;
        cv::Mat sub_minima = ExtendedMinima(crop, h) & region;
        cv::Mat sub_labels, sub_stats, sub_centroids;
        const int n = cv::connectedComponentsWithStats(sub_minima, sub_labels, sub_stats,
                                                       sub_centroids, 8, CV_32S) -
                      1;
        int big = 0;
        for (int l = 1; l <= n; ++l)
          if (sub_stats.at<int>(l, cv::CC_STAT_AREA) >= 0.1 * median) ++big;
        if (big < 2) continue;
        // Replace the basin's marker by the sub-markers.
        cv::Mat roi = markers(padded);
        roi.setTo(0, markers(padded) == int(b));
        for (int y = 0; y < sub_labels.rows; ++y)
          for (int x = 0; x < sub_labels.cols; ++x) {
            const int l = sub_labels.at<int>(y, x);
            if (l > 0 && sub_stats.at<int>(l, cv::CC_STAT_AREA) >= 0.1 * median)
              roi.at<int>(y, x) = next_label + l - 1;
          }
        next_label += n;
        ++out.num_split;
        changed = true;
        break;
      }
    }
  }
  if (changed) {
    num_basins = next_label - 1;
    basins = run_watershed(markers.clone());
    stats =
        ComputeBasinStats(basins, num_basins, out.response, options.line_threshold, dilated_mask);
    median = median_area(stats);
  }
  out.basins = basins;
  out.median_area_px = median;

  // Accept basins; interior labels.
  std::vector<int> square_of_basin(num_basins + 1, -1);
  out.basin_interiors.assign(num_basins + 1, Square());
  for (int b = 1; b <= num_basins; ++b) {
    const auto& s = stats[b];
    if (s.area == 0) continue;
    Square& interior = out.basin_interiors[b];
    interior.area_px = static_cast<int>(s.area);
    interior.centroid_px = Vector2d(s.sx / s.area, s.sy / s.area);
    interior.centroid_px += Vector2d(work.x, work.y);
    interior.bbox = cv::Rect(s.x0 + work.x, s.y0 + work.y, s.x1 - s.x0 + 1, s.y1 - s.y0 + 1);
    if (s.touches_border || s.inside < options.min_inside_mask * s.area) {
      ++out.num_rejected_mask;
      continue;
    }
    if (median <= 0 || s.area < options.min_area_ratio * median) {
      ++out.num_rejected_small;
      continue;
    }
    if (s.area > options.max_area_ratio * median || s.Elongation() > options.max_elongation) {
      ++out.num_rejected_large;
      continue;
    }
    square_of_basin[b] = static_cast<int>(out.squares.size());
    out.squares.push_back(interior);
  }
  // Back to the whole image: no basin and no response (0) beyond the box.
  out.labels = cv::Mat::zeros(full.size(), CV_32SC1);
  cv::Mat labels_work = out.labels(work);
  for (int y = 0; y < c.rows; ++y) {
    const int* b = basins.ptr<int>(y);
    const uint8_t* r = out.response.ptr<uint8_t>(y);
    int* l = labels_work.ptr<int>(y);
    for (int x = 0; x < c.cols; ++x) {
      if (b[x] > 0 && b[x] <= num_basins && r[x] < options.line_threshold &&
          square_of_basin[b[x]] >= 0)
        l[x] = square_of_basin[b[x]] + 1;
    }
  }
  if (work != full) {
    cv::Mat whole = cv::Mat::zeros(full.size(), CV_32SC1);
    basins.copyTo(whole(work));
    out.basins = whole;
    cv::Mat response = cv::Mat::zeros(full.size(), CV_8UC1);
    out.response.copyTo(response(work));
    out.response = response;
  }
  return out;
}

}  // namespace

cv::Mat DrawSquares(const cv::Mat& color_bgr, const SquareSet& squares) {
  cv::Mat out = color_bgr.clone();
  for (int y = 0; y < out.rows; ++y) {
    const int* l = squares.labels.ptr<int>(y);
    cv::Vec3b* p = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < out.cols; ++x) {
      if (l[x] <= 0) continue;
      const int id = l[x] - 1;
      const cv::Vec3b tint((id * 67) % 200 + 55, (id * 131) % 200 + 55, (id * 29) % 200 + 55);
      for (int k = 0; k < 3; ++k) p[x][k] = static_cast<uint8_t>((p[x][k] + tint[k]) / 2);
    }
  }
  for (int y = 0; y < out.rows; ++y) {
    const int* b = squares.basins.ptr<int>(y);
    cv::Vec3b* p = out.ptr<cv::Vec3b>(y);
    for (int x = 0; x < out.cols; ++x)
      if (b[x] == -1) p[x] = cv::Vec3b(0, 200, 255);
  }
  return out;
}

// ---------------------------------------------------------------------------------------------

Neighbourhoods FindNeighbourhoods(const SquareSet& squares, const NeighbourhoodOptions& options) {
  options.Check();
  const int n = static_cast<int>(squares.squares.size());
  Neighbourhoods out;
  out.edge.assign(n, {});
  out.corner.assign(n, {});
  const double w = std::max(1.0, squares.line_width_px);
  const double r_edge = 1.5 * w + options.edge_margin_px;
  const double r_corner = 2.0 * w + options.corner_margin_px;
  const int pad = static_cast<int>(std::ceil(r_corner)) + 1;
  const cv::Rect image(0, 0, squares.labels.cols, squares.labels.rows);
  std::vector<int> edge_count, corner_count;
  ChamferDistance3x3 chamfer;
  std::vector<uint8_t> own;
  std::vector<float> dist_buffer;
  for (int s = 0; s < n; ++s) {
    const Square& sq = squares.squares[s];
    const cv::Rect crop = cv::Rect(sq.bbox.x - pad, sq.bbox.y - pad, sq.bbox.width + 2 * pad,
                                   sq.bbox.height + 2 * pad) &
                          image;
    const cv::Mat labels = squares.labels(crop);
    own.resize(crop.area());
    dist_buffer.resize(crop.area());
    for (int y = 0; y < crop.height; ++y) {
      const int* l = labels.ptr<int>(y);
      for (int x = 0; x < crop.width; ++x) own[y * crop.width + x] = l[x] == s + 1;
    }
    chamfer.Compute(own.data(), crop.width, crop.height, dist_buffer.data());
    // Every other square within the larger dilation: its smallest distance (first pass over the
    // crop), then its pixels within edge_margin_px of that (second pass). A handful of labels
    // per square: a linear search.
    struct Hits {
      int label;
      float dmin;
      int near;
    };
    std::vector<Hits> hits;
    auto find = [&](int label) {
      for (Hits& h : hits)
        if (h.label == label) return &h;
      return static_cast<Hits*>(nullptr);
    };
    for (int pass = 0; pass < 2; ++pass)
      for (int y = 0; y < labels.rows; ++y) {
        const int* l = labels.ptr<int>(y);
        const float* d = dist_buffer.data() + static_cast<size_t>(y) * crop.width;
        for (int x = 0; x < labels.cols; ++x) {
          if (l[x] <= 0 || l[x] == s + 1 || d[x] > r_corner) continue;
          Hits* h = find(l[x] - 1);
          if (pass == 0) {
            if (!h)
              hits.push_back({l[x] - 1, d[x], 0});
            else
              h->dmin = std::min(h->dmin, d[x]);
          } else if (d[x] <= h->dmin + options.edge_margin_px) {
            ++h->near;
          }
        }
      }
    std::sort(hits.begin(), hits.end(),
              [](const Hits& a, const Hits& b) { return a.label < b.label; });
    const double side = std::sqrt(double(sq.area_px));
    for (const Hits& h : hits) {
      // Residue of the small dilation (radius: the gap to this square + a margin): a 4-neighbour
      // fills it along a whole side, a diagonal neighbour only at a tip.
      if (h.dmin <= r_edge && h.near >= options.min_edge_overlap * side * options.edge_margin_px) {
        out.edge[s].push_back(h.label);
      } else {
        out.corner[s].push_back(h.label);
      }
    }
  }
  return out;
}

}  // namespace drapelab::measure
