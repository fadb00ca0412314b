// Stage 4 of the grid detection (corners), DetectGrid, debug drawing and label overrides.
#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <future>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <tuple>

#include <Eigen/Dense>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "measure/chamfer.h"
#include "measure/grid_detection.h"
#include "measure/grid_template.h"

namespace drapelab::measure {

void CornerOptions::Check() const {
  template_fit.Check();
  DRAPELAB_CHECK_INPUT(smoothing_sigma_px >= 0, "corners.smoothing_sigma_px must be ≥ 0");
  DRAPELAB_CHECK_INPUT(window_fraction > 0.05 && window_fraction < 0.5,
                       "corners.window_fraction must be in (0.05, 0.5)");
  DRAPELAB_CHECK_INPUT(max_iterations >= 1, "corners.max_iterations must be ≥ 1");
  DRAPELAB_CHECK_INPUT(max_shift_fraction > 0 && max_shift_fraction < 1,
                       "corners.max_shift_fraction must be in (0, 1)");
  DRAPELAB_CHECK_INPUT(max_border_disagreement_fraction > 0 && max_border_disagreement_fraction < 1,
                       "corners.max_border_disagreement_fraction must be in (0, 1)");
  DRAPELAB_CHECK_INPUT(
      flap_edge_max_disagreement_fraction > 0 && flap_edge_max_disagreement_fraction < 1,
      "corners.flap_edge_max_disagreement_fraction must be in (0, 1)");
  DRAPELAB_CHECK_INPUT(flap_edge_min_stub_darkness >= 0 && flap_edge_min_stub_darkness <= 1,
                       "corners.flap_edge_min_stub_darkness must be in [0, 1]");
  DRAPELAB_CHECK_INPUT(std::isfinite(flap_edge_stub_from_px) && flap_edge_stub_from_px >= 0,
                       "corners.flap_edge_stub_from_px must be ≥ 0");
  DRAPELAB_CHECK_INPUT(std::isfinite(flap_edge_stub_length_px) && flap_edge_stub_length_px > 0,
                       "corners.flap_edge_stub_length_px must be > 0");
  DRAPELAB_CHECK_INPUT(max_border_curvature_deviation_px > 0,
                       "corners.max_border_curvature_deviation_px must be > 0");
  DRAPELAB_CHECK_INPUT(line_fit_mask_dilation_px >= 0,
                       "corners.line_fit_mask_dilation_px must be ≥ 0");
  DRAPELAB_CHECK_INPUT(rim_distance_fraction > 0 && rim_distance_fraction < 1,
                       "corners.rim_distance_fraction must be in (0, 1)");
  DRAPELAB_CHECK_INPUT(rim_trace_max_rms_px > 0, "corners.rim_trace_max_rms_px must be > 0");
  DRAPELAB_CHECK_INPUT(flap_border_max_rms_px >= 0,
                       "corners.flap_border_max_rms_px must be >= 0 (0: off)");
  DRAPELAB_CHECK_INPUT(line_fit_rounds >= 1 && line_fit_rounds <= 5,
                       "corners.line_fit_rounds must be in [1, 5]");
  DRAPELAB_CHECK_INPUT(min_squares_inside >= 1 && min_squares_inside <= 4,
                       "corners.min_squares_inside must be in [1, 4]");
  DRAPELAB_CHECK_INPUT(min_eigen_ratio >= 0 && min_eigen_ratio < 1,
                       "corners.min_eigen_ratio must be in [0, 1)");
  DRAPELAB_CHECK_INPUT(trace_agreement_px > 0, "corners.trace_agreement_px must be > 0");
  DRAPELAB_CHECK_INPUT(trace_agreement_along_px > 0,
                       "corners.trace_agreement_along_px must be > 0");
  DRAPELAB_CHECK_INPUT(trace_min_prominence > 0, "corners.trace_min_prominence must be > 0");
  DRAPELAB_CHECK_INPUT(trace_bridge_min_prominence > 0,
                       "corners.trace_bridge_min_prominence must be > 0");
  DRAPELAB_CHECK_INPUT(trace_bridge_min_ratio >= 1, "corners.trace_bridge_min_ratio must be ≥ 1");
  DRAPELAB_CHECK_INPUT(flatten_max_shift_px >= 0, "corners.flatten_max_shift_px must be ≥ 0");
}

void GridDetectionOptions::Check() const {
  squares.Check();
  neighbourhoods.Check();
  lattice.Check();
  corners.Check();
}

std::string_view ToString(CornerSeed seed) {
  switch (seed) {
    case CornerSeed::kMinimax:
      return "minimax";
    case CornerSeed::kExtrapolated:
      return "extrapolated";
    case CornerSeed::kCellGeometry:
      return "cell";
    case CornerSeed::kTemplate:
      return "template";
    case CornerSeed::kTraced:
      return "traced";
  }
  return "minimax";
}

namespace {

/// Unit direction of a grid line through c0 from its neighbours p (next) and m (previous) along
/// it: p − m when both exist, else p − c0 or c0 − m; `direction` is left as it is when fewer than
/// two of the three exist.
void LineDirection(const Corner* p, const Corner* m, const Corner* c0, Vector2d* direction) {
  if (p && m)
    *direction = (p->px - m->px).normalized();
  else if (p && c0)
    *direction = (p->px - c0->px).normalized();
  else if (m && c0)
    *direction = (c0->px - m->px).normalized();
}

using Key = std::pair<int, int>;  // (i, j)

struct Refiner {
  cv::Mat gx, gy;       // CV_32F gradients of the smoothed channel
  cv::Mat weight_mask;  // CV_8U, nonzero where gradients may be used
  const CornerOptions* options = nullptr;

