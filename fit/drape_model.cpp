#include "fit/drape_model.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <sstream>
#include <unordered_map>

#include <Eigen/LU>
#include <Eigen/SVD>

#include "core/error.h"

namespace drapelab::fit {

std::string ToString(PinPlacement placement) {
  switch (placement) {
    case PinPlacement::kRigidPerPin:
      return "rigid";
    case PinPlacement::kMeasuredPerVertex:
      return "measured";
    case PinPlacement::kScene:
      return "scene";
  }
  return "unknown";
}

PinPlacement PinPlacementFromString(const std::string& name) {
  if (name == "rigid") return PinPlacement::kRigidPerPin;
  if (name == "measured") return PinPlacement::kMeasuredPerVertex;
  if (name == "scene") return PinPlacement::kScene;
  throw InputError("unknown pin placement '" + name + "' (expected rigid, measured or scene)");
}

bool DrapeModelOptions::IsValid(std::string* error) const {
  if (!(pin_scene_tolerance_m >= 0.0)) {
    if (error) *error = "pin_scene_tolerance_m must be >= 0";
    return false;
  }
  if (!(initial_state_outlier_edge_error_m > 0.0)) {
    if (error) *error = "initial_state_outlier_edge_error_m must be positive";
    return false;
  }
  for (size_t k = 0; k < homotopy_stiffness_N_m.size(); ++k)
    if (!(homotopy_stiffness_N_m[k] > 0.0 && std::isfinite(homotopy_stiffness_N_m[k]))) {
      if (error)
        *error = "homotopy_stiffness_N_m[" + std::to_string(k) + "] must be positive and finite";
      return false;
    }
  if (!(homotopy_huber_m > 0.0)) {
    if (error) *error = "homotopy_huber_m must be positive";
    return false;
  }
  return static_solver.IsValid(error);
}

namespace {

/// The measured mesh restricted to triangles whose three vertices are valid (so that
/// interpolating it only uses measured positions).
ClothMesh ValidTriangleMesh(const ClothMesh& measured) {
  ClothMesh out = measured;
  std::vector<int> keep;
  for (int t = 0; t < measured.num_triangles(); ++t) {
    bool ok = true;
    for (int k = 0; k < 3; ++k) ok = ok && measured.valid[measured.triangles(t, k)] != 0;
    if (ok) keep.push_back(t);
  }
  out.triangles.resize(static_cast<Eigen::Index>(keep.size()), 3);
  for (size_t r = 0; r < keep.size(); ++r) out.triangles.row(r) = measured.triangles.row(keep[r]);
  return out;
}

/// Valid measured vertices that are gross outliers (false corners): cloth hardly stretches, so a
/// measured edge between two valid vertices should keep its rest (uv) length; a vertex is flagged
/// when more than half of its (at least two) measured edges are off by more than `threshold_m`.
std::vector<bool> EdgeLengthOutliers(const ClothMesh& measured, double threshold_m) {
  const int n = measured.num_vertices();
  std::vector<int> num_edges(n, 0), num_bad(n, 0);
  std::vector<std::pair<int, int>> edges;
  for (int t = 0; t < measured.num_triangles(); ++t)
    for (int k = 0; k < 3; ++k) {
      const int a = measured.triangles(t, k), b = measured.triangles(t, (k + 1) % 3);
      edges.emplace_back(std::min(a, b), std::max(a, b));
    }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  for (const auto& [a, b] : edges) {
    if (!measured.valid[a] || !measured.valid[b]) continue;
    const double rest = (measured.uv.row(a) - measured.uv.row(b)).norm();
    const double length = (measured.xyz.row(a) - measured.xyz.row(b)).norm();
    const bool bad = std::abs(length - rest) > threshold_m;
    ++num_edges[a], ++num_edges[b];
    num_bad[a] += bad, num_bad[b] += bad;
  }
  std::vector<bool> out(n, false);
  for (int v = 0; v < n; ++v) out[v] = num_edges[v] >= 2 && 2 * num_bad[v] > num_edges[v];
  return out;
}

/// Positions at `points_uv_m` (P×2) extrapolated from scattered measured points (uv, xyz): the
/// weighted least-squares affine map uv → xyz of the `k` nearest points in uv (weights
/// 1/(d² + h²), h the distance to the nearest one, ridge-regularised). Rows whose nearest point is
/// farther than `max_distance_m` are NaN.
MatrixX3d AffineExtrapolation(const MatrixX2d& known_uv, const MatrixX3d& known_xyz,
                              const MatrixX2d& points_uv_m, int k, double max_distance_m) {
  MatrixX3d out(points_uv_m.rows(), 3);
  out.setConstant(std::numeric_limits<double>::quiet_NaN());
  const Eigen::Index num_known = known_uv.rows();
  if (num_known == 0) return out;
  std::vector<std::pair<double, int>> by_distance(num_known);
  for (Eigen::Index p = 0; p < points_uv_m.rows(); ++p) {
    for (Eigen::Index q = 0; q < num_known; ++q)
      by_distance[q] = {(known_uv.row(q) - points_uv_m.row(p)).squaredNorm(), static_cast<int>(q)};
    const int m = std::min<int>(k, static_cast<int>(num_known));
    std::partial_sort(by_distance.begin(), by_distance.begin() + m, by_distance.end());
    const double nearest2 = by_distance[0].first;
    if (std::sqrt(nearest2) > max_distance_m) continue;
    const double h2 = std::max(nearest2, 1e-12);
    Matrix3d ata = Matrix3d::Zero();
    Matrix3d atb = Matrix3d::Zero();
    Vector3d mean = Vector3d::Zero();
    double weight_sum = 0.0;
    for (int r = 0; r < m; ++r) {
      const int q = by_distance[r].second;
      const double w = 1.0 / (by_distance[r].first + h2);
      // Local coordinates relative to the point: the constant term is the value there.
      const Vector3d a(1.0, known_uv(q, 0) - points_uv_m(p, 0), known_uv(q, 1) - points_uv_m(p, 1));
      ata += w * a * a.transpose();
      atb += w * a * known_xyz.row(q);
      mean += w * known_xyz.row(q).transpose();
      weight_sum += w;
    }
    ata(1, 1) += 1e-9 * ata(0, 0);
    ata(2, 2) += 1e-9 * ata(0, 0);
    const Eigen::FullPivLU<Matrix3d> lu(ata);
    if (lu.rank() == 3)
      out.row(p) = lu.solve(atb).row(0);
    else
      out.row(p) = (mean / weight_sum).transpose();
  }
  return out;
}

/// Least-squares rigid transform (no scale) taking points a (rows) onto b: b ≈ R a + t
/// (Umeyama 1991 / Kabsch). Degenerate configurations (one point, collinear points) give a
/// transform that is exact on the points' span.
void RigidAlign(const MatrixX3d& a, const MatrixX3d& b, Matrix3d* rotation, Vector3d* translation) {
  const Vector3d ca = a.colwise().mean().transpose();
  const Vector3d cb = b.colwise().mean().transpose();
  Matrix3d cov = Matrix3d::Zero();
  for (Eigen::Index r = 0; r < a.rows(); ++r)
    cov += (b.row(r).transpose() - cb) * (a.row(r).transpose() - ca).transpose();
  Eigen::JacobiSVD<Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Matrix3d d = Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0) d(2, 2) = -1.0;
  *rotation = svd.matrixU() * d * svd.matrixV().transpose();
  if (a.rows() < 2) rotation->setIdentity();
  *translation = cb - *rotation * ca;
}

}  // namespace

