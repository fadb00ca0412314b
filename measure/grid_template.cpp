#include "measure/grid_template.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <set>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace drapelab::measure {

void TemplateFitOptions::Check() const {
  DRAPELAB_CHECK_INPUT(half_window_pitch > 0 && half_window_pitch <= 1,
                       "template_fit.half_window_pitch must be in (0, 1]");
  DRAPELAB_CHECK_INPUT(cell_margin_pitch >= 0, "template_fit.cell_margin_pitch must be ≥ 0");
  DRAPELAB_CHECK_INPUT(border_margin_pitch >= 0, "template_fit.border_margin_pitch must be ≥ 0");
  DRAPELAB_CHECK_INPUT(prior_scale_px > 0, "template_fit.prior_scale_px must be > 0");
  DRAPELAB_CHECK_INPUT(robust_scale > 0, "template_fit.robust_scale must be > 0");
  DRAPELAB_CHECK_INPUT(min_r2 <= 1, "template_fit.min_r2 must be ≤ 1");
  DRAPELAB_CHECK_INPUT(min_contrast_ratio >= 0, "template_fit.min_contrast_ratio must be ≥ 0");
  DRAPELAB_CHECK_INPUT(max_rounds >= 1, "template_fit.max_rounds must be ≥ 1");
  DRAPELAB_CHECK_INPUT(num_reference_corners >= 1,
                       "template_fit.num_reference_corners must be ≥ 1");
  DRAPELAB_CHECK_INPUT(refine_max_shift_px >= 0, "template_fit.refine_max_shift_px must be ≥ 0");
}

namespace {

using Key = std::pair<int, int>;
using Matrix3d = Eigen::Matrix3d;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// Bounds of the fitted line width (pitches) and blur (pixels).
constexpr double kMinWidth = 0.03, kMaxWidth = 0.3, kMinBlur = 0.3, kMaxBlur = 2.5;

// erf(x) to 1.5e-7 (Abramowitz & Stegun 1964, 7.1.26), and exp(−x²), which it computes on the way.
inline double Erf(double x, double* gauss) {
  *gauss = std::exp(static_cast<float>(-x * x));  // float: as accurate as the formula
  const double t = 1.0 / (1.0 + 0.3275911 * std::abs(x));
  const double y =
      1.0 - t *
                (0.254829592 +
                 t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429)))) *
                *gauss;
  return x >= 0 ? y : -y;
}

Vector2d Apply(const Matrix3d& H, const Vector2d& ab) {
  const Eigen::Vector3d q = H * Eigen::Vector3d(ab.x(), ab.y(), 1.0);
  return q.head<2>() / q.z();
}

// The fit of one window: pixels, their intensities and the cell of the square each is nearest,
// the neighbours' prior, and the model's parameters x = (E: 8 entries of the correction
// H = H0 (I + E), then the line width and blur when they are fitted).
struct Window {
  const GridSpec* grid = nullptr;
  int i = 0, j = 0;
  Matrix3d H0;
  std::vector<Vector2d> px;
  std::vector<double> intensity;
  std::vector<Eigen::Vector2i> cell;  // nearest square's cell minus (i, j): −1 or 0 per axis
  std::vector<Vector2d> prior_ab, prior_px;
  double prior_weight = 1;  // residual per pixel of a neighbour's misfit
  double half = 0.6, cell_margin = 0.12, border_margin = 0.05;
  bool free_shape = true;
  double width = 0.1, blur = 0.8;
  std::vector<char> use;  // per pixel: in the window for the current outer iteration

