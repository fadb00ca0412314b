#include "sim/static_solver.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>

#include <Eigen/Geometry>

#include "core/error.h"
#include "sim/cloth_energy.h"
#include "sim/linear_solver.h"
#include "sim/obstacles.h"

namespace drapelab::sim {
namespace {

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

bool InRange(double value, const std::optional<Vector2d>& range, double tolerance) {
  if (!range) return true;
  return value >= (*range)[0] - tolerance && value <= (*range)[1] + tolerance;
}

/// Range pins of `scene` on `mesh` (selected by rest uv), held at mesh.xyz + offset.
void AddRangePins(const Scene& scene, const ClothMesh& mesh, std::vector<int>& vertices,
                  std::vector<Vector3d>& positions, std::vector<bool>& taken) {
  const double tolerance = 0.25 * scene.cloth.spacing_m;
  for (size_t p = 0; p < scene.pins.size(); ++p) {
    const PinSpec& pin = scene.pins[p];
    if (!pin.ij.empty()) continue;
    int count = 0;
    for (int v = 0; v < mesh.num_vertices(); ++v) {
      if (!InRange(mesh.uv(v, 0), pin.u_range_m, tolerance) ||
          !InRange(mesh.uv(v, 1), pin.v_range_m, tolerance)) {
        continue;
      }
      ++count;
      if (taken[v]) continue;
      DRAPELAB_CHECK_INPUT(
          mesh.valid.size() == 0 || mesh.valid[v] != 0,
          "pins[" << p << "]: pinned vertex " << v << " has no known position (valid = 0)");
      taken[v] = true;
      vertices.push_back(v);
      positions.push_back(mesh.xyz.row(v).transpose() + pin.offset_m);
    }
    DRAPELAB_CHECK_INPUT(count > 0,
                         "pins[" << p << "]: the u/v ranges select no vertex of the cloth");
  }
}

DrapeProblem FinishProblem(const Scene& scene, ClothMesh mesh, std::vector<int> vertices,
                           std::vector<Vector3d> positions) {
  DrapeProblem problem;
  std::vector<int> order(vertices.size());
  for (size_t k = 0; k < order.size(); ++k) order[k] = static_cast<int>(k);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return vertices[a] < vertices[b]; });
  problem.pinned_xyz_m.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (size_t k = 0; k < order.size(); ++k) {
    problem.pinned_vertices.push_back(vertices[order[k]]);
    problem.pinned_xyz_m.row(static_cast<Eigen::Index>(k)) = positions[order[k]].transpose();
  }
  problem.mesh = std::move(mesh);
  problem.material = scene.material;
  problem.gravity_m_s2 = scene.gravity_m_s2;
  problem.obstacles = scene.obstacles;
  problem.contact_stiffness_N_m3 = scene.solve.contact_stiffness_N_m3;
  problem.contact_edge_samples = scene.solve.contact_edge_samples;
  return problem;
}

}  // namespace

void DrapeProblem::Validate(const std::string& what) const {
  mesh.Validate(what + ": mesh");
  material.Validate(what + ": material");
  const int n = mesh.num_vertices();
  DRAPELAB_CHECK_INPUT(mesh.xyz.allFinite(), what << ": mesh xyz must be finite (initial state)");
  DRAPELAB_CHECK_INPUT(pinned_xyz_m.rows() == static_cast<Eigen::Index>(pinned_vertices.size()),
                       what << ": " << pinned_vertices.size() << " pinned vertices but "
                            << pinned_xyz_m.rows() << " pinned positions");
  DRAPELAB_CHECK_INPUT(pinned_xyz_m.allFinite(), what << ": pinned positions must be finite");
  std::vector<bool> seen(n, false);
  for (int v : pinned_vertices) {
    DRAPELAB_CHECK_INPUT(v >= 0 && v < n,
                         what << ": pinned vertex " << v << " out of range [0, " << n << ")");
    DRAPELAB_CHECK_INPUT(!seen[v], what << ": vertex " << v << " is pinned twice");
    seen[v] = true;
  }
  DRAPELAB_CHECK_INPUT(gravity_m_s2.allFinite(), what << ": gravity must be finite");
  DRAPELAB_CHECK_INPUT(std::isfinite(contact_stiffness_N_m3) && contact_stiffness_N_m3 > 0,
                       what << ": contact stiffness must be positive");
  DRAPELAB_CHECK_INPUT(
      contact_edge_samples >= 0 && contact_edge_samples <= 64,
      what << ": contact_edge_samples must be in [0, 64], got " << contact_edge_samples);
  DRAPELAB_CHECK_INPUT(external_force_N.rows() == 0 ||
                           (external_force_N.rows() == n && external_force_N.allFinite()),
                       what << ": external forces must be empty or " << n << "×3 finite values");
  DRAPELAB_CHECK_INPUT(attraction_xyz_m.rows() == attraction_stiffness_N_m.size() &&
                           (attraction_xyz_m.rows() == 0 || attraction_xyz_m.rows() == n),
                       what << ": attraction_xyz_m and attraction_stiffness_N_m must both be empty "
                               "or have "
                            << n << " rows");
  DRAPELAB_CHECK_INPUT(
      attraction_xyz_m.allFinite() && attraction_stiffness_N_m.allFinite() &&
          (attraction_stiffness_N_m.size() == 0 || attraction_stiffness_N_m.minCoeff() >= 0.0),
      what << ": attraction targets must be finite and stiffnesses ≥ 0");
  for (size_t k = 0; k < obstacles.size(); ++k)
    ValidateObstacle(obstacles[k], what + ": obstacles[" + std::to_string(k) + "]");
}