  // Förstner/cornerSubPix-style: q = argmin Σ w (g·(p − q))². Returns false when the window
  // has no crossing structure or leaves the image.
  bool Refine(const Vector2d& start, double pitch_px, Vector2d* q_out) const {
    const double radius = std::max(3.0, options->window_fraction * pitch_px);
    const double sigma = 0.6 * radius;
    const int r = static_cast<int>(std::ceil(radius));
    Vector2d q = start;
    for (int it = 0; it < options->max_iterations; ++it) {
      const int cx = static_cast<int>(std::lround(q.x())),
                cy = static_cast<int>(std::lround(q.y()));
      if (cx - r < 1 || cy - r < 1 || cx + r >= gx.cols - 1 || cy + r >= gx.rows - 1) return false;
      Matrix2d A = Matrix2d::Zero();
      Vector2d b = Vector2d::Zero();
      for (int y = cy - r; y <= cy + r; ++y) {
        const float* px = gx.ptr<float>(y);
        const float* py = gy.ptr<float>(y);
        const uint8_t* m = weight_mask.ptr<uint8_t>(y);
        for (int x = cx - r; x <= cx + r; ++x) {
          if (!m[x]) continue;
          const double dx = x - q.x(), dy = y - q.y();
          const double d2 = dx * dx + dy * dy;
          if (d2 > radius * radius) continue;
          const double w = std::exp(-d2 / (2 * sigma * sigma));
          const double g0 = px[x], g1 = py[x];
          const double a00 = w * g0 * g0, a01 = w * g0 * g1, a11 = w * g1 * g1;
          A(0, 0) += a00;
          A(0, 1) += a01;
          A(1, 1) += a11;
          b.x() += a00 * x + a01 * y;
          b.y() += a01 * x + a11 * y;
        }
      }
      A(1, 0) = A(0, 1);
      Eigen::SelfAdjointEigenSolver<Matrix2d> eig(A);
      const double l0 = eig.eigenvalues()(0), l1 = eig.eigenvalues()(1);
      if (!(l1 > 0) || l0 < options->min_eigen_ratio * l1) return false;
      const Vector2d next = A.ldlt().solve(b);
      const double step = (next - q).norm();
      q = next;
      if (!q.allFinite()) return false;
      if (step < 0.005) break;
    }
    *q_out = q;
    return true;
  }
};

double Bilinear(const cv::Mat& f, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  const double ax = x - x0, ay = y - y0;
  const float* r0 = f.ptr<float>(y0);
  const float* r1 = f.ptr<float>(y0 + 1);
  return (1 - ay) * ((1 - ax) * r0[x0] + ax * r0[x0 + 1]) +
         ay * ((1 - ax) * r1[x0] + ax * r1[x0 + 1]);
}

// Centre of a dark line across the profile at c along the normal n: the midpoint of the
// strongest (bright→dark, dark→bright) edge pair whose separation matches the line width.
// Edges of neighbouring dark features (a stripe printed beside the border line) have the
// wrong separation or polarity and are not paired. Returns false when no pair is found.
// side = 0: both edges (pair mode, *separation = edge distance). side = ±1: a border line
// with the squares on the ±n side only: the edge facing the squares, shifted by half the
// measured line width (`width_px`) away from them — the far edge may touch a printed stripe.
// prefer = ±1 (pair mode on a border line whose squares lie on the ±n side): of the pairs at
// least half as strong as the strongest, the one nearest the squares — a stripe printed in the
// margin beyond the border line is as dark as the line and, seen foreshortened, as narrow.
bool LineCentre(const cv::Mat& f, const cv::Mat& mask, const Vector2d& c, const Vector2d& n,
                double width_px, double search_px, int side, double* offset, double* separation,
                int prefer = 0) {
  constexpr double kStep = 0.25;
  const int half = static_cast<int>(std::ceil((search_px + width_px) / kStep)) + 2;
  // The channel at the half steps c + (k ± ½) kStep n, k = −half..half (each value serves two
  // differences), then d[k] = (value at k + ½ − value at k − ½) / kStep.
  thread_local std::vector<double> v, d;
  v.resize(2 * half + 2);
  d.resize(2 * half + 1);
  for (int k = -half; k <= half + 1; ++k) {
    const Vector2d a = c + (k - 0.5) * kStep * n;
    // Written so that a NaN position fails too.
    if (!(a.x() >= 1 && a.y() >= 1 && a.x() <= f.cols - 2 && a.y() <= f.rows - 2)) return false;
    v[k + half] = Bilinear(f, a.x(), a.y());
  }
  for (int k = -half; k <= half; ++k) {
    // Only the line itself must be on the cloth; the profile's ends may reach past the cloth
    // edge (narrow, foreshortened margins) — that edge has no partner at the line's width.
    if (std::abs(k * kStep) <= 0.5 * width_px + 0.5) {
      const Vector2d m = c + k * kStep * n;
      if (!mask.at<uint8_t>(static_cast<int>(std::lround(m.y())),
                            static_cast<int>(std::lround(m.x()))))
        return false;
    }
    d[k + half] = (v[k + half + 1] - v[k + half]) / kStep;
  }
  auto peak = [&](int k) {  // parabolic sub-sample peak of d around index k
    if (k <= 0 || k >= static_cast<int>(d.size()) - 1) return double(k);
    const double l = d[k - 1], m = d[k], r = d[k + 1], den = l - 2 * m + r;
    return std::abs(den) < 1e-12 ? double(k) : k + 0.5 * (l - r) / den;
  };
  if (side != 0) {
    // Scan from the squares' side towards the line for the first strong edge of the polarity
    // of the line's inner edge (dark→bright towards the squares).
    double strongest = 0;
    for (double v : d) strongest = std::max(strongest, side * v);
    if (strongest <= 0) return false;
    const int n_samples = static_cast<int>(d.size());
    for (int step = 0; step < n_samples; ++step) {
      const int k = side > 0 ? n_samples - 2 - step : 1 + step;
      if (k < 1 || k > n_samples - 2) continue;
      const double v = side * d[k];
      if (v >= 0.7 * strongest && v >= side * d[k - 1] && v >= side * d[k + 1]) {
        *offset = (peak(k) - half) * kStep - side * 0.5 * width_px;
        return std::abs(*offset) <= search_px;
      }
    }
    return false;
  }
  const int min_sep = std::max(1, static_cast<int>(std::floor(0.4 * width_px / kStep)));
  const int max_sep = static_cast<int>(std::ceil((2.0 * width_px + 1.0) / kStep));
  double best = 0;
  int best_a = -1, best_b = -1;
  struct Pair {
    int a, b;
    double strength;
  };
  std::vector<Pair> pairs;
  for (int a = 1; a + 1 < static_cast<int>(d.size()); ++a) {
    if (!(d[a] < 0 && d[a] <= d[a - 1] && d[a] <= d[a + 1])) continue;  // entering the dark line
    for (int b = a + min_sep; b <= std::min(a + max_sep, static_cast<int>(d.size()) - 2); ++b) {
      if (!(d[b] > 0 && d[b] >= d[b - 1] && d[b] >= d[b + 1])) continue;  // leaving it
      const double mid = 0.5 * (a + b) - half;
      if (std::abs(mid * kStep) > search_px) continue;
      // Strong edges, and a separation close to the expected width.
      const double strength = std::min(-d[a], d[b]);
      if (prefer != 0) pairs.push_back({a, b, strength});
      if (strength > best) {
        best = strength;
        best_a = a;
        best_b = b;
      }
    }
  }
  if (best_a < 0) return false;
  if (prefer != 0) {
    // Only another dark feature counts (not the strongest pair's own edges paired with a noise
    // peak beside them): its centre at least a line width nearer the squares, and its edges
    // outside the strongest pair's.
    const double best_mid = prefer * 0.5 * (best_a + best_b);
    const double min_gap = std::max(1.5, width_px) / kStep;
    double nearest = best_mid;
    for (const Pair& p : pairs) {
      const double mid = prefer * 0.5 * (p.a + p.b);
      const bool disjoint = prefer > 0 ? p.a > best_b : p.b < best_a;
      if (p.strength >= 0.5 * best && mid > nearest && mid - best_mid >= min_gap && disjoint) {
        nearest = mid;
        best_a = p.a;
        best_b = p.b;
      }
    }
  }
  *offset = (0.5 * (peak(best_a) + peak(best_b)) - half) * kStep;
  if (separation) *separation = (peak(best_b) - peak(best_a)) * kStep;
  return true;
}

// Darkness of a dark line of width width_px along d from c, over arc positions [t_from, t_to]
// (pixels): the mean channel value width_px + 1.5 px to either side minus the mean at the line's
// centre (the darkest of the offsets within ±1 px across it, per position). NaN when a sample
// leaves the image.
double LineDarkness(const cv::Mat& f, const Vector2d& c, const Vector2d& d, double width_px,
                    double t_from, double t_to) {
  const Vector2d n(-d.y(), d.x());
  const double side = width_px + 1.5;
  double centre = 0, beside = 0;
  int num = 0;
  for (double t = t_from; t <= t_to + 1e-9; t += 0.5) {
    const Vector2d p = c + t * d;
    double darkest = std::numeric_limits<double>::infinity();
    for (double o = -1.0; o <= 1.0 + 1e-9; o += 0.5) {
      const Vector2d q = p + o * n;
      if (!(q.x() >= 0 && q.y() >= 0 && q.x() <= f.cols - 2 && q.y() <= f.rows - 2))
        return std::numeric_limits<double>::quiet_NaN();
      darkest = std::min(darkest, Bilinear(f, q.x(), q.y()));
    }
    for (int s : {1, -1}) {
      const Vector2d q = p + s * side * n;
      if (!(q.x() >= 0 && q.y() >= 0 && q.x() <= f.cols - 2 && q.y() <= f.rows - 2))
        return std::numeric_limits<double>::quiet_NaN();
      beside += 0.5 * Bilinear(f, q.x(), q.y());
    }
    centre += darkest;
    ++num;
  }
  return num ? (beside - centre) / num : std::numeric_limits<double>::quiet_NaN();
}

// Fits one grid line through the corner: offsets o(t) of the line centre along the normal n at
// arc positions t along d, on the arms that exist; returns the polynomial o(t) = p0 + p1 t
// [+ p2 t²] (quadratic when both arms have enough samples). With `slope_one_arm` a line with one
// arm is sampled over 0.45 of the spacing and fitted with its slope (p0 + p1 t). `rms_out`: the
// RMS of every sample's residual (outliers included) after the last round, pixels.
bool FitLine(const cv::Mat& f, const cv::Mat& mask, const Vector2d& q0, const Vector2d& d,
             bool plus, bool minus, double width_px, double pitch_px, int side,
             Eigen::Vector3d* poly, std::vector<double>* separations, int prefer = 0,
             bool slope_one_arm = false, double* rms_out = nullptr) {
  if (!q0.allFinite() || !d.allFinite() || !(pitch_px > 0)) return false;
  const Vector2d n(-d.y(), d.x());
  std::vector<double> ts, os;
  // Samples from t0 (off the crossing line) to 0.4 of the spacing; where the spacing is squeezed
  // (beside a fold seen edge-on) so that this leaves under three samples per arm, up to a pixel
  // beyond t0, as long as t0 stays between the samples and the next crossing.
  const double t0 = std::max(2.0, 1.25 * width_px + 1.5);
  // One arm only (the stem of a T or L junction) needs four samples from it alone.
  double t1 = std::max(0.4 * pitch_px, std::min(pitch_px - t0, t0 + (plus && minus ? 1.0 : 1.5)));
  if (slope_one_arm && plus != minus) t1 = std::max(t1, 0.45 * pitch_px);
  for (int s : {+1, -1}) {
    if ((s > 0 && !plus) || (s < 0 && !minus)) continue;
    const double t_step = 0.5;
    for (double t = t0; t <= t1; t += t_step) {
      double o, sep = 0;
      // A border line is searched further: its start is extrapolated from inside, which falls
      // short where the cloth turns away towards its edge (foreshortening grows); the nearest
      // pair to the squares keeps the search off the stripe beyond.
      const double search = (prefer != 0 ? 0.2 : 0.12) * pitch_px + 1.0;
      if (LineCentre(f, mask, q0 + s * t * d, n, width_px, search, side, &o, &sep, prefer)) {
        ts.push_back(s * t);
        os.push_back(o);
        if (side == 0 && separations) separations->push_back(sep);
      }
    }
  }
  if (ts.size() < 4) return false;
  int pos = 0, neg = 0;
  for (double t : ts) (t > 0 ? pos : neg)++;
  // One arm only (the stem of a T or L junction): extrapolating a fitted slope to the crossing
  // amplifies noise, so keep the direction from the neighbouring corners and fit the offset.
  // (Measured: fitting the slope too where it is significant, |slope| > 3 or 5 standard errors,
  // raised the pixel RMS on every bundled scene and lost corners on four of them.)
  // (Where the direction comes from the traced line itself, slope_one_arm, its slope is fitted.)
  const int cols = (pos >= 4 && neg >= 4) ? 3 : (slope_one_arm && ts.size() >= 6 ? 2 : 1);
  // Robust: two rounds, dropping samples more than 3 robust sigmas (≥ 0.3 px) away.
  std::vector<char> use(ts.size(), 1);
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int round = 0; round < 2; ++round) {
    Eigen::MatrixXd A(ts.size(), cols);
    Eigen::VectorXd b(ts.size());
    int rows = 0;
    for (size_t k = 0; k < ts.size(); ++k) {
      if (!use[k]) continue;
      for (int c = 0; c < cols; ++c) A(rows, c) = std::pow(ts[k], c);
      b(rows++) = os[k];
    }
    if (rows < cols + 2) return false;
    const Eigen::VectorXd x = A.topRows(rows).colPivHouseholderQr().solve(b.head(rows));
    p.setZero();
    p.head(cols) = x;
    std::vector<double> res;
    for (size_t k = 0; k < ts.size(); ++k)
      res.push_back(std::abs(os[k] - (p(0) + p(1) * ts[k] + p(2) * ts[k] * ts[k])));
    std::vector<double> sorted = res;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double limit = std::max(0.3, 3 * 1.4826 * sorted[sorted.size() / 2]);
    for (size_t k = 0; k < ts.size(); ++k) use[k] = res[k] <= limit;
    if (rms_out && round == 1) {
      double ss = 0;
      for (double r : res) ss += r * r;
      *rms_out = std::sqrt(ss / res.size());
    }
  }
  *poly = p;
  return true;
}

// Crossing of the two fitted lines (each q0 + t d + o(t) n), by fixed-point iteration.
Vector2d IntersectLines(const Vector2d& q0, const Vector2d& da, const Eigen::Vector3d& pa,
                        const Vector2d& db, const Eigen::Vector3d& pb) {
  const Vector2d na(-da.y(), da.x()), nb(-db.y(), db.x());
  Matrix2d N;
  N.row(0) = na.transpose();
  N.row(1) = nb.transpose();
  Vector2d x = q0;
  for (int it = 0; it < 10; ++it) {
    const double ta = (x - q0).dot(da), tb = (x - q0).dot(db);
    const Vector2d rhs(pa(0) + pa(1) * ta + pa(2) * ta * ta, pb(0) + pb(1) * tb + pb(2) * tb * tb);
    x = q0 + N.inverse() * rhs;
  }
  return x;
}

// Minimax point of the given squares on a crop around `centre`: argmin over pixels of the
// largest distance to any of the squares (report 3.2.3; chamfer distances within the crop, as
// cv::distanceTransform DIST_MASK_3 gives, `chamfer` its reused buffer). Returns false on a
// degenerate crop.
bool MinimaxPoint(const cv::Mat& labels, const std::vector<int>& squares, const Vector2d& centre,
                  double radius, ChamferDistance3x3* chamfer, Vector2d* point) {
  const int r = static_cast<int>(std::ceil(radius));
  const cv::Rect crop =
      cv::Rect(static_cast<int>(std::lround(centre.x())) - r,
               static_cast<int>(std::lround(centre.y())) - r, 2 * r + 1, 2 * r + 1) &
      cv::Rect(0, 0, labels.cols, labels.rows);
  if (crop.width < 5 || crop.height < 5) return false;
  const int w = crop.width, h = crop.height;
  std::vector<float> worst(static_cast<size_t>(w) * h, 0.0f), dist(worst.size());
  std::vector<uint8_t> in_square(worst.size());
  const cv::Mat lab = labels(crop);
  for (int s : squares) {
    bool any = false;
    for (int y = 0; y < h; ++y) {
      const int* l = lab.ptr<int>(y);
      for (int x = 0; x < w; ++x) {
        in_square[y * w + x] = l[x] == s + 1;
        any = any || l[x] == s + 1;
      }
    }
    if (!any) return false;  // not in the crop
    chamfer->Compute(in_square.data(), w, h, dist.data());
    for (size_t k = 0; k < worst.size(); ++k) worst[k] = std::max(worst[k], dist[k]);
  }
  // The first minimum in raster order.
  size_t min_k = 0;
  for (size_t k = 1; k < worst.size(); ++k)
    if (worst[k] < worst[min_k]) min_k = k;
  const float min_value = worst[min_k];
  const int min_x = static_cast<int>(min_k % w), min_y = static_cast<int>(min_k / w);
  if (min_x == 0 || min_y == 0 || min_x == w - 1 || min_y == h - 1) return false;
  // Centre of the (often flat, line-wide) minimum plateau.
  double sx = 0, sy = 0;
  int count = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (worst[y * w + x] <= min_value + 0.5f) {
        sx += x;
        sy += y;
        ++count;
      }
  *point = Vector2d(crop.x + sx / count, crop.y + sy / count);
  return true;
}

// True when a pixel within `radius` (pixels, Chebyshev) of px is on the cloth.
bool OnCloth(const cv::Mat& cloth, const Vector2d& px, int radius) {
  const int cx = static_cast<int>(std::lround(px.x())), cy = static_cast<int>(std::lround(px.y()));
  for (int y = cy - radius; y <= cy + radius; ++y)
    for (int x = cx - radius; x <= cx + radius; ++x)
      if (x >= 0 && y >= 0 && x < cloth.cols && y < cloth.rows && cloth.at<uint8_t>(y, x))
        return true;
  return false;
}

// One crossing found along a traced grid line: the k-th crossing line from the start, its
// position on the traced line's centre and the traced line's direction there.
struct TraceHit {
  int k = 0;
  Vector2d p = Vector2d::Zero();
  Vector2d d = Vector2d::Zero();
  Vector2d across = Vector2d::Zero();  // direction of the crossing line (from the start's)
  int from = 0;                        // +1 / −1: traced towards increasing / decreasing index
};

// Traces the dark grid line through c0 in direction d0 (unit) on the smoothed channel f (CV_32F):
// steps of 0.5 px, each re-centred on the minimum of the profile across the line (detrended
// between its ends, so the shading of a fold does not pull it), stopping off `cloth`, at the
// image edge, after `max_len_px`, or when the line's profile is lost for more than a line width
// plus a pixel (a crossing flattens it briefly). Crossing lines are the minima of the channel
// sampled on both sides of the traced line; they are counted in order (spacing checks against
// `spacing_px`, the step to the previous intersection). Returns the hits, at most `max_hits`.
// The samples of a trace: centre points every 0.5 px, directions, and the crossing profile g (the
// channel summed on both sides of the line; crossing lines are its minima); the first n_valid
// samples are evidence (trailing samples where the line's profile was lost are not).
// With `across` set (input: the crossing lines' direction, unit), g is sampled along it instead
// of across the traced line: both samples then lie on a crossing line where the traced line meets
// it, also where the lines cross obliquely (a row climbing through a fold seen edge-on crosses the
// columns at 30–50°, and the two perpendicular samples meet a column a pixel or more apart).
struct TracePath {
  Vector2d across = Vector2d::Zero();
  std::vector<Vector2d> pts, dirs;
  std::vector<double> g;
  int n_valid = 0;
};

std::vector<TraceHit> TraceLine(const cv::Mat& f, const cv::Mat& cloth, const Vector2d& c0,
                                const Vector2d& d0, double spacing_px, double width_px,
                                double max_len_px, int max_hits, double min_prominence,
                                std::vector<Vector2d>* centres = nullptr,
                                TracePath* path = nullptr) {
  constexpr double kStep = 0.5, kProfileStep = 0.25;
  const double R = std::max(2.0, 0.75 * width_px + 1.0);
  const double side = 0.5 * width_px + 1.0;
  auto inside = [&](const Vector2d& q) {
    return q.x() >= 2 && q.y() >= 2 && q.x() < f.cols - 3 && q.y() < f.rows - 3;
  };
  std::vector<Vector2d> pts{c0}, dirs{d0};
  std::vector<double> g{}, ga{};
  Vector2d p = c0, d = d0;
  const bool along_across = path && path->across.squaredNorm() > 0.5;
  // Sample of the crossing profile along the crossing direction, far enough off the traced line.
  auto across_sample = [&](const Vector2d& q, const Vector2d& dq) {
    const Vector2d n(-dq.y(), dq.x());
    const double s = side / std::max(0.5, std::abs(n.dot(path->across)));
    const Vector2d a = path->across * s;
    return Bilinear(f, (q + a).x(), (q + a).y()) + Bilinear(f, (q - a).x(), (q - a).y());
  };
  {
    const Vector2d n(-d.y(), d.x());
    if (!inside(p + R * n) || !inside(p - R * n)) return {};
    if (along_across &&
        (!inside(p + 2 * side * path->across) || !inside(p - 2 * side * path->across)))
      return {};
    g.push_back(Bilinear(f, (p + side * n).x(), (p + side * n).y()) +
                Bilinear(f, (p - side * n).x(), (p - side * n).y()));
    if (along_across) ga.push_back(across_sample(p, d));
  }
  int lost = 0;
  const int max_lost = static_cast<int>(std::ceil((width_px + 1.0) / kStep));
  const int back = static_cast<int>(std::lround(3.0 / kStep));
  for (double t = kStep; t <= max_len_px; t += kStep) {
    Vector2d q = p + kStep * d;
    const Vector2d n(-d.y(), d.x());
    if (!inside(q + R * n) || !inside(q - R * n)) break;
    if (along_across &&
        (!inside(q + 2 * side * path->across) || !inside(q - 2 * side * path->across)))
      break;
    if (!cloth.at<uint8_t>(static_cast<int>(std::lround(q.y())),
                           static_cast<int>(std::lround(q.x()))))
      break;
    const int half = static_cast<int>(std::lround(R / kProfileStep));
    std::vector<double> v(2 * half + 1);
    for (int k = -half; k <= half; ++k) {
      const Vector2d a = q + k * kProfileStep * n;
      v[k + half] = Bilinear(f, a.x(), a.y());
    }
    const double v0 = v.front(), v1 = v.back();
    int best = -1;
    double best_v = 0;
    for (int k = 0; k <= 2 * half; ++k) {
      const double dv = v[k] - (v0 + (v1 - v0) * k / (2.0 * half));
      v[k] = dv;
      if (best < 0 || dv < best_v) {
        best_v = dv;
        best = k;
      }
    }
    // The line may bend by up to 1.5 px per half-pixel step where it runs into a fold (measured:
    // offsets of 0.6–1.5 px at the start of rows on the rotated scene's fold).
    constexpr double kOff = 1.5;
    bool found = best > 0 && best < 2 * half && -best_v >= min_prominence;
    double off = 0;
    if (found) {
      const double l = v[best - 1], m = v[best], r = v[best + 1], den = l - 2 * m + r;
      off = ((best - half) + (std::abs(den) < 1e-12 ? 0.0 : 0.5 * (l - r) / den)) * kProfileStep;
      if (std::abs(off) > kOff) found = false;
    }
    if (found) {
      q += off * n;
      lost = 0;
      if (centres) centres->push_back(q);
    } else if (++lost > max_lost) {
      break;
    }
    p = q;
    pts.push_back(p);
    const int b = std::max(0, static_cast<int>(pts.size()) - 1 - back);
    if (found && (p - pts[b]).norm() > 1.0) {
      // Direction: the chord over the last 3 px, blended with the previous one.
      d = (0.5 * d + 0.5 * (p - pts[b]).normalized()).normalized();
    }
    dirs.push_back(d);
    const Vector2d n2(-d.y(), d.x());
    g.push_back(Bilinear(f, (p + side * n2).x(), (p + side * n2).y()) +
                Bilinear(f, (p - side * n2).x(), (p - side * n2).y()));
    if (along_across) ga.push_back(across_sample(p, d));
  }
  // Trailing samples where the profile was lost are not evidence.
  const int n_keep = static_cast<int>(g.size()) - lost;
  if (path) {
    path->pts = pts;
    path->dirs = dirs;
    path->g = along_across ? ga : g;
    path->n_valid = n_keep;
  }
  std::vector<TraceHit> hits;
  const int win = static_cast<int>(std::lround(2.0 / kStep));
  const int prom = static_cast<int>(std::lround(3.0 / kStep));
  double last_t = 0, last_gap = spacing_px, first_depth = 0;
  constexpr double kFaintFirst = 0.2;
  // A crossing may be where the trace loses its line (the crossing line darkens the profile, or
  // the traced line fades beyond it: rotated's column 13 below row 8): its minimum must lie on
  // the valid part, but the samples after it, taken straight on along the last direction, still
  // show the crossing's far side (rotated 496 → 498 found, 0 wrong labels).
  const int n_look = static_cast<int>(g.size());
  for (int m = win; m < n_keep && m + win < n_look && static_cast<int>(hits.size()) < max_hits;
       ++m) {
    const double tm = m * kStep;
    if (tm < 2.5) continue;
    bool is_min = true;
    for (int k = m - win; k <= m + win && is_min; ++k)
      if (k != m && g[k] < g[m]) is_min = false;
    if (!is_min) continue;
    double lmax = g[m], rmax = g[m];
    for (int k = std::max(0, m - prom); k < m; ++k) lmax = std::max(lmax, g[k]);
    for (int k = m + 1; k <= std::min(n_look - 1, m + prom); ++k) rmax = std::max(rmax, g[k]);
    if (std::min(lmax, rmax) - g[m] < 2 * min_prominence) continue;
    const double l = g[m - 1], c = g[m], r = g[m + 1], den = l - 2 * c + r;
    const double frac = std::abs(den) < 1e-12 ? 0.0 : std::clamp(0.5 * (l - r) / den, -0.5, 0.5);
    const double t = (m + frac) * kStep;
    const double depth = std::min(lmax, rmax) - g[m];
    // A faint first hit followed, nearer than the step before, by a much deeper one: a noise
    // minimum before the first crossing, or a crossing thinned into a fold — the count is
    // ambiguous, so the trace gives nothing. Where a mask cuts straight through the grid the
    // trace starts on the first line inside the cut (the squares beside the cut are off the
    // mask) and meets 11 grey levels of noise 0.6 steps out, then the crossing at 247; counted,
    // that noise put 1–2 intersections a line off. (In a fold the lines thin together, so a
    // crossing is rarely followed by a much deeper one.)
    if (hits.size() == 1 && first_depth < kFaintFirst * depth && t - last_t < spacing_px) {
      hits.clear();
      break;
    }
    const double gap = t - last_t;
    // A crossing missed or a noise minimum: the spacing changes smoothly along the line.
    // The first may be much nearer than the previous step (the spacing collapses into a fold).
    if (gap > 1.6 * last_gap || (!hits.empty() && gap < 0.4 * last_gap)) break;
    if (hits.empty()) first_depth = depth;
    TraceHit h;
    h.k = static_cast<int>(hits.size()) + 1;
    const int m0 = frac >= 0 ? m : m - 1;
    const double a = (t - m0 * kStep) / kStep;
    h.p = (1 - a) * pts[m0] + a * pts[m0 + 1];
    h.d = dirs[m].normalized();
    hits.push_back(h);
    last_gap = gap;
    last_t = t;
  }
  return hits;
}

// Bridging: a traced line that passes through the known intersection `end` (within `tol_px`) has
// exactly n crossings between its start and `end`. They are the n most prominent minima of the
// crossing profile there, taken only when clearly so: each at least `min_prominence` deep and at
// least `min_ratio` times as deep as the next candidate (a threshold relative to this line's own
// crossings, not an absolute one: the crossing lines squeezed into a fold seen edge-on are 2–10
// grey levels deep against 50–120 elsewhere). Returns the n hits in order, or nothing.
std::vector<TraceHit> BridgeHits(const TracePath& tp, const Vector2d& end, int n, double tol_px,
                                 double min_prominence, double min_ratio) {
  constexpr double kStep = 0.5;
  if (n < 1 || tp.n_valid < 4) return {};
  int m_end = -1;
  double d_end = tol_px;
  for (int m = 0; m < tp.n_valid; ++m) {
    const double d = (tp.pts[m] - end).norm();
    if (d <= d_end) {
      d_end = d;
      m_end = m;
    }
  }
  if (m_end < 0) return {};
  const int win = static_cast<int>(std::lround(1.0 / kStep));
  const int prom = static_cast<int>(std::lround(2.5 / kStep));
  struct Min {
    int m;
    double depth;
  };
  std::vector<Min> mins;
  const auto& g = tp.g;
  // The two known crossings: the minimum nearest each end within 2.5 px (a known intersection
  // may itself be 1–2 px off its crossing beside a fold), else 1.5 px around the end.
  auto end_min = [&](int m_at) {
    int best = -1;
    for (int m = std::max(1, m_at - prom); m <= std::min(m_end - 1, m_at + prom); ++m) {
      bool is_min = true;
      for (int k = std::max(0, m - win); k <= std::min(m_end, m + win) && is_min; ++k)
        if (k != m && g[k] < g[m]) is_min = false;
      if (is_min && (best < 0 || std::abs(m - m_at) < std::abs(best - m_at))) best = m;
    }
    return best;
  };
  const int excl = static_cast<int>(std::lround(1.5 / kStep));
  const int m_a = end_min(0), m_b = end_min(m_end);
  const int lo = std::max(m_a < 0 ? 0 : m_a, 0) + excl, hi = (m_b < 0 ? m_end : m_b) - excl;
  for (int m = std::max(1, lo); m <= std::min(m_end - 1, hi); ++m) {
    bool is_min = true;
    for (int k = std::max(0, m - win); k <= std::min(m_end, m + win) && is_min; ++k)
      if (k != m && (g[k] < g[m] || (g[k] == g[m] && k < m))) is_min = false;
    if (!is_min) continue;
    double lmax = g[m], rmax = g[m];
    for (int k = std::max(0, m - prom); k < m; ++k) lmax = std::max(lmax, g[k]);
    for (int k = m + 1; k <= std::min(m_end, m + prom); ++k) rmax = std::max(rmax, g[k]);
    mins.push_back({m, std::min(lmax, rmax) - g[m]});
  }
  std::sort(mins.begin(), mins.end(), [](const Min& a, const Min& b) { return a.depth > b.depth; });
  if (static_cast<int>(mins.size()) < n) return {};
  if (mins[n - 1].depth < min_prominence) return {};
  if (static_cast<int>(mins.size()) > n && mins[n - 1].depth < min_ratio * mins[n].depth) return {};
  mins.resize(n);
  std::sort(mins.begin(), mins.end(), [](const Min& a, const Min& b) { return a.m < b.m; });
  std::vector<TraceHit> hits;
  for (int k = 0; k < n; ++k) {
    const int m = mins[k].m;
    const double l = g[m - 1], c = g[m], r = g[m + 1], den = l - 2 * c + r;
    const double frac = std::abs(den) < 1e-12 ? 0.0 : std::clamp(0.5 * (l - r) / den, -0.5, 0.5);
    const int m0 = frac >= 0 ? m : m - 1;
    const double a = frac >= 0 ? frac : 1.0 + frac;
    TraceHit h;
    h.k = k + 1;
    h.p = (1 - a) * tp.pts[m0] + a * tp.pts[m0 + 1];
    h.d = tp.dirs[m].normalized();
    hits.push_back(h);
  }
  return hits;
}

// Crossing of two grid lines traced from known intersections a0 (unit direction da towards the
// crossing; spacing_a, pixels, the step to the next intersection behind it) and b0 (db,
// spacing_b): each traced for up to 1.5 spacings and cut where it turns by more than 35° over
// 3 px (at an L junction a trace runs round the corner onto the other line), then the first
// crossing of the two centre polylines, or where they stop short of each other, of their end
// tangents (over the last 3 px) within a line width + 2 px of both ends. tangent_a / tangent_b:
// the traced directions at the crossing (unit, pointing along da / db). False when the traces
// do not meet.
bool TracedCrossing(const cv::Mat& f, const cv::Mat& cloth, const Vector2d& a0, const Vector2d& da,
                    double spacing_a, const Vector2d& b0, const Vector2d& db, double spacing_b,
                    double width_px, double min_prominence, Vector2d* crossing, Vector2d* tangent_a,
                    Vector2d* tangent_b) {
  std::vector<Vector2d> pa{a0}, pb{b0};
  TraceLine(f, cloth, a0, da, spacing_a, width_px, 1.5 * spacing_a + 2.0, 0, min_prominence, &pa);
  TraceLine(f, cloth, b0, db, spacing_b, width_px, 1.5 * spacing_b + 2.0, 0, min_prominence, &pb);
  constexpr int kChord = 6;  // samples over 3 px (TraceLine's centres are 0.5 px apart)
  auto cut_at_turn = [](std::vector<Vector2d>* p, const Vector2d& d0) {
    const double cos_turn = std::cos(35.0 * M_PI / 180.0);
    for (size_t k = kChord; k < p->size(); ++k) {
      const Vector2d chord = (*p)[k] - (*p)[k - kChord];
      if (chord.norm() > 1.0 && chord.normalized().dot(d0) < cos_turn) {
        p->resize(k - kChord + 1);  // up to where the turning chord starts
        return;
      }
    }
  };
  cut_at_turn(&pa, da);
  cut_at_turn(&pb, db);
  if (pa.size() < 4 || pb.size() < 4) return false;
  // p + t r = q + u s.
  auto cross = [](const Vector2d& p, const Vector2d& r, const Vector2d& q, const Vector2d& s,
                  double* t, double* u) {
    const double den = r.x() * s.y() - r.y() * s.x();
    if (std::abs(den) < 1e-9) return false;
    const Vector2d qp = q - p;
    *t = (qp.x() * s.y() - qp.y() * s.x()) / den;
    *u = (qp.x() * r.y() - qp.y() * r.x()) / den;
    return true;
  };
  auto end_tangent = [](const std::vector<Vector2d>& p, Vector2d* dir) {
    size_t k = p.size() - 1;
    while (k > 0 && (p.back() - p[k]).norm() < 3.0) --k;
    *dir = p.back() - p[k];
    if (dir->norm() <= 1.0) return false;
    dir->normalize();
    return true;
  };
  Vector2d ta, tb;
  if (!end_tangent(pa, &ta) || !end_tangent(pb, &tb)) return false;
  for (size_t k = 0; k + 1 < pa.size(); ++k)
    for (size_t m = 0; m + 1 < pb.size(); ++m) {
      double t, u;
      if (cross(pa[k], pa[k + 1] - pa[k], pb[m], pb[m + 1] - pb[m], &t, &u) && t >= 0 && t <= 1 &&
          u >= 0 && u <= 1) {
        *crossing = pa[k] + t * (pa[k + 1] - pa[k]);
        *tangent_a = ta;
        *tangent_b = tb;
        return true;
      }
    }
  double t = 0, u = 0;
  const double reach = width_px + 2.0;
  if (!cross(pa.back(), ta, pb.back(), tb, &t, &u) || t < 0 || u < 0 || t > reach || u > reach)
    return false;
  *crossing = pa.back() + t * ta;
  *tangent_a = ta;
  *tangent_b = tb;
  return true;
}

// DetectCorners' stages, in the order it runs them, and the state they share: the labelled
// squares' cells, the gradient refiners, the intersections found so far (`done_`) and the sets of
// intersections the stages mark (rim, flap) for the later ones.
class CornerDetector {
 public:
  // Builds the map from cell to square.
  CornerDetector(const SquareSet& set, const SquareLattice& lattice, const GridSpec& grid,
                 const cv::Mat& mask_in, const CornerOptions& options);