  Matrix3d H(const Eigen::VectorXd& x) const {
    Matrix3d E;
    E << x(0), x(1), x(2), x(3), x(4), x(5), x(6), x(7), 0.0;
    return H0 * (Matrix3d::Identity() + E);
  }
  // Cell coordinates (a, b) of each pixel under H.
  std::vector<Vector2d> CellCoordinates(const Matrix3d& Hm) const {
    const Matrix3d Hi = Hm.inverse();
    std::vector<Vector2d> ab(px.size());
    for (size_t k = 0; k < px.size(); ++k) {
      const Eigen::Vector3d q = Hi * Eigen::Vector3d(px[k].x(), px[k].y(), 1.0);
      ab[k] = q.head<2>() / q.z();
    }
    return ab;
  }
  // Marks the pixels of the window under H: within the half window (and the border's limit) and
  // within the margin of the cell of the square they are nearest.
  void Select(const Matrix3d& Hm) {
    const std::vector<Vector2d> ab = CellCoordinates(Hm);
    const double lo_a = i == 0 ? -border_margin : -half;
    const double hi_a = i == grid->num_u - 1 ? border_margin : half;
    const double lo_b = j == 0 ? -border_margin : -half;
    const double hi_b = j == grid->num_v - 1 ? border_margin : half;
    use.assign(px.size(), 0);
    for (size_t k = 0; k < px.size(); ++k) {
      const double a = ab[k].x(), b = ab[k].y();
      use[k] = a >= lo_a && a <= hi_a && b >= lo_b && b <= hi_b && a >= cell[k].x() - cell_margin &&
               a <= cell[k].x() + 1 + cell_margin && b >= cell[k].y() - cell_margin &&
               b <= cell[k].y() + 1 + cell_margin;
    }
  }
  int NumUsed() const { return static_cast<int>(std::count(use.begin(), use.end(), 1)); }