DrapeProblem BuildDrapeProblem(const Scene& scene) {
  for (size_t p = 0; p < scene.pins.size(); ++p) {
    DRAPELAB_CHECK_INPUT(
        scene.pins[p].ij.empty(),
        "pins[" << p << "].ij: grid-intersection pins need a measured mesh (drapelab fit)");
  }
  ClothMesh mesh = BuildRestMesh(scene);
  std::vector<int> vertices;
  std::vector<Vector3d> positions;
  std::vector<bool> taken(mesh.num_vertices(), false);
  AddRangePins(scene, mesh, vertices, positions, taken);
  // Pins are placed on the unfolded cloth; the free vertices start from the placed state, with
  // the placement's imperfection (pinned vertices are held at their own positions).
  if (scene.placement.fold) mesh.xyz = BuildPlacedMesh(scene).xyz;
  if (scene.placement.imperfection_m > 0) {
    const Vector3d normal = scene.placement.u_axis.cross(scene.placement.v_axis).normalized();
    const Eigen::VectorXd d = ImperfectionDisplacements(scene.placement, mesh.num_vertices());
    for (int v = 0; v < mesh.num_vertices(); ++v)
      if (!taken[v]) mesh.xyz.row(v) += d[v] * normal.transpose();
  }
  return FinishProblem(scene, std::move(mesh), std::move(vertices), std::move(positions));
}

DrapeProblem BuildDrapeProblem(const Scene& scene, const ClothMesh& rest_mesh) {
  rest_mesh.Validate("rest mesh");
  std::vector<int> vertices;
  std::vector<Vector3d> positions;
  std::vector<bool> taken(rest_mesh.num_vertices(), false);
  for (size_t p = 0; p < scene.pins.size(); ++p) {
    for (const auto& ij : scene.pins[p].ij) {
      int found = -1;
      for (int v = 0; v < rest_mesh.num_vertices(); ++v) {
        if (rest_mesh.ij(v, 0) == ij[0] && rest_mesh.ij(v, 1) == ij[1]) found = v;
      }
      DRAPELAB_CHECK_INPUT(found >= 0, "pins[" << p << "].ij [" << ij[0] << ", " << ij[1]
                                               << "]: not a vertex of the mesh");
      DRAPELAB_CHECK_INPUT(rest_mesh.valid[found] != 0, "pins[" << p << "].ij [" << ij[0] << ", "
                                                                << ij[1]
                                                                << "]: vertex was not measured");
      if (taken[found]) continue;
      taken[found] = true;
      vertices.push_back(found);
      positions.push_back(rest_mesh.xyz.row(found).transpose() + scene.pins[p].offset_m);
    }
  }
  AddRangePins(scene, rest_mesh, vertices, positions, taken);
  ClothMesh mesh = rest_mesh;
  // Unknown positions start at the mean of the known ones (the caller should warm-start).
  if (!mesh.xyz.allFinite()) {
    Vector3d mean = Vector3d::Zero();
    int count = 0;
    for (int v = 0; v < mesh.num_vertices(); ++v) {
      if (mesh.valid[v] && mesh.xyz.row(v).allFinite())
        mean += mesh.xyz.row(v).transpose(), ++count;
    }
    if (count > 0) mean /= count;
    for (int v = 0; v < mesh.num_vertices(); ++v) {
      if (!mesh.xyz.row(v).allFinite()) mesh.xyz.row(v) = mean.transpose();
    }
  }
  return FinishProblem(scene, std::move(mesh), std::move(vertices), std::move(positions));
}

