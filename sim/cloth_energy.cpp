#include "sim/cloth_energy.h"

#include <algorithm>
#include <map>
#include <thread>
#include <utility>

#include "core/error.h"
#include "sim/element_kernels.h"
#include "sim/obstacles.h"

namespace drapelab::sim {

ClothEnergy::ClothEnergy(const DrapeProblem& problem, std::vector<int> free_slot_of_vertex)
    : problem_(problem), free_slot_(std::move(free_slot_of_vertex)) {
  const ClothMesh& mesh = problem_.mesh;
  const int n = mesh.num_vertices(), m = mesh.num_triangles();
  DRAPELAB_CHECK(static_cast<int>(free_slot_.size()) == n, "free slot map has the wrong size");
  triangle_rest_.resize(m);
  lumped_area_.setZero(n);
  for (int t = 0; t < m; ++t) {
    const int a = mesh.triangles(t, 0), b = mesh.triangles(t, 1), c = mesh.triangles(t, 2);
    triangle_rest_[t] = ComputeTriangleRest(mesh.uv.row(a).transpose(), mesh.uv.row(b).transpose(),
                                            mesh.uv.row(c).transpose());
    for (int k = 0; k < 3; ++k)
      lumped_area_[mesh.triangles(t, k)] += triangle_rest_[t].area_m2 / 3.0;
  }
  // The contact points on the edges (ContactEdge), each edge once.
  const int samples = problem_.obstacles.empty() ? 0 : problem_.contact_edge_samples;
  if (samples > 0) {
    std::map<std::pair<int, int>, size_t> edge_of;
    // Pair index in triangle_slots: (0,0) (0,1) (0,2) (1,1) (1,2) (2,2).
    constexpr int kPair[3][3] = {{0, 1, 2}, {1, 3, 4}, {2, 4, 5}};
    for (int t = 0; t < m; ++t)
      for (int k = 0; k < 3; ++k) {
        const int ka = k, kb = (k + 1) % 3;
        const int a = mesh.triangles(t, ka), b = mesh.triangles(t, kb);
        const auto key = std::minmax(a, b);
        if (!edge_of.try_emplace({key.first, key.second}, contact_edges_.size()).second) continue;
        ContactEdge e;
        e.a = a;
        e.b = b;
        e.triangle = t;
        e.pair = kPair[ka][kb];
        e.point_weight_m2 = 0.5 * (lumped_area_[a] + lumped_area_[b]);
        contact_edges_.push_back(e);
      }
  }
  hinges_ = BuildHinges(mesh);
  hinge_rest_.resize(hinges_.size());
  for (size_t h = 0; h < hinges_.size(); ++h) {
    const Hinge& e = hinges_[h];
    hinge_rest_[h] = ComputeHingeRest(mesh.uv.row(e.v0).transpose(), mesh.uv.row(e.v1).transpose(),
                                      mesh.uv.row(e.v2).transpose(), mesh.uv.row(e.v3).transpose());
    hinge_factor_.push_back(detail::HingeGeometricFactor(hinge_rest_[h]));
  }
}

HessianAssembler ClothEnergy::MakeAssembler() const {
  return HessianAssembler(free_slot_, problem_.mesh.triangles, hinges_);
}

void ClothEnergy::EvaluateRange(const MatrixX3d& xyz, const Material& material, int tri_begin,
                                int tri_end, int hinge_begin, int hinge_end,
                                Eigen::VectorXd* gradient, double* values,
                                HessianAssembler* assembler, HessianMode mode,
                                EnergyTerms& terms) const {
  // Fused assembly: the factored kernels of sim/element_kernels.h (the same math as
  // StretchShearEnergy / BendEnergy, which the finite-difference tests check) scattered block by
  // block into the CSC values, with no dense 9×9 / 12×12 element matrices.
  const MatrixX3i& tris = problem_.mesh.triangles;
  const TriangleStiffness k = StiffnessOf(material);
  const HessianMode kernel_mode = assembler ? mode : HessianMode::kNone;
  double* v = assembler ? (values ? values : assembler->matrix().values.data()) : nullptr;
  double* g = gradient ? gradient->data() : nullptr;
  auto X = [&xyz](int i) { return Vector3d(xyz(i, 0), xyz(i, 1), xyz(i, 2)); };
  const bool has_stretch_shear =
      k.stretch_u_N_m != 0.0 || k.stretch_v_N_m != 0.0 || k.shear_N_m != 0.0;
  for (int t = tri_begin; t < tri_end && has_stretch_shear; ++t) {
    const int vt[3] = {tris(t, 0), tris(t, 1), tris(t, 2)};
    const TriangleRest& rest = triangle_rest_[t];
    const Vector3d& al = rest.alpha_1_m;
    const Vector3d& be = rest.beta_1_m;
    const detail::StretchShearFactors f =
        detail::ComputeStretchShear(rest, k, X(vt[0]), X(vt[1]), X(vt[2]), kernel_mode);
    terms.stretch_shear_J += f.energy_J;
    if (g) {
      for (int i = 0; i < 3; ++i) {
        Eigen::Map<Vector3d>(g + 3 * vt[i]) += al[i] * f.gu + be[i] * f.gv;
      }
    }
    if (!v) continue;
    const HessianAssembler::ElementSlots<3>& slots = assembler->triangle_slots(t);
    Vector3d sg[3];
    for (int i = 0; i < 3; ++i) sg[i] = al[i] * f.wv + be[i] * f.wu;
    int p = 0;
    for (int i = 0; i < 3; ++i) {
      for (int j = i; j < 3; ++j, ++p) {
        if (slots.pair[p].position < 0) continue;
        // H_ij of sim/element_kernels.h, entry by entry (no 3×3 temporary).
        const double aa = al[i] * al[j], bb = be[i] * be[j];
        const double diagonal = f.iu * aa + f.iv * bb + f.iuv * (al[i] * be[j] + be[i] * al[j]);
        const Vector3d si = f.shear_a * sg[i];
        const Vector3d& sj = sg[j];
        HessianAssembler::AddBlock(
            slots.pair[p],
            [&](int r, int c) {
              return aa * f.U(r, c) + bb * f.V(r, c) + si[r] * sj[c] + (r == c ? diagonal : 0.0);
            },
            v);
      }
    }
  }
  for (int h = hinge_begin; h < hinge_end; ++h) {
    const Hinge& hg = hinges_[h];
    const HingeRest& rest = hinge_rest_[h];
    const double B = HingeBendingRigidity(rest, material);
    if (B == 0.0) continue;
    if (v && mode == HessianMode::kExact) {  // needs ∂²θ: the dense kernel
      const HingeEnergy e =
          BendEnergy(hinge_rest_[h], B, X(hg.v0), X(hg.v1), X(hg.v2), X(hg.v3), kernel_mode);
      terms.bend_J += e.energy_J;
      if (g) {
        const int vh[4] = {hg.v0, hg.v1, hg.v2, hg.v3};
        for (int q = 0; q < 4; ++q)
          Eigen::Map<Vector3d>(g + 3 * vh[q]) += e.gradient_N.segment<3>(3 * q);
      }
      assembler->AddHinge(h, e.hessian_N_m, v);
      continue;
    }
    const int vh[4] = {hg.v0, hg.v1, hg.v2, hg.v3};
    const detail::DihedralGradient d =
        detail::ComputeDihedralGradient(X(vh[0]), X(vh[1]), X(vh[2]), X(vh[3]));
    const double K = B * hinge_factor_[h];
    terms.bend_J += K * d.angle_rad * d.angle_rad;
    if (g) {
      const double c = 2.0 * K * d.angle_rad;
      for (int q = 0; q < 4; ++q) Eigen::Map<Vector3d>(g + 3 * vh[q]) += c * d.g[q];
    }
    if (!v) continue;
    // Gauss–Newton: 2K ∇θ ∇θᵀ, block (a, b) = 2K g_a g_bᵀ.
    const HessianAssembler::ElementSlots<4>& slots = assembler->hinge_slots(h);
    int p = 0;
    for (int a = 0; a < 4; ++a) {
      const Vector3d ga = (2.0 * K) * d.g[a];
      for (int b = a; b < 4; ++b, ++p) {
        if (slots.pair[p].position < 0) continue;
        const Vector3d& gb = d.g[b];
        HessianAssembler::AddBlock(
            slots.pair[p], [&](int r, int c) { return ga[r] * gb[c]; }, v);
      }
    }
  }
}

EnergyTerms ClothEnergy::Evaluate(const MatrixX3d& xyz, const Material& material,
                                  Eigen::VectorXd* gradient, HessianAssembler* hessian,
                                  HessianMode mode, int num_threads) const {
  const int n = problem_.mesh.num_vertices();
  if (mode == HessianMode::kNone) hessian = nullptr;
  if (gradient) gradient->setZero(3 * n);
  if (hessian) hessian->SetZero();
  const int m = problem_.mesh.num_triangles();
  const int nh = static_cast<int>(hinges_.size());
  EnergyTerms terms;
  if (num_threads <= 1 || m < 2000) {
    EvaluateRange(xyz, material, 0, m, 0, nh, gradient, nullptr, hessian, mode, terms);
  } else {
    // Two halves: the second thread writes its own gradient and Hessian values, summed after.
    EnergyTerms terms2;
    Eigen::VectorXd gradient2;
    std::vector<double> values2;
    if (gradient) gradient2.setZero(3 * n);
    if (hessian) values2.assign(hessian->matrix().values.size(), 0.0);
    std::thread worker([&] {
      EvaluateRange(xyz, material, m / 2, m, nh / 2, nh, gradient ? &gradient2 : nullptr,
                    hessian ? values2.data() : nullptr, hessian, mode, terms2);
    });
    EvaluateRange(xyz, material, 0, m / 2, 0, nh / 2, gradient, nullptr, hessian, mode, terms);
    worker.join();
    terms.stretch_shear_J += terms2.stretch_shear_J;
    terms.bend_J += terms2.bend_J;
    if (gradient) *gradient += gradient2;
    if (hessian) {
      std::vector<double>& v = hessian->matrix().values;
      for (size_t i = 0; i < v.size(); ++i) v[i] += values2[i];
    }
  }

  // Per-vertex terms: gravity, external forces, obstacles.
  const MatrixX3d& rest_xyz = problem_.mesh.xyz;
  const bool has_external = problem_.external_force_N.rows() == n;
  const bool projected = mode != HessianMode::kExact;
  const bool has_attraction = problem_.attraction_stiffness_N_m.size() == n;
  // Each vertex's distance to the nearest obstacle (m; for the edge points' quick rejection).
  Eigen::VectorXd clearance_m;
  if (!contact_edges_.empty()) clearance_m.resize(n);
  for (int v = 0; v < n; ++v) {
    const Vector3d x(xyz(v, 0), xyz(v, 1), xyz(v, 2));
    const Vector3d dx = x - rest_xyz.row(v).transpose();
    const double mass = material.density_kg_m2 * lumped_area_[v];
    terms.gravity_J -= mass * problem_.gravity_m_s2.dot(dx);
    if (gradient) gradient->segment<3>(3 * v) -= mass * problem_.gravity_m_s2;
    if (has_external) {
      const Vector3d f = problem_.external_force_N.row(v).transpose();
      terms.external_J -= f.dot(dx);
      if (gradient) gradient->segment<3>(3 * v) -= f;
    }
    if (has_attraction && problem_.attraction_stiffness_N_m[v] > 0.0) {
      const double k = problem_.attraction_stiffness_N_m[v];
      const Vector3d d = x - problem_.attraction_xyz_m.row(v).transpose();
      terms.external_J += 0.5 * k * d.squaredNorm();
      if (gradient) gradient->segment<3>(3 * v) += k * d;
      if (hessian && free_slot_[v] >= 0)
        hessian->AddDiagonalBlock(free_slot_[v], k * Eigen::Matrix3d::Identity());
    }
    if (!problem_.obstacles.empty()) {
      const ContactEnergy c = VertexContactEnergy(
          problem_.obstacles, problem_.contact_stiffness_N_m3, lumped_area_[v], x, projected);
      if (clearance_m.size() > 0) clearance_m[v] = c.clearance_m;
      if (c.energy_J > 0) {
        terms.contact_J += c.energy_J;
        terms.max_penetration_m = std::max(terms.max_penetration_m, c.max_penetration_m);
        if (gradient) gradient->segment<3>(3 * v) += c.gradient_N;
        if (hessian && free_slot_[v] >= 0) hessian->AddDiagonalBlock(free_slot_[v], c.hessian_N_m);
      }
    }
  }
  if (!contact_edges_.empty())
    AddEdgeContact(xyz, clearance_m, projected, gradient, hessian, terms);
  return terms;
}

void ClothEnergy::AddEdgeContact(const MatrixX3d& xyz, const Eigen::VectorXd& clearance_m,
                                 bool projected, Eigen::VectorXd* gradient,
                                 HessianAssembler* hessian, EnergyTerms& terms) const {
  const int samples = problem_.contact_edge_samples;
  for (const ContactEdge& e : contact_edges_) {
    const Vector3d xa = xyz.row(e.a).transpose(), xb = xyz.row(e.b).transpose();
    const double length = (xb - xa).norm();
    // The signed distance is 1-Lipschitz: a point at t along the edge is at least
    // max(φ_a − t L, φ_b − (1 − t) L) from every obstacle.
    if (clearance_m[e.a] > length || clearance_m[e.b] > length) continue;
    for (int k = 1; k <= samples; ++k) {
      const double t = static_cast<double>(k) / (samples + 1);
      if (clearance_m[e.a] > t * length || clearance_m[e.b] > (1 - t) * length) continue;
      const Vector3d x = (1 - t) * xa + t * xb;
      const ContactEnergy c = VertexContactEnergy(
          problem_.obstacles, problem_.contact_stiffness_N_m3, e.point_weight_m2, x, projected);
      if (!(c.energy_J > 0)) continue;
      terms.contact_J += c.energy_J;
      terms.max_penetration_m = std::max(terms.max_penetration_m, c.max_penetration_m);
      // x = (1 − t) x_a + t x_b: the point's gradient and Hessian carried to its two vertices.
      if (gradient) {
        gradient->segment<3>(3 * e.a) += (1 - t) * c.gradient_N;
        gradient->segment<3>(3 * e.b) += t * c.gradient_N;
      }
      if (!hessian) continue;
      const int sa = free_slot_[e.a], sb = free_slot_[e.b];
      if (sa >= 0) hessian->AddDiagonalBlock(sa, (1 - t) * (1 - t) * c.hessian_N_m);
      if (sb >= 0) hessian->AddDiagonalBlock(sb, t * t * c.hessian_N_m);
      const Matrix3d off = (1 - t) * t * c.hessian_N_m;  // symmetric
      HessianAssembler::AddBlock(
          hessian->triangle_slots(e.triangle).pair[e.pair],
          [&](int r, int col) { return off(r, col); }, hessian->matrix().values.data());
    }
  }
}

Eigen::VectorXd ClothEnergy::ParameterGradient(const MatrixX3d& xyz,
                                               MaterialParameter parameter) const {
  Material unit;
  unit.stretch_u_N_m = unit.stretch_v_N_m = unit.shear_N_m = unit.bend_u_Nm = unit.bend_v_Nm = 0.0;
  Set(unit, parameter, 1.0);
  const int n = problem_.mesh.num_vertices();
  Eigen::VectorXd g = Eigen::VectorXd::Zero(3 * n);
  EnergyTerms terms;
  EvaluateRange(xyz, unit, 0, problem_.mesh.num_triangles(), 0, static_cast<int>(hinges_.size()),
                &g, nullptr, nullptr, HessianMode::kNone, terms);
  return g;
}

}  // namespace drapelab::sim