  // Residuals (intensity misfits of the used pixels, then the neighbours' prior) after the
  // photometric coefficients (c0, c_a, c_b, c1) are solved for by weighted least squares, and,
  // when J is given, their derivatives by x (variable projection in Kaufman's approximation, the
  // lines' image widths |∇a|, |∇b| held fixed: a Gauss–Newton approximation with the same
  // minimum).
  Eigen::VectorXd Residuals(const Eigen::VectorXd& x, const Eigen::VectorXd& weights,
                            Eigen::MatrixXd* J = nullptr, Eigen::Vector4d* coef = nullptr,
                            double* r2 = nullptr) const {
    const int m_params = static_cast<int>(x.size());
    const double w = free_shape ? x(8) : width, s = free_shape ? x(9) : blur;
    const double k = 1.0 / (s * std::sqrt(2.0));
    constexpr double kInvSqrtPi = 0.56418958354775628;
    const Matrix3d Hm = H(x);
    Matrix3d E;
    E << x(0), x(1), x(2), x(3), x(4), x(5), x(6), x(7), 0.0;
    const Matrix3d M = (Matrix3d::Identity() + E).inverse();
    const Matrix3d Hi = M * H0.inverse();
    const int n = static_cast<int>(weights.size());
    Eigen::MatrixXd A(n, 4);
    Eigen::VectorXd y(n);
    // Per used pixel: a, b, and the derivatives of L by a, b, w and s.
    Eigen::MatrixXd dL;
    std::vector<Eigen::Vector3d> u_of;
    if (J) {
      dL.resize(n, 4);
      u_of.resize(n);
    }
    for (size_t p = 0, r = 0; p < px.size(); ++p) {
      if (!use[p]) continue;
      const Eigen::Vector3d u = Hi * Eigen::Vector3d(px[p].x(), px[p].y(), 1.0);
      const double ab[2] = {u.x() / u.z(), u.y() / u.z()};
      // |∇a|, |∇b| over the pixel coordinates: pitches per pixel across each family of lines.
      const double ax = (Hi(0, 0) - ab[0] * Hi(2, 0)) / u.z(),
                   ay = (Hi(0, 1) - ab[0] * Hi(2, 1)) / u.z();
      const double bx = (Hi(1, 0) - ab[1] * Hi(2, 0)) / u.z(),
                   by = (Hi(1, 1) - ab[1] * Hi(2, 1)) / u.z();
      const double grad[2] = {std::sqrt(ax * ax + ay * ay), std::sqrt(bx * bx + by * by)};
      // The line picture L: the nearest line of each family (the others are ≥ 1 − w pitches
      // away and contribute nothing), the larger of the two.
      double L = 0;
      Eigen::Vector4d dLr = Eigen::Vector4d::Zero();
      for (int axis = 0; axis < 2; ++axis) {
        const double c = ab[axis];
        const int first = axis == 0 ? i : j, count = axis == 0 ? grid->num_u : grid->num_v;
        const int m = std::clamp(static_cast<int>(std::lround(c)), -first, count - 1 - first);
        if (m < -1 || m > 1) continue;
        const double g = std::max(grad[axis], 1e-9);
        const double d = std::abs(c - m) / g, hw = 0.5 * w / g;
        if ((d - hw) * k > 4) continue;  // the profile is below 1e-8 there
        double ep = 0, em = 0;           // exp(−k²(d ± hw)²), which the derivatives need too
        const double P = 0.5 * (Erf((d + hw) * k, &ep) - Erf((d - hw) * k, &em));
        if (P <= L) continue;
        L = P;
        if (!J) continue;
        dLr.setZero();
        dLr(axis) = k * kInvSqrtPi * (ep - em) * (c >= m ? 1.0 : -1.0) / g;
        dLr(2) = k * kInvSqrtPi * (ep + em) * 0.5 / g;
        dLr(3) = kInvSqrtPi * ((d + hw) * ep - (d - hw) * em) * (-k / s);
      }
      A.row(r) << 1.0, ab[0], ab[1], L;
      y(r) = intensity[p];
      if (J) {
        dL.row(r) = dLr.transpose();
        u_of[r] = u;
      }
      ++r;
    }
    // Weighted least squares by the normal equations (4 × 4).
    const Eigen::MatrixXd WA = weights.asDiagonal() * A;
    const Eigen::LDLT<Eigen::Matrix4d> AtWA(A.transpose() * WA);
    const Eigen::Vector4d c = AtWA.solve(WA.transpose() * y);
    if (coef) *coef = c;
    const Eigen::VectorXd photometric = A * c - y;
    if (r2) {
      const double mean = y.mean();
      *r2 = 1.0 - photometric.squaredNorm() / std::max((y.array() - mean).square().sum(), 1e-12);
    }
    const int n_prior = static_cast<int>(prior_ab.size());
    Eigen::VectorXd out(n + 2 * n_prior);
    out.head(n) = photometric;
    if (J) J->setZero(n + 2 * n_prior, m_params);
    for (int r = 0; J && r < n; ++r) {
      // (a, b) = (u0, u1) / u2 with u = (I + E)⁻¹ H0⁻¹ x: ∂u/∂E_rs = −M e_r u_s.
      const Eigen::Vector3d& u = u_of[r];
      const double a = A(r, 1), b = A(r, 2);
      const double fa = c(1) + c(3) * dL(r, 0), fb = c(2) + c(3) * dL(r, 1);
      for (int e = 0; e < 8; ++e) {
        const int row = e / 3, col = e % 3;
        const double da = -u(col) * (M(0, row) - a * M(2, row)) / u.z();
        const double db = -u(col) * (M(1, row) - b * M(2, row)) / u.z();
        (*J)(r, e) = fa * da + fb * db;
      }
      if (free_shape) {
        (*J)(r, 8) = c(3) * dL(r, 2);
        (*J)(r, 9) = c(3) * dL(r, 3);
      }
    }
    if (J) {
      // Variable projection (Kaufman's form): the coefficients follow x, which removes from the
      // derivatives what a change of (c0, c_a, c_b, c1) absorbs: J ← (I − A (AᵀWA)⁻¹ AᵀW) J.
      const Eigen::MatrixXd G = AtWA.solve(WA.transpose() * J->topRows(n));  // 4 × parameters
      J->topRows(n).noalias() -= A * G;
    }
    for (int q = 0; q < n_prior; ++q) {
      const Eigen::Vector3d sq(prior_ab[q].x(), prior_ab[q].y(), 1.0);
      const Eigen::Vector3d z = Hm * sq;
      const Vector2d P = z.head<2>() / z.z();
      out.segment<2>(n + 2 * q) = prior_weight * (P - prior_px[q]);
      if (!J) continue;
      // z = H0 (I + E) s: ∂z/∂E_rs = H0 e_r s_s.
      for (int e = 0; e < 8; ++e) {
        const int row = e / 3, col = e % 3;
        const Eigen::Vector3d dz = H0.col(row) * sq(col);
        J->block<2, 1>(n + 2 * q, e) = prior_weight * (dz.head<2>() - P * dz.z()) / z.z();
      }
    }
    return out;
  }
};

// Soft-L1 weights ρ'(r²/f²) = 1/√(1 + r²/f²) of the robust loss f²·2(√(1 + r²/f²) − 1).
Eigen::VectorXd RobustWeights(const Eigen::VectorXd& r, double f) {
  return (1.0 + (r.array() / f).square()).rsqrt().matrix();
}