  // Sobel gradients of the channel for the gradient refinement, raw and shading-flattened.
  void BuildRefiners();
  // Intersections of the squares on a flap (flap_keys_).
  void CollectFlapKeys();
  // The intersections to place, with the squares around each (pending_).
  void CollectPending();
  // Pass 1: minimax seeds, refined.
  void SeedMinimax();
  // Passes 2+: seeds extrapolated along the grid lines, then from the cell geometry, refined.
  void Extrapolate();
  // Final subpixel stage: the line-profile fit of both grid lines at each intersection.
  void FitLineProfiles();
  // Drops border intersections whose border line bends unlike the line inside, worst first.
  void DropBorderCurvatureOutliers();
  // The corners kept from `done_`: enough squares around, not at another part's edge, no
  // duplicates; sorted by (j, i).
  std::vector<Corner> FilterCorners();
  // Fold tracing: adds to `kept` the missing intersections reached by traced grid lines.
  void TraceFoldLines(std::vector<Corner>* kept_io);
  // Every grid intersection without a corner in `kept`, and why (sorted by (j, i)).
  std::vector<CornerNotPlaced> NotPlaced(const std::vector<Corner>& kept) const;
  void ApplyTemplateFit(std::vector<Corner>* kept, std::vector<CornerNotPlaced>* without,
                        TemplateImages images) const;

 private:
  struct Pending {
    std::vector<int>
        around;  // squares around the intersection (−1 missing): (i−1,j−1),(i,j−1),(i−1,j),(i,j)
  };

  // The square at cell (a,b), or −1.
  int Cell(int a, int b) const { return cells_.SquareAt(a, b); }
  // Local pitch at a square: mean length of its cell axes.
  double LocalPitch(int s) const;
  // The labelled part holding most of `squares` (−1 entries skipped; on a tie the lower part,
  // the main one first); −1 when there is none.
  // The labelled square at px, or −1.
  int LabelledAt(const Vector2d& px) const;
  // A rim intersection's inward direction (si, sj) (see RimDirs' definition); false where both
  // sides exist along both lines.
  bool RimDirs(const Key& key, int* si, int* sj) const;
  // On the grid's border row or column.
  bool IsGridBorder(const Key& key) const;
  // A pixel off the cloth within rim_distance_fraction × pitch of px (on the image).
  bool NearOutline(const Vector2d& px, double pitch) const;
  // Beside the free edge of a flap folded over the front (see the definition).
  bool BesideFlapEdge(const Key& key, const Vector2d& seed_px, double pitch) const;
  // Refines the intersection `key` from seed_px by the gradient estimate and records it in
  // `done_` (and in `rim_` when it is a rim intersection); false when it is not placed.
  bool TryRefine(const Key& key, const Vector2d& seed_px, CornerSeed how, double pitch,
                 int num_squares);
  // The hits of the lines traced in one pass of the fold tracing, per missing key.
  struct TraceHitMaps {
    // Per missing key: hits of traced rows (along i) and columns (along j).
    std::map<Key, std::vector<TraceHit>> row_hits, col_hits;
    // Hits of lines traced between two known intersections (exact counts, BridgeHits).
    std::map<Key, std::vector<TraceHit>> bridge_row, bridge_col;
  };
  // The fold tracing's traces from the known intersections (see the definition).
  void TraceFromKnown(const cv::Mat& f, const cv::Mat& cloth, double width,
                      const std::map<Key, Vector2d>& known, const std::set<Key>& at_flap_edge,
                      TraceHitMaps* maps) const;
  // The crossing line through a hit, fitted (see the definition).
  bool RefineAcross(const cv::Mat& f, const cv::Mat& cloth, double width, const TraceHit& h,
                    Vector2d* x) const;
  // The fold tracing's evidence for a missing intersection (see the definition).
  bool TracedEvidence(const cv::Mat& f, const cv::Mat& cloth, double width,
                      const TraceHitMaps& maps, const Key& key,
                      const std::map<Key, Vector2d>& known, std::vector<TraceHit>* rows_out,
                      std::vector<TraceHit>* cols_out, bool* bridged_out) const;
  // Where that evidence places it (see the definition).
  bool TracedPosition(const cv::Mat& f, const cv::Mat& cloth, double width,
                      const TraceHitMaps& maps, const Key& key,
                      const std::map<Key, Vector2d>& known, const std::vector<TraceHit>& rows,
                      const std::vector<TraceHit>& cols, bool bridged, Vector2d* x_out) const;
  // A traced crossing of another part of the grid, or short of its own (see the definition).
  bool ForeignToTrace(const Key& key, const Vector2d& x, const std::vector<TraceHit>& rows,
                      const std::vector<TraceHit>& cols) const;
  // The fold tracing's decision on one missing intersection (see the definition).
  bool PlaceTracedKey(const cv::Mat& f, const cv::Mat& cloth, double width,
                      const TraceHitMaps& maps, const Key& key, std::map<Key, Vector2d>* known_io,
                      std::vector<Corner>* kept_io) const;
  // One intersection's line-profile fit: what FitLines needs besides the lines' directions.
  struct LineFitState {
    Key key{0, 0};
    const std::map<Key, Corner>* nbrs = nullptr;  // the neighbours the directions come from
    Vector2d start_px = Vector2d::Zero();         // the intersection's estimate before the fit
    const cv::Mat* f = nullptr;                   // the blurred channel (CV_32F)
    const cv::Mat* fit_cloth = nullptr;           // the mask the lines are fitted in
    double width = 0;                             // the line width, pixels
    bool traced = false;             // rim L junction on its traced lines (LineFitStart)
    bool fit_slope = false;          // the lines' slopes are fitted (traced)
    int prefer_a = 0, prefer_b = 0;  // FitLine's `prefer` per line (border lines)
    bool rms_wanted = false;         // the fits' sample RMS is needed
  };
  // Mean distance to the neighbours along a line (see the definition).
  double LocalSpacing(const LineFitState& st, int di, int dj) const;
  // The lines' arms that exist at an intersection (see the definition).
  void Arms(const Key& key, bool one_arm, bool* a_plus, bool* a_minus, bool* b_plus,
            bool* b_minus) const;
  // The side of a border line the squares are on (see the definition).
  int SquaresSide(const Key& key, const Vector2d& px, const Vector2d& d) const;
  // Fits both lines at an intersection (see the definition).
  bool FitLines(const LineFitState& st, bool one_arm, Vector2d* x_io, Vector2d* da_io,
                Vector2d* db_io, Eigen::Vector3d* pa_out, Eigen::Vector3d* pb_out,
                std::vector<double>* separations_out, double* rms_a, double* rms_b) const;
  // Beside a flap's edge: the line ending at an intersection goes on past it (see the
  // definition).
  bool StubPastCrossing(const cv::Mat& f, double width, const Key& key, const Vector2d& x,
                        const Vector2d& da, const Vector2d& db, bool along_j) const;
  // The line-profile fit at one intersection (see the definition).
  void FitIntersection(const cv::Mat& f, const cv::Mat& cloth, const cv::Mat& fit_cloth,
                       const std::map<Key, Corner>& done_plain, double width, int phase,
                       const Key& key, Corner* c_io, std::vector<double>* separations_io);
  // The line-profile fit's start at a border or rim intersection (see the definition).
  void LineFitStart(const cv::Mat& f, const cv::Mat& cloth, double width,
                    const std::map<Key, Corner>& nbrs, const Key& key, bool at_rim, int rim_si,
                    int rim_sj, Vector2d* x_start_io, Vector2d* da_io, Vector2d* db_io,
                    bool* extrapolated_io, bool* rim_start_io, bool* traced_io) const;
  // At the edge of another labelled part (see the definition).
  bool AtOtherPart(const Key& key, const Vector2d& px, bool at_flap_edge) const;