namespace {

/// RMS spreads of the rows of `points` (N×D) about their centroid along their principal axes,
/// largest first: the singular values of the centred points / √N.
Eigen::VectorXd PrincipalSpreads(const Eigen::MatrixXd& points) {
  const Eigen::MatrixXd centred = points.rowwise() - points.colwise().mean();
  return Eigen::JacobiSVD<Eigen::MatrixXd>(centred).singularValues() /
         std::sqrt(static_cast<double>(points.rows()));
}

}  // namespace

void CheckMeasuredSpread(const ClothMesh& measured, const std::string& what) {
  std::vector<int> valid;
  for (int v = 0; v < measured.num_vertices(); ++v)
    if (measured.valid[v] && measured.xyz.row(v).allFinite()) valid.push_back(v);
  if (valid.empty()) return;
  const Eigen::Index n = static_cast<Eigen::Index>(valid.size());
  Eigen::MatrixXd xyz(n, 3), uv(n, 2);
  for (Eigen::Index k = 0; k < n; ++k) {
    xyz.row(k) = measured.xyz.row(valid[k]);
    uv.row(k) = measured.uv.row(valid[k]);
  }
  // Singular values of an N×D matrix: min(N, D) of them; the missing ones are 0.
  Eigen::VectorXd spread_xyz = Eigen::VectorXd::Zero(3), spread_uv = Eigen::VectorXd::Zero(2);
  const Eigen::VectorXd sx = PrincipalSpreads(xyz), su = PrincipalSpreads(uv);
  spread_xyz.head(sx.size()) = sx;
  spread_uv.head(su.size()) = su;
  const double kMinSpread_m = 1e-6, kMinFractionOfRest = 1e-3;
  const Eigen::RowVector3d centroid = xyz.colwise().mean();
  std::ostringstream s;
  s.precision(3);
  DRAPELAB_CHECK_INPUT(n >= 3, what << ": only " << n
                                    << " valid measured vertices: not a measured surface (a fit "
                                       "needs at least 3, not on one line)");
  const double point_tolerance_m = std::max(kMinSpread_m, kMinFractionOfRest * spread_uv[0]);
  if (!(spread_xyz[0] > point_tolerance_m)) {
    s << what << ": the " << n
      << " valid measured vertices all lie at one point: their RMS distance "
      << "from (" << centroid.x() << ", " << centroid.y() << ", " << centroid.z() << ") m is "
      << spread_xyz[0] * 1e3 << " mm (at most " << point_tolerance_m * 1e3
      << " mm), while their rest (u,v) lie " << spread_uv[0] * 1e3
      << " mm RMS from their centroid: not a measured surface (every xyz zero or the same?)";
    throw InputError(s.str());
  }
  const double line_tolerance_m = std::max(kMinSpread_m, kMinFractionOfRest * spread_uv[1]);
  if (!(spread_xyz[1] > line_tolerance_m)) {
    s << what << ": the " << n << " valid measured vertices all lie on one line: their RMS "
      << "distance from it is " << spread_xyz[1] * 1e3 << " mm (at most " << line_tolerance_m * 1e3
      << " mm), while their rest (u,v) spread across it over " << spread_uv[1] * 1e3
      << " mm: not a measured surface (a cloth cannot be folded onto a "
         "line; are two xyz columns constant?)";
    throw InputError(s.str());
  }
}