// Levenberg–Marquardt on the robustly weighted residuals (weights refreshed each iteration),
// parameters clamped to their bounds.
void Minimise(const Window& w, double robust_scale, Eigen::VectorXd* x_io) {
  Eigen::VectorXd x = *x_io;
  const int m = static_cast<int>(x.size());
  auto clamp = [&](Eigen::VectorXd* v) {
    for (int k = 0; k < 8; ++k) (*v)(k) = std::clamp((*v)(k), -1.0, 1.0);
    if (m > 8) {
      (*v)(8) = std::clamp((*v)(8), kMinWidth, kMaxWidth);
      (*v)(9) = std::clamp((*v)(9), kMinBlur, kMaxBlur);
    }
  };
  const int n_photo = w.NumUsed();
  Eigen::VectorXd r = w.Residuals(x, Eigen::VectorXd::Ones(n_photo));
  double lambda = 1e-3;
  Eigen::MatrixXd J;
  for (int it = 0; it < 25; ++it) {
    const Eigen::VectorXd wt = RobustWeights(r, robust_scale);
    const Eigen::VectorXd sw = wt.cwiseSqrt();
    const Eigen::VectorXd photo_w = wt.head(n_photo);
    const Eigen::VectorXd rw = sw.cwiseProduct(w.Residuals(x, photo_w, &J));
    J.array().colwise() *= sw.array();
    const Eigen::MatrixXd JtJ = J.transpose() * J;
    const Eigen::VectorXd Jtr = J.transpose() * rw;
    const double cost = rw.squaredNorm();
    bool improved = false, converged = false;
    for (int tries = 0; tries < 8 && !improved; ++tries) {
      Eigen::MatrixXd Aug = JtJ;
      Aug.diagonal() += lambda * JtJ.diagonal().cwiseMax(1e-9);
      const Eigen::VectorXd step = -Aug.ldlt().solve(Jtr);
      // At the minimum no step gains what the convergence test below asks for: the model's
      // predicted decrease says so without evaluating the residuals.
      if (tries == 0 && -(2 * step.dot(Jtr) + step.dot(JtJ * step)) < 1e-6 * cost) {
        converged = improved = true;
        break;
      }
      Eigen::VectorXd x_new = x + step;
      clamp(&x_new);
      const Eigen::VectorXd r_new = w.Residuals(x_new, photo_w);
      const double cost_new = sw.cwiseProduct(r_new).squaredNorm();
      if (cost_new < cost) {
        // Steps below 1e-4 (pitches: ≈ 0.003 px at 25 px; widths in pitches, blur in pixels).
        converged = (x_new - x).cwiseAbs().maxCoeff() < 1e-4 || cost - cost_new < 1e-6 * cost;
        x = x_new;
        r = r_new;
        lambda = std::max(lambda / 3, 1e-9);
        improved = true;
      } else {
        lambda *= 4;
      }
    }
    if (!improved || converged) break;
  }
  *x_io = x;
}

}  // namespace

GridTemplateFitter::GridTemplateFitter(const SquareSet& set, const SquareLattice& lattice,
                                       const GridSpec& grid, const TemplateFitOptions& options,
                                       TemplateImages images)
    : set_(set), lattice_(lattice), cells_(lattice), grid_(grid), options_(options) {
  options_.Check();
  if (!images.nearest.empty()) {
    DRAPELAB_CHECK_INPUT(images.nearest.size() == set.labels.size() &&
                             images.intensity.size() == set.labels.size() &&
                             images.inside.size() == set.labels.size(),
                         "template images must be the size of the squares' label image");
    images_ = std::move(images);
  }
}

double GridTemplateFitter::PitchPx() const {
  return set_.pitch_px > 0 ? set_.pitch_px : 25.0;
}