  const SquareSet& set_;
  const SquareLattice& lattice_;
  const GridSpec& grid_;
  const cv::Mat& mask_;
  const CornerOptions& options_;
  const std::vector<Square>& sq_;
  const LatticeCells cells_;
  // refiner: on the flattened channel (inside the grid); raw_refiner: on the channel itself, for
  // border and rim intersections, where the background beside the border line is margin print.
  Refiner refiner_, raw_refiner_;
  // Intersections of squares on a flap labelled mirrored (SquareLattice::mirrored).
  std::set<Key> flap_keys_;
  std::map<Key, Corner> done_;
  std::map<Key, Pending> pending_;
  // Rim intersections are looked for (CornerOptions::rim_corners, with a mask).
  const bool rims_;
  std::set<Key> rim_;
  std::set<Key> rim_traced_;  // rim L junctions fitted on their lines traced from inside
  // A flap's border T junctions beside a missing square whose line fits are clean
  // (CornerOptions::flap_border_max_rms_px).
  std::set<Key> clean_border_t_;
  // Why an intersection was dropped, by the last stage that dropped it, and where it was then
  // (NotPlaced).
  NotPlacedReasons why_;
  // Some square lies on a part other than the main one (set by FilterCorners).
  bool multi_part_ = false;
};

CornerDetector::CornerDetector(const SquareSet& set, const SquareLattice& lattice,
                               const GridSpec& grid, const cv::Mat& mask_in,
                               const CornerOptions& options)
    : set_(set),
      lattice_(lattice),
      grid_(grid),
      mask_(mask_in),
      options_(options),
      sq_(set.squares),
      cells_(lattice),
      rims_(options.rim_corners && !mask_in.empty()) {}

void CornerDetector::BuildRefiners() {
  refiner_.options = &options_;
  raw_refiner_.options = &options_;
  cv::Mat f;
  set_.channel.convertTo(f, CV_32F);
  cv::Mat fs;
  if (options_.smoothing_sigma_px > 0)
    cv::GaussianBlur(f, fs, cv::Size(0, 0), options_.smoothing_sigma_px);
  else
    fs = f;
  cv::Sobel(fs, raw_refiner_.gx, CV_32F, 1, 0, 3);
  cv::Sobel(fs, raw_refiner_.gy, CV_32F, 0, 1, 3);
  if (mask_.empty()) {
    raw_refiner_.weight_mask = cv::Mat(f.size(), CV_8U, cv::Scalar(1));
  } else {
    // Keep the cloth outline's own edge out of the refinement.
    cv::erode(mask_ != 0, raw_refiner_.weight_mask,
              cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(5, 5)));
  }
  refiner_.weight_mask = raw_refiner_.weight_mask;
  refiner_.gx = raw_refiner_.gx;
  refiner_.gy = raw_refiner_.gy;
  if (options_.flatten_shading) {
    // Shading is a multiplicative ramp across the lines (a fold's flank); its gradient adds to
    // one edge of a line and subtracts from the other, pulling the crossing sideways. Divide by
    // the background: the local maximum over cloth pixels (the dark lines removed), blurred
    // with the mask's normalisation (the dark surroundings would darken it near the outline).
    // Computed on the cloth's bounding box only.
    const int k = 2 * static_cast<int>(std::ceil(std::max(1.5, set_.line_width_px))) + 3;
    const cv::Rect full(0, 0, f.cols, f.rows);
    cv::Rect roi = full;
    if (!mask_.empty()) {
      const cv::Rect box = cv::boundingRect(mask_);
      roi = cv::Rect(box.x - 4 * k, box.y - 4 * k, box.width + 8 * k, box.height + 8 * k) & full;
    }
    if (roi.area() > 0) {
      const cv::Mat fr = f(roi);
      cv::Mat m;
      if (mask_.empty())
        m = cv::Mat(fr.size(), CV_32F, cv::Scalar(1));
      else
        cv::Mat(mask_(roi) != 0).convertTo(m, CV_32F, 1.0 / 255);
      cv::Mat bg, wsum, flat;
      cv::dilate(fr.mul(m), bg, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(k, k)));
      // Two box filters of the width k (≈ a Gaussian of σ = 0.4 k, cheaper).
      cv::boxFilter(bg.mul(m), bg, -1, cv::Size(k, k));
      cv::boxFilter(bg, bg, -1, cv::Size(k, k));
      cv::boxFilter(m, wsum, -1, cv::Size(k, k));
      cv::boxFilter(wsum, wsum, -1, cv::Size(k, k));
      cv::max(wsum, 1e-3, wsum);
      cv::divide(bg, wsum, bg);
      cv::max(bg, 1.0, bg);
      cv::divide(fr, bg, flat, 128.0);
      if (options_.smoothing_sigma_px > 0)
        cv::GaussianBlur(flat, flat, cv::Size(0, 0), options_.smoothing_sigma_px);
      cv::Mat gx, gy;
      cv::Sobel(flat, gx, CV_32F, 1, 0, 3);
      cv::Sobel(flat, gy, CV_32F, 0, 1, 3);
      refiner_.gx = cv::Mat::zeros(f.size(), CV_32F);
      refiner_.gy = cv::Mat::zeros(f.size(), CV_32F);
      gx.copyTo(refiner_.gx(roi));
      gy.copyTo(refiner_.gy(roi));
    }
  }
}

double CornerDetector::LocalPitch(int s) const {
  const double p = 0.5 * (lattice_.axis_i_px[s].norm() + lattice_.axis_j_px[s].norm());
  return p > 2 ? p : set_.pitch_px;
}

void CornerDetector::CollectFlapKeys() {
  const int n = static_cast<int>(set_.squares.size());
  for (int s = 0; s < n; ++s)
    if (!lattice_.mirrored.empty() && lattice_.mirrored[s] && lattice_.IsLabelled(s))
      for (int da = 0; da < 2; ++da)
        for (int db = 0; db < 2; ++db)
          flap_keys_.insert({lattice_.cell[s].x() + da, lattice_.cell[s].y() + db});
}

int CornerDetector::LabelledAt(const Vector2d& px) const {
  const int l = set_.SquareAt(px);
  return l >= 0 && lattice_.IsLabelled(l) ? l : -1;
}

void CornerDetector::CollectPending() {
  for (int j = 0; j < grid_.num_v; ++j) {
    for (int i = 0; i < grid_.num_u; ++i) {
      Pending p;
      p.around = cells_.Around(i, j);
      // Squares of different labelled parts meet only across a fold (hidden between them, or the
      // crease of a flap folded over the front): the intersection is placed from the part with
      // the most squares there (the main part on a tie), the others count as missing.
      if (!lattice_.part.empty()) {
        const int own = cells_.MajorityPart(p.around);
        for (int& s : p.around)
          if (s >= 0 && lattice_.part[s] != own) s = -1;
      }
      if (std::count(p.around.begin(), p.around.end(), -1) < 4) pending_[{i, j}] = p;
    }
  }
}

// Rim intersections: inside the grid, with the cells on one side (or two sides) missing and
// the cloth's outline within a third of a pitch: the grid lines run up to the silhouette, the
// cloth beyond turns away (a fold's crease seen edge-on) and its squares are slivers or hidden.
// Like border intersections they are fitted on the grid lines' arms that exist, from the
// position extrapolated inwards; (si, sj) is the inward direction (0 where both sides exist).
bool CornerDetector::RimDirs(const Key& key, int* si, int* sj) const {
  const LatticeCells::Sides h = cells_.SidesOf(key.first, key.second);
  *si = h.left == h.right ? 0 : (h.right ? 1 : -1);
  *sj = h.below == h.above ? 0 : (h.above ? 1 : -1);
  return *si != 0 || *sj != 0;
}

bool CornerDetector::IsGridBorder(const Key& key) const {
  return key.first == 0 || key.second == 0 || key.first == grid_.num_u - 1 ||
         key.second == grid_.num_v - 1;
}

// A pixel off the cloth within rim_distance_fraction × pitch of px (on the image).
bool CornerDetector::NearOutline(const Vector2d& px, double pitch) const {
  if (!rims_) return false;
  const double r = options_.rim_distance_fraction * pitch;
  const int cx = static_cast<int>(std::lround(px.x())), cy = static_cast<int>(std::lround(px.y()));
  const int ri = static_cast<int>(std::floor(r));
  for (int y = std::max(0, cy - ri); y <= std::min(mask_.rows - 1, cy + ri); ++y) {
    const uint8_t* m = mask_.ptr<uint8_t>(y);
    for (int x = std::max(0, cx - ri); x <= std::min(mask_.cols - 1, cx + ri); ++x)
      if (!m[x] && (x - cx) * (x - cx) + (y - cy) * (y - cy) <= r * r) return true;
  }
  return false;
}

// Intersections of a part beside the free edge of a flap folded over the front (SquareLattice::
// mirrored), with this part's squares on one side only: the flap hides the cells beyond, whose
// visible slivers are too narrow to be detected as squares. A labelled square of a flap lies
// 0.5–1.6 pitch ahead, straight out from the present squares (across the margin beyond the
// flap's border line). Kept in `rim` as well; Corner::beside_flap_edge marks them.
bool CornerDetector::BesideFlapEdge(const Key& key, const Vector2d& seed_px, double pitch) const {
  if (lattice_.mirrored.empty() || !options_.flap_edge_corners) return false;
  int si = 0, sj = 0;
  if (!RimDirs(key, &si, &sj) || (si != 0) == (sj != 0)) return false;
  const auto [i, j] = key;
  const std::vector<int> around = cells_.Around(i, j);
  const int own = cells_.MajorityPart(around);
  Vector2d out = Vector2d::Zero();
  for (int s : around)
    if (s >= 0) out -= si * lattice_.axis_i_px[s] + sj * lattice_.axis_j_px[s];
  if (own < 0 || out.norm() < 1e-6) return false;
  for (int s : around)
    if (s >= 0 && lattice_.part[s] == own && lattice_.mirrored[s]) return false;  // the flap's own
  out.normalize();
  for (double t = 0.5; t <= 1.6 + 1e-9; t += 0.1) {
    const int l = LabelledAt(seed_px + t * pitch * out);
    if (l >= 0 && lattice_.part[l] != own && lattice_.mirrored[l]) return true;
  }
  return false;
}

bool CornerDetector::TryRefine(const Key& key, const Vector2d& seed_px, CornerSeed how,
                               double pitch, int num_squares) {
  Vector2d q;
  int rim_si = 0, rim_sj = 0;
  const bool short_of_squares = !IsGridBorder(key) && num_squares < options_.min_squares_inside;
  const bool at_flap_edge = short_of_squares && BesideFlapEdge(key, seed_px, pitch);
  const bool at_rim =
      at_flap_edge ||
      (short_of_squares && rims_ && RimDirs(key, &rim_si, &rim_sj) && NearOutline(seed_px, pitch));
  if (at_rim) rim_.insert(key);
  const bool border = IsGridBorder(key) || at_rim;
  // Inside: the flattened estimate where it stays within flatten_max_shift_px of the raw one
  // (elsewhere the raw one: a background estimate across a crease or an occluding edge can
  // pull the flattened one onto other print).
  auto refine = [&](Vector2d* out) {
    if (border || !options_.flatten_shading) return raw_refiner_.Refine(seed_px, pitch, out);
    // The raw estimate decides; the flattened one is started from it (a few iterations).
    if (!raw_refiner_.Refine(seed_px, pitch, out)) return false;
    Vector2d qf;
    if (refiner_.Refine(*out, pitch, &qf) && (qf - *out).norm() <= options_.flatten_max_shift_px)
      *out = qf;
    return true;
  };
  if (!refine(&q) || (q - seed_px).norm() > options_.max_shift_fraction * pitch) {
    // Border T/L junctions beside dark print in the margin (stripes): the gradient estimate
    // has no crossing structure or is pulled onto the stripe. Keep the seed: the line-profile
    // fit of the final stage positions border corners from the grid lines themselves (and
    // drops the corner when its lines cannot be fitted).
    if (!border) return false;
    q = seed_px;
  }
  Corner c;
  c.i = key.first;
  c.j = key.second;
  c.px = q;
  if (!border) c.px_gradient = q;
  c.seed_px = seed_px;
  c.seed = how;
  c.num_squares = num_squares;
  c.beside_flap_edge = at_flap_edge;
  done_[key] = c;
  return true;
}

// Pass 1: minimax seeds (≥ 3 squares, or 2 diagonal ones).
void CornerDetector::SeedMinimax() {
  std::vector<Key> failed;
  ChamferDistance3x3 chamfer;
  for (auto& [key, p] : pending_) {
    std::vector<int> present;
    for (int s : p.around)
      if (s >= 0) present.push_back(s);
    const bool diagonal = present.size() == 2 && ((p.around[0] >= 0 && p.around[3] >= 0) ||
                                                  (p.around[1] >= 0 && p.around[2] >= 0));
    if (present.size() < 3 && !diagonal) continue;
    double pitch = 0;
    Vector2d centre = Vector2d::Zero();
    for (int s : present) {
      pitch += LocalPitch(s);
      // Corner of square s towards the intersection: ±½ axis from its centroid.
      const int a = lattice_.cell[s].x(), b = lattice_.cell[s].y();
      const double si = a == key.first ? -0.5 : 0.5;   // intersection left (−) or right (+)
      const double sj = b == key.second ? -0.5 : 0.5;  // below (−) or above (+)
      centre += sq_[s].centroid_px + si * lattice_.axis_i_px[s] + sj * lattice_.axis_j_px[s];
    }
    pitch /= present.size();
    centre /= present.size();
    Vector2d seed_px;
    if (!MinimaxPoint(set_.labels, present, centre, 0.45 * pitch, &chamfer, &seed_px)) continue;
    TryRefine(key, seed_px, CornerSeed::kMinimax, pitch, static_cast<int>(present.size()));
  }
}

// Passes 2+: extrapolate along the grid lines from refined neighbours, then cell geometry.
void CornerDetector::Extrapolate() {
  for (int pass = 0; pass < 4; ++pass) {
    int added = 0;
    for (auto& [key, p] : pending_) {
      if (done_.count(key)) continue;
      const auto [i, j] = key;
      Vector2d sum = Vector2d::Zero();
      int count = 0;
      const int dirs[4][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}};
      for (const auto& d : dirs) {
        auto c1 = done_.find({i + d[0], j + d[1]});
        auto c2 = done_.find({i + 2 * d[0], j + 2 * d[1]});
        if (c1 == done_.end() || c2 == done_.end()) continue;
        sum += 2 * c1->second.px - c2->second.px;
        ++count;
      }
      std::vector<int> present;
      for (int s : p.around)
        if (s >= 0) present.push_back(s);
      double pitch = 0;
      for (int s : present) pitch += LocalPitch(s);
      pitch /= present.size();
      if (count > 0) {
        if (TryRefine(key, sum / count, CornerSeed::kExtrapolated, pitch, present.size())) ++added;
      } else if (pass == 3) {
        Vector2d centre = Vector2d::Zero();
        for (int s : present) {
          const int a = lattice_.cell[s].x(), b = lattice_.cell[s].y();
          const double si = a == i ? -0.5 : 0.5, sj = b == j ? -0.5 : 0.5;
          centre += sq_[s].centroid_px + si * lattice_.axis_i_px[s] + sj * lattice_.axis_j_px[s];
        }
        if (TryRefine(key, centre / present.size(), CornerSeed::kCellGeometry, pitch,
                      present.size()))
          ++added;
      }
    }
    if (added == 0 && pass < 3) pass = 2;  // jump to the cell-geometry pass
  }
}

// Final subpixel stage: fit both grid lines to the dark line profile on each arm and
// intersect them. Line directions come from the neighbouring corners. Interior lines first
// (both edges; their edge separations measure the line width in the image), then the border
// lines (the edge facing the squares, shifted by half that width).
void CornerDetector::FitLineProfiles() {
  cv::Mat f;
  set_.channel.convertTo(f, CV_32F);
  cv::GaussianBlur(f, f, cv::Size(0, 0), 0.7);
  std::map<Key, Corner> refined = done_;
  std::map<Key, Corner> done_plain;
  for (const auto& [key, c] : done_)
    if (!c.beside_flap_edge) done_plain[key] = c;
  std::vector<double> separations;
  const cv::Mat cloth =
      mask_.empty() ? cv::Mat(f.size(), CV_8U, cv::Scalar(1)) : cv::Mat(mask_ != 0);
  // The lines may be fitted up to a few pixels beyond the mask, as squares are accepted inside
  // the dilated mask: a mask from stereo matching can stop short of the border line (measured:
  // 1–2 px inside it along the turned specimen's left border, next to the margin stripe).
  cv::Mat fit_cloth = cloth;
  if (!mask_.empty() && options_.line_fit_mask_dilation_px > 0) {
    const int d = 2 * options_.line_fit_mask_dilation_px + 1;
    cv::dilate(cloth, fit_cloth, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(d, d)));
  }
  double width = std::max(1.5, set_.line_width_px);
  for (int phase = 0; phase < 2; ++phase) {
    if (phase == 1 && separations.size() >= 20) {
      std::nth_element(separations.begin(), separations.begin() + separations.size() / 2,
                       separations.end());
      width = separations[separations.size() / 2];
    }
    for (auto& [key, c] : refined)
      FitIntersection(f, cloth, fit_cloth, done_plain, width, phase, key, &c, &separations);
  }
  // Corners whose lines could not be fitted are dropped: the gradient estimate alone is biased
  // next to other dark print (measured up to 3 px beside the margin stripes).
  done_.clear();
  for (auto& [key, c] : refined)
    if (c.seed_px.allFinite()) done_[key] = c;
}