bool StaticSolverOptions::IsValid(std::string* error) const {
  auto fail = [error](const std::string& message) {
    if (error) *error = message;
    return false;
  };
  if (max_iterations < 1) return fail("max_iterations must be ≥ 1");
  if (!(gradient_tolerance_N >= 0) || !std::isfinite(gradient_tolerance_N))
    return fail("gradient_tolerance_N must be ≥ 0");
  if (!(relative_step_tolerance >= 0)) return fail("relative_step_tolerance must be ≥ 0");
  if (max_line_search_steps < 1) return fail("max_line_search_steps must be ≥ 1");
  if (max_step_expansions < 0) return fail("max_step_expansions must be ≥ 0");
  if (!(armijo_c > 0 && armijo_c < 0.5)) return fail("armijo_c must be in (0, 0.5)");
  if (!(max_step_fraction > 0) || !std::isfinite(max_step_fraction))
    return fail("max_step_fraction must be > 0");
  if (num_threads < 1) return fail("num_threads must be ≥ 1");
  return true;
}

std::string ToString(TerminationType type) {
  switch (type) {
    case TerminationType::kConverged:
      return "CONVERGENCE";
    case TerminationType::kNoConvergence:
      return "NO_CONVERGENCE";
    case TerminationType::kLineSearchFailed:
      return "LINE_SEARCH_FAILED";
    case TerminationType::kLinearSolverFailed:
      return "LINEAR_SOLVER_FAILED";
  }
  return "UNKNOWN";
}

std::string StaticSolverSummary::BriefReport() const {
  std::ostringstream s;
  s << "Newton: " << ToString(termination_type) << ", " << iterations << " iterations, energy "
    << final_energy_J << " J, max |gradient| " << final_gradient_norm_N << " N, max penetration "
    << max_penetration_m * 1e3 << " mm, " << total_time_s << " s";
  if (!message.empty()) s << " (" << message << ")";
  return s.str();
}

struct DrapeSolver::Impl {
  DrapeProblem problem;
  StaticSolverOptions options;
  std::vector<int> free_slot;      // per vertex, −1 pinned
  std::vector<int> free_vertices;  // per slot
  std::unique_ptr<ClothEnergy> energy;
  std::unique_ptr<HessianAssembler> assembler;
  std::unique_ptr<SparseSymmetricSolver> solver;
  MatrixX3d xyz;
  Material material;
  bool has_factorization = false;
  double cloth_size_m = 1.0;

  Eigen::VectorXd FreeOf(const Eigen::VectorXd& full) const {
    Eigen::VectorXd out(3 * free_vertices.size());
    for (size_t s = 0; s < free_vertices.size(); ++s)
      out.segment<3>(3 * s) = full.segment<3>(3 * free_vertices[s]);
    return out;
  }

  /// Factorizes the assembled matrix, adding a growing multiple of the mean diagonal on failure.
  bool FactorizeRegularized(int* num_factorizations) {
    SymmetricCsc& A = assembler->matrix();
    if (A.n == 0) return true;
    ++*num_factorizations;
    if (solver->Factorize(A)) return true;
    const double mean_diagonal = std::max(A.Diagonal().cwiseAbs().mean(), 1e-300);
    double added = 0.0;
    for (double mu = 1e-10; mu <= 1e2; mu *= 100.0) {
      assembler->AddToDiagonal(mu * mean_diagonal - added);
      added = mu * mean_diagonal;
      ++*num_factorizations;
      if (solver->Factorize(A)) return true;
    }
    return false;
  }
};