// The nearest square of each pixel: a distance transform to the square interiors, each interior
// pixel its own label, mapped back to its square.
TemplateImages PrepareTemplateImages(const SquareSet& set) {
  TemplateImages out;
  if (set.labels.empty()) return out;
  set.channel.convertTo(out.intensity, CV_32F, -1.0, 255.0);
  cv::erode(set.mask, out.inside, cv::Mat::ones(3, 3, CV_8U));
  const cv::Mat not_interior = set.labels == 0;
  cv::Mat dist, pixel_label;
  cv::distanceTransform(not_interior, dist, pixel_label, cv::DIST_L2, 5, cv::DIST_LABEL_PIXEL);
  double max_label = 0;
  cv::minMaxLoc(pixel_label, nullptr, &max_label);
  std::vector<int> square_of(static_cast<size_t>(max_label) + 1, -1);
  for (int y = 0; y < set.labels.rows; ++y)
    for (int x = 0; x < set.labels.cols; ++x)
      if (const int l = set.labels.at<int>(y, x); l > 0)
        square_of[pixel_label.at<int>(y, x)] = l - 1;
  out.nearest.create(set.labels.size(), CV_32SC1);
  for (int y = 0; y < set.labels.rows; ++y)
    for (int x = 0; x < set.labels.cols; ++x)
      out.nearest.at<int>(y, x) = square_of[pixel_label.at<int>(y, x)];
  return out;
}

// The images, made on the first fit unless the constructor was given them.
void GridTemplateFitter::Prepare() const {
  if (images_.nearest.empty()) images_ = PrepareTemplateImages(set_);
}

bool GridTemplateFitter::PartOfCorner(int i, int j, int part) const {
  for (int s : cells_.Around(i, j))
    if (s >= 0 && lattice_.part[s] == part) return true;
  return false;
}