// One intersection of the line-profile fit (FitLineProfiles) in the given phase (0: interior,
// 1: border and rim): c, its copy in `refined`, gets the fitted position (line_fit), or a NaN
// seed_px where it is to be dropped. f: the blurred channel; cloth, fit_cloth: the mask and the
// mask the lines are fitted in; done_plain: `done_` without the intersections beside a flap's
// edge; width: the line width; separations: the interior lines' edge separations collected.
void CornerDetector::FitIntersection(const cv::Mat& f, const cv::Mat& cloth,
                                     const cv::Mat& fit_cloth,
                                     const std::map<Key, Corner>& done_plain, double width,
                                     int phase, const Key& key, Corner* c_io,
                                     std::vector<double>* separations_io) {
  Corner& c = *c_io;
  std::vector<double>& separations = *separations_io;
  const auto [i, j] = key;
  int rim_si = 0, rim_sj = 0;
  const bool at_rim = rim_.count(key) && RimDirs(key, &rim_si, &rim_sj);
  // The line along i ends here (grid border row, or a rim with the cells above or below
  // missing); likewise the line along j.
  const bool grid_a = j == 0 || j == grid_.num_v - 1, grid_b = i == 0 || i == grid_.num_u - 1;
  const bool border_a = grid_a || (at_rim && rim_sj != 0),
             border_b = grid_b || (at_rim && rim_si != 0);
  if ((phase == 0) == (border_a || border_b || at_rim)) return;
  // Inside, the line fit is needed beside a foreshortened square (below); elsewhere one
  // crossing in eight is fitted only to measure the line width for the border.
  bool foreshortened = false;
  for (const auto& [a, b] : {Key{i - 1, j - 1}, Key{i, j - 1}, Key{i - 1, j}, Key{i, j}}) {
    const int s = Cell(a, b);
    // A cell without a square is as asymmetric: too foreshortened to be detected (the
    // columns squeezed beside a fold seen edge-on bias the gradient estimate by 1–2 px).
    if (s < 0 || sq_[s].area_px < options_.foreshortened_area_ratio * set_.median_area_px)
      foreshortened = true;
  }
  const bool fit_all = options_.interior_line_fit_far_switch_px > 0;
  if (phase == 0 && !options_.line_fit_interior && !foreshortened && !fit_all &&
      (i + 2 * j) % 8 != 0)
    return;
  const Corner& start = done_.at(key);
  // The neighbours the start and the line directions come from. For an intersection not
  // beside a flap's edge, not those beside it: their positions are seeds not fitted yet
  // (extrapolated, kept where the gradient estimate fails; measured: a crossing next to
  // them fitted 2.3 px off).
  const bool at_flap_edge = start.beside_flap_edge;
  const std::map<Key, Corner>& nbrs = at_flap_edge ? done_ : done_plain;
  auto direction = [&](int di, int dj) -> Vector2d {
    auto p = nbrs.find({i + di, j + dj}), m = nbrs.find({i - di, j - dj});
    if (p != nbrs.end() && m != nbrs.end()) return (p->second.px - m->second.px).normalized();
    if (p != nbrs.end()) return (p->second.px - start.px).normalized();
    if (m != nbrs.end()) return (start.px - m->second.px).normalized();
    return Vector2d::Zero();
  };
  Vector2d da = direction(1, 0), db = direction(0, 1);
  // Border corners: the gradient estimate beside margin print (stripes) may sit on the
  // stripe, and so may its border neighbours. Start from the grid lines inside instead:
  // the position extrapolated from the next two intersections inwards, x = 2 x₁ − x₂, and
  // the line directions from the interior row/column next to the border.
  Vector2d x_start = start.px;
  bool extrapolated = false;
  bool rim_start = false;  // a rim corner's start from its own row and column
  // ... traced (CornerOptions::trace_rim_lines): the lines' directions are the traced ones,
  // kept, and their slopes fitted.
  bool traced = false;
  double rms_a = 0, rms_b = 0;  // the line fits' sample RMS, pixels
  LineFitStart(f, cloth, width, nbrs, key, at_rim, rim_si, rim_sj, &x_start, &da, &db,
               &extrapolated, &rim_start, &traced);
  // Rim corners with one side missing have only the extrapolation along their row or column
  // to start from, which overshoots where the spacing shrinks towards a crease (measured:
  // onto the next intersection); they are dropped. Not beside a flap's free edge: the
  // cloth behind it does not turn away, the extrapolation holds and the lines are fitted.
  if (at_rim && !rim_start && !at_flap_edge) {
    c.seed_px = Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
    why_[key] = {CornerDrop::kRimWithoutStart, c.px};
    return;
  }
  if (da.squaredNorm() < 0.5 || db.squaredNorm() < 0.5) return;
  LineFitState st;
  st.key = key;
  st.nbrs = &nbrs;
  st.start_px = start.px;
  st.f = &f;
  st.fit_cloth = &fit_cloth;
  st.width = width;
  st.traced = traced;
  st.fit_slope = traced;
  // With one square missing inside the grid, the fit on the arms between present squares only
  // (FitLines' one_arm).
  const bool missing_one = c.num_squares == 3 && !border_a && !border_b && !at_rim;
  // Pair mode, nearest the squares on a border line (line along i on the bottom/top row,
  // along j on the left/right column): a margin stripe lies beyond it.
  st.prefer_a = grid_a ? SquaresSide(key, start.px, da) : 0;
  st.prefer_b = grid_b ? SquaresSide(key, start.px, db) : 0;
  // A T junction on a flap's grid border with one of its two squares missing (beside the flap's
  // crease): kept only where both lines fit their samples cleanly (FilterCorners).
  const bool border_t_missing = options_.flap_border_max_rms_px > 0 && grid_a != grid_b &&
                                c.num_squares < 2 && flap_keys_.count(key);
  st.rms_wanted = traced || border_t_missing;
  const double pitch = set_.pitch_px;
  // Inside, the gradient estimate is less noisy; it is replaced only where the fit
  // disagrees with it (asymmetric surroundings bias it: a fold's shading, a foreshortened
  // square beside the crossing), elsewhere only where it disagrees by more
  // (interior_line_fit_far_switch_px: the shading beside a fold seen edge-on).
  const bool gradient_decides = phase == 0 && !options_.line_fit_interior;
  const double switch_px = foreshortened ? options_.interior_line_fit_switch_px
                           : fit_all     ? options_.interior_line_fit_far_switch_px
                                         : std::numeric_limits<double>::infinity();
  auto replaces_gradient = [&](const Vector2d& p) {
    return p.allFinite() && (p - x_start).norm() > switch_px;
  };
  Eigen::Vector3d pa, pb;
  Vector2d x = x_start;
  // On a flap the intersections with one square missing lie on its crease's roll: always
  // fitted on one arm per line, and kept only where that fit succeeds (below).
  const bool flap_crease =
      options_.fit_beside_missing_square && missing_one && flap_keys_.count(key);
  const Vector2d da_traced = da, db_traced = db;
  bool ok = FitLines(st, flap_crease, &x, &da, &db, &pa, &pb, &separations, &rms_a, &rms_b);
  if (flap_crease && !ok) return;
  // Elsewhere, where the fit over every arm would replace the gradient estimate (below), the
  // arms beside the missing cell are suspect: fitted again without them, the result decides.
  if (gradient_decides && !flap_crease && ok && missing_one && options_.fit_beside_missing_square &&
      replaces_gradient(x)) {
    Vector2d x1 = x_start, da1 = da, db1 = db;
    Eigen::Vector3d pa1, pb1;
    if (FitLines(st, true, &x1, &da1, &db1, &pa1, &pb1, nullptr, &rms_a, &rms_b)) {
      x = x1;
      da = da1;
      db = db1;
    }
  }
  // A rim L junction on its traced lines whose fit with the lines' slopes fails, lands too far or
  // fits its samples roughly: fitted again with the traced directions kept, the lines' offsets
  // only (CornerOptions::rim_offset_only_fallback), under the same limits below.
  const double limit = at_flap_edge ? options_.flap_edge_max_disagreement_fraction * pitch
                       : extrapolated && border_a && border_b
                           ? options_.max_border_disagreement_fraction * pitch
                           : options_.max_shift_fraction * pitch;
  if (traced && options_.rim_offset_only_fallback &&
      (!ok || !x.allFinite() || (x - x_start).norm() > limit ||
       std::max(rms_a, rms_b) > options_.rim_trace_max_rms_px)) {
    LineFitState offsets_only = st;
    offsets_only.fit_slope = false;
    Vector2d x1 = x_start, da1 = da_traced, db1 = db_traced;
    double rms_a1 = 0, rms_b1 = 0;
    if (FitLines(offsets_only, false, &x1, &da1, &db1, &pa, &pb, nullptr, &rms_a1, &rms_b1)) {
      ok = true;
      x = x1;
      da = da1;
      db = db1;
      rms_a = rms_a1;
      rms_b = rms_b1;
    }
  }
  if (!ok) {
    // Interior crossings keep the gradient estimate (symmetric surroundings, unbiased);
    // border ones are dropped (see below).
    if (border_a || border_b || at_rim) {
      c.seed_px = Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
      why_[key] = {CornerDrop::kLinesNotFitted, c.px};
    }
    return;
  }
  // A grid corner (L junction, one short arm per line) is estimated twice: extrapolated
  // from the two intersections diagonally inwards and fitted on its own lines. Where they
  // disagree the fit has locked onto the corner of the margin print (stripes): `limit` above.
  if (gradient_decides && !flap_crease && !replaces_gradient(x)) return;
  // A rim crossing must lie on the cloth (within a pixel of it): one extrapolated beyond the
  // outline is hidden behind the crease.
  const bool on_cloth = !at_rim || (x.allFinite() && OnCloth(cloth, x, 1));
  const bool stub =
      !at_flap_edge || !x.allFinite() || StubPastCrossing(f, width, key, x, da, db, rim_sj != 0);
  const bool traced_fits = !traced || std::max(rms_a, rms_b) <= options_.rim_trace_max_rms_px;
  if (x.allFinite() && (x - x_start).norm() <= limit && on_cloth && stub && traced_fits) {
    c.px = x;
    c.line_fit = true;
    if (traced)
      rim_traced_.insert(key);
    else
      rim_traced_.erase(key);
    if (border_t_missing && std::max(rms_a, rms_b) <= options_.flap_border_max_rms_px)
      clean_border_t_.insert(key);
    else
      clean_border_t_.erase(key);
  } else {
    c.seed_px = Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
    const CornerDrop why = !(x.allFinite() && (x - x_start).norm() <= limit)
                               ? CornerDrop::kFitTooFar
                           : !on_cloth ? CornerDrop::kOffCloth
                           : !stub     ? CornerDrop::kNoStubPastEdge
                                       : CornerDrop::kTracedFitRough;
    // A rim junction dropped for its rough samples only is reported where its lines crossed: the
    // stereo stage can still confirm it there (MeasureOptions::rough_rim_kept_if_triangulated).
    why_[key] = {why, why == CornerDrop::kTracedFitRough ? x : c.px};
  }
}

// Beside a flap's edge the line ending at `key` must be seen on past its crossing x, towards the
// flap: the sheet's intersection just under the flap's edge has no stub there and is found on
// the half of its line the edge leaves (measured on the exact folds over SGBM depth: 0.9–1.0 px
// from where it projects, hidden; the depth check cannot tell). The line ending there is the one
// along j (direction db) where `along_j`, else the one along i (da); just beyond the crossing
// line's half width it must be as dark past the crossing as before it
// (CornerOptions::flap_edge_min_stub_darkness). f: the blurred channel; width: the line width.
bool CornerDetector::StubPastCrossing(const cv::Mat& f, double width, const Key& key,
                                      const Vector2d& x, const Vector2d& da, const Vector2d& db,
                                      bool along_j) const {
  bool a_plus, a_minus, b_plus, b_minus;  // every arm
  Arms(key, false, &a_plus, &a_minus, &b_plus, &b_minus);
  const Vector2d d = along_j ? db : da;
  const int in = along_j ? (b_plus ? 1 : -1) : (a_plus ? 1 : -1);
  const double t_from = 0.5 * width + options_.flap_edge_stub_from_px,
               t_to = t_from + options_.flap_edge_stub_length_px;
  const double past = LineDarkness(f, x, -in * d, width, t_from, t_to);
  const double before = LineDarkness(f, x, in * d, width, t_from, t_to);
  return std::isfinite(past) && std::isfinite(before) && before > 0 &&
         past >= options_.flap_edge_min_stub_darkness * before;
}

// The mean distance from the intersection (st.start_px) to its neighbours along the line
// (di, dj) in st.nbrs, pixels; the grid's pitch when it has none.
double CornerDetector::LocalSpacing(const LineFitState& st, int di, int dj) const {
  const auto [i, j] = st.key;
  double sum = 0;
  int n = 0;
  for (int sgn : {1, -1}) {
    auto it = st.nbrs->find({i + sgn * di, j + sgn * dj});
    if (it != st.nbrs->end()) {
      sum += (it->second.px - st.start_px).norm();
      ++n;
    }
  }
  return n ? sum / n : set_.pitch_px;
}

// The arms of the two lines at `key` that exist: the segment to a neighbouring intersection
// beside a labelled square, or (one_arm) between two labelled squares. With one square missing
// inside the grid, one_arm keeps only the arms between present squares
// (CornerOptions::fit_beside_missing_square): the lines' other arms run beside the missing cell,
// over a crease's roll, a flap's margin or a cell too foreshortened to detect, where they bend or
// meet other print.
void CornerDetector::Arms(const Key& key, bool one_arm, bool* a_plus, bool* a_minus, bool* b_plus,
                          bool* b_minus) const {
  const auto [i, j] = key;
  auto arm = [&](int s1, int s2) { return one_arm ? s1 >= 0 && s2 >= 0 : s1 >= 0 || s2 >= 0; };
  *a_plus = i + 1 < grid_.num_u && arm(Cell(i, j - 1), Cell(i, j));
  *a_minus = i - 1 >= 0 && arm(Cell(i - 1, j - 1), Cell(i - 1, j));
  *b_plus = j + 1 < grid_.num_v && arm(Cell(i - 1, j), Cell(i, j));
  *b_minus = j - 1 >= 0 && arm(Cell(i - 1, j - 1), Cell(i, j - 1));
}

// Which side of a border line with direction d through px the squares around `key` are on:
// the sign along the line's normal (−d.y, d.x).
int CornerDetector::SquaresSide(const Key& key, const Vector2d& px, const Vector2d& d) const {
  const auto [i, j] = key;
  const Vector2d n(-d.y(), d.x());
  double sum = 0;
  for (const auto& [a, b] : {Key{i - 1, j - 1}, Key{i, j - 1}, Key{i - 1, j}, Key{i, j}}) {
    const int s = Cell(a, b);
    if (s >= 0) sum += (sq_[s].centroid_px - px).dot(n);
  }
  return sum > 0 ? 1 : -1;
}

// Fits both lines at st.key from x (in: the start, out: the crossing) with the line directions
// da, db (in/out), on every arm or (one_arm) on those between present squares only; pa, pb: the
// lines' offset polynomials (FitLine); separations: the lines' edge separations, collected in
// the first round (may be null); rms_a, rms_b: the fits' sample RMS, pixels, set where
// st.rms_wanted. False when a line does not fit, or (one_arm) when the neighbour on an arm is
// missing or still a seed (a border intersection, fitted in the second phase), which leaves the
// arm's direction unknown.
bool CornerDetector::FitLines(const LineFitState& st, bool one_arm, Vector2d* x_io, Vector2d* da_io,
                              Vector2d* db_io, Eigen::Vector3d* pa_out, Eigen::Vector3d* pb_out,
                              std::vector<double>* separations_out, double* rms_a,
                              double* rms_b) const {
  const auto [i, j] = st.key;
  const std::map<Key, Corner>& nbrs = *st.nbrs;
  bool a_plus, a_minus, b_plus, b_minus;
  Arms(st.key, one_arm, &a_plus, &a_minus, &b_plus, &b_minus);
  Vector2d& x = *x_io;
  Vector2d& da = *da_io;
  Vector2d& db = *db_io;
  Eigen::Vector3d& pa = *pa_out;
  Eigen::Vector3d& pb = *pb_out;
  // Pair mode on every line: measured on the renders it beats the single-edge mode even beside
  // the margin stripes; the single-edge mode stays available for patterns whose border lines
  // touch a dark band (side = SquaresSide(...)).
  const int side_a = 0, side_b = 0;
  bool ok = true;
  // A line with one arm (it ends at this intersection, on the border) keeps its direction
  // and fits the offset only; after the first round that direction is the chord from the
  // neighbour on the arm to the crossing found, the segment the samples lie on (the chord
  // one step further in differs where the line bends, e.g. beside a pinned top edge).
  auto arm_chord = [&](int di, int dj, bool plus, bool minus, Vector2d* d) {
    if (plus == minus || st.traced) return;
    const int sgn = plus ? 1 : -1;
    auto it = nbrs.find({i + sgn * di, j + sgn * dj});
    if (it == nbrs.end()) return;
    const Vector2d v = sgn * (it->second.px - x);
    if (v.norm() > 0.25 * set_.pitch_px) *d = v.normalized();
  };
  if (one_arm) {
    for (const auto& [di, dj, plus] : {std::tuple{1, 0, a_plus}, std::tuple{0, 1, b_plus}}) {
      const Key next{i + (plus ? di : -di), j + (plus ? dj : -dj)};
      if (!nbrs.count(next) || IsGridBorder(next)) return false;
    }
    arm_chord(1, 0, a_plus, a_minus, &da);
    arm_chord(0, 1, b_plus, b_minus, &db);
  }
  const cv::Mat& f = *st.f;
  const cv::Mat& fit_cloth = *st.fit_cloth;
  for (int round = 0; round < options_.line_fit_rounds && ok; ++round) {
    if (round > 0) {
      arm_chord(1, 0, a_plus, a_minus, &da);
      arm_chord(0, 1, b_plus, b_minus, &db);
    }
    auto fit_a = [&](std::vector<double>* seps) {
      return FitLine(f, fit_cloth, x, da, a_plus, a_minus, st.width, LocalSpacing(st, 1, 0), side_a,
                     &pa, seps, st.prefer_a, st.fit_slope, st.rms_wanted ? rms_a : nullptr);
    };
    auto fit_b = [&](std::vector<double>* seps) {
      return FitLine(f, fit_cloth, x, db, b_plus, b_minus, st.width, LocalSpacing(st, 0, 1), side_b,
                     &pb, seps, st.prefer_b, st.fit_slope, st.rms_wanted ? rms_b : nullptr);
    };
    const bool ok_a = fit_a(round == 0 ? separations_out : nullptr);
    const bool ok_b = fit_b(round == 0 ? separations_out : nullptr);
    ok = ok_a && ok_b;
    if (!ok && round == 0 && ok_a != ok_b && options_.line_fit_recentre) {
      // A start several pixels off along one line (extrapolated where foreshortening
      // shrinks the spacing towards the border) puts the other line's samples onto the
      // crossing line, which flattens their profile. Re-centred on the line that did fit,
      // both are fitted again.
      if (ok_a)
        x += pa(0) * Vector2d(-da.y(), da.x());
      else
        x += pb(0) * Vector2d(-db.y(), db.x());
      ok = fit_a(nullptr) && fit_b(nullptr);
    }
    if (!ok) break;
    const Vector2d next = IntersectLines(x, da, pa, db, pb);
    const double moved = (next - x).norm();
    x = next;
    if (moved < 0.1) break;  // converged: a further round would refit the same samples
  }
  return ok;
}