struct DrapeModel::Impl {
  std::string name;
  DrapeModelOptions options;
  sim::DrapeProblem problem;
  Vector3d scene_gravity = Vector3d::Zero();
  Vector3d solver_gravity = Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  std::optional<sim::DrapeSolver> solver;
  MatrixX3d initial_xyz;
  std::vector<bool> covered;  ///< simulation vertices where the measurement covers the cloth
  MatrixX3d last_good_xyz;
  std::vector<int> measured_vertices;
  MatrixX3d measured_xyz;
  std::vector<SurfaceSample> samples;
  std::vector<Matrix3d> weights;
  Eigen::VectorXd lumped_mass_kg;
  std::vector<std::string> warnings;
  Material last_material;
  int num_solves = 0;
  int num_initial_outliers = 0;
  bool pins_at_scene = false;
  int num_branch_jumps = 0;
  int num_branch_switches = 0;
  bool solver_at_last_good = false;  ///< the solver's state and factorization are last_good_xyz's
  bool on_jumped_branch = false;  ///< a jump was kept: compare with the initial state every solve
  bool solver_at_last_good_ever = false;  ///< a Solve happened (last_good_xyz is an equilibrium)
};

DrapeModel::DrapeModel(const FitExperiment& experiment, const DrapeModelOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.name = experiment.name;
  m.options = options;
  std::string error;
  DRAPELAB_CHECK_INPUT(options.IsValid(&error), experiment.name << ": " << error);
  const sim::Scene& scene = experiment.scene;
  const ClothMesh& measured = experiment.measured;
  measured.Validate(experiment.name + ": measured mesh");
  const double spacing = scene.cloth.spacing_m;

  // Range pins through sim (one group per pin entry), ij pins resolved here on the finer mesh.
  sim::Scene range_scene = scene;
  range_scene.pins.clear();
  std::vector<sim::PinSpec> ij_pins;
  for (const sim::PinSpec& pin : scene.pins)
    (pin.ij.empty() ? range_scene.pins : ij_pins).push_back(pin);
  m.problem = sim::BuildDrapeProblem(range_scene);
  m.scene_gravity = scene.gravity_m_s2;
  const ClothMesh& sim_mesh = m.problem.mesh;
  const int num_vertices = sim_mesh.num_vertices();

  // Measured surface sampled at every simulation vertex (measured triangles whose vertices are
  // valid and not gross outliers only).
  ClothMesh measured_clean = measured;
  const std::vector<bool> outliers =
      EdgeLengthOutliers(measured, options.initial_state_outlier_edge_error_m);
  int num_initial_outliers = 0;
  for (int v = 0; v < measured.num_vertices(); ++v)
    if (measured.valid[v] && outliers[v]) measured_clean.valid[v] = 0, ++num_initial_outliers;
  const ClothMesh measured_valid = ValidTriangleMesh(measured_clean);
  const SurfaceSampler at_sim_vertices(measured_valid, sim_mesh.uv, 0.25 * spacing);
  const MatrixX3d measured_at_sim = at_sim_vertices.Evaluate(measured.xyz);

  std::map<int, Vector3d> pins;  // vertex → held position
  int num_pins_unmeasured = 0;
  PinPlacement placement = options.pin_placement;
  if (placement == PinPlacement::kRigidPerPin && options.pin_scene_tolerance_m > 0.0 &&
      !range_scene.pins.empty()) {
    // Is the scene already in the measurement's frame? (median over the measured pinned vertices)
    std::vector<double> distance_m;
    for (size_t r = 0; r < m.problem.pinned_vertices.size(); ++r) {
      const int v = m.problem.pinned_vertices[r];
      if (at_sim_vertices.IsInside(v))
        distance_m.push_back((measured_at_sim.row(v) - m.problem.pinned_xyz_m.row(r)).norm());
    }
    if (!distance_m.empty()) {
      std::nth_element(distance_m.begin(), distance_m.begin() + distance_m.size() / 2,
                       distance_m.end());
      if (distance_m[distance_m.size() / 2] <= options.pin_scene_tolerance_m) {
        placement = PinPlacement::kScene;
        m.pins_at_scene = true;
        std::ostringstream s;
        s << experiment.name << ": the measured pins agree with the scene's (median "
          << 1e3 * distance_m[distance_m.size() / 2]
          << " mm <= " << 1e3 * options.pin_scene_tolerance_m
          << " mm), so the pins are held where the scene puts them";
        m.warnings.push_back(s.str());
      }
    }
  }
  for (size_t g = 0; g < range_scene.pins.size(); ++g) {
    sim::Scene one = range_scene;
    one.pins = {range_scene.pins[g]};
    const sim::DrapeProblem group = sim::BuildDrapeProblem(one);
    const int n = static_cast<int>(group.pinned_vertices.size());
    std::vector<int> located;
    for (int r = 0; r < n; ++r)
      if (at_sim_vertices.IsInside(group.pinned_vertices[r])) located.push_back(r);
    if (placement == PinPlacement::kScene || located.empty()) {
      if (placement != PinPlacement::kScene) num_pins_unmeasured += n;
      for (int r = 0; r < n; ++r)
        pins[group.pinned_vertices[r]] = group.pinned_xyz_m.row(r).transpose();
      continue;
    }
    if (placement == PinPlacement::kRigidPerPin) {
      MatrixX3d a(located.size(), 3), b(located.size(), 3);
      for (size_t k = 0; k < located.size(); ++k) {
        a.row(k) = group.pinned_xyz_m.row(located[k]);
        b.row(k) = measured_at_sim.row(group.pinned_vertices[located[k]]);
      }
      Matrix3d rotation;
      Vector3d translation;
      RigidAlign(a, b, &rotation, &translation);
      // Trim false corners among the pin measurements: refit without the points farther than
      // the threshold from the aligned pin shape (a few rounds).
      for (int round = 0; round < 3 && a.rows() > 1; ++round) {
        std::vector<int> keep;
        for (Eigen::Index k = 0; k < a.rows(); ++k)
          if ((rotation * a.row(k).transpose() + translation - b.row(k).transpose()).norm() <=
              options.pin_outlier_threshold_m)
            keep.push_back(static_cast<int>(k));
        if (keep.size() == static_cast<size_t>(a.rows()) || keep.empty()) break;
        MatrixX3d a2(keep.size(), 3), b2(keep.size(), 3);
        for (size_t k = 0; k < keep.size(); ++k)
          a2.row(k) = a.row(keep[k]), b2.row(k) = b.row(keep[k]);
        a = a2;
        b = b2;
        RigidAlign(a, b, &rotation, &translation);
      }
      for (int r = 0; r < n; ++r)
        pins[group.pinned_vertices[r]] =
            rotation * group.pinned_xyz_m.row(r).transpose() + translation;
    } else {
      for (int r = 0; r < n; ++r) {
        const int v = group.pinned_vertices[r];
        if (at_sim_vertices.IsInside(v)) {
          pins[v] = measured_at_sim.row(v).transpose();
        } else {
          pins[v] = group.pinned_xyz_m.row(r).transpose();
          ++num_pins_unmeasured;
        }
      }
    }
  }
  if (num_pins_unmeasured > 0) {
    std::ostringstream s;
    s << experiment.name << ": " << num_pins_unmeasured
      << " pinned vertices are not covered by the measurement and are held where the scene puts "
         "them";
    m.warnings.push_back(s.str());
  }
  if (!ij_pins.empty()) {
    std::unordered_map<long long, int> by_ij;
    for (int v = 0; v < measured.num_vertices(); ++v)
      if (measured.ij(v, 0) >= 0) by_ij[measured.ij(v, 0) * 1000003LL + measured.ij(v, 1)] = v;
    for (const sim::PinSpec& pin : ij_pins) {
      for (const auto& ij : pin.ij) {
        auto it = by_ij.find(ij[0] * 1000003LL + ij[1]);
        DRAPELAB_CHECK_INPUT(it != by_ij.end(), experiment.name
                                                    << ": pins.ij [" << ij[0] << ", " << ij[1]
                                                    << "] is not a vertex of the measured mesh");
        const int mv = it->second;
        DRAPELAB_CHECK_INPUT(measured.valid[mv] != 0, experiment.name
                                                          << ": pins.ij [" << ij[0] << ", " << ij[1]
                                                          << "] was not measured (valid = 0)");
        int best = -1;
        double best_dist = std::numeric_limits<double>::infinity();
        for (int v = 0; v < num_vertices; ++v) {
          const double d = (sim_mesh.uv.row(v) - measured.uv.row(mv)).norm();
          if (d < best_dist) best_dist = d, best = v;
        }
        DRAPELAB_CHECK_INPUT(best_dist <= 0.25 * spacing,
                             experiment.name
                                 << ": pins.ij [" << ij[0] << ", " << ij[1] << "] at uv ("
                                 << measured.uv(mv, 0) << ", " << measured.uv(mv, 1)
                                 << ") m has no simulation vertex within a quarter spacing;"
                                    " choose cloth.spacing_m dividing the grid pitch");
        pins[best] = measured.xyz.row(mv).transpose();
      }
    }
  }
  m.problem.pinned_vertices.clear();
  m.problem.pinned_xyz_m.resize(static_cast<Eigen::Index>(pins.size()), 3);
  int row = 0;
  for (const auto& [v, x] : pins) {
    m.problem.pinned_vertices.push_back(v);
    m.problem.pinned_xyz_m.row(row++) = x.transpose();
  }

  // Initial state: the measured surface (gross outliers removed) interpolated where it covers the
  // cloth; where it does not (dropped vertices, margins outside the grid) the local affine fit of
  // the nearest measured points; farther than a few grid pitches from any measurement, the rest
  // placement moved by the mean measured displacement.
  m.initial_xyz = sim_mesh.xyz;
  if (options.initial_state_from_measurement) {
    Vector3d shift = Vector3d::Zero();
    int count = 0;
    for (int v = 0; v < num_vertices; ++v)
      if (at_sim_vertices.IsInside(v))
        shift += (measured_at_sim.row(v) - sim_mesh.xyz.row(v)).transpose(), ++count;
    if (count > 0) {
      shift /= count;
      std::vector<int> known;
      for (int v = 0; v < measured_clean.num_vertices(); ++v)
        if (measured_clean.valid[v]) known.push_back(v);
      MatrixX2d known_uv(known.size(), 2);
      MatrixX3d known_xyz(known.size(), 3);
      for (size_t r = 0; r < known.size(); ++r)
        known_uv.row(r) = measured.uv.row(known[r]), known_xyz.row(r) = measured.xyz.row(known[r]);
      // Typical measured pitch: median distance to the nearest other known vertex.
      std::vector<double> nearest;
      for (Eigen::Index r = 0; r < known_uv.rows(); ++r) {
        double best = std::numeric_limits<double>::infinity();
        for (Eigen::Index q = 0; q < known_uv.rows(); ++q)
          if (q != r) best = std::min(best, (known_uv.row(q) - known_uv.row(r)).norm());
        nearest.push_back(best);
      }
      double pitch = spacing;
      if (!nearest.empty()) {
        std::nth_element(nearest.begin(), nearest.begin() + nearest.size() / 2, nearest.end());
        pitch = std::max(spacing, nearest[nearest.size() / 2]);
      }
      std::vector<int> outside;
      for (int v = 0; v < num_vertices; ++v)
        if (!at_sim_vertices.IsInside(v)) outside.push_back(v);
      MatrixX2d outside_uv(outside.size(), 2);
      for (size_t r = 0; r < outside.size(); ++r) outside_uv.row(r) = sim_mesh.uv.row(outside[r]);
      const MatrixX3d extrapolated =
          AffineExtrapolation(known_uv, known_xyz, outside_uv, 8, 3.0 * pitch);
      for (int v = 0; v < num_vertices; ++v)
        if (at_sim_vertices.IsInside(v)) m.initial_xyz.row(v) = measured_at_sim.row(v);
      for (size_t r = 0; r < outside.size(); ++r) {
        if (extrapolated.row(r).allFinite())
          m.initial_xyz.row(outside[r]) = extrapolated.row(r);
        else
          m.initial_xyz.row(outside[r]) = sim_mesh.xyz.row(outside[r]) + shift.transpose();
      }
    }
  }
  m.num_initial_outliers = num_initial_outliers;
  m.covered.assign(num_vertices, false);
  for (int v = 0; v < num_vertices; ++v) m.covered[v] = at_sim_vertices.IsInside(v);
  for (size_t r = 0; r < m.problem.pinned_vertices.size(); ++r)
    m.initial_xyz.row(m.problem.pinned_vertices[r]) = m.problem.pinned_xyz_m.row(r);
  m.problem.mesh.xyz = m.initial_xyz;
  m.last_good_xyz = m.initial_xyz;

  // Measurements: valid measured vertices inside the simulated cloth, not entirely pinned.
  std::vector<bool> is_pinned(num_vertices, false);
  for (int v : m.problem.pinned_vertices) is_pinned[v] = true;
  MatrixX2d uv_valid(measured.num_vertices(), 2);
  std::vector<int> valid_index;
  for (int v = 0; v < measured.num_vertices(); ++v)
    if (measured.valid[v]) {
      uv_valid.row(static_cast<Eigen::Index>(valid_index.size())) = measured.uv.row(v);
      valid_index.push_back(v);
    }
  uv_valid.conservativeResize(static_cast<Eigen::Index>(valid_index.size()), 2);
  const SurfaceSampler at_measured(sim_mesh, uv_valid, 0.25 * spacing);
  int num_outside = 0;
  for (size_t k = 0; k < valid_index.size(); ++k) {
    if (!at_measured.IsInside(static_cast<int>(k))) {
      ++num_outside;
      continue;
    }
    const SurfaceSample& s = at_measured.samples()[k];
    bool all_pinned = true;
    for (int c = 0; c < 3; ++c)
      all_pinned = all_pinned && (std::abs(s.weights[c]) < 1e-12 || is_pinned[s.vertices[c]]);
    if (all_pinned) continue;
    m.measured_vertices.push_back(valid_index[k]);
    m.samples.push_back(s);
  }
  // A measurement of this cloth lies on it: with most of it outside, the mesh is of another cloth
  // or its grid placement (--grid-origin-mm, pitch) is wrong, and a fit on the few vertices left
  // would look converged and mean nothing.
  if (2 * num_outside > static_cast<int>(valid_index.size())) {
    const Eigen::Vector2d lo = uv_valid.colwise().minCoeff(), hi = uv_valid.colwise().maxCoeff();
    const Eigen::Vector2d sim_lo = sim_mesh.uv.colwise().minCoeff(),
                          sim_hi = sim_mesh.uv.colwise().maxCoeff();
    std::ostringstream s;
    s << experiment.name << ": " << num_outside << " of its " << valid_index.size()
      << " valid measured vertices lie outside the simulated cloth (measured rest uv [" << lo.x()
      << ", " << hi.x() << "] × [" << lo.y() << ", " << hi.y() << "] m, the scene's cloth ["
      << sim_lo.x() << ", " << sim_hi.x() << "] × [" << sim_lo.y() << ", " << sim_hi.y()
      << "] m): not a measurement of this cloth (check the scene's cloth size and the "
         "measurement's --grid, --pitch-mm and --grid-origin-mm)";
    throw InputError(s.str());
  }
  if (num_outside > 0) {
    std::ostringstream s;
    s << experiment.name << ": " << num_outside
      << " measured vertices lie outside the simulated cloth and are ignored";
    m.warnings.push_back(s.str());
  }
  DRAPELAB_CHECK_INPUT(!m.measured_vertices.empty(),
                       experiment.name << ": no valid measured vertex lies on the free part of the "
                                          "simulated cloth (check cloth size and placement)");
  m.measured_xyz.resize(static_cast<Eigen::Index>(m.measured_vertices.size()), 3);
  for (size_t k = 0; k < m.measured_vertices.size(); ++k)
    m.measured_xyz.row(k) = measured.xyz.row(m.measured_vertices[k]);

  DRAPELAB_CHECK_INPUT(
      experiment.across_over_along_noise > 0.0 && experiment.across_over_along_noise <= 1.0,
      experiment.name << ": across_over_along_noise must be in (0, 1]");
  m.weights.assign(m.measured_vertices.size(), Matrix3d::Identity());
  if (experiment.camera_center_m) {
    for (size_t k = 0; k < m.measured_vertices.size(); ++k) {
      const Vector3d ray = m.measured_xyz.row(k).transpose() - *experiment.camera_center_m;
      if (!(ray.norm() > 0.0)) continue;
      const Vector3d n = ray.normalized();
      m.weights[k] -= (1.0 - experiment.across_over_along_noise) * n * n.transpose();
    }
  }

  m.lumped_mass_kg = Eigen::VectorXd::Zero(num_vertices);
  for (int t = 0; t < sim_mesh.num_triangles(); ++t)
    for (int k = 0; k < 3; ++k)
      m.lumped_mass_kg[sim_mesh.triangles(t, k)] += sim_mesh.RestArea(t) / 3.0;
  // (multiplied by the density of the material at each use)
}