bool GridTemplateFitter::Fit(int i, int j, const std::vector<Corner>& corners,
                             double line_width_pitch, double blur_px, TemplateFit* fit) const {
  // A lattice without its parts (made by hand, not by LabelSquares) gives no own squares.
  if (lattice_.part.size() != lattice_.cell.size()) return false;
  Prepare();
  // Its own squares: of its four cells, those detected, of their majority part.
  std::vector<int> own = cells_.Around(i, j);
  const int part = cells_.MajorityPart(own);
  if (part < 0) return false;
  own.erase(std::remove_if(own.begin(), own.end(),
                           [&](int s) { return s < 0 || lattice_.part[s] != part; }),
            own.end());
  // Neighbours of its part within two pitches, and the homography they agree on.
  std::vector<cv::Point2f> src, dst;
  for (const Corner& c : corners) {
    const int di = c.i - i, dj = c.j - j;
    // Not the one-sided corners (they may lie on an occluder's outline), nor the rim junctions
    // (where the cloth turns away, off the plane the homography models: corner_fold's (12,2),
    // 0.3 px from its truth, moved the fit of (11,0) off).
    if ((di == 0 && dj == 0) || std::abs(di) > 2 || std::abs(dj) > 2 || c.one_sided || c.rim_traced)
      continue;
    if (!PartOfCorner(c.i, c.j, part)) continue;
    src.emplace_back(static_cast<float>(di), static_cast<float>(dj));
    dst.emplace_back(static_cast<float>(c.px.x()), static_cast<float>(c.px.y()));
  }
  if (src.size() < 4) return false;
  cv::Mat inliers;
  // At most 200 RANSAC samples (OpenCV's default is 2000): with half the neighbours off, 200 miss
  // an all-inlier sample with a probability of 3e-6, and where no consensus exists (corner_fold's
  // (12,1), 5 neighbours) the search no longer takes 12 ms.
  const cv::Mat Hcv = cv::findHomography(src, dst, cv::RANSAC, 1.0, inliers, 200);
  if (Hcv.empty() || cv::countNonZero(inliers) < 4) return false;
  Window w;
  w.grid = &grid_;
  w.i = i;
  w.j = j;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) w.H0(r, c) = Hcv.at<double>(r, c) / Hcv.at<double>(2, 2);
  for (size_t q = 0; q < src.size(); ++q)
    if (inliers.at<uchar>(static_cast<int>(q))) {
      w.prior_ab.emplace_back(src[q].x, src[q].y);
      w.prior_px.emplace_back(dst[q].x, dst[q].y);
    }
  w.prior_weight = options_.robust_scale / options_.prior_scale_px;
  w.half = options_.half_window_pitch;
  w.cell_margin = options_.cell_margin_pitch;
  w.border_margin = options_.border_margin_pitch;
  // The window's pixels: inside the mask and nearest one of its own squares.
  double x0 = 1e30, y0 = 1e30, x1 = -1e30, y1 = -1e30;
  for (double a : {-w.half, w.half})
    for (double b : {-w.half, w.half}) {
      const Vector2d p = Apply(w.H0, Vector2d(a, b));
      if (!p.allFinite()) return false;
      x0 = std::min(x0, p.x());
      x1 = std::max(x1, p.x());
      y0 = std::min(y0, p.y());
      y1 = std::max(y1, p.y());
    }
  const int ix0 = std::max(0, static_cast<int>(std::floor(x0)));
  const int iy0 = std::max(0, static_cast<int>(std::floor(y0)));
  const int ix1 = std::min(images_.intensity.cols - 1, static_cast<int>(std::ceil(x1)));
  const int iy1 = std::min(images_.intensity.rows - 1, static_cast<int>(std::ceil(y1)));
  // The window spans 1.2 pitches; one spanning more than 4 is a degenerate homography.
  const double pitch_px = PitchPx();
  if (ix1 < ix0 || iy1 < iy0 || ix1 - ix0 > 4 * pitch_px || iy1 - iy0 > 4 * pitch_px) return false;
  // A large print is sampled on a coarser raster: about 30 samples across a pitch suffice.
  const int stride = std::max(1, static_cast<int>(pitch_px / 30));
  const std::set<int> own_set(own.begin(), own.end());
  // Inside the squares, away from every line (0.2 pitch and more from the nearest under H0), the
  // picture is the background only: one pixel in four there.
  const Matrix3d H0i = w.H0.inverse();
  for (int y = iy0; y <= iy1; y += stride)
    for (int x = ix0; x <= ix1; x += stride) {
      if (!images_.inside.at<uchar>(y, x)) continue;
      const int s = images_.nearest.at<int>(y, x);
      if (!own_set.count(s)) continue;
      if (((x - ix0) / stride) % 2 || ((y - iy0) / stride) % 2) {
        const Vector2d ab = Apply(H0i, Vector2d(x, y));
        const double da = std::abs(ab.x() - std::round(ab.x())),
                     db = std::abs(ab.y() - std::round(ab.y()));
        if (std::min(da, db) > 0.2) continue;
      }
      w.px.emplace_back(x, y);
      w.intensity.push_back(images_.intensity.at<float>(y, x));
      w.cell.emplace_back(lattice_.cell[s].x() - i, lattice_.cell[s].y() - j);
    }
  w.free_shape = line_width_pitch <= 0 || blur_px <= 0;
  w.width = line_width_pitch;
  w.blur = blur_px;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(w.free_shape ? 10 : 8);
  if (w.free_shape) {
    x(8) = 0.1;
    x(9) = 0.8;
  }
  constexpr int kMinPixels = 30;
  // The window follows the fit: selected again after each minimisation, up to three times, until
  // it no longer changes.
  w.Select(w.H(x));
  for (int outer = 0; outer < 3; ++outer) {
    if (w.NumUsed() < kMinPixels) return false;
    Minimise(w, options_.robust_scale, &x);
    const std::vector<char> before = w.use;
    w.Select(w.H(x));
    if (w.use == before) break;
  }
  if (w.NumUsed() < kMinPixels) return false;
  Eigen::Vector4d coef;
  double r2 = 0;
  w.Residuals(x, Eigen::VectorXd::Ones(w.NumUsed()), nullptr, &coef, &r2);
  fit->px = Apply(w.H(x), Vector2d::Zero());
  fit->r2 = r2;
  fit->contrast = coef(3);
  fit->relative_contrast = 255.0 - coef(0) > 0 ? coef(3) / (255.0 - coef(0)) : kNaN;
  fit->line_width_pitch = w.free_shape ? x(8) : w.width;
  fit->blur_px = w.free_shape ? x(9) : w.blur;
  fit->num_pixels = w.NumUsed();
  return fit->px.allFinite() && std::isfinite(r2) && std::isfinite(coef(3));
}