DrapeSolver::DrapeSolver(const DrapeProblem& problem, const StaticSolverOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  std::string error;
  DRAPELAB_CHECK_INPUT(options.IsValid(&error), "static solver options: " << error);
  problem.Validate();
  m.problem = problem;
  m.options = options;
  const int n = problem.mesh.num_vertices();
  m.free_slot.assign(n, 0);
  for (int v : problem.pinned_vertices) m.free_slot[v] = -1;
  for (int v = 0; v < n; ++v) {
    if (m.free_slot[v] < 0) continue;
    m.free_slot[v] = static_cast<int>(m.free_vertices.size());
    m.free_vertices.push_back(v);
  }
  m.energy = std::make_unique<ClothEnergy>(m.problem, m.free_slot);
  m.assembler = std::make_unique<HessianAssembler>(m.energy->MakeAssembler());
  m.solver = SparseSymmetricSolver::Create(options.linear_solver);
  if (m.assembler->matrix().n > 0) m.solver->Analyze(m.assembler->matrix());
  m.xyz = problem.mesh.xyz;
  m.material = problem.material;
  const Eigen::Vector2d extent =
      problem.mesh.uv.colwise().maxCoeff() - problem.mesh.uv.colwise().minCoeff();
  m.cloth_size_m = std::max(extent.maxCoeff(), 1e-9);
}

DrapeSolver::~DrapeSolver() = default;
DrapeSolver::DrapeSolver(DrapeSolver&&) noexcept = default;
DrapeSolver& DrapeSolver::operator=(DrapeSolver&&) noexcept = default;

StaticSolverSummary DrapeSolver::Solve(const Material& material) {
  return Solve(material, impl_->xyz);
}