// The line-profile fit's start at a border or rim intersection (FitIntersection): x_start,
// extrapolated from the next two intersections inwards, with the line directions da, db from
// the row/column inside (extrapolated set); at a rim L junction the crossing of its own row and
// column from inside (rim_start), traced where CornerOptions::trace_rim_lines (traced). Left as
// they are elsewhere. nbrs: the intersections the start comes from; f, cloth, width: as in
// FitIntersection.
void CornerDetector::LineFitStart(const cv::Mat& f, const cv::Mat& cloth, double width,
                                  const std::map<Key, Corner>& nbrs, const Key& key, bool at_rim,
                                  int rim_si, int rim_sj, Vector2d* x_start_io, Vector2d* da_io,
                                  Vector2d* db_io, bool* extrapolated_io, bool* rim_start_io,
                                  bool* traced_io) const {
  const auto [i, j] = key;
  Vector2d& x_start = *x_start_io;
  Vector2d& da = *da_io;
  Vector2d& db = *db_io;
  bool& extrapolated = *extrapolated_io;
  bool& rim_start = *rim_start_io;
  bool& traced = *traced_io;
  const int si = i == 0 ? 1 : (i == grid_.num_u - 1 ? -1 : rim_si);
  const int sj = j == 0 ? 1 : (j == grid_.num_v - 1 ? -1 : rim_sj);
  auto at = [&](int a, int b) -> const Corner* {
    auto it = nbrs.find({a, b});
    return it == nbrs.end() ? nullptr : &it->second;
  };
  const Corner* x1 = at(i + si, j + sj);
  const Corner* x2 = at(i + 2 * si, j + 2 * sj);
  if (x1 && x2) {
    x_start = 2 * x1->px - x2->px;
    extrapolated = true;
    if (sj != 0) {
      // Line along j: through the column inside (this one, or the next inwards at a
      // grid corner).
      const Corner* p1 = at(i + si, j + sj);
      const Corner* p2 = at(i + si, j + 2 * sj);
      if (p1 && p2) db = (sj > 0 ? p2->px - p1->px : p1->px - p2->px).normalized();
    }
    if (si != 0) {
      const Corner* p1 = at(i + si, j + sj);
      const Corner* p2 = at(i + 2 * si, j + sj);
      if (p1 && p2) da = (si > 0 ? p2->px - p1->px : p1->px - p2->px).normalized();
    }
    // A border line along a side: the direction of the row/column inside.
    if (sj != 0 && si == 0) LineDirection(at(i + 1, j + sj), at(i - 1, j + sj), at(i, j + sj), &da);
    if (si != 0 && sj == 0) LineDirection(at(i + si, j + 1), at(i + si, j - 1), at(i + si, j), &db);
  }
  // A rim corner (L junction at the silhouette): the crossing of its own row and column
  // traced from inside. Foreshortening grows towards a crease, so a point extrapolated
  // along the diagonal falls short by several pixels; the lines' directions hold.
  if (at_rim && si != 0 && sj != 0) {
    const Corner* r1 = at(i + si, j);
    const Corner* r2 = at(i + 2 * si, j);
    const Corner* c1 = at(i, j + sj);
    const Corner* c2 = at(i, j + 2 * sj);
    if (r1 && r2 && c1 && c2) {
      const Vector2d ra = (si > 0 ? r2->px - r1->px : r1->px - r2->px).normalized();
      const Vector2d cb = (sj > 0 ? c2->px - c1->px : c1->px - c2->px).normalized();
      Matrix2d A;
      A.col(0) = ra;
      A.col(1) = -cb;
      if (std::abs(A.determinant()) > 0.3) {
        const Vector2d st = A.inverse() * (c1->px - r1->px);
        x_start = r1->px + st.x() * ra;
        da = ra;
        db = cb;
        extrapolated = true;
        rim_start = true;
        // The chords miss the lines' bend towards the rim; traced, the lines show it.
        Vector2d crossing, ta, tb;
        if (options_.trace_rim_lines &&
            TracedCrossing(f, cloth, r1->px, -si * ra, (r1->px - r2->px).norm(), c1->px, -sj * cb,
                           (c1->px - c2->px).norm(), width, options_.trace_min_prominence,
                           &crossing, &ta, &tb)) {
          x_start = crossing;
          da = -si * ta;
          db = -sj * tb;
          traced = true;
        }
      }
    }
  }
}

// Border lines bend like the grid line next to them (the cloth is smooth): the second
// difference of the border polyline at a border intersection, c₋ − 2c + c₊, must match that of
// the parallel line one step inside. Where it does not, the fit locked onto other print
// (measured up to 6.5 px next to the pinned corners of a sagging top edge). The worst
// intersection is dropped first (an outlier also disturbs its two neighbours), repeatedly.
void CornerDetector::DropBorderCurvatureOutliers() {
  for (;;) {
    double worst = options_.max_border_curvature_deviation_px;
    Key worst_key{-1, -1};
    for (const auto& [key, c] : done_) {
      const auto [i, j] = key;
      // (direction along the border, direction inwards) for each side the intersection is on.
      std::vector<std::pair<Eigen::Vector2i, Eigen::Vector2i>> sides;
      if (i > 0 && i < grid_.num_u - 1) {
        if (j == 0) sides.push_back({{1, 0}, {0, 1}});
        if (j == grid_.num_v - 1) sides.push_back({{1, 0}, {0, -1}});
      }
      if (j > 0 && j < grid_.num_v - 1) {
        if (i == 0) sides.push_back({{0, 1}, {1, 0}});
        if (i == grid_.num_u - 1) sides.push_back({{0, 1}, {-1, 0}});
      }
      for (const auto& [along, in] : sides) {
        auto px = [&](int a, int b) -> const Vector2d* {
          auto it = done_.find({i + a, j + b});
          return it == done_.end() ? nullptr : &it->second.px;
        };
        // The second difference over three consecutive border intersections that include this
        // one (centred on it, or ending on it from either side) against that of the parallel
        // line one step inside (two steps where the first is incomplete). The smallest counts:
        // an outlier is in every triple, a good intersection next to it has a triple without it
        // (the centred difference alone blames both equally, and cannot judge an intersection
        // with a neighbour on one side only: rotated's (15,24), 10 px off, beside a gap).
        double deviation = std::numeric_limits<double>::infinity();
        for (int first : {-1, 0, -2}) {
          const Vector2d* b[3];
          for (int k = 0; k < 3; ++k) b[k] = px((first + k) * along.x(), (first + k) * along.y());
          if (!b[0] || !b[1] || !b[2]) continue;
          // The parallel line one step inside, or two steps where the first is incomplete.
          const Vector2d* q[3] = {nullptr, nullptr, nullptr};
          for (int step = 1; step <= 2 && !(q[0] && q[1] && q[2]); ++step)
            for (int k = 0; k < 3; ++k)
              q[k] = px(step * in.x() + (first + k) * along.x(),
                        step * in.y() + (first + k) * along.y());
          if (!q[0] || !q[1] || !q[2]) continue;
          deviation = std::min(deviation,
                               ((*b[0] - 2 * *b[1] + *b[2]) - (*q[0] - 2 * *q[1] + *q[2])).norm());
        }
        if (!std::isfinite(deviation)) continue;
        if (deviation > worst) {
          worst = deviation;
          worst_key = key;
        }
      }
    }
    if (worst_key.first < 0) break;
    why_[worst_key] = {CornerDrop::kBorderCurvature, done_.at(worst_key).px};
    done_.erase(worst_key);
  }
}

// An intersection with a labelled square of another part within 0.4 (local) pitch lies at that
// part's edge: the sheet's intersections hidden under a flap folded over the front were placed on
// the flap's free edge (its border line looks like theirs), 17–19 px from any of their own, where
// the capture's mask kept the sheet's squares cut by that edge.
// `at_flap_edge`: the intersection's Corner::beside_flap_edge.
bool CornerDetector::AtOtherPart(const Key& key, const Vector2d& px, bool at_flap_edge) const {
  const std::vector<int> around = cells_.Around(key.first, key.second);
  double pitch = 0;
  int num = 0;
  for (int s : around)
    if (s >= 0) {
      pitch += LocalPitch(s);
      ++num;
    }
  pitch = num ? pitch / num : set_.pitch_px;
  const int own = cells_.MajorityPart(around);
  // Up to a pitch away: for a rim intersection (squares on one side only) — beyond the outline
  // lies another part of the grid, so the outline is that part's edge, not a crease — and
  // beside a flap folded over the front, whose margin lies over the sheet: the sheet's
  // intersections hidden under it were placed on the flap's border line, which runs where
  // the sheet's hidden line does when the margin is half a pitch wide (the default tea towel),
  // 1.6–2 px from where they project.
  for (double r = 0.4; r <= 1.0 + 1e-9; r += 0.3)
    for (int dir = 0; dir < 8; ++dir) {
      const double a = dir * M_PI / 4;
      const int l = LabelledAt(px + r * pitch * Vector2d(std::cos(a), std::sin(a)));
      if (l < 0 || lattice_.part[l] == own) continue;
      const bool flap = !lattice_.mirrored.empty() && lattice_.mirrored[l];
      if (r < 0.5) return true;
      // Beside a flap's free edge the flap's squares lie 0.5–1.6 pitch out (beside_flap_edge).
      if (at_flap_edge) continue;
      if (rim_.count(key) || flap) return true;
    }
  return false;
}

std::vector<Corner> CornerDetector::FilterCorners() {
  multi_part_ = false;
  for (int p : lattice_.part) multi_part_ = multi_part_ || p > 0;

  // Intersections with squares on one side only (inside the grid), or a missing square beside a
  // border intersection, lie on the edge of a fold or an occlusion: the cloth beyond is hidden or
  // too foreshortened to be detected, and the estimate (extrapolated, refined on one-sided
  // lines) is unreliable there. Dropped.
  std::vector<Corner> corners;
  for (auto& [key, c] : done_) {
    const auto [i, j] = key;
    // Grid cells around the intersection: 4 inside, 2 on a side of the border, 1 at a corner.
    const int expected =
        (i > 0 && i < grid_.num_u - 1 ? 2 : 1) * (j > 0 && j < grid_.num_v - 1 ? 2 : 1);
    const int needed = expected == 4 ? options_.min_squares_inside : expected;
    // ... except a flap's border T junction whose line fits are clean
    // (CornerOptions::flap_border_max_rms_px).
    const bool clean_border_t = c.line_fit && clean_border_t_.count(key);
    if (c.num_squares < needed && !rim_.count(key) && !clean_border_t) {
      why_[key] = {CornerDrop::kSquaresMissing, c.px};
      continue;
    }
    // On a flap folded over the front: only with every square around it, or one missing beside
    // its crease and line-fitted (with fit_beside_missing_square every such intersection is
    // fitted on the arms between the present squares, and keeps line_fit only where that fit
    // succeeded; the gradient estimate and a fit over both arms are 1–4.5 px off there, where the
    // cloth rolls over). Or an L junction on its rim fitted on its traced lines
    // (CornerOptions::trace_rim_lines), or a clean border T junction (above).
    const bool crease_fitted =
        options_.fit_beside_missing_square && expected == 4 && c.num_squares == 3 && c.line_fit;
    if (flap_keys_.count(key) && c.num_squares < expected && !crease_fitted &&
        !rim_traced_.count(key) && !clean_border_t) {
      why_[key] = {CornerDrop::kFlapSquaresMissing, c.px};
      continue;
    }
    if (multi_part_ && AtOtherPart(key, c.px, c.beside_flap_edge)) {
      why_[key] = {CornerDrop::kOtherPartEdge, c.px};
      continue;
    }
    corners.push_back(c);
    corners.back().rim_traced = rim_traced_.count(key) > 0;
  }
  std::sort(corners.begin(), corners.end(),
            [](const Corner& a, const Corner& b) { return a.j != b.j ? a.j < b.j : a.i < b.i; });
  // Duplicate positions (two labels refined onto one crossing) are inconsistent: drop both.
  std::vector<char> drop(corners.size(), 0);
  for (size_t a = 0; a < corners.size(); ++a)
    for (size_t b = a + 1; b < corners.size(); ++b)
      if (std::abs(corners[a].j - corners[b].j) <= 1 &&
          (corners[a].px - corners[b].px).norm() < 0.3 * set_.pitch_px)
        drop[a] = drop[b] = 1;
  std::vector<Corner> kept;
  for (size_t a = 0; a < corners.size(); ++a)
    if (!drop[a])
      kept.push_back(corners[a]);
    else
      why_[{corners[a].i, corners[a].j}] = {CornerDrop::kDuplicate, corners[a].px};
  return kept;
}

// Fold tracing (see CornerOptions::trace_fold_lines): missing intersections reached by a traced
// row and a traced column with the same counted label.
void CornerDetector::TraceFoldLines(std::vector<Corner>* kept_io) {
  std::vector<Corner>& kept = *kept_io;
  cv::Mat f;
  set_.channel.convertTo(f, CV_32F);
  cv::GaussianBlur(f, f, cv::Size(0, 0), 0.7);
  const cv::Mat cloth =
      mask_.empty() ? cv::Mat(f.size(), CV_8U, cv::Scalar(1)) : cv::Mat(mask_ != 0);
  const double width = std::max(1.5, set_.line_width_px);
  std::map<Key, Vector2d> known;
  std::set<Key> at_flap_edge;  // no trace starts there (below)
  for (const Corner& c : kept) {
    known[{c.i, c.j}] = c.px;
    if (c.beside_flap_edge) at_flap_edge.insert({c.i, c.j});
  }
  for (int pass = 0; pass < 3; ++pass) {
    TraceHitMaps maps;
    TraceFromKnown(f, cloth, width, known, at_flap_edge, &maps);
    const std::map<Key, std::vector<TraceHit>>& row_hits = maps.row_hits;
    const std::map<Key, std::vector<TraceHit>>& col_hits = maps.col_hits;
    const std::map<Key, std::vector<TraceHit>>& bridge_row = maps.bridge_row;
    const std::map<Key, std::vector<TraceHit>>& bridge_col = maps.bridge_col;
    int added = 0;
    std::set<Key> keys;
    for (const auto& [key, h] : row_hits) keys.insert(key);
    for (const auto& [key, h] : col_hits) keys.insert(key);
    for (const auto& [key, h] : bridge_row) keys.insert(key);
    for (const auto& [key, h] : bridge_col) keys.insert(key);
    for (const Key& key : keys)
      if (PlaceTracedKey(f, cloth, width, maps, key, &known, &kept)) ++added;
    if (added == 0) break;
  }
  std::sort(kept.begin(), kept.end(),
            [](const Corner& a, const Corner& b) { return a.j != b.j ? a.j < b.j : a.i < b.i; });
}