std::optional<GridTemplateFitter::Look> GridTemplateFitter::LearnScene(
    const std::vector<Corner>& corners) const {
  // Learnt once per fitter (the first call's corners: those of the line fits).
  if (look_learnt_) return look_;
  look_learnt_ = true;
  // Fits of detected corners with four squares, evenly spread, with free width and blur.
  std::vector<const Corner*> full;
  for (const Corner& c : corners)
    if (c.num_squares == 4) full.push_back(&c);
  if (full.empty()) return look_;
  const int n_ref = std::min<int>(options_.num_reference_corners, static_cast<int>(full.size()));
  std::vector<TemplateFit> fits(n_ref);
  std::vector<char> ok(n_ref, 0);
  Prepare();  // before the threads
  cv::parallel_for_(cv::Range(0, n_ref), [&](const cv::Range& range) {
    for (int k = range.start; k < range.end; ++k) {
      const Corner& c = *full[(static_cast<size_t>(k) * full.size()) / n_ref];
      ok[k] = Fit(c.i, c.j, corners, 0, 0, &fits[k]) && fits[k].relative_contrast > 0;
    }
  });
  std::vector<double> widths, blurs, contrasts;
  for (int k = 0; k < n_ref; ++k)
    if (ok[k]) {
      widths.push_back(fits[k].line_width_pitch);
      blurs.push_back(fits[k].blur_px);
      contrasts.push_back(fits[k].relative_contrast);
    }
  if (widths.empty()) return look_;
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  look_ = Look{median(widths), median(blurs), median(contrasts)};
  return look_;
}

bool GridTemplateFitter::Accepted(const TemplateFit& f, double relative_contrast) const {
  // (Written so that a NaN fails.)
  return f.r2 >= options_.min_r2 &&
         f.relative_contrast >= options_.min_contrast_ratio * relative_contrast &&
         f.relative_contrast <= relative_contrast / options_.min_contrast_ratio;
}

bool GridTemplateFitter::Fittable(int i, int j) const {
  // Not fittable without conditions: no squares, or inside the grid all on one side of one of its
  // lines (beyond them the grid may go on under an occluding edge or a fold's roll, whose outline
  // the fit would take for the line: fold_over reach16cm's hidden (13,1), (13,3) 3.5 px off; on
  // rotated's fold the rim corners (14,18..20) were moved 0.12–0.36 → 0.40–0.48 px off). The
  // latter are placed as one-sided corners (TemplateFitOptions::one_sided).
  const LatticeCells::Sides h = cells_.SidesOf(i, j);
  if (!h.left && !h.right) return false;
  const bool border_i = i == 0 || i == grid_.num_u - 1;
  const bool border_j = j == 0 || j == grid_.num_v - 1;
  return !((h.left != h.right && !border_i) || (h.below != h.above && !border_j));
}

bool GridTemplateFitter::OneSided(int i, int j) const {
  const LatticeCells::Sides h = cells_.SidesOf(i, j);
  return (h.left || h.right) && !Fittable(i, j);
}

int GridTemplateFitter::RefineBorderCorners(std::vector<Corner>* corners) const {
  if (!options_.refine_border || corners->empty()) return 0;
  std::vector<size_t> border;
  for (size_t k = 0; k < corners->size(); ++k) {
    const Corner& c = (*corners)[k];
    if (!c.px_gradient.allFinite() && c.seed != CornerSeed::kTemplate && Fittable(c.i, c.j))
      border.push_back(k);
  }
  if (border.empty()) return 0;
  const std::optional<Look> look = LearnScene(*corners);
  if (!look) return 0;
  // The fits are independent (each reads the corners as detected): in parallel, each writing
  // its own slot, so the result does not depend on the number of threads.
  Prepare();  // before the threads
  std::vector<Vector2d> refined(border.size(), Vector2d::Constant(kNaN));
  const std::vector<Corner>& detected = *corners;
  cv::parallel_for_(cv::Range(0, static_cast<int>(border.size())), [&](const cv::Range& range) {
    for (int q = range.start; q < range.end; ++q) {
      const Corner& c = detected[border[q]];
      TemplateFit f;
      if (Fit(c.i, c.j, detected, look->width_pitch, look->blur_px, &f) &&
          Accepted(f, look->relative_contrast) &&
          (f.px - c.px).norm() <= options_.refine_max_shift_px)
        refined[q] = f.px;
    }
  });
  int moved = 0;
  for (size_t q = 0; q < border.size(); ++q)
    if (refined[q].allFinite()) {
      (*corners)[border[q]].px = refined[q];
      ++moved;
    }
  return moved;
}