DrapeModel::~DrapeModel() = default;
DrapeModel::DrapeModel(DrapeModel&&) noexcept = default;
DrapeModel& DrapeModel::operator=(DrapeModel&&) noexcept = default;

const std::string& DrapeModel::name() const {
  return impl_->name;
}
int DrapeModel::num_measurements() const {
  return static_cast<int>(impl_->measured_vertices.size());
}
const std::vector<int>& DrapeModel::measured_vertices() const {
  return impl_->measured_vertices;
}
const MatrixX3d& DrapeModel::measured_xyz() const {
  return impl_->measured_xyz;
}
const sim::DrapeProblem& DrapeModel::problem() const {
  return impl_->problem;
}
const Vector3d& DrapeModel::scene_gravity_m_s2() const {
  return impl_->scene_gravity;
}
const std::vector<std::string>& DrapeModel::warnings() const {
  return impl_->warnings;
}
int DrapeModel::num_solves() const {
  return impl_->num_solves;
}
bool DrapeModel::pins_at_scene() const {
  return impl_->pins_at_scene;
}
int DrapeModel::num_initial_outliers() const {
  return impl_->num_initial_outliers;
}
const std::vector<Matrix3d>& DrapeModel::measurement_weights() const {
  return impl_->weights;
}
int DrapeModel::num_branch_jumps() const {
  return impl_->num_branch_jumps;
}
int DrapeModel::num_branch_switches() const {
  return impl_->num_branch_switches;
}