StaticSolverSummary DrapeSolver::Solve(const Material& material, const MatrixX3d& warm_start_xyz) {
  Impl& m = *impl_;
  const auto start = std::chrono::steady_clock::now();
  material.Validate("material");
  const int n = m.problem.mesh.num_vertices();
  DRAPELAB_CHECK_INPUT(warm_start_xyz.rows() == n && warm_start_xyz.allFinite(),
                       "warm start must be " << n << "×3 finite positions");
  m.material = material;
  m.has_factorization = false;
  MatrixX3d x = warm_start_xyz;
  for (size_t k = 0; k < m.problem.pinned_vertices.size(); ++k)
    x.row(m.problem.pinned_vertices[k]) = m.problem.pinned_xyz_m.row(k);

  StaticSolverSummary summary;
  const int nf = static_cast<int>(m.free_vertices.size());
  Eigen::VectorXd gradient, gradient_trial;
  auto timed_evaluate = [&](const MatrixX3d& at, Eigen::VectorXd* g, HessianMode mode) {
    const auto t0 = std::chrono::steady_clock::now();
    const EnergyTerms terms = m.energy->Evaluate(
        at, material, g, mode == HessianMode::kNone ? nullptr : m.assembler.get(), mode,
        m.options.num_threads);
    summary.assembly_time_s += Seconds(t0);
    return terms;
  };
  auto max_free = [&](const Eigen::VectorXd& full) {
    double g = 0.0;
    for (int v : m.free_vertices) g = std::max(g, full.segment<3>(3 * v).cwiseAbs().maxCoeff());
    return g;
  };

  EnergyTerms terms = timed_evaluate(x, &gradient, HessianMode::kProjected);
  summary.initial_energy_J = terms.total_J();
  double energy = terms.total_J();
  double gnorm = max_free(gradient);
  summary.termination_type = TerminationType::kNoConvergence;
  summary.message = "maximum number of iterations reached";
  if (nf == 0 || gnorm <= m.options.gradient_tolerance_N) {
    summary.termination_type = TerminationType::kConverged;
    summary.message =
        nf == 0 ? "every vertex is pinned" : "initial state satisfies the gradient tolerance";
  }
  Eigen::VectorXd step_free;
  bool need_hessian = false;  // the Hessian of x is already assembled
  // Projected (PSD) Hessians are robust far from the solution but converge only linearly; once
  // two full Newton steps in a row were accepted, the exact Hessian is used (quadratic
  // convergence), falling back to the projected one whenever it is not positive definite (or,
  // with shift_indefinite_hessian, only when even a large shift does not make it so).
  HessianMode hessian_mode = HessianMode::kProjected;
  int full_steps = 0;
  double shift = 0.0;  // relative diagonal shift of the exact Hessian in the last iteration
  for (int it = 0;
       summary.termination_type != TerminationType::kConverged && it < m.options.max_iterations;
       ++it) {
    if (need_hessian) terms = timed_evaluate(x, &gradient, hessian_mode);
    need_hessian = true;
    const auto t0 = std::chrono::steady_clock::now();
    bool factorized = false;
    if (hessian_mode == HessianMode::kExact) {
      SymmetricCsc& A = m.assembler->matrix();
      const bool use_shift = m.options.shift_indefinite_hessian;
      if (!use_shift || shift <= 1e-9) {
        ++summary.num_factorizations;
        factorized = m.solver->Factorize(A);
      }
      if (!factorized && use_shift) {
        // Indefinite exact Hessian (compression, buckling): shift it by μ·d̄·I with the smallest
        // μ (×10 steps, remembered between iterations) that makes it positive definite, so that
        // the step still follows the soft and negative-curvature directions.
        const double mean_diagonal = std::max(A.Diagonal().cwiseAbs().mean(), 1e-300);
        double added = 0.0;
        for (double mu = std::max(shift, 1e-8); mu <= 1e-2 && !factorized; mu *= 10.0) {
          m.assembler->AddToDiagonal(mu * mean_diagonal - added);
          added = mu * mean_diagonal;
          ++summary.num_factorizations;
          factorized = m.solver->Factorize(A);
          if (factorized) shift = mu;
        }
        if (!factorized) shift = 0.0;
      } else if (factorized) {
        shift = 0.0;
      }
      if (!factorized) {
        hessian_mode = HessianMode::kProjected;
        full_steps = 0;
        terms = timed_evaluate(x, &gradient, hessian_mode);
      }
    }
    if (!factorized && !m.FactorizeRegularized(&summary.num_factorizations)) {
      summary.termination_type = TerminationType::kLinearSolverFailed;
      summary.message = "the Hessian could not be factorized even with regularisation";
      break;
    }
    const Eigen::VectorXd g_free = m.FreeOf(gradient);
    step_free.setZero(g_free.size());
    m.solver->Solve(-g_free, step_free);
    summary.linear_solver_time_s += Seconds(t0);
    double slope = g_free.dot(step_free);
    if (!(slope < 0) && hessian_mode == HessianMode::kExact) {  // back to the projected Hessian
      hessian_mode = HessianMode::kProjected;
      full_steps = 0;
      need_hessian = true;
      continue;
    }
    if (!(slope < 0)) {  // not a descent direction (inexact solve): fall back to steepest descent
      step_free =
          -g_free / std::max(m.assembler->matrix().Diagonal().cwiseAbs().maxCoeff(), 1e-300);
      slope = g_free.dot(step_free);
    }
    // Cap the step: at a flat start the Hessian is (nearly) singular along rigid swings about the
    // pins and out-of-plane modes, and the raw Newton step can be absurdly long.
    const double max_step = step_free.cwiseAbs().maxCoeff();
    const double step_cap = m.options.max_step_fraction * m.cloth_size_m;
    if (max_step > step_cap) {
      step_free *= step_cap / max_step;
      slope = g_free.dot(step_free);
    }
    // Backtracking line search (Armijo) on the total energy; near the optimum the energy change
    // drops below round-off, then a decrease of the gradient norm is accepted instead.
    double alpha = 1.0;
    bool accepted = false;
    MatrixX3d trial;
    EnergyTerms trial_terms;
    for (int ls = 0; ls < m.options.max_line_search_steps; ++ls, alpha *= 0.5) {
      trial = x;
      for (int s = 0; s < nf; ++s)
        trial.row(m.free_vertices[s]) += alpha * step_free.segment<3>(3 * s).transpose();
      trial_terms = timed_evaluate(trial, &gradient_trial, HessianMode::kNone);
      const double e_trial = trial_terms.total_J();
      const double roundoff = 1e-12 * (std::abs(energy) + std::abs(terms.stretch_shear_J) +
                                       std::abs(terms.gravity_J) + 1e-300);
      if (std::isfinite(e_trial) &&
          (e_trial <= energy + m.options.armijo_c * alpha * slope ||
           (std::abs(e_trial - energy) <= roundoff && max_free(gradient_trial) < gnorm))) {
        accepted = true;
        break;
      }
    }
    // Expansion: a full step that was accepted may be far short of the minimum along the
    // direction (the projected Hessian overestimates the curvature of soft modes).
    if (accepted && alpha == 1.0) {
      double e_best = trial_terms.total_J();
      for (int ex = 0; ex < m.options.max_step_expansions; ++ex) {
        const double a2 = 2.0 * alpha;
        if (a2 * step_free.cwiseAbs().maxCoeff() > step_cap) break;
        MatrixX3d trial2 = x;
        for (int s = 0; s < nf; ++s)
          trial2.row(m.free_vertices[s]) += a2 * step_free.segment<3>(3 * s).transpose();
        Eigen::VectorXd g2;
        const EnergyTerms t2 = timed_evaluate(trial2, &g2, HessianMode::kNone);
        if (!(t2.total_J() < e_best + m.options.armijo_c * (a2 - alpha) * slope)) break;
        e_best = t2.total_J();
        alpha = a2;
        trial = std::move(trial2);
        trial_terms = t2;
        gradient_trial = std::move(g2);
      }
    }
    summary.iterations = it + 1;
    if (!accepted) {
      summary.termination_type = TerminationType::kLineSearchFailed;
      summary.message = "no decrease of the energy along the Newton direction";
      break;
    }
    // A full step lowers the shift for the next iteration, a shortened one raises it (the
    // Levenberg–Marquardt rule).
    if (hessian_mode == HessianMode::kExact && shift > 0)
      shift = alpha >= 1.0 ? 0.1 * shift : 10.0 * shift;
    full_steps = alpha >= 1.0 ? full_steps + 1 : 0;
    if (full_steps >= 2) hessian_mode = HessianMode::kExact;
    x = trial;
    terms = trial_terms;
    energy = trial_terms.total_J();
    gradient = gradient_trial;
    gnorm = max_free(gradient);
    if (m.options.progress) m.options.progress(it + 1, energy, gnorm);
    const double taken_step = alpha * step_free.cwiseAbs().maxCoeff();
    if (gnorm <= m.options.gradient_tolerance_N) {
      summary.termination_type = TerminationType::kConverged;
      summary.message = "gradient tolerance reached";
    } else if (taken_step <= m.options.relative_step_tolerance * m.cloth_size_m) {
      // A vanishing step is convergence only where rounding keeps the gradient from its
      // tolerance, within 1000 times it. With more force left the solve has stalled (a cloth
      // without stretch stiffness stopped here at 80510 N and was reported converged).
      if (gnorm <= 1e3 * m.options.gradient_tolerance_N) {
        summary.termination_type = TerminationType::kConverged;
        summary.message = "step tolerance reached";
      } else {
        summary.termination_type = TerminationType::kNoConvergence;
        std::ostringstream s;
        s << "stalled: the Newton step vanished (≤ " << m.options.relative_step_tolerance
          << " × the cloth's size) with max |gradient| " << gnorm
          << " N left, over 1000 × the gradient tolerance (" << m.options.gradient_tolerance_N
          << " N): the problem is singular or ill-posed there";
        summary.message = s.str();
      }
      break;
    }
  }

  // Exact Hessian at the result for SolveWithHessian (projected if the exact one is indefinite).
  m.xyz = x;
  const auto t0 = std::chrono::steady_clock::now();
  if (m.options.factorize_at_solution) {
    terms = timed_evaluate(x, &gradient, HessianMode::kExact);
    bool ok = m.assembler->matrix().n == 0 || m.solver->Factorize(m.assembler->matrix());
    ++summary.num_factorizations;
    if (!ok) {
      timed_evaluate(x, &gradient, HessianMode::kProjected);
      ok = m.FactorizeRegularized(&summary.num_factorizations);
    }
    m.has_factorization = ok;
  }
  summary.linear_solver_time_s += Seconds(t0);
  summary.final_energy_J = terms.total_J();
  summary.final_gradient_norm_N = max_free(gradient);
  summary.max_penetration_m = terms.max_penetration_m;
  // The penalty holds a cloth in contact at a penetration of pressure / k_c (≤ 1 mm at the
  // default k_c up to 1 kPa; a fabric's own weight is a few Pa). An equilibrium much deeper than
  // that is not a contact but a cloth held inside the solid: pins inside it, or a cloth placed so
  // deep that the penalty pushes it towards no outside (a 1 m sphere around a 15 cm strip
  // "converged" 950 mm inside it). It is reported as not converged, naming the obstacle.
  if (summary.termination_type == TerminationType::kConverged && !m.problem.obstacles.empty()) {
    const double kMaxContactPressure_Pa = 1e4, kMinLimit_m = 1e-3;
    const double limit_m =
        std::max(kMinLimit_m, kMaxContactPressure_Pa / m.problem.contact_stiffness_N_m3);
    if (summary.max_penetration_m > limit_m) {
      int deepest_obstacle = 0, deepest_vertex = 0, num_inside = 0;
      double deepest_m = 0.0;
      for (size_t k = 0; k < m.problem.obstacles.size(); ++k)
        for (int v = 0; v < n; ++v) {
          const double depth_m =
              -ComputeSignedDistance(m.problem.obstacles[k], x.row(v).transpose()).phi_m;
          if (depth_m > limit_m) ++num_inside;
          if (depth_m > deepest_m)
            deepest_m = depth_m, deepest_obstacle = static_cast<int>(k), deepest_vertex = v;
        }
      std::ostringstream s;
      s.precision(4);
      s << "the equilibrium lies " << summary.max_penetration_m * 1e3 << " mm inside an obstacle ("
        << num_inside << " vertices deeper than " << limit_m * 1e3
        << " mm, the contact penalty's penetration at 10 kPa; the deepest vertex, "
        << deepest_vertex << " at rest uv (" << m.problem.mesh.uv(deepest_vertex, 0) << ", "
        << m.problem.mesh.uv(deepest_vertex, 1) << ") m, " << deepest_m * 1e3
        << " mm inside obstacles[" << deepest_obstacle << "] ("
        << ToString(m.problem.obstacles[deepest_obstacle].type)
        << ")): the cloth is held inside the solid, not in contact with it (pins inside it, or a "
           "start deep inside); place the cloth or the obstacle so that it starts outside";
      summary.termination_type = TerminationType::kNoConvergence;
      summary.message = s.str();
    }
  }
  summary.total_time_s = Seconds(start);
  return summary;
}