int GridTemplateFitter::AddCorners(std::vector<Corner>* corners,
                                   std::vector<CornerNotPlaced>* not_placed,
                                   const std::function<void(Corner*)>& mark) const {
  if (!options_.enabled || corners->empty() || !not_placed) return 0;
  // Candidates: not placed, not one of the grid's four corners (both lines end there: one arm
  // each, the least determined fit), with a square of its own.
  std::vector<Key> candidates;
  for (const auto& n : *not_placed) {
    const bool corner_of_grid =
        (n.i == 0 || n.i == grid_.num_u - 1) && (n.j == 0 || n.j == grid_.num_v - 1);
    if (corner_of_grid || n.why == CornerDrop::kDuplicate) continue;
    if (!Fittable(n.i, n.j) && !(options_.one_sided && OneSided(n.i, n.j))) continue;
    candidates.push_back({n.i, n.j});
  }
  if (candidates.empty()) return 0;
  const std::optional<Look> look = LearnScene(*corners);
  if (!look) return 0;
  const double pitch_px = PitchPx();
  int added = 0;
  std::set<Key> placed_now;
  std::vector<Key> placed_last;  // a candidate is fitted again only beside a corner placed since
  for (int round = 0; round < options_.max_rounds; ++round) {
    // This round's fits, in parallel; then kept in the candidates' order.
    std::vector<Key> to_fit;
    for (const Key& key : candidates) {
      if (placed_now.count(key)) continue;
      if (round > 0 && std::none_of(placed_last.begin(), placed_last.end(), [&](const Key& p) {
            return std::abs(p.first - key.first) <= 2 && std::abs(p.second - key.second) <= 2;
          }))
        continue;
      to_fit.push_back(key);
    }
    std::vector<TemplateFit> fits(to_fit.size());
    std::vector<char> fitted(to_fit.size(), 0);
    const std::vector<Corner>& known = *corners;
    cv::parallel_for_(cv::Range(0, static_cast<int>(to_fit.size())), [&](const cv::Range& range) {
      for (int q = range.start; q < range.end; ++q)
        fitted[q] = Fit(to_fit[q].first, to_fit[q].second, known, look->width_pitch, look->blur_px,
                        &fits[q]);
    });
    std::vector<Corner> accepted;
    for (size_t q = 0; q < to_fit.size(); ++q) {
      const Key& key = to_fit[q];
      const TemplateFit& f = fits[q];
      if (!fitted[q] || !Accepted(f, look->relative_contrast)) continue;
      const int x = static_cast<int>(std::lround(f.px.x())),
                y = static_cast<int>(std::lround(f.px.y()));
      if (x < 0 || y < 0 || x >= images_.inside.cols || y >= images_.inside.rows ||
          !images_.inside.at<uchar>(y, x))
        continue;
      // Not on another corner's crossing (placed before, or in this round).
      auto near = [&](const Corner& c) { return (c.px - f.px).norm() < 0.3 * pitch_px; };
      if (std::any_of(corners->begin(), corners->end(), near) ||
          std::any_of(accepted.begin(), accepted.end(), near))
        continue;
      Corner c;
      c.i = key.first;
      c.j = key.second;
      c.px = f.px;
      c.seed_px = f.px;
      c.seed = CornerSeed::kTemplate;
      c.line_fit = true;
      for (int sq : cells_.Around(c.i, c.j)) c.num_squares += sq >= 0;
      c.one_sided = !Fittable(c.i, c.j);
      if (mark) mark(&c);
      accepted.push_back(c);
    }
    if (accepted.empty()) break;
    placed_last.clear();
    for (const Corner& c : accepted) {
      placed_last.push_back({c.i, c.j});
      corners->push_back(c);
      placed_now.insert({c.i, c.j});
      ++added;
    }
  }
  std::sort(corners->begin(), corners->end(), [](const Corner& a, const Corner& b) {
    return std::tie(a.j, a.i) < std::tie(b.j, b.i);
  });
  not_placed->erase(std::remove_if(not_placed->begin(), not_placed->end(),
                                   [&](const CornerNotPlaced& n) {
                                     return placed_now.count({n.i, n.j}) > 0;
                                   }),
                    not_placed->end());
  return added;
}

}  // namespace drapelab::measure