// One pass of the fold tracing (TraceFoldLines): the rows and columns traced on from each known
// intersection (not one beside a flap's free edge, at_flap_edge) towards the missing ones, and
// the lines bridged between two known intersections, their hits collected in `maps`. f: the
// blurred channel; cloth: the mask; width: the line width.
void CornerDetector::TraceFromKnown(const cv::Mat& f, const cv::Mat& cloth, double width,
                                    const std::map<Key, Vector2d>& known,
                                    const std::set<Key>& at_flap_edge, TraceHitMaps* maps) const {
  std::map<Key, std::vector<TraceHit>>& row_hits = maps->row_hits;
  std::map<Key, std::vector<TraceHit>>& col_hits = maps->col_hits;
  std::map<Key, std::vector<TraceHit>>& bridge_row = maps->bridge_row;
  std::map<Key, std::vector<TraceHit>>& bridge_col = maps->bridge_col;
  for (const auto& [key, c0] : known) {
    // Not from beside a flap's free edge: the line runs on under the flap, whose border line
    // and margin print the trace would count as the sheet's crossings.
    if (at_flap_edge.count(key)) continue;
    const auto [i, j] = key;
    for (int axis = 0; axis < 2; ++axis) {
      for (int sgn : {1, -1}) {
        const int di = axis == 0 ? sgn : 0, dj = axis == 1 ? sgn : 0;
        const Key next{i + di, j + dj}, prev{i - di, j - dj};
        if (next.first < 0 || next.second < 0 || next.first >= grid_.num_u ||
            next.second >= grid_.num_v || known.count(next) || !known.count(prev))
          continue;
        const Vector2d step = c0 - known.at(prev);
        const double spacing = step.norm();
        if (spacing < 2.0) continue;
        // Direction of the crossing lines at the start: its other grid line.
        Vector2d across = Vector2d::Zero();
        {
          const int ei = axis == 0 ? 0 : 1, ej = axis == 0 ? 1 : 0;
          auto p = known.find({i + ei, j + ej}), m = known.find({i - ei, j - ej});
          if (p != known.end() && m != known.end())
            across = p->second - m->second;
          else if (p != known.end())
            across = p->second - c0;
          else if (m != known.end())
            across = c0 - m->second;
          if (across.norm() < 2.0) continue;
          across.normalize();
        }
        const int max_hits =
            axis == 0 ? (sgn > 0 ? grid_.num_u - 1 - i : i) : (sgn > 0 ? grid_.num_v - 1 - j : j);
        if (options_.trace_bridge_max_gap >= 2) {
          int gap = 0;
          for (int k = 2; k <= std::min(max_hits, options_.trace_bridge_max_gap); ++k)
            if (known.count({i + k * di, j + k * dj})) {
              gap = k;
              break;
            }
          if (gap >= 2) {
            const Vector2d end = known.at({i + gap * di, j + gap * dj});
            TracePath tp;
            tp.across = across;
            TraceLine(f, cloth, c0, step / spacing, spacing, width, 1.5 * (end - c0).norm() + 5.0,
                      0, options_.trace_min_prominence, nullptr, &tp);
            std::vector<TraceHit> bh =
                BridgeHits(tp, end, gap - 1, 2 * options_.trace_agreement_px,
                           options_.trace_bridge_min_prominence, options_.trace_bridge_min_ratio);
            for (TraceHit& h : bh) {
              h.across = across;
              h.from = sgn;
              (axis == 0 ? bridge_row : bridge_col)[{i + h.k * di, j + h.k * dj}].push_back(h);
            }
          }
        }
        const std::vector<TraceHit> hits =
            TraceLine(f, cloth, c0, step / spacing, spacing, width, 3.0 * set_.pitch_px, max_hits,
                      options_.trace_min_prominence);
        // Counting check: a hit on a known intersection must be at its position.
        bool consistent = true;
        int usable = static_cast<int>(hits.size());
        for (size_t h = 0; h < hits.size(); ++h) {
          const Key at{i + hits[h].k * di, j + hits[h].k * dj};
          auto it = known.find(at);
          if (it == known.end()) continue;
          if ((it->second - hits[h].p).norm() > 2 * options_.trace_agreement_px) consistent = false;
          usable = static_cast<int>(h);
          break;
        }
        if (!consistent) continue;
        for (int h = 0; h < usable; ++h) {
          const Key at{i + hits[h].k * di, j + hits[h].k * dj};
          TraceHit hit = hits[h];
          hit.across = across;
          hit.from = sgn;
          (axis == 0 ? row_hits : col_hits)[at].push_back(hit);
        }
      }
    }
  }
}

// The crossing line through a hit: traced a little either way from it, its centre points
// (off the crossing itself, where the traced line darkens the profile) fitted by a line.
bool CornerDetector::RefineAcross(const cv::Mat& f, const cv::Mat& cloth, double width,
                                  const TraceHit& h, Vector2d* x) const {
  std::vector<Vector2d> pts;
  for (int sgn : {1, -1}) {
    std::vector<Vector2d> c;
    TraceLine(f, cloth, h.p, sgn * h.across, 1e9, width, 0.35 * set_.pitch_px, 0,
              options_.trace_min_prominence, &c);
    for (const Vector2d& q : c)
      if ((q - h.p).norm() > width + 1.0) pts.push_back(q);
  }
  if (pts.size() < 6) return false;
  Vector2d mean = Vector2d::Zero();
  for (const Vector2d& q : pts) mean += q;
  mean /= pts.size();
  Matrix2d C = Matrix2d::Zero();
  for (const Vector2d& q : pts) C += (q - mean) * (q - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Matrix2d> eig(C);
  const Vector2d dc = eig.eigenvectors().col(1);
  double res2 = 0;
  const Vector2d nc(-dc.y(), dc.x());
  for (const Vector2d& q : pts) res2 += std::pow((q - mean).dot(nc), 2);
  if (std::sqrt(res2 / pts.size()) > 0.5) return false;  // not one straight line piece
  Matrix2d A;
  A.col(0) = h.d;
  A.col(1) = -dc;
  if (std::abs(A.determinant()) < 0.3) return false;
  const Vector2d st = A.inverse() * (mean - h.p);
  *x = h.p + st.x() * h.d;
  return true;
}

// The fold tracing's decision on the missing intersection `key` (TraceFoldLines), from the hits
// in `maps`: where the traces reaching it give evidence enough, agree and place it on the cloth,
// away from other parts and from the known intersections, it is added to `known` and to `kept`
// (CornerSeed::kTraced). True when added.
// The fold tracing's evidence for the missing intersection `key` (PlaceTracedKey): the hits of
// the rows and columns traced to it (`rows`, `cols`; where a line was bridged between two known
// intersections, its hits, and the other axis's one-sided hits only where they agree), and
// whether one was bridged. False when the evidence is not enough: neither a bridged line, nor a
// row and a column, nor one line traced from both sides, nor a one-sided trace corroborated by
// its crossing line.
bool CornerDetector::TracedEvidence(const cv::Mat& f, const cv::Mat& cloth, double width,
                                    const TraceHitMaps& maps, const Key& key,
                                    const std::map<Key, Vector2d>& known,
                                    std::vector<TraceHit>* rows_out,
                                    std::vector<TraceHit>* cols_out, bool* bridged_out) const {
  const std::map<Key, std::vector<TraceHit>>& row_hits = maps.row_hits;
  const std::map<Key, std::vector<TraceHit>>& col_hits = maps.col_hits;
  const std::map<Key, std::vector<TraceHit>>& bridge_row = maps.bridge_row;
  const std::map<Key, std::vector<TraceHit>>& bridge_col = maps.bridge_col;
  const auto rit = row_hits.find(key), cit = col_hits.find(key);
  const std::vector<TraceHit> none;
  std::vector<TraceHit>& rows = *rows_out;
  std::vector<TraceHit>& cols = *cols_out;
  rows = rit == row_hits.end() ? none : rit->second;
  cols = cit == col_hits.end() ? none : cit->second;
  // A line bridged between two known intersections is evidence enough (its count is fixed
  // at both ends); one-sided traces of the other axis are used only where they agree.
  const auto brit = bridge_row.find(key), bcit = bridge_col.find(key);
  const bool bridged = brit != bridge_row.end() || bcit != bridge_col.end();
  *bridged_out = bridged;
  if (bridged) {
    auto pick = [&](const auto& it, const auto& map, std::vector<TraceHit>* one_sided,
                    const Vector2d& ref) {
      if (it != map.end()) {
        *one_sided = it->second;
        return;
      }
      std::vector<TraceHit> near;
      for (const auto& h : *one_sided)
        if ((h.p - ref).norm() <= 2 * options_.trace_agreement_px) near.push_back(h);
      *one_sided = near;
    };
    const Vector2d ref = brit != bridge_row.end() ? brit->second.front().p : bcit->second.front().p;
    pick(brit, bridge_row, &rows, ref);
    pick(bcit, bridge_col, &cols, ref);
  }
  // Evidence from both directions: a traced row and a traced column, or one line traced
  // from known intersections on both sides (the counts from either end agree).
  auto both_sides = [](const std::vector<TraceHit>& hs) {
    bool plus = false, minus = false;
    for (const auto& h : hs) (h.from > 0 ? plus : minus) = true;
    return plus && minus;
  };
  // Or a line traced from one side only, whose crossing line, traced from the hit, meets
  // the next intersection along it (known, or counted independently on its own line).
  auto corroborated = [&](const std::vector<TraceHit>& hs, int axis) {
    if (hs.empty()) return false;
    const TraceHit& h = hs.front();
    for (int sgn : {1, -1}) {
      const Key nb =
          axis == 0 ? Key{key.first, key.second + sgn} : Key{key.first + sgn, key.second};
      Vector2d q;
      if (auto k = known.find(nb); k != known.end()) {
        q = k->second;
      } else {
        const auto& other = axis == 0 ? row_hits : col_hits;
        auto o = other.find(nb);
        if (o == other.end()) continue;
        q = o->second.front().p;
      }
      const double spacing = (q - h.p).norm();
      if (spacing < 2.5) continue;
      const std::vector<TraceHit> up = TraceLine(f, cloth, h.p, sgn * h.across, spacing, width,
                                                 1.7 * spacing, 1, options_.trace_min_prominence);
      if (!up.empty() && (up.front().p - q).norm() <= 2 * options_.trace_agreement_px) return true;
    }
    return false;
  };
  if (!(bridged || (!rows.empty() && !cols.empty()) || both_sides(rows) || both_sides(cols) ||
        corroborated(rows, 0) || corroborated(cols, 1)))
    return false;
  return true;
}

// Where the traces `rows` and `cols` (TracedEvidence) place the missing intersection `key`:
// every hit must agree, the crossing of a row and a column, or the crossing line refitted
// through a single axis's hit (RefineAcross; where that axis was bridged, the crossing line
// through its two neighbours must pass the hit), within the agreement tolerances of every hit
// and on the cloth. False when it is not placed.
bool CornerDetector::TracedPosition(const cv::Mat& f, const cv::Mat& cloth, double width,
                                    const TraceHitMaps& maps, const Key& key,
                                    const std::map<Key, Vector2d>& known,
                                    const std::vector<TraceHit>& rows,
                                    const std::vector<TraceHit>& cols, bool bridged,
                                    Vector2d* x_out) const {
  const std::map<Key, std::vector<TraceHit>>& bridge_row = maps.bridge_row;
  const std::map<Key, std::vector<TraceHit>>& bridge_col = maps.bridge_col;
  // Every trace reaching the key must agree.
  bool agree = true;
  std::vector<TraceHit> all = rows;
  all.insert(all.end(), cols.begin(), cols.end());
  for (const auto& h : all)
    if ((h.p - all.front().p).norm() > 2 * options_.trace_agreement_px) agree = false;
  if (!agree) return false;
  Vector2d x;
  bool ok = false;
  if (!rows.empty() && !cols.empty()) {
    const TraceHit& r = rows.front();
    const TraceHit& c = cols.front();
    Matrix2d A;
    A.col(0) = r.d;
    A.col(1) = -c.d;
    if (std::abs(A.determinant()) >= 0.3) {
      x = r.p + (A.inverse() * (c.p - r.p)).x() * r.d;
      ok = true;
    }
  } else {
    ok = RefineAcross(f, cloth, width, all.front(), &x);
  }
  if (bridged && (rows.empty() || cols.empty())) {
    // One axis bridged: its crossing line through the two neighbours along the other axis
    // (known, or bridged on their own lines) must pass the hit within trace_agreement_px
    // (a wrong count puts it a line off, 3–10 px); without the local trace of the crossing
    // line the crossing is taken on the line through the neighbours.
    const bool on_row = !rows.empty();
    const TraceHit& h = all.front();
    auto neighbour = [&](int sgn, Vector2d* q) {
      const Key nb = on_row ? Key{key.first, key.second + sgn} : Key{key.first + sgn, key.second};
      if (auto k = known.find(nb); k != known.end()) {
        *q = k->second;
        return true;
      }
      const auto& bmap = on_row ? bridge_row : bridge_col;
      if (auto b = bmap.find(nb); b != bmap.end()) {
        *q = b->second.front().p;
        return true;
      }
      return false;
    };
    Vector2d qm, qp;
    if (neighbour(-1, &qm) && neighbour(1, &qp) && (qp - qm).norm() > 4.0) {
      const Vector2d dl = (qp - qm).normalized();
      const Vector2d nl(-dl.y(), dl.x());
      if (std::abs((h.p - qm).dot(nl)) > options_.trace_agreement_px) {
        ok = false;
      } else if (!ok) {
        Matrix2d A;
        A.col(0) = h.d;
        A.col(1) = -dl;
        if (std::abs(A.determinant()) >= 0.3) {
          x = h.p + (A.inverse() * (qm - h.p)).x() * h.d;
          ok = true;
        }
      }
    }
  }
  if (!ok) return false;
  bool near_all = true;
  for (const auto& h : all)
    if (std::abs((x - h.p).dot(Vector2d(-h.d.y(), h.d.x()))) > options_.trace_agreement_px ||
        std::abs((x - h.p).dot(h.d)) > options_.trace_agreement_along_px)
      near_all = false;
  if (!near_all || !OnCloth(cloth, x, 0)) return false;
  *x_out = x;
  return true;
}

// A traced crossing x for `key` that belongs to another part of the grid or stopped short
// (PlaceTracedKey): see the checks below. rows, cols: the hits it was placed from.
bool CornerDetector::ForeignToTrace(const Key& key, const Vector2d& x,
                                    const std::vector<TraceHit>& rows,
                                    const std::vector<TraceHit>& cols) const {
  std::vector<TraceHit> all = rows;
  all.insert(all.end(), cols.begin(), cols.end());
  // A crossing among labelled squares of other cells is another part of the grid (a trace
  // run on from the sheet onto a flap folded over it): only the cells around the key and
  // their neighbours may lie within 0.4 pitch of it.
  bool foreign = false;
  for (int dir = 0; dir < 8 && !foreign; ++dir) {
    const double a = dir * M_PI / 4;
    const int l = LabelledAt(x + 0.4 * set_.pitch_px * Vector2d(std::cos(a), std::sin(a)));
    if (l < 0) continue;
    const Eigen::Vector2i c = lattice_.cell[l];
    if (c.x() < key.first - 2 || c.x() > key.first + 1 || c.y() < key.second - 2 ||
        c.y() > key.second + 1)
      foreign = true;
  }
  // The crossing must lie beyond the squares its trace started among: a square of the start's
  // side a little further along the traced line means the trace stopped short, on a noise
  // minimum inside that row of squares (corner_fold through SGBM: (9,1) traced halfway
  // along (8,1)'s edge, 12 px short of its own crossing, beside the flap's shadow).
  for (size_t k = 0; k < all.size(); ++k) {
    const TraceHit& h = all[k];
    // `all` holds the rows' hits (traced along i), then the columns' (along j).
    const bool is_row = k < rows.size();
    const Vector2d d = h.d.normalized(), nd(-d.y(), d.x());
    for (int side : {-1, 1}) {
      // Off the traced line itself (a line pixel belongs to no square), on either side.
      const int l = LabelledAt(x + 0.35 * set_.pitch_px * d + side * 0.25 * set_.pitch_px * nd);
      if (l < 0) continue;
      const int index = is_row ? key.first : key.second;
      const int cell_index = is_row ? lattice_.cell[l].x() : lattice_.cell[l].y();
      if (h.from > 0 ? cell_index <= index - 1 : cell_index >= index) foreign = true;
    }
  }
  return foreign || (multi_part_ && AtOtherPart(key, x, false));
}

bool CornerDetector::PlaceTracedKey(const cv::Mat& f, const cv::Mat& cloth, double width,
                                    const TraceHitMaps& maps, const Key& key,
                                    std::map<Key, Vector2d>* known_io,
                                    std::vector<Corner>* kept_io) const {
  std::map<Key, Vector2d>& known = *known_io;
  std::vector<Corner>& kept = *kept_io;
  if (flap_keys_.count(key)) return false;  // a flap's crease is a rim, not a fold to trace
  std::vector<TraceHit> rows, cols;
  bool bridged = false;
  if (!TracedEvidence(f, cloth, width, maps, key, known, &rows, &cols, &bridged)) return false;
  Vector2d x;
  if (!TracedPosition(f, cloth, width, maps, key, known, rows, cols, bridged, &x)) return false;
  if (ForeignToTrace(key, x, rows, cols)) return false;
  bool clash = false;
  for (const auto& [k2, p2] : known)
    if ((p2 - x).norm() < 2.0) clash = true;
  if (clash) return false;
  known[key] = x;
  Corner nc;
  nc.i = key.first;
  nc.j = key.second;
  nc.px = x;
  nc.seed_px = x;
  nc.seed = CornerSeed::kTraced;
  nc.num_squares = 0;
  nc.line_fit = true;
  kept.push_back(nc);
  return true;
}
}  // namespace