const DrapeProblem& DrapeSolver::problem() const {
  return impl_->problem;
}
const MatrixX3d& DrapeSolver::xyz() const {
  return impl_->xyz;
}
int DrapeSolver::num_free_dofs() const {
  return 3 * static_cast<int>(impl_->free_vertices.size());
}
int DrapeSolver::FreeDofIndex(int vertex, int axis) const {
  DRAPELAB_CHECK(
      vertex >= 0 && vertex < static_cast<int>(impl_->free_slot.size()) && axis >= 0 && axis < 3,
      "FreeDofIndex out of range");
  const int s = impl_->free_slot[vertex];
  return s < 0 ? -1 : 3 * s + axis;
}
const std::vector<int>& DrapeSolver::free_vertices() const {
  return impl_->free_vertices;
}

Eigen::VectorXd DrapeSolver::SolveWithHessian(const Eigen::VectorXd& rhs) const {
  DRAPELAB_CHECK(
      impl_->has_factorization,
      "SolveWithHessian needs a successful Solve with options.factorize_at_solution first");
  DRAPELAB_CHECK(rhs.size() == num_free_dofs(),
                 "rhs has " << rhs.size() << " entries, expected " << num_free_dofs());
  Eigen::VectorXd y = Eigen::VectorXd::Zero(rhs.size());
  if (rhs.size() > 0) impl_->solver->Solve(rhs, y);
  return y;
}

Eigen::VectorXd DrapeSolver::ParameterGradientDerivative(MaterialParameter parameter) const {
  return impl_->FreeOf(impl_->energy->ParameterGradient(impl_->xyz, parameter));
}

Eigen::VectorXd DrapeSolver::EquilibriumDerivative(MaterialParameter parameter) const {
  return -SolveWithHessian(ParameterGradientDerivative(parameter));
}

DrapeResult SolveDrape(const DrapeProblem& problem, const StaticSolverOptions& options) {
  StaticSolverOptions o = options;
  o.factorize_at_solution = false;
  DrapeSolver solver(problem, o);
  DrapeResult result;
  result.summary = solver.Solve(problem.material, problem.mesh.xyz);
  result.mesh = problem.mesh;
  result.mesh.xyz = solver.xyz();
  return result;
}

DrapeResult SolveDrape(const Scene& scene, const StaticSolverOptions& options) {
  StaticSolverOptions o = options;
  o.max_iterations = scene.solve.max_iterations;
  o.gradient_tolerance_N = scene.solve.gradient_tolerance_N;
  return SolveDrape(BuildDrapeProblem(scene), o);
}

}  // namespace drapelab::sim