sim::StaticSolverSummary DrapeModel::PolishedSolve(const Material& material,
                                                   const Vector3d& gravity_m_s2,
                                                   const MatrixX3d& start_xyz) {
  Impl& m = *impl_;
  sim::DrapeSolver& solver = *m.solver;
  sim::StaticSolverSummary summary = solver.Solve(material, start_xyz);
  const bool has_contact = !m.problem.obstacles.empty();
  // sim's Newton projects every element Hessian, so it converges only linearly where elements are
  // compressed; finish with full Newton steps on the exact Hessian it factorized at its result.
  // The gradient is rebuilt from the API: E is linear in each stiffness (∇E = Σ θ ∂∇E/∂θ) plus
  // gravity −m g. (Contact forces are not available, so with obstacles the re-solve decides.)
  for (int polish = 0; polish < m.options.max_polish_steps && !summary.IsSolutionUsable() &&
                       summary.final_gradient_norm_N < m.options.polish_below_gradient_N;
       ++polish) {
    Eigen::VectorXd gradient = Eigen::VectorXd::Zero(solver.num_free_dofs());
    for (int k = 0; k < kNumMaterialParameters; ++k) {
      const auto p = static_cast<MaterialParameter>(k);
      if (Get(material, p) != 0.0)
        gradient += Get(material, p) * solver.ParameterGradientDerivative(p);
    }
    for (int v : solver.free_vertices())
      for (int a = 0; a < 3; ++a)
        gradient[solver.FreeDofIndex(v, a)] -=
            material.density_kg_m2 * m.lumped_mass_kg[v] * gravity_m_s2[a];
    const Eigen::VectorXd step = -solver.SolveWithHessian(gradient);
    if (!step.allFinite()) break;
    MatrixX3d x = solver.xyz();
    for (int v : solver.free_vertices())
      for (int a = 0; a < 3; ++a) x(v, a) += step[solver.FreeDofIndex(v, a)];
    const int iterations_so_far = summary.iterations;
    const sim::StaticSolverSummary next = solver.Solve(material, x);
    if (!next.IsSolutionUsable() && next.final_gradient_norm_N > summary.final_gradient_norm_N &&
        !has_contact) {
      summary = solver.Solve(material, start_xyz);  // restore the unpolished state
      break;
    }
    summary = next;
    summary.iterations += iterations_so_far;
  }
  return summary;
}

