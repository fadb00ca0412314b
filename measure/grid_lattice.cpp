// Stage 3 of the grid detection: (a,b) lattice cells for the squares, anchored to the grid.
#include <algorithm>
#include <climits>
#include <cmath>
#include <deque>
#include <limits>
#include <map>
#include <sstream>

#include <Eigen/Dense>

#include "core/error.h"
#include "measure/grid_detection.h"

namespace drapelab::measure {

void LatticeOptions::Check() const {
  DRAPELAB_CHECK_INPUT(step_tolerance > 0 && step_tolerance < 0.5,
                       "lattice.step_tolerance must be in (0, 0.5)");
  DRAPELAB_CHECK_INPUT(max_step_3d_fraction > 1, "lattice.max_step_3d_fraction must be > 1");
  DRAPELAB_CHECK_INPUT(min_component_squares >= 1, "lattice.min_component_squares must be ≥ 1");
}

bool SquareLattice::IsLabelled(int square) const {
  return square >= 0 && square < static_cast<int>(cell.size()) && cell[square].x() != INT_MIN;
}

LatticeCells::LatticeCells(const SquareLattice& lattice) : lattice_(lattice) {
  for (int s = 0; s < static_cast<int>(lattice.cell.size()); ++s)
    if (lattice.IsLabelled(s)) square_at_[{lattice.cell[s].x(), lattice.cell[s].y()}] = s;
}

int LatticeCells::SquareAt(int a, int b) const {
  const auto it = square_at_.find({a, b});
  return it == square_at_.end() ? -1 : it->second;
}

std::vector<int> LatticeCells::Around(int i, int j) const {
  return {SquareAt(i - 1, j - 1), SquareAt(i, j - 1), SquareAt(i - 1, j), SquareAt(i, j)};
}

int LatticeCells::MajorityPart(const std::vector<int>& squares) const {
  std::map<int, int> count;
  for (int s : squares)
    if (s >= 0) ++count[lattice_.part[s]];
  int best = -1, best_n = 0;
  for (const auto& [part, num] : count)
    if (num > best_n) {
      best = part;
      best_n = num;
    }
  return best;
}

LatticeCells::Sides LatticeCells::SidesOf(int i, int j) const {
  const std::vector<int> c = Around(i, j);
  return {c[0] >= 0 || c[2] >= 0, c[1] >= 0 || c[3] >= 0, c[0] >= 0 || c[1] >= 0,
          c[2] >= 0 || c[3] >= 0};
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
                           const LatticeOptions& options,
                           const std::vector<Vector3d>* square_xyz_m) {
  options.Check();
  const int n = static_cast<int>(set.squares.size());
  SquareLattice out;
  out.cell.assign(n, kNone);
  out.mirrored.assign(n, 0);
  out.axis_i_px.assign(n, Vector2d::Zero());
  out.axis_j_px.assign(n, Vector2d::Zero());
  const auto& sq = set.squares;
  if (n == 0)
    throw FailureError("no grid found: no grid squares detected (" + set.BriefReport() + ")");
  DRAPELAB_CHECK(square_xyz_m == nullptr || static_cast<int>(square_xyz_m->size()) == n,
                 "one 3D point per square");

  // A lattice step between 4-neighbours in the image must also be one pitch on the cloth: where
  // both squares have 3D, their centres may be at most max_step_3d_fraction × pitch apart (a
  // chord is never longer than the arc). Squares next to each other in the image but far apart
  // in depth are not neighbours on the cloth: a fold hides or foreshortens the rows between them.
  const double max_step_m = options.max_step_3d_fraction * std::max(grid.pitch_u_m, grid.pitch_v_m);
  auto step_ok_3d = [&](int a, int b) {
    if (!square_xyz_m) return true;
    const Vector3d& pa = (*square_xyz_m)[a];
    const Vector3d& pb = (*square_xyz_m)[b];
    if (!pa.allFinite() || !pb.allFinite()) return true;
    if ((pa - pb).norm() <= max_step_m) return true;
    ++out.num_cut_3d;
    return false;
  };
  // 4-adjacency without the steps that fail the 3D check (symmetric).
  std::vector<std::vector<int>> edge(n);
  int num_steps_3d = 0;  // 4-adjacencies with 3D at both ends (each counted twice)
  for (int s = 0; s < n; ++s)
    for (int m : nb.edge[s]) {
      if (square_xyz_m && (*square_xyz_m)[s].allFinite() && (*square_xyz_m)[m].allFinite())
        ++num_steps_3d;
      if (step_ok_3d(s, m)) edge[s].push_back(m);
    }
  out.num_cut_3d /= 2;
  num_steps_3d /= 2;
  // Why the lattice may have failed, for the failure messages below: most steps cut in 3D means
  // the pitch given is much smaller than the printed one, or the depth is wrong (a depth range
  // that misses the cloth matches the printed grid one or more periods off). Empty otherwise.
  // any: whenever a step was cut (else only where at least half of them were).
  auto steps_cut_report = [&](bool any = false) -> std::string {
    if (out.num_cut_3d == 0 || (!any && 2 * out.num_cut_3d < num_steps_3d)) return "";
    std::vector<double> steps_m;
    for (int a = 0; a < n; ++a)
      for (int b : nb.edge[a])
        if (a < b && (*square_xyz_m)[a].allFinite() && (*square_xyz_m)[b].allFinite())
          steps_m.push_back(((*square_xyz_m)[a] - (*square_xyz_m)[b]).norm());
    std::nth_element(steps_m.begin(), steps_m.begin() + steps_m.size() / 2, steps_m.end());
    std::ostringstream why;
    why << "; " << out.num_cut_3d << " of " << num_steps_3d
        << " neighbour steps were cut for being longer than " << options.max_step_3d_fraction
        << " × the pitch in 3D: the squares lie " << steps_m[steps_m.size() / 2] * 1e3
        << " mm apart (median), the grid's pitch is "
        << std::max(grid.pitch_u_m, grid.pitch_v_m) * 1e3
        << " mm (check --pitch-mm, the calibration, and the capture's depth: a --depth-range "
           "that misses the cloth gives depth far off)";
    return why.str();
  };

  // Seed of a component: a square with four 4-neighbours, one each to the right, left, top and
  // bottom (among the allowed squares), closest to `middle`. Returns −1 when there is none.
  auto find_seed = [&](const std::vector<char>& allowed, const Vector2d& middle, Vector2d* ei,
                       Vector2d* ej) {
    int seed = -1;
    double best = 1e300;
    for (int s = 0; s < n; ++s) {
      if (!allowed[s]) continue;
      int num = 0;
      for (int m : edge[s]) num += allowed[m] ? 1 : 0;
      if (num != 4) continue;
      // right = max x, left = min x, up = min y, down = max y; must be four distinct neighbours.
      int right = -1, left = -1, up = -1, down = -1;
      double mx = -1e300, nx = 1e300, my = -1e300, ny = 1e300;
      for (int m : edge[s]) {
        if (!allowed[m]) continue;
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
        *ei = 0.5 * (sq[right].centroid_px - sq[left].centroid_px);
        *ej = 0.5 * (sq[up].centroid_px - sq[down].centroid_px);
      }
    }
    return seed;
  };

  std::vector<double> xs, ys;
  for (const auto& s : sq) {
    xs.push_back(s.centroid_px.x());
    ys.push_back(s.centroid_px.y());
  }
  std::nth_element(xs.begin(), xs.begin() + n / 2, xs.end());
  std::nth_element(ys.begin(), ys.begin() + n / 2, ys.end());
  const Vector2d middle(xs[n / 2], ys[n / 2]);
  std::vector<char> allowed(n, 1);
  Vector2d seed_ei, seed_ej;
  const int seed = find_seed(allowed, middle, &seed_ei, &seed_ej);
  if (seed < 0) {
    std::ostringstream why;
    why << "no grid found: no square has four neighbouring squares (" << set.BriefReport() << ")"
        << steps_cut_report(true);
    throw FailureError(why.str());
  }

  // Breadth-first walk from a seed over the not yet visited squares; each square's axes start
  // from its parent's and adapt to the step taken. Returns the squares reached.
  std::vector<char> visited(n, 0);
  auto walk = [&](int start, const Vector2d& ei0, const Vector2d& ej0) {
    std::vector<int> reached;
    std::deque<int> queue;
    out.cell[start] = {0, 0};
    out.axis_i_px[start] = ei0;
    out.axis_j_px[start] = ej0;
    visited[start] = 1;
    queue.push_back(start);
    std::vector<char> in_walk(n, 0);
    in_walk[start] = 1;
    while (!queue.empty()) {
      const int s = queue.front();
      queue.pop_front();
      reached.push_back(s);
      // Re-estimate the axes from the already labelled neighbours.
      Vector2d ei = Vector2d::Zero(), ej = Vector2d::Zero();
      int ni = 0, nj = 0;
      for (int m : edge[s]) {
        if (!in_walk[m]) continue;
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
      for (int m : edge[s]) {
        if (visited[m] && !in_walk[m]) continue;  // another component's square
        const Vector2d v = sq[m].centroid_px - sq[s].centroid_px;
        const Eigen::Vector2i step =
            ClassifyStep(v, out.axis_i_px[s], out.axis_j_px[s], options.step_tolerance);
        if (step == Eigen::Vector2i(0, 0)) continue;
        const Eigen::Vector2i c = out.cell[s] + step;
        if (in_walk[m]) continue;
        visited[m] = 1;
        in_walk[m] = 1;
        out.cell[m] = c;
        out.axis_i_px[m] = out.axis_i_px[s];
        out.axis_j_px[m] = out.axis_j_px[s];
        if (step.x() != 0) out.axis_i_px[m] = v * step.x();
        if (step.y() != 0) out.axis_j_px[m] = v * step.y();
        queue.push_back(m);
      }
    }
    return reached;
  };

  // Consistency: each square's lattice edges must be unit steps; two squares may not share a
  // cell. Rejected squares get kNone; returns the squares kept.
  auto make_consistent = [&](const std::vector<int>& comp) {
    std::vector<char> member(n, 0);
    for (int s : comp) member[s] = 1;
    std::vector<int> kept, inconsistent;
    for (int s : comp) {
      int good = 0, bad = 0;
      for (int m : edge[s]) {
        if (!member[m]) continue;
        const Eigen::Vector2i d = out.cell[m] - out.cell[s];
        if (std::abs(d.x()) + std::abs(d.y()) == 1)
          ++good;
        else
          ++bad;
      }
      if (bad > good) inconsistent.push_back(s);
    }
    for (int s : inconsistent) {
      out.cell[s] = kNone;
      ++out.num_rejected_inconsistent;
    }
    std::map<std::pair<int, int>, std::vector<int>> by_cell;
    for (int s : comp)
      if (out.cell[s] != kNone) by_cell[{out.cell[s].x(), out.cell[s].y()}].push_back(s);
    for (auto& [c, list] : by_cell) {
      if (list.size() < 2) {
        kept.push_back(list[0]);
        continue;
      }
      for (int s : list) {
        out.cell[s] = kNone;
        ++out.num_rejected_duplicate;
      }
    }
    return kept;
  };

  std::vector<std::vector<int>> components;
  components.push_back(make_consistent(walk(seed, seed_ei, seed_ej)));
  // Further components: parts of the grid the walk cannot reach (cut off by a fold); each is
  // labelled on its own and kept only if it can be anchored on its own (below).
  for (;;) {
    std::vector<char> free(n, 0);
    int num_free = 0;
    for (int s = 0; s < n; ++s)
      if (!visited[s]) {
        free[s] = 1;
        ++num_free;
      }
    if (num_free < options.min_component_squares) break;
    Vector2d ei, ej;
    const int s0 = find_seed(free, middle, &ei, &ej);
    if (s0 < 0) break;
    std::vector<int> comp = walk(s0, ei, ej);
    if (static_cast<int>(comp.size()) < options.min_component_squares) {
      for (int s : comp) out.cell[s] = kNone;
      continue;
    }
    components.push_back(make_consistent(comp));
  }
  for (int s = 0; s < n; ++s)
    if (!visited[s]) ++out.num_unreached;

  // Which component each labelled square belongs to (−1: none).
  std::vector<int> component_of(n, -1);
  for (size_t k = 0; k < components.size(); ++k)
    for (int s : components[k]) component_of[s] = static_cast<int>(k);

  struct Extent {
    int lo[2] = {INT_MAX, INT_MAX}, hi[2] = {INT_MIN, INT_MIN};
    int count = 0;
  };
  auto extent_of = [&](const std::vector<int>& comp) {
    Extent e;
    for (int s : comp) {
      ++e.count;
      for (int axis = 0; axis < 2; ++axis) {
        e.lo[axis] = std::min(e.lo[axis], out.cell[s][axis]);
        e.hi[axis] = std::max(e.hi[axis], out.cell[s][axis]);
      }
    }
    return e;
  };
  const int cells[2] = {grid.num_u - 1, grid.num_v - 1};
  const Extent main_extent = extent_of(components[0]);
  if (main_extent.count == 0)
    throw FailureError("no grid found: no consistent lattice (" + set.BriefReport() + ")" +
                       steps_cut_report());
  const int span_u = main_extent.hi[0] - main_extent.lo[0] + 1,
            span_v = main_extent.hi[1] - main_extent.lo[1] + 1;
  std::ostringstream found;
  found << "detected a lattice of " << span_u << "×" << span_v << " squares (" << main_extent.count
        << " labelled; " << set.BriefReport() << "), the grid " << grid.num_u << "x" << grid.num_v
        << " has " << cells[0] << "×" << cells[1] << " squares";
  if (span_u > cells[0] || span_v > cells[1]) {
    throw FailureError("wrong grid size: " + found.str() +
                       " (check --grid; a corner folded over the front can also join its flap to "
                       "the sheet in one lattice, larger than the grid)" +
                       steps_cut_report());
  }

  // Border evidence for a side of component k: the cloth one step beyond its outer squares
  // carries no accepted square (margin, stripe, mask edge or image edge) and no basin of a square's
  // size and shape (a grid square rejected off the mask) for most squares of that side — and no
  // square of another labelled component lies up to 3 steps beyond (the far side of a fold is grid,
  // not border).
  auto is_border = [&](int k, const Extent& e, int axis, int sign, bool as_main) {
    const int extreme = sign < 0 ? e.lo[axis] : e.hi[axis];
    int yes = 0, total = 0, other = 0;
    for (int s : components[k]) {
      if (out.cell[s][axis] != extreme) continue;
      ++total;
      const Vector2d step = axis == 0 ? out.axis_i_px[s] : out.axis_j_px[s];
      for (double t = 1.0; t <= 3.0; t += 0.1) {
        const Vector2d r = sq[s].centroid_px + sign * t * step;
        const int rx = static_cast<int>(std::lround(r.x())),
                  ry = static_cast<int>(std::lround(r.y()));
        if (rx < 0 || ry < 0 || rx >= set.labels.cols || ry >= set.labels.rows) break;
        const int l = set.labels.at<int>(ry, rx) - 1;
        if (l >= 0 && component_of[l] >= 0 && component_of[l] != k) {
          ++other;
          break;
        }
      }
      const Vector2d p = sq[s].centroid_px + sign * 0.75 * step;
      const int x = static_cast<int>(std::lround(p.x())), y = static_cast<int>(std::lround(p.y()));
      if (x < 0 || y < 0 || x >= set.basins.cols || y >= set.basins.rows) {
        if (as_main) ++yes;
        continue;
      }
      // A part other than the main one is bounded by silhouettes — a crease it turns away at, the
      // edge of a flap folded over the front — and a silhouette is no printed border: for it
      // only the margin counts, cloth beyond the outer line (measured: a corner folded over the
      // front, its back showing the grid mirrored, was anchored on its crease and 28 of its
      // corners were labelled wrong, tests/measure/fold_over_test.cpp). The main part may also
      // end at the mask (a capture mask that stops short of the border line).
      if (!as_main && !set.mask.empty() && !set.mask.at<uint8_t>(y, x)) continue;
      const int basin = set.basins.at<int>(y, x);
      // Beyond the border line lies the margin: no square there, and no grid line one step on.
      bool line_beyond = false;
      // A continuing grid would put a square between 1.25 and 1.75 steps out: sample there.
      for (double t = 1.3; t <= 1.7; t += 0.05) {
        const Vector2d r = sq[s].centroid_px + sign * t * step;
        const int rx = static_cast<int>(std::lround(r.x())),
                  ry = static_cast<int>(std::lround(r.y()));
        if (rx < 0 || ry < 0 || rx >= set.basins.cols || ry >= set.basins.rows) break;
        if (set.labels.at<int>(ry, rx) > 0) line_beyond = true;  // an accepted square beyond
      }
      // A basin beyond that is not an accepted square but has the outer square's size and shape
      // is a grid square rejected for lying off the mask (a mask that stops short of the cloth:
      // stereo depth missing on part of it) or merged: the grid goes on, this is no border.
      // (Interiors compared: measured on the bundled rotated scene through the capture stage,
      // whose mask missed the left third of the cloth, see docs/measure.md.)
      bool square_beyond = false;
      if (set.labels.at<int>(y, x) == 0 && basin > 0 &&
          basin < static_cast<int>(set.basin_interiors.size())) {
        const Square& b = set.basin_interiors[basin];
        if (b.area_px > 0) {
          const double area = b.area_px / double(sq[s].area_px);
          const double w = b.bbox.width / double(sq[s].bbox.width);
          const double h = b.bbox.height / double(sq[s].bbox.height);
          square_beyond =
              area >= 0.5 && area <= 2.0 && w >= 0.6 && w <= 1.6 && h >= 0.6 && h <= 1.6;
        }
      }
      if (square_beyond) continue;
      if ((basin <= 0 || set.labels.at<int>(y, x) == 0) && !line_beyond) ++yes;
    }
    // A border is a whole side: its outer line holds at least half as many squares as the part
    // spans along it. A silhouette across the lattice (the diagonal crease of a folded corner)
    // leaves a staircase whose outermost step holds a square or two.
    const int along = e.hi[1 - axis] - e.lo[1 - axis] + 1;
    return total > 0 && 2 * total >= along && yes >= 0.6 * total && other <= 0.2 * total;
  };

  // Shift of component k along an axis; returns false (with `why`) when it cannot be anchored.
  // `prefer_low`: when both sides look like the border, take the low one (the main component,
  // as before); other components are then ambiguous and dropped.
  // `warning` (may be null): set where both sides look like the border and the low one is taken.
  auto anchor = [&](int k, const Extent& e, int axis, bool prefer_low, bool as_main, int* shift,
                    std::string* how, std::string* warning = nullptr) {
    const char* name = axis == 0 ? "i" : "j";
    const int lo = e.lo[axis], hi = e.hi[axis];
    if (hi - lo + 1 == cells[axis]) {
      *how += std::string(name) + ": the outermost detected lines are the grid border; ";
      *shift = -lo;
      return true;
    }
    const bool low = is_border(k, e, axis, -1, as_main), high = is_border(k, e, axis, +1, as_main);
    if (low && (prefer_low || !high)) {
      if (high) {
        // Both printed borders seen, fewer squares apart than the grid has: a --grid larger than
        // the print, or the cloth cut on both sides by the mask or the image edge (which looks
        // the same to the test above, so this is no failure).
        *how += std::string(name) + ": both sides look like the border, the low side taken; ";
        if (warning) {
          std::ostringstream w;
          w << (axis == 0 ? "the outer grid lines on the left and right of the image"
                          : "the outer grid lines at the bottom and top of the image")
            << " both look like the grid's border, but they are " << hi - lo + 1
            << " squares apart and the grid has " << cells[axis] << ": the labels count from the "
            << (axis == 0 ? "left" : "bottom")
            << " one (check --grid; where the mask or the image edge cuts the cloth on both "
               "sides it looks the same, and a label override file's \"shift\" corrects it)";
          *warning = w.str();
        }
      } else {
        *how += std::string(name) + ": border found on the low side; ";
      }
      *shift = -lo;
      return true;
    }
    if (high && !low) {
      *how += std::string(name) + ": border found on the high side; ";
      *shift = (cells[axis] - 1) - hi;
      return true;
    }
    *how += std::string(name) +
            (low ? ": both sides look like the border; " : ": neither side is the border; ");
    return false;
  };

  std::string how;
  int shift_main[2] = {0, 0};
  {
    // The main part: of the parts that can be anchored (the one the walk from the image's middle
    // reached first, then the others largest first), the one with the most border evidence. A
    // corner folded over the front can cover the middle.
    std::vector<size_t> order(components.size());
    for (size_t k = 0; k < order.size(); ++k) order[k] = k;
    std::stable_sort(order.begin() + 1, order.end(), [&](size_t a, size_t b) {
      return components[a].size() > components[b].size();
    });
    // Evidence per axis: 2 where the part spans the whole grid (its outer lines are the border),
    // 1 where a border was found on one side. A part with more evidence than the middle one is
    // the main part (a flap folded over the middle shows printed borders of its own — mirrored —
    // but not the whole grid along an axis where the sheet beside it does).
    std::string first_how;
    int failed_axis = -1, best_score = -1;
    size_t main = components.size();
    if (options.anchor) {
      // The labelled square nearest the anchor's pixel, and of its four corners the nearest.
      const Vector2d at = options.anchor->px;
      int best = -1;
      double best_d2 = std::numeric_limits<double>::infinity();
      for (size_t k = 0; k < components.size(); ++k)
        for (int s : components[k]) {
          const double d2 = (sq[s].centroid_px - at).squaredNorm();
          if (d2 < best_d2) {
            best_d2 = d2;
            best = s;
          }
        }
      if (best < 0)
        throw FailureError("the anchor: no labelled square to anchor (" + found.str() + ")");
      Eigen::Vector2i corner = out.cell[best];
      double corner_d = std::numeric_limits<double>::infinity();
      for (int di = 0; di <= 1; ++di)
        for (int dj = 0; dj <= 1; ++dj) {
          const Vector2d p = sq[best].centroid_px + (di - 0.5) * out.axis_i_px[best] +
                             (dj - 0.5) * out.axis_j_px[best];
          if ((p - at).norm() < corner_d) {
            corner_d = (p - at).norm();
            corner = out.cell[best] + Eigen::Vector2i(di, dj);
          }
        }
      const double step = 0.5 * (out.axis_i_px[best].norm() + out.axis_j_px[best].norm());
      if (corner_d > 0.35 * step) {
        std::ostringstream m;
        m << "the anchor at (" << at.x() << ", " << at.y() << ") px lies " << corner_d
          << " px from the nearest detected intersection, more than 0.35 of a cell (" << step
          << " px): give the pixel of an intersection of the grid (" << found.str() << ")";
        throw FailureError(m.str());
      }
      const size_t k = static_cast<size_t>(component_of[best]);
      const Extent e = extent_of(components[k]);
      for (int axis = 0; axis < 2; ++axis) {
        shift_main[axis] = options.anchor->ij[axis] - corner[axis];
        if (e.lo[axis] + shift_main[axis] < 0 || e.hi[axis] + shift_main[axis] > cells[axis] - 1) {
          std::ostringstream m;
          m << "the anchor (" << options.anchor->ij.x() << ", " << options.anchor->ij.y()
            << ") at (" << at.x() << ", " << at.y() << ") px puts the detected part's squares "
            << (axis == 0 ? "i" : "j") << " " << e.lo[axis] + shift_main[axis] << ".."
            << e.hi[axis] + shift_main[axis] << " outside the grid's 0.." << cells[axis] - 1 << " ("
            << found.str() << ")";
          throw FailureError(m.str());
        }
      }
      main = k;
      std::ostringstream h;
      h << "anchored by the override file: the intersection " << corner_d << " px from (" << at.x()
        << ", " << at.y() << ") px is (" << options.anchor->ij.x() << ", " << options.anchor->ij.y()
        << "); ";
      how = h.str();
    }
    for (size_t k : order) {
      if (options.anchor) break;
      if (k > 0 && static_cast<int>(components[k].size()) < options.min_component_squares) break;
      std::string h;
      const Extent e = extent_of(components[k]);
      if (e.hi[0] - e.lo[0] + 1 > cells[0] || e.hi[1] - e.lo[1] + 1 > cells[1]) continue;
      int axis = 0, score = 0, shift[2];
      std::string warnings[2];
      for (; axis < 2; ++axis) {
        if (!anchor(static_cast<int>(k), e, axis, true, true, &shift[axis], &h, &warnings[axis]))
          break;
        score += e.hi[axis] - e.lo[axis] + 1 == cells[axis] ? 2 : 1;
      }
      if (k == 0) {
        first_how = h;
        failed_axis = axis;
      }
      if (axis == 2 && score > best_score) {
        main = k;
        how = h;
        best_score = score;
        shift_main[0] = shift[0];
        shift_main[1] = shift[1];
        out.warnings.clear();
        for (const std::string& w : warnings)
          if (!w.empty()) out.warnings.push_back(w);
      }
    }
    if (main == components.size()) {
      throw FailureError(std::string("cannot anchor the grid labels along ") +
                         (failed_axis == 1 ? "j" : "i") + ": " + found.str() +
                         " and neither outer line of the detected part is the grid border "
                         "(give the label of one intersection in a label override file: "
                         "{\"anchor\": {\"px\": [x, y], \"ij\": [i, j]}}, the intersection "
                         "nearest the left image's pixel (x, y) is (i, j); --debug-dir "
                         "squares.png shows the squares found)" +
                         steps_cut_report());
    }
    if (main != 0) {
      if (!options.anchor)
        how = "the part at the image's middle (" + first_how +
              ") is not the main part; the part with the most border evidence: " + how;
      std::swap(components[0], components[main]);
      for (size_t k = 0; k < components.size(); ++k)
        for (int s : components[k]) component_of[s] = static_cast<int>(k);
    }
  }
  std::map<std::pair<int, int>, int> owner;  // final cell → component
  for (int s : components[0]) {
    out.cell[s] += Eigen::Vector2i(shift_main[0], shift_main[1]);
    owner[{out.cell[s].x(), out.cell[s].y()}] = 0;
  }
  // Mean image axes and centre of the main component, for the order check below.
  Vector2d main_axis[2] = {Vector2d::Zero(), Vector2d::Zero()}, main_centre = Vector2d::Zero();
  Vector2d main_cell_mean = Vector2d::Zero();
  for (int s : components[0]) {
    main_axis[0] += out.axis_i_px[s];
    main_axis[1] += out.axis_j_px[s];
    main_centre += sq[s].centroid_px;
    main_cell_mean += out.cell[s].cast<double>();
  }
  main_centre /= components[0].size();
  main_cell_mean /= components[0].size();

  // Orientation of a part's cell axes in the image: the majority sign of axis_i × axis_j.
  auto orientation = [&](const std::vector<int>& squares) {
    int sum = 0;
    for (int s : squares) {
      const Vector2d& a = out.axis_i_px[s];
      const Vector2d& b = out.axis_j_px[s];
      sum += a.x() * b.y() - a.y() * b.x() > 0 ? 1 : -1;
    }
    return sum >= 0 ? 1 : -1;
  };
  const int main_orientation = orientation(components[0]);

  // A corner folded over the front (LatticeOptions::label_folded_flaps). Its free edges — the
  // cloth's border lines around the corner — lie on the main part: beyond each, cloth that is
  // not this part's (the margin, 0.75 step out) and then the main part's squares (1–2.5 steps
  // out); the crease bounds it elsewhere. Seen from its back, the flap shows the grid
  // mirrored: cloth cell c[p0] = σ0·a + t0, c[p1] = σ1·b + t1 reversing the orientation, the two
  // free edges mapped onto the two borders of a grid corner. Kept when exactly one grid corner
  // fits with every cell inside the grid and not labelled already.
  auto label_flap = [&](int k, const Extent& e, std::map<std::pair<int, int>, int>* owner_map,
                        std::string* how_out) {
    const auto& comp = components[k];
    // Free edge on side (axis, sign).
    auto free_edge = [&](int axis, int sign) {
      const int extreme = sign < 0 ? e.lo[axis] : e.hi[axis];
      int total = 0, margin = 0, sheet = 0;
      for (int s : comp) {
        if (out.cell[s][axis] != extreme) continue;
        ++total;
        const Vector2d step = axis == 0 ? out.axis_i_px[s] : out.axis_j_px[s];
        const Vector2d p = sq[s].centroid_px + sign * 0.75 * step;
        const int x = static_cast<int>(std::lround(p.x())),
                  y = static_cast<int>(std::lround(p.y()));
        if (x < 0 || y < 0 || x >= set.basins.cols || y >= set.basins.rows) continue;
        if (!set.mask.empty() && !set.mask.at<uint8_t>(y, x)) continue;
        // The margin, or a square of the main part: where the margin is half a pitch wide the
        // sheet's square cut by the flap's edge and the margin beside it make one square-sized
        // basin (the flap's border line runs where the sheet's hidden grid line would), accepted
        // or not.
        const int at = set.labels.at<int>(y, x) - 1;
        if (at >= 0 && component_of[at] != 0) continue;
        ++margin;
        // The main part's squares beyond the margin, in a band a step wide (the flap's rows are
        // offset from the sheet's by the margin's width: a single ray can run along a line).
        const Vector2d across = axis == 0 ? out.axis_j_px[s] : out.axis_i_px[s];
        bool hit = false;
        for (double t = 1.0; t <= 2.5 && !hit; t += 0.1) {
          for (double o = -0.4; o <= 0.41 && !hit; o += 0.2) {
            const int l = set.SquareAt(sq[s].centroid_px + sign * t * step + o * across);
            hit = l >= 0 && component_of[l] == 0;
          }
        }
        if (hit) ++sheet;
      }
      const int along = e.hi[1 - axis] - e.lo[1 - axis] + 1;
      return total > 0 && 2 * total >= along && margin >= 0.6 * total && sheet >= 0.5 * total;
    };
    int edge_sign[2] = {0, 0};
    for (int axis = 0; axis < 2; ++axis) {
      const bool lo = free_edge(axis, -1), hi = free_edge(axis, +1);
      if (lo == hi) return false;  // a free edge on exactly one side of each axis
      edge_sign[axis] = lo ? -1 : 1;
    }
    // Seen from its back, the flap's cloth labels run the other way round in the image than the
    // main part's: det(M) = −(orientation of the main part's cell axes in the image) ×
    // (orientation of the flap's own walk axes), each the sign of axis_i × axis_j.
    const int mirror_det = -main_orientation * orientation(comp);
    const int max_cell[2] = {cells[0] - 1, cells[1] - 1};
    struct Map {
      int p0, sigma[2], t[2];
    };
    std::vector<Map> fits;
    for (int corner = 0; corner < 4; ++corner) {
      const int side_c[2] = {corner & 1 ? 1 : -1, corner & 2 ? 1 : -1};  // the corner's borders
      for (int p0 = 0; p0 < 2; ++p0) {
        const int p1 = 1 - p0;
        Map m;
        m.p0 = p0;
        m.sigma[0] = side_c[p0] * edge_sign[0];  // local a → cloth axis p0
        m.sigma[1] = side_c[p1] * edge_sign[1];  // local b → cloth axis p1
        const int det = p0 == 0 ? m.sigma[0] * m.sigma[1] : -m.sigma[0] * m.sigma[1];
        if (det != mirror_det) continue;
        const int a_ext = edge_sign[0] < 0 ? e.lo[0] : e.hi[0];
        const int b_ext = edge_sign[1] < 0 ? e.lo[1] : e.hi[1];
        m.t[0] = (side_c[p0] < 0 ? 0 : max_cell[p0]) - m.sigma[0] * a_ext;
        m.t[1] = (side_c[p1] < 0 ? 0 : max_cell[p1]) - m.sigma[1] * b_ext;
        bool fit = true;
        for (int s : comp) {
          Eigen::Vector2i c;
          c[p0] = m.sigma[0] * out.cell[s][0] + m.t[0];
          c[p1] = m.sigma[1] * out.cell[s][1] + m.t[1];
          if (c[0] < 0 || c[1] < 0 || c[0] > max_cell[0] || c[1] > max_cell[1] ||
              owner_map->count({c.x(), c.y()})) {
            fit = false;
            break;
          }
        }
        if (fit) fits.push_back(m);
      }
    }
    if (fits.size() != 1) return false;
    const Map& m = fits.front();
    for (int s : comp) {
      Eigen::Vector2i c;
      c[m.p0] = m.sigma[0] * out.cell[s][0] + m.t[0];
      c[1 - m.p0] = m.sigma[1] * out.cell[s][1] + m.t[1];
      const Vector2d along_a = out.axis_i_px[s], along_b = out.axis_j_px[s];
      Vector2d axis_new[2];
      axis_new[m.p0] = m.sigma[0] * along_a;
      axis_new[1 - m.p0] = m.sigma[1] * along_b;
      out.axis_i_px[s] = axis_new[0];
      out.axis_j_px[s] = axis_new[1];
      out.cell[s] = c;
      out.mirrored[s] = 1;
      (*owner_map)[{c.x(), c.y()}] = k;
    }
    out.num_mirrored += static_cast<int>(comp.size());
    *how_out += "a flap folded over the front (" + std::to_string(comp.size()) +
                " squares), seen from its back: labelled mirrored; ";
    return true;
  };

  // Other components: anchored on their own; kept when both axes anchor, the cells are free and
  // inside the grid, and the component lies on the same side of the main one in the image as in
  // the grid.
  for (size_t k = 1; k < components.size(); ++k) {
    auto& comp = components[k];
    const Extent e = extent_of(comp);
    std::string comp_how;
    int shift[2];
    std::string why;
    bool ok = e.count >= options.min_component_squares && e.hi[0] - e.lo[0] + 1 <= cells[0] &&
              e.hi[1] - e.lo[1] + 1 <= cells[1] &&
              anchor(static_cast<int>(k), e, 0, false, false, &shift[0], &comp_how) &&
              anchor(static_cast<int>(k), e, 1, false, false, &shift[1], &comp_how);
    if (ok) {
      Vector2d centre = Vector2d::Zero(), cell_mean = Vector2d::Zero();
      for (int s : comp) {
        const Eigen::Vector2i c = out.cell[s] + Eigen::Vector2i(shift[0], shift[1]);
        if (owner.count({c.x(), c.y()})) {
          ok = false;
          why = "its cells are taken";
        }
        centre += sq[s].centroid_px;
        cell_mean += c.cast<double>();
      }
      centre /= comp.size();
      cell_mean /= comp.size();
      for (int axis = 0; axis < 2 && ok; ++axis) {
        const double cell_diff = cell_mean[axis] - main_cell_mean[axis];
        if (std::abs(cell_diff) < 1) continue;
        const double image_diff = (centre - main_centre).dot(main_axis[axis]);
        if ((cell_diff > 0) != (image_diff > 0)) {
          ok = false;
          why = "it lies on the wrong side of the main part";
        }
      }
    } else {
      why = "it cannot be anchored";
    }
    if (!ok && options.label_folded_flaps && e.count >= options.min_component_squares &&
        label_flap(static_cast<int>(k), e, &owner, &how)) {
      ++out.num_components;
      continue;
    }
    if (!ok) {
      how += "another part (" + std::to_string(comp.size()) + " squares) dropped: " + why + " (" +
             comp_how + "); ";
      for (int s : comp) out.cell[s] = kNone;
      out.num_rejected_component += static_cast<int>(comp.size());
      continue;
    }
    for (int s : comp) {
      out.cell[s] += Eigen::Vector2i(shift[0], shift[1]);
      owner[{out.cell[s].x(), out.cell[s].y()}] = static_cast<int>(k);
    }
    ++out.num_components;
    how += "another part (" + std::to_string(comp.size()) + " squares): " + comp_how;
  }
  out.part.assign(n, -1);
  for (int s = 0; s < n; ++s)
    if (out.cell[s] != kNone) {
      ++out.num_labelled;
      out.part[s] = component_of[s];
    }
  out.anchoring = how;
  return out;
}

}  // namespace drapelab::measure
