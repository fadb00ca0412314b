// Stage 3 of the grid detection: (a,b) lattice cells for the squares, anchored to the grid.
#include <algorithm>
#include <climits>
#include <cmath>
#include <deque>
#include <map>
#include <sstream>

#include <Eigen/Dense>

#include "core/error.h"
#include "measure/grid_detection.h"

namespace drapelab::measure {

void LatticeOptions::Check() const {
  DRAPELAB_CHECK_INPUT(step_tolerance > 0 && step_tolerance < 0.5,
                       "lattice.step_tolerance must be in (0, 0.5)");
}

bool SquareLattice::IsLabelled(int square) const {
  return square >= 0 && square < static_cast<int>(cell.size()) && cell[square].x() != INT_MIN;
}

namespace {

const Eigen::Vector2i kNone(INT_MIN, INT_MIN);

// Lattice step (±1,0)/(0,±1) of the image vector v in the axes (ei, ej), or (0,0) when v is
// not close to one step.
Eigen::Vector2i ClassifyStep(const Vector2d& v, const Vector2d& ei, const Vector2d& ej,
                             double tol) {
  Matrix2d A;
  A.col(0) = ei;
  A.col(1) = ej;
  if (std::abs(A.determinant()) < 1e-9) return {0, 0};
  const Vector2d ab = A.inverse() * v;
  const double ra = std::round(ab.x()), rb = std::round(ab.y());
  if (std::abs(ra) + std::abs(rb) != 1) return {0, 0};
  if (std::abs(ab.x() - ra) > tol || std::abs(ab.y() - rb) > tol) return {0, 0};
  return {static_cast<int>(ra), static_cast<int>(rb)};
}

}  // namespace

SquareLattice LabelSquares(const SquareSet& set, const Neighbourhoods& nb, const GridSpec& grid,
                           const LatticeOptions& options) {
  options.Check();
  const int n = static_cast<int>(set.squares.size());
  SquareLattice out;
  out.cell.assign(n, kNone);
  out.axis_i_px.assign(n, Vector2d::Zero());
  out.axis_j_px.assign(n, Vector2d::Zero());
  const auto& sq = set.squares;
  if (n == 0)
    throw FailureError("no grid found: no grid squares detected (" + set.BriefReport() + ")");

  // Seed: a square with four 4-neighbours, one each to the right, left, top and bottom, closest
  // to the median centroid.
  std::vector<double> xs, ys;
  for (const auto& s : sq) {
    xs.push_back(s.centroid_px.x());
    ys.push_back(s.centroid_px.y());
  }
  std::nth_element(xs.begin(), xs.begin() + n / 2, xs.end());
  std::nth_element(ys.begin(), ys.begin() + n / 2, ys.end());
  const Vector2d middle(xs[n / 2], ys[n / 2]);
  int seed = -1;
  double best = 1e300;
  Vector2d seed_ei, seed_ej;
  for (int s = 0; s < n; ++s) {
    if (nb.edge[s].size() != 4) continue;
    // right = max x, left = min x, up = min y, down = max y; must be four distinct neighbours.
    int right = -1, left = -1, up = -1, down = -1;
    double mx = -1e300, nx = 1e300, my = -1e300, ny = 1e300;
    for (int m : nb.edge[s]) {
      const Vector2d v = sq[m].centroid_px - sq[s].centroid_px;
      if (v.x() > mx) {
        mx = v.x();
        right = m;
      }
      if (v.x() < nx) {
        nx = v.x();
        left = m;
      }
      if (v.y() > my) {
        my = v.y();
        down = m;
      }
      if (v.y() < ny) {
        ny = v.y();
        up = m;
      }
    }
    std::vector<int> dirs = {right, left, up, down};
    std::sort(dirs.begin(), dirs.end());
    if (std::unique(dirs.begin(), dirs.end()) != dirs.end()) continue;
    const double d = (sq[s].centroid_px - middle).squaredNorm();
    if (d < best) {
      best = d;
      seed = s;
      seed_ei = 0.5 * (sq[right].centroid_px - sq[left].centroid_px);
      seed_ej = 0.5 * (sq[up].centroid_px - sq[down].centroid_px);
    }
  }
  if (seed < 0) {
    throw FailureError("no grid found: no square has four neighbouring squares (" +
                       set.BriefReport() + ")");
  }

  // Breadth-first walk; each square's axes start from its parent's and adapt to the step taken.
  std::vector<std::vector<Eigen::Vector2i>> claims(n);
  std::vector<char> visited(n, 0);
  std::deque<int> queue;
  out.cell[seed] = {0, 0};
  out.axis_i_px[seed] = seed_ei;
  out.axis_j_px[seed] = seed_ej;
  visited[seed] = 1;
  queue.push_back(seed);
  while (!queue.empty()) {
    const int s = queue.front();
    queue.pop_front();
    // Re-estimate the axes from the already labelled neighbours.
    Vector2d ei = Vector2d::Zero(), ej = Vector2d::Zero();
    int ni = 0, nj = 0;
    for (int m : nb.edge[s]) {
      if (!visited[m]) continue;
      const Eigen::Vector2i d = out.cell[m] - out.cell[s];
      const Vector2d v = sq[m].centroid_px - sq[s].centroid_px;
      if (d.y() == 0 && std::abs(d.x()) == 1) {
        ei += v * d.x();
        ++ni;
      }
      if (d.x() == 0 && std::abs(d.y()) == 1) {
        ej += v * d.y();
        ++nj;
      }
    }
    if (ni > 0) out.axis_i_px[s] = ei / ni;
    if (nj > 0) out.axis_j_px[s] = ej / nj;
    for (int m : nb.edge[s]) {
      const Vector2d v = sq[m].centroid_px - sq[s].centroid_px;
      const Eigen::Vector2i step =
          ClassifyStep(v, out.axis_i_px[s], out.axis_j_px[s], options.step_tolerance);
      if (step == Eigen::Vector2i(0, 0)) continue;
      const Eigen::Vector2i c = out.cell[s] + step;
      if (visited[m]) {
        if (out.cell[m] != c) claims[m].push_back(c);
        continue;
      }
      visited[m] = 1;
      out.cell[m] = c;
      out.axis_i_px[m] = out.axis_i_px[s];
      out.axis_j_px[m] = out.axis_j_px[s];
      if (step.x() != 0) out.axis_i_px[m] = v * step.x();
      if (step.y() != 0) out.axis_j_px[m] = v * step.y();
      queue.push_back(m);
    }
  }

  // Consistency: each square's lattice edges must be unit steps; two squares may not share a cell.
  for (int s = 0; s < n; ++s) {
    if (!visited[s]) continue;
    int good = 0, bad = 0;
    for (int m : nb.edge[s]) {
      if (!visited[m]) continue;
      const Eigen::Vector2i d = out.cell[m] - out.cell[s];
      if (std::abs(d.x()) + std::abs(d.y()) == 1)
        ++good;
      else
        ++bad;
    }
    if (bad > good) {
      out.cell[s] = kNone;
      ++out.num_rejected_inconsistent;
    }
  }
  std::map<std::pair<int, int>, std::vector<int>> by_cell;
  for (int s = 0; s < n; ++s)
    if (out.cell[s] != kNone) by_cell[{out.cell[s].x(), out.cell[s].y()}].push_back(s);
  for (auto& [c, list] : by_cell) {
    if (list.size() < 2) continue;
    for (int s : list) {
      out.cell[s] = kNone;
      ++out.num_rejected_duplicate;
    }
  }
  for (int s = 0; s < n; ++s)
    if (!visited[s]) ++out.num_unreached;

  // Extent of the labelled cells.
  int a0 = INT_MAX, a1 = INT_MIN, b0 = INT_MAX, b1 = INT_MIN, count = 0;
  for (int s = 0; s < n; ++s) {
    if (out.cell[s] == kNone) continue;
    ++count;
    a0 = std::min(a0, out.cell[s].x());
    a1 = std::max(a1, out.cell[s].x());
    b0 = std::min(b0, out.cell[s].y());
    b1 = std::max(b1, out.cell[s].y());
  }
  if (count == 0)
    throw FailureError("no grid found: no consistent lattice (" + set.BriefReport() + ")");
  const int cells_u = grid.num_u - 1, cells_v = grid.num_v - 1;
  const int span_u = a1 - a0 + 1, span_v = b1 - b0 + 1;
  std::ostringstream found;
  found << "detected a lattice of " << span_u << "×" << span_v << " squares (" << count
        << " labelled; " << set.BriefReport() << "), the grid " << grid.num_u << "x" << grid.num_v
        << " has " << cells_u << "×" << cells_v << " squares";
  if (span_u > cells_u || span_v > cells_v) {
    throw FailureError("wrong grid size: " + found.str());
  }

  // Border evidence for a side: the cloth one step beyond the outer squares carries no accepted
  // square (margin, stripe, mask edge or image edge) for most squares of that side.
  auto is_border = [&](int axis, int sign) {
    const int extreme = axis == 0 ? (sign < 0 ? a0 : a1) : (sign < 0 ? b0 : b1);
    int yes = 0, total = 0;
    for (int s = 0; s < n; ++s) {
      if (out.cell[s] == kNone || out.cell[s][axis] != extreme) continue;
      ++total;
      const Vector2d step = axis == 0 ? out.axis_i_px[s] : out.axis_j_px[s];
      const Vector2d p = sq[s].centroid_px + sign * 0.75 * step;
      const int x = static_cast<int>(std::lround(p.x())), y = static_cast<int>(std::lround(p.y()));
      if (x < 0 || y < 0 || x >= set.basins.cols || y >= set.basins.rows) {
        ++yes;
        continue;
      }
      const int basin = set.basins.at<int>(y, x);
      // Beyond the border line lies the margin: no square there, and no grid line one step on.
      const Vector2d q = sq[s].centroid_px + sign * 1.5 * step;
      const int qx = static_cast<int>(std::lround(q.x())),
                qy = static_cast<int>(std::lround(q.y()));
      bool line_beyond = false;
      if (qx >= 0 && qy >= 0 && qx < set.basins.cols && qy < set.basins.rows) {
        // A continuing grid would put a line crossing at ±0.5 step around q... sample along
        // the step direction between 1.25 and 1.75 steps for a line response.
        for (double t = 1.3; t <= 1.7; t += 0.05) {
          const Vector2d r = sq[s].centroid_px + sign * t * step;
          const int rx = static_cast<int>(std::lround(r.x())),
                    ry = static_cast<int>(std::lround(r.y()));
          if (rx < 0 || ry < 0 || rx >= set.basins.cols || ry >= set.basins.rows) break;
          if (set.labels.at<int>(ry, rx) > 0) line_beyond = true;  // an accepted square beyond
        }
      }
      if ((basin <= 0 || set.labels.at<int>(y, x) == 0) && !line_beyond) ++yes;
    }
    return total > 0 && yes >= 0.6 * total;
  };

  auto anchor = [&](int axis, int lo, int hi, int cells, std::string* how) {
    const char* name = axis == 0 ? "i" : "j";
    if (hi - lo + 1 == cells) {
      *how += std::string(name) + ": the outermost detected lines are the grid border; ";
      return -lo;
    }
    const bool low = is_border(axis, -1), high = is_border(axis, +1);
    if (low) {
      *how += std::string(name) + ": border found on the low side; ";
      return -lo;
    }
    if (high) {
      *how += std::string(name) + ": border found on the high side; ";
      return (cells - 1) - hi;
    }
    throw FailureError(std::string("cannot anchor the grid labels along ") + name + ": " +
                       found.str() +
                       " and neither outer line of the detected part is the grid border "
                       "(use a label override file with \"shift\")");
  };
  std::string how;
  const int da = anchor(0, a0, a1, cells_u, &how);
  const int db = anchor(1, b0, b1, cells_v, &how);
  for (int s = 0; s < n; ++s) {
    if (out.cell[s] == kNone) continue;
    out.cell[s] += Eigen::Vector2i(da, db);
    ++out.num_labelled;
  }
  out.anchoring = how;
  return out;
}

}  // namespace drapelab::measure