MatrixX3d DrapeModel::ColdStart(const Material& material, const Vector3d& gravity_m_s2) {
  Impl& m = *impl_;
  if (m.options.homotopy_stiffness_N_m.empty()) return m.initial_xyz;
  sim::DrapeProblem problem = m.problem;
  problem.gravity_m_s2 = gravity_m_s2;
  problem.material = material;
  const int n = problem.mesh.num_vertices();
  problem.attraction_xyz_m = m.initial_xyz;
  problem.attraction_stiffness_N_m = Eigen::VectorXd::Zero(n);
  sim::StaticSolverOptions options = m.options.static_solver;
  options.factorize_at_solution = false;
  MatrixX3d x = m.initial_xyz;
  std::optional<sim::DrapeSolver> solver;
  for (double lambda : m.options.homotopy_stiffness_N_m) {
    for (int v = 0; v < n; ++v) {
      if (!m.covered[v]) continue;
      const double d = (x.row(v) - m.initial_xyz.row(v)).norm();
      problem.attraction_stiffness_N_m[v] =
          lambda * (d > m.options.homotopy_huber_m ? m.options.homotopy_huber_m / d : 1.0);
    }
    solver.emplace(problem, options);
    const sim::StaticSolverSummary summary = solver->Solve(material, x);
    if (summary.final_energy_J < summary.initial_energy_J || summary.IsSolutionUsable())
      x = solver->xyz();
  }
  return x;
}

