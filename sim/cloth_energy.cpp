#include "sim/cloth_energy.h"

#include <algorithm>
#include <thread>

#include "core/error.h"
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
  hinges_ = BuildHinges(mesh);
  hinge_rest_.resize(hinges_.size());
  for (size_t h = 0; h < hinges_.size(); ++h) {
    const Hinge& e = hinges_[h];
    hinge_rest_[h] = ComputeHingeRest(mesh.uv.row(e.v0).transpose(), mesh.uv.row(e.v1).transpose(),
                                      mesh.uv.row(e.v2).transpose(), mesh.uv.row(e.v3).transpose());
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
  const MatrixX3i& tris = problem_.mesh.triangles;
  const TriangleStiffness k = StiffnessOf(material);
  const HessianMode kernel_mode = assembler ? mode : HessianMode::kNone;
  auto X = [&xyz](int v) { return Vector3d(xyz(v, 0), xyz(v, 1), xyz(v, 2)); };
  for (int t = tri_begin; t < tri_end; ++t) {
    const int a = tris(t, 0), b = tris(t, 1), c = tris(t, 2);
    const TriangleEnergy e =
        StretchShearEnergy(triangle_rest_[t], k, X(a), X(b), X(c), kernel_mode);
    terms.stretch_shear_J += e.energy_J;
    if (gradient) {
      gradient->segment<3>(3 * a) += e.gradient_N.segment<3>(0);
      gradient->segment<3>(3 * b) += e.gradient_N.segment<3>(3);
      gradient->segment<3>(3 * c) += e.gradient_N.segment<3>(6);
    }
    if (assembler) assembler->AddTriangle(t, e.hessian_N_m, values);
  }
  for (int h = hinge_begin; h < hinge_end; ++h) {
    const Hinge& g = hinges_[h];
    const double B = HingeBendingRigidity(hinge_rest_[h], material);
    if (B == 0.0) continue;
    const HingeEnergy e =
        BendEnergy(hinge_rest_[h], B, X(g.v0), X(g.v1), X(g.v2), X(g.v3), kernel_mode);
    terms.bend_J += e.energy_J;
    if (gradient) {
      const int v[4] = {g.v0, g.v1, g.v2, g.v3};
      for (int q = 0; q < 4; ++q) gradient->segment<3>(3 * v[q]) += e.gradient_N.segment<3>(3 * q);
    }
    if (assembler) assembler->AddHinge(h, e.hessian_N_m, values);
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
    if (!problem_.obstacles.empty()) {
      const ContactEnergy c = VertexContactEnergy(
          problem_.obstacles, problem_.contact_stiffness_N_m3, lumped_area_[v], x, projected);
      if (c.energy_J > 0) {
        terms.contact_J += c.energy_J;
        terms.max_penetration_m = std::max(terms.max_penetration_m, c.max_penetration_m);
        if (gradient) gradient->segment<3>(3 * v) += c.gradient_N;
        if (hessian && free_slot_[v] >= 0) hessian->AddDiagonalBlock(free_slot_[v], c.hessian_N_m);
      }
    }
  }
  return terms;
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