std::vector<Corner> DetectCorners(const SquareSet& set, const SquareLattice& lattice,
                                  const GridSpec& grid, const cv::Mat& mask_in,
                                  const CornerOptions& options,
                                  std::vector<CornerNotPlaced>* not_placed) {
  options.Check();
  // The template fit's images need the squares only: made on another thread meanwhile (should
  // that fail, the fitter makes them itself on its first fit, and fails there as it would have).
  std::future<TemplateImages> template_images;
  if (options.template_fit.enabled || options.template_fit.refine_border)
    template_images = std::async(std::launch::async, [&set] {
      try {
        return PrepareTemplateImages(set);
      } catch (...) {
        return TemplateImages{};
      }
    });
  CornerDetector detector(set, lattice, grid, mask_in, options);
  detector.BuildRefiners();
  detector.CollectFlapKeys();
  detector.CollectPending();
  detector.SeedMinimax();
  detector.Extrapolate();
  detector.FitLineProfiles();
  detector.DropBorderCurvatureOutliers();
  std::vector<Corner> kept = detector.FilterCorners();
  if (options.trace_fold_lines) detector.TraceFoldLines(&kept);
  std::vector<CornerNotPlaced> without = detector.NotPlaced(kept);
  detector.ApplyTemplateFit(&kept, &without,
                            template_images.valid() ? template_images.get() : TemplateImages{});
  // Every corner on the cloth, to within 3 px: a printed intersection cannot lie off it. (The
  // bundled Cusick drape seen from above had one extrapolated onto the background beside a steep
  // wall, labelled (4, 11) and 16 px from it, 8 px off the cloth.) Not closer: a capture's mask
  // keeps only pixels with depth, and has holes along the outline where stereo matching found
  // none (bundled corner_fold through SGBM: within 1 px it lost (15, 4), 0.26 px from its truth,
  // in the right image, whose mask is the left's projected).
  if (!set.mask.empty()) {
    std::vector<Corner> on;
    on.reserve(kept.size());
    for (const Corner& c : kept) {
      if (OnCloth(set.mask, c.px, 3)) {
        on.push_back(c);
        continue;
      }
      CornerNotPlaced n;
      n.i = c.i;
      n.j = c.j;
      n.why = CornerDrop::kOffCloth;
      n.px = c.px;
      without.push_back(n);
    }
    if (on.size() < kept.size()) {
      kept = std::move(on);
      std::sort(without.begin(), without.end(),
                [](const CornerNotPlaced& a, const CornerNotPlaced& b) {
                  return std::tie(a.j, a.i) < std::tie(b.j, b.i);
                });
    }
  }
  if (not_placed) *not_placed = std::move(without);
  return kept;
}

// The grid template fit (grid_template.h): the intersections still without a corner placed by
// fitting the grid's picture (those beside a flap's free edge marked as the line fits mark
// theirs), then the line fits' border corners moved to their fits (TemplateFitOptions::
// refine_border). One fitter for both: the images it prepares and the scene's line width, blur and
// contrast are made once.
void CornerDetector::ApplyTemplateFit(std::vector<Corner>* kept,
                                      std::vector<CornerNotPlaced>* without,
                                      TemplateImages images) const {
  const TemplateFitOptions& o = options_.template_fit;
  if (!o.enabled && !o.refine_border) return;
  const GridTemplateFitter fitter(set_, lattice_, grid_, o, std::move(images));
  fitter.AddCorners(kept, without, [&](Corner* c) {
    c->beside_flap_edge = BesideFlapEdge({c->i, c->j}, c->px, set_.pitch_px);
  });
  fitter.RefineBorderCorners(kept);
}

std::vector<CornerNotPlaced> CornerDetector::NotPlaced(const std::vector<Corner>& kept) const {
  // Seeded intersections that no stage dropped were not refined; the others had no square.
  NotPlacedReasons why = why_;
  for (const auto& [key, p] : pending_)
    why.emplace(key, std::pair{CornerDrop::kNotRefined,
                               Vector2d::Constant(std::numeric_limits<double>::quiet_NaN())});
  return IntersectionsWithoutCorner(grid_, kept, why, CornerDrop::kNoSquare);
}

std::vector<CornerNotPlaced> IntersectionsWithoutCorner(const GridSpec& grid,
                                                        const std::vector<Corner>& corners,
                                                        const NotPlacedReasons& why,
                                                        CornerDrop fallback) {
  std::set<Key> placed;
  for (const Corner& c : corners) placed.insert({c.i, c.j});
  std::vector<CornerNotPlaced> out;
  for (int j = 0; j < grid.num_v; ++j)
    for (int i = 0; i < grid.num_u; ++i) {
      if (placed.count({i, j})) continue;
      CornerNotPlaced n;
      n.i = i;
      n.j = j;
      n.why = fallback;
      if (const auto it = why.find({i, j}); it != why.end()) {
        n.why = it->second.first;
        n.px = it->second.second;
      }
      out.push_back(n);
    }
  return out;
}

namespace {
// Each reason's identifier (ToCode) and phrase (ToString).
struct CornerDropName {
  CornerDrop why;
  const char* code;
  const char* text;
};
constexpr CornerDropName kCornerDropNames[] = {
    {CornerDrop::kNoSquare, "no_square", "no labelled square beside it"},
    {CornerDrop::kNotRefined, "not_refined", "no crossing found near its seed"},
    {CornerDrop::kRimWithoutStart, "rim_without_start",
     "at a silhouette with one side missing, no start for its lines"},
    {CornerDrop::kLinesNotFitted, "lines_not_fitted", "its two lines could not both be fitted"},
    {CornerDrop::kFitTooFar, "fit_too_far", "the line fit landed beyond the shift limit"},
    {CornerDrop::kOffCloth, "off_cloth", "its crossing lies off the cloth"},
    {CornerDrop::kNoStubPastEdge, "no_stub_past_edge",
     "beside a flap's edge, its line does not go on past the crossing"},
    {CornerDrop::kTracedFitRough, "traced_fit_rough",
     "its traced lines fit their samples too roughly"},
    {CornerDrop::kBorderCurvature, "border_curvature",
     "its border line bends unlike the line inside"},
    {CornerDrop::kSquaresMissing, "squares_missing", "too few squares around it"},
    {CornerDrop::kFlapSquaresMissing, "flap_squares_missing",
     "on a flap with squares missing, not fitted on its crease"},
    {CornerDrop::kOtherPartEdge, "other_part_edge", "at the edge of another part of the grid"},
    {CornerDrop::kDuplicate, "duplicate", "on the same crossing as another label"},
    {CornerDrop::kAtOcclusionEdge, "at_occlusion_edge", "at an occlusion edge of the depth map"},
    {CornerDrop::kOffSheetSurface, "off_sheet_surface",
     "beside a flap's edge, off the sheet's surface in depth"},
    {CornerDrop::kNeighbourTooFar, "neighbour_too_far",
     "further from a neighbour in 3D than the line between them can stretch"},
    {CornerDrop::kOverridden, "overridden", "rejected or relabelled away by the overrides file"},
};
const CornerDropName* FindCornerDropName(CornerDrop why) {
  for (const auto& n : kCornerDropNames)
    if (n.why == why) return &n;
  return nullptr;
}
}  // namespace

const char* ToString(CornerDrop why) {
  const CornerDropName* n = FindCornerDropName(why);
  return n ? n->text : "unknown";
}

const char* ToCode(CornerDrop why) {
  const CornerDropName* n = FindCornerDropName(why);
  return n ? n->code : "unknown";
}

std::string GridDetection::NotPlacedCsv() const {
  std::ostringstream s;
  s << "i,j,px,py,reason,description\n";
  char px[64];
  for (const auto& n : not_placed) {
    if (n.px.allFinite())
      std::snprintf(px, sizeof px, "%.3f,%.3f", n.px.x(), n.px.y());
    else
      std::snprintf(px, sizeof px, "nan,nan");
    s << n.i << "," << n.j << "," << px << "," << ToCode(n.why) << ",\"" << ToString(n.why)
      << "\"\n";
  }
  return s.str();
}

std::string GridDetection::NotPlacedReport(int max_labels) const {
  if (not_placed.empty()) return "";
  std::map<CornerDrop, std::vector<const CornerNotPlaced*>> by_reason;
  for (const auto& n : not_placed) by_reason[n.why].push_back(&n);
  std::ostringstream s;
  s << "not placed: " << not_placed.size() << " of " << not_placed.size() + corners.size()
    << " intersections";
  const char* sep = " — ";
  for (const auto& [why, list] : by_reason) {
    s << sep << list.size() << " " << ToString(why);
    sep = "; ";
    for (int k = 0; k < static_cast<int>(list.size()) && k < max_labels; ++k)
      s << " (" << list[k]->i << "," << list[k]->j << ")";
    if (static_cast<int>(list.size()) > max_labels) s << " …";
  }
  return s.str();
}

std::string GridDetection::BriefReport() const {
  std::ostringstream s;
  s << corners.size() << " corners from " << lattice.num_labelled << " labelled squares; "
    << squares.BriefReport() << "; anchoring: " << lattice.anchoring;
  return s.str();
}

GridDetection DetectGrid(const cv::Mat& color_bgr, const cv::Mat& mask, const GridSpec& grid,
                         const GridDetectionOptions& options, const PointLookup& xyz_at) {
  options.Check();
  return DetectGridFromSquares(DetectSquares(color_bgr, mask, grid, options.squares), mask, grid,
                               options, xyz_at);
}

GridDetection DetectGridFromSquares(SquareSet squares, const cv::Mat& mask, const GridSpec& grid,
                                    const GridDetectionOptions& options,
                                    const PointLookup& xyz_at) {
  options.Check();
  GridDetection out;
  out.squares = std::move(squares);
  out.neighbourhoods = FindNeighbourhoods(out.squares, options.neighbourhoods);
  std::vector<Vector3d> square_xyz;
  if (xyz_at) {
    square_xyz.assign(out.squares.squares.size(),
                      Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
    for (size_t s = 0; s < square_xyz.size(); ++s) {
      Vector3d p;
      if (xyz_at(out.squares.squares[s].centroid_px, &p) && p.allFinite()) square_xyz[s] = p;
    }
  }
  out.lattice = LabelSquares(out.squares, out.neighbourhoods, grid, options.lattice,
                             xyz_at ? &square_xyz : nullptr);
  out.corners =
      DetectCorners(out.squares, out.lattice, grid, mask, options.corners, &out.not_placed);
  if (out.corners.empty()) throw FailureError("no grid corners found: " + out.BriefReport());

  return out;
}

cv::Mat DrawDetection(const cv::Mat& color_bgr, const GridDetection& det, int label_every) {
  cv::Mat out = DrawSquares(color_bgr, det.squares);
  const int shift = 4;
  const double scale = 1 << shift;
  int max_i = 0, max_j = 0;
  for (const auto& c : det.corners) {
    max_i = std::max(max_i, c.i);
    max_j = std::max(max_j, c.j);
  }
  for (const auto& c : det.corners) {
    const cv::Point p(static_cast<int>(std::lround(c.px.x() * scale)),
                      static_cast<int>(std::lround(c.px.y() * scale)));
    // Red: minimax start; cyan: placed by the template fit; orange: the others.
    const cv::Scalar colour = c.seed == CornerSeed::kMinimax    ? cv::Scalar(0, 0, 255)
                              : c.seed == CornerSeed::kTemplate ? cv::Scalar(255, 200, 0)
                                                                : cv::Scalar(0, 140, 255);
    cv::circle(out, p, 3 << shift, colour, 1, cv::LINE_AA, shift);
    cv::drawMarker(out, cv::Point(p.x >> shift, p.y >> shift), colour, cv::MARKER_CROSS, 5, 1);
    const bool border = c.i == 0 || c.j == 0 || c.i == max_i || c.j == max_j;
    if (label_every > 0 && ((c.i % label_every == 0 && c.j % label_every == 0) || border)) {
      cv::putText(out, std::to_string(c.i) + "," + std::to_string(c.j),
                  cv::Point(static_cast<int>(c.px.x()) + 3, static_cast<int>(c.px.y()) - 3),
                  cv::FONT_HERSHEY_PLAIN, 0.6, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    }
  }
  return out;
}

// ---------------------------------------------------------------------------------------------

LabelOverrides ReadLabelOverrides(const std::filesystem::path& path) {
  std::ifstream in(path);
  DRAPELAB_CHECK_INPUT(in.good(), path.string() << ": cannot open the label override file");
  nlohmann::json json;
  try {
    in >> json;
  } catch (const std::exception& e) {
    throw InputError(path.string() + ": not valid JSON: " + e.what());
  }
  DRAPELAB_CHECK_INPUT(json.is_object(), path.string() << ": expected a JSON object");
  auto read_ij = [&](const nlohmann::json& v, const std::string& key) {
    DRAPELAB_CHECK_INPUT(
        v.is_array() && v.size() == 2 && v[0].is_number_integer() && v[1].is_number_integer(),
        path.string() << ": " << key << ": expected [i, j] integer pairs");
    return Eigen::Vector2i(v[0].get<int>(), v[1].get<int>());
  };
  LabelOverrides out;
  out.source = path.string();
  for (const auto& [key, value] : json.items()) {
    if (key == "reject") {
      DRAPELAB_CHECK_INPUT(value.is_array(), path.string()
                                                 << ": reject: expected a list of [i, j]");
      for (const auto& v : value) out.reject.push_back(read_ij(v, "reject"));
    } else if (key == "relabel") {
      DRAPELAB_CHECK_INPUT(value.is_array(), path.string() << ": relabel: expected a list");
      for (const auto& v : value) {
        DRAPELAB_CHECK_INPUT(v.is_object() && v.contains("from") && v.contains("to"),
                             path.string()
                                 << ": relabel: expected {\"from\": [i, j], \"to\": [i, j]}");
        out.relabel.emplace_back(read_ij(v["from"], "relabel.from"),
                                 read_ij(v["to"], "relabel.to"));
      }
    } else if (key == "shift") {
      out.shift = read_ij(value, "shift");
    } else if (key == "anchor") {
      DRAPELAB_CHECK_INPUT(
          value.is_object() && value.contains("px") && value.contains("ij") && value.size() == 2,
          path.string() << ": anchor: expected {\"px\": [x, y], \"ij\": [i, j]}");
      const auto& px = value["px"];
      DRAPELAB_CHECK_INPUT(px.is_array() && px.size() == 2 && px[0].is_number() &&
                               px[1].is_number() && std::isfinite(px[0].get<double>()) &&
                               std::isfinite(px[1].get<double>()),
                           path.string() << ": anchor.px: expected [x, y], pixels of the left "
                                            "image");
      LabelOverrides::Anchor a;
      a.px = Vector2d(px[0].get<double>(), px[1].get<double>());
      a.ij = read_ij(value["ij"], "anchor.ij");
      out.anchor = a;
    } else {
      throw InputError(path.string() + ": unknown key '" + key +
                       "' (expected reject, relabel, shift, anchor)");
    }
  }
  DRAPELAB_CHECK_INPUT(!out.anchor || out.shift == Eigen::Vector2i::Zero(),
                       path.string() << ": give an anchor or a shift, not both (the anchor names "
                                        "the labels themselves)");
  return out;
}

void LabelOverrides::Validate(const GridSpec& grid) const {
  auto check = [&](const Eigen::Vector2i& ij, const char* what) {
    DRAPELAB_CHECK_INPUT(ij.x() >= 0 && ij.y() >= 0 && ij.x() < grid.num_u && ij.y() < grid.num_v,
                         (source.empty() ? std::string("label overrides") : source)
                             << ": " << what << " [" << ij.x() << ", " << ij.y()
                             << "] is outside the " << grid.num_u << "×" << grid.num_v
                             << " grid (i 0.." << grid.num_u - 1 << ", j 0.." << grid.num_v - 1
                             << ")");
  };
  for (const auto& ij : reject) check(ij, "reject");
  if (anchor) check(anchor->ij, "anchor.ij");
  for (const auto& [from, to] : relabel) {
    check(from, "relabel.from");
    check(to, "relabel.to");
  }
}

int ApplyLabelOverrides(const LabelOverrides& overrides, const GridSpec& grid,
                        std::vector<Corner>* corners) {
  int changed = 0;
  std::vector<Corner> result;
  for (Corner c : *corners) {
    Eigen::Vector2i ij(c.i, c.j);
    const Eigen::Vector2i original = ij;
    ij += overrides.shift;
    for (const auto& [from, to] : overrides.relabel) {
      if (from == ij) {
        ij = to;
        break;
      }
    }
    bool rejected =
        std::find(overrides.reject.begin(), overrides.reject.end(), ij) != overrides.reject.end();
    if (ij.x() < 0 || ij.y() < 0 || ij.x() >= grid.num_u || ij.y() >= grid.num_v) rejected = true;
    if (rejected || ij != original) ++changed;
    if (rejected) continue;
    c.i = ij.x();
    c.j = ij.y();
    result.push_back(c);
  }
  // Labels made duplicate by the relabelling: drop all copies.
  std::map<Key, int> count;
  for (const auto& c : result) ++count[{c.i, c.j}];
  corners->clear();
  for (const auto& c : result) {
    if (count[{c.i, c.j}] > 1) {
      ++changed;
      continue;
    }
    corners->push_back(c);
  }
  std::sort(corners->begin(), corners->end(),
            [](const Corner& a, const Corner& b) { return a.j != b.j ? a.j < b.j : a.i < b.i; });
  return changed;
}

}  // namespace drapelab::measure