double DrapeModel::MeasurementMisfit() const {
  const Impl& m = *impl_;
  const double scale2 = m.options.branch_misfit_scale_m * m.options.branch_misfit_scale_m;
  const MatrixX3d r = SimulatedAtMeasurements() - m.measured_xyz;
  double sum = 0.0;
  for (Eigen::Index p = 0; p < r.rows(); ++p) sum += std::min(r.row(p).squaredNorm(), scale2);
  return sum;
}

sim::StaticSolverSummary DrapeModel::Solve(const Material& material, const Vector3d& gravity_m_s2) {
  Impl& m = *impl_;
  if (!m.solver || gravity_m_s2 != m.solver_gravity) {
    m.problem.gravity_m_s2 = gravity_m_s2;
    m.problem.material = material;
    m.solver.emplace(m.problem, m.options.static_solver);
    m.solver_gravity = gravity_m_s2;
    m.solver_at_last_good = false;
  }
  const bool warm = m.options.warm_start_from_previous;
  // Branch tracking: the equilibrium predicted to first order from the previous one (implicit
  // function theorem, the factorization of the previous solve), x̂ = x₀ + Σ_θ dx*/dθ Δθ.
  std::optional<MatrixX3d> predicted;
  if (warm && m.solver_at_last_good && m.options.branch_jump_threshold_m > 0.0) {
    MatrixX3d x = m.last_good_xyz;
    const sim::DrapeSolver& solver = *m.solver;
    for (int k = 0; k < kNumMaterialParameters; ++k) {
      const auto p = static_cast<MaterialParameter>(k);
      const double delta = Get(material, p) - Get(m.last_material, p);
      if (delta == 0.0) continue;
      const Eigen::VectorXd dx = solver.EquilibriumDerivative(p);
      for (int v : solver.free_vertices())
        for (int a = 0; a < 3; ++a) x(v, a) += delta * dx[solver.FreeDofIndex(v, a)];
    }
    if (x.allFinite()) predicted = std::move(x);
  }
  m.last_material = material;
  ++m.num_solves;
  sim::StaticSolverSummary summary = PolishedSolve(
      material, gravity_m_s2,
      warm && m.solver_at_last_good_ever ? m.last_good_xyz : ColdStart(material, gravity_m_s2));
  m.solver_at_last_good_ever = true;
  if (!summary.IsSolutionUsable()) {
    ++m.num_solves;
    summary = PolishedSolve(material, gravity_m_s2, ColdStart(material, gravity_m_s2));
  } else if (predicted) {
    // A jump: the warm-started solve moved far from the first-order prediction (a fold appeared
    // or vanished). Solve again from the initial state (the measured surface) and keep the
    // equilibrium that matches the measurement better (robust misfit). After a jump the check is
    // repeated at every solve until the initial state's branch wins again: the branch entered by
    // a jump can be followed smoothly back to parameters where the measured branch exists.
    double jump = 0.0;
    const MatrixX3d& x = m.solver->xyz();
    for (Eigen::Index v = 0; v < x.rows(); ++v)
      jump = std::max(jump, (x.row(v) - predicted->row(v)).norm());
    const bool jumped = jump > m.options.branch_jump_threshold_m;
    if (jumped) ++m.num_branch_jumps;
    if (jumped || m.on_jumped_branch) {
      m.on_jumped_branch = true;
      const MatrixX3d warm_xyz = x;
      const double warm_misfit = MeasurementMisfit();
      ++m.num_solves;
      const sim::StaticSolverSummary other =
          PolishedSolve(material, gravity_m_s2, ColdStart(material, gravity_m_s2));
      // The check stops only when the cold start wins on another equilibrium: when both land on
      // the same one (the homotopy from the data can follow the jumped fold where the measured
      // branch does not exist), the warm start continues that fold, so keep comparing.
      double gap = 0.0;
      for (Eigen::Index v = 0; v < warm_xyz.rows(); ++v)
        gap = std::max(gap, (warm_xyz.row(v) - m.solver->xyz().row(v)).norm());
      if (!other.IsSolutionUsable() || MeasurementMisfit() >= warm_misfit) {
        ++m.num_solves;
        summary = PolishedSolve(material, gravity_m_s2, warm_xyz);  // back (converged: 0 steps)
      } else {
        summary = other;
        ++m.num_branch_switches;
        if (gap > m.options.branch_jump_threshold_m) m.on_jumped_branch = false;
      }
    }
  }
  m.solver_at_last_good = summary.IsSolutionUsable();
  if (summary.IsSolutionUsable()) m.last_good_xyz = m.solver->xyz();
  return summary;
}

bool DrapeModel::SwitchToMeasuredBranch(const Material& material, const Vector3d& gravity_m_s2,
                                        double min_improvement) {
  Impl& m = *impl_;
  DRAPELAB_CHECK(m.solver.has_value() && gravity_m_s2 == m.solver_gravity,
                 "DrapeModel::SwitchToMeasuredBranch: call it after a Solve with this gravity");
  DRAPELAB_CHECK_INPUT(min_improvement >= 0.0 && min_improvement < 1.0,
                       m.name << ": SwitchToMeasuredBranch: min_improvement must be in [0, 1)");
  const MatrixX3d current_xyz = m.solver->xyz();
  const double current_misfit = MeasurementMisfit();
  ++m.num_solves;
  const sim::StaticSolverSummary cold =
      PolishedSolve(material, gravity_m_s2, ColdStart(material, gravity_m_s2));
  if (cold.IsSolutionUsable() && MeasurementMisfit() < (1.0 - min_improvement) * current_misfit) {
    m.last_material = material;
    m.last_good_xyz = m.solver->xyz();
    m.solver_at_last_good = true;
    m.on_jumped_branch = false;
    ++m.num_branch_switches;
    return true;
  }
  PolishedSolve(material, gravity_m_s2, current_xyz);  // back (converged: 0 Newton iterations)
  return false;
}

void DrapeModel::set_warm_start_from_previous(bool warm) {
  impl_->options.warm_start_from_previous = warm;
}
bool DrapeModel::warm_start_from_previous() const {
  return impl_->options.warm_start_from_previous;
}

const MatrixX3d& DrapeModel::equilibrium_xyz() const {
  DRAPELAB_CHECK(impl_->solver.has_value(), "DrapeModel: no Solve yet");
  return impl_->solver->xyz();
}

ClothMesh DrapeModel::EquilibriumMesh() const {
  ClothMesh mesh = impl_->problem.mesh;
  mesh.xyz = equilibrium_xyz();
  return mesh;
}

MatrixX3d DrapeModel::SimulatedAtMeasurements() const {
  const MatrixX3d& x = equilibrium_xyz();
  MatrixX3d out(num_measurements(), 3);
  for (int p = 0; p < num_measurements(); ++p) {
    const SurfaceSample& s = impl_->samples[p];
    out.row(p) = s.weights[0] * x.row(s.vertices[0]) + s.weights[1] * x.row(s.vertices[1]) +
                 s.weights[2] * x.row(s.vertices[2]);
  }
  return out;
}

namespace {
/// Interpolates a free-DOF vector onto the measurement points (pinned vertices contribute 0).
Eigen::VectorXd ToMeasurements(const sim::DrapeSolver& solver,
                               const std::vector<SurfaceSample>& samples,
                               const Eigen::VectorXd& free_dofs) {
  Eigen::VectorXd out = Eigen::VectorXd::Zero(3 * static_cast<Eigen::Index>(samples.size()));
  for (size_t p = 0; p < samples.size(); ++p)
    for (int c = 0; c < 3; ++c) {
      if (samples[p].weights[c] == 0.0) continue;
      for (int a = 0; a < 3; ++a) {
        const int dof = solver.FreeDofIndex(samples[p].vertices[c], a);
        if (dof >= 0) out[3 * p + a] += samples[p].weights[c] * free_dofs[dof];
      }
    }
  return out;
}
}  // namespace

Eigen::VectorXd DrapeModel::MeasurementDerivative(MaterialParameter parameter) const {
  DRAPELAB_CHECK(impl_->solver.has_value(), "DrapeModel: no Solve yet");
  return ToMeasurements(*impl_->solver, impl_->samples,
                        impl_->solver->EquilibriumDerivative(parameter));
}

Eigen::MatrixXd DrapeModel::MeasurementGravityDerivative() const {
  const Impl& m = *impl_;
  DRAPELAB_CHECK(m.solver.has_value(), "DrapeModel: no Solve yet");
  const sim::DrapeSolver& solver = *m.solver;
  const double density = m.last_material.density_kg_m2;
  Eigen::MatrixXd out(3 * num_measurements(), 3);
  for (int a = 0; a < 3; ++a) {
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(solver.num_free_dofs());
    for (int v : solver.free_vertices())
      rhs[solver.FreeDofIndex(v, a)] = density * m.lumped_mass_kg[v];
    out.col(a) = ToMeasurements(solver, m.samples, solver.SolveWithHessian(rhs));
  }
  return out;
}

}  // namespace drapelab::fit
