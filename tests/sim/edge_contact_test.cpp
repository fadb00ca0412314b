// Contact on the mesh edges (DrapeProblem::contact_edge_samples): the energy's gradient and
// Hessian against finite differences where edges straddle a disk's rim, and a coarse strip hung
// over a sharp rim, which with vertex contact alone the edges pass through.
#include <cmath>
#include <cstdio>
#include <vector>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "core/error.h"
#include "sim/assembler.h"
#include "sim/cloth_energy.h"
#include "sim/obstacles.h"
#include "sim/scene.h"
#include "sim/static_solver.h"

namespace drapelab::sim {
namespace {

Eigen::MatrixXd Dense(const SymmetricCsc& A) {
  Eigen::MatrixXd D = Eigen::MatrixXd::Zero(A.n, A.n);
  for (int c = 0; c < A.n; ++c)
    for (int k = A.col_ptr[c]; k < A.col_ptr[c + 1]; ++k) {
      D(A.row_index[k], c) = A.values[k];
      D(c, A.row_index[k]) = A.values[k];
    }
  return D;
}

// Deepest point of any mesh edge inside the obstacle (m), each edge sampled every 0.1 mm.
double MaxEdgePenetration(const MatrixX3d& xyz, const MatrixX3i& triangles, const Obstacle& o) {
  double deepest = 0;
  for (int t = 0; t < triangles.rows(); ++t)
    for (int k = 0; k < 3; ++k) {
      const Vector3d a = xyz.row(triangles(t, k)).transpose();
      const Vector3d b = xyz.row(triangles(t, (k + 1) % 3)).transpose();
      const int n = std::max(2, static_cast<int>((b - a).norm() / 1e-4));
      for (int q = 0; q <= n; ++q)
        deepest = std::max(deepest, -ComputeSignedDistance(o, a + (b - a) * q / n).phi_m);
    }
  return deepest;
}

// A 10 × 4 cm strip at 1 cm spacing hanging across a disk of radius 5 cm (top face z = 0),
// pinned along its middle line on the disk; vertices at u = 0, 1, ... cm, the rim at 5.5 cm from
// the strip's pinned edge, between two columns.
Scene StripOverRim(int edge_samples) {
  Scene s;
  s.cloth.width_m = 0.10;
  s.cloth.height_m = 0.04;
  s.cloth.spacing_m = 0.01;
  s.material.stretch_u_N_m = s.material.stretch_v_N_m = 500;
  s.material.shear_N_m = 20;
  s.material.bend_u_Nm = s.material.bend_v_Nm = 2e-5;
  s.gravity_m_s2 = Vector3d(0, 0, -9.81);
  s.placement.origin_m = Vector3d(-0.055, -0.02, 0.0005);
  s.placement.u_axis = Vector3d::UnitX();
  s.placement.v_axis = Vector3d::UnitY();
  PinSpec pin;
  pin.u_range_m = Vector2d(0.0, 0.0);
  pin.v_range_m = Vector2d(0.0, 0.04);
  s.pins = {pin};
  Obstacle disk;
  disk.type = ObstacleType::kDisk;
  disk.center_m = Vector3d(-0.055, 0, 0);
  disk.normal = Vector3d::UnitZ();
  disk.radius_m = 0.055;
  disk.thickness_m = 0.005;
  s.obstacles = {disk};
  s.solve.contact_edge_samples = edge_samples;
  return s;
}

TEST(EdgeContact, GradientAndHessianMatchFiniteDifferences) {
  // The strip bent down over the rim by hand, so that edges cross it inside the disk. The rim
  // moved 0.3 mm off the middle of an edge, where a point would lie on it (the Hessian of the
  // penalty jumps there).
  Scene s = StripOverRim(3);
  s.obstacles[0].center_m.x() -= 0.0003;
  DrapeProblem p = BuildDrapeProblem(s);
  p.pinned_vertices.clear();
  p.pinned_xyz_m.resize(0, 3);
  const int n = p.mesh.num_vertices();
  for (int v = 0; v < n; ++v) {
    const double x = p.mesh.xyz(v, 0);
    if (x > 0) p.mesh.xyz(v, 2) = -0.8 * x + 0.0005 * std::sin(40 * p.mesh.xyz(v, 1));
  }
  std::vector<int> slot(n);
  for (int v = 0; v < n; ++v) slot[v] = v;
  const ClothEnergy energy(p, slot);
  const MatrixX3d x0 = p.mesh.xyz;
  Eigen::VectorXd g;
  HessianAssembler H = energy.MakeAssembler();
  const EnergyTerms terms = energy.Evaluate(x0, p.material, &g, &H, HessianMode::kExact);
  // Vertex contact alone would see far less: the edges are what is inside.
  DrapeProblem vertices_only = p;
  vertices_only.contact_edge_samples = 0;
  const EnergyTerms terms0 = ClothEnergy(vertices_only, slot)
                                 .Evaluate(x0, p.material, nullptr, nullptr, HessianMode::kNone);
  std::printf("contact energy %.3e J with edge points, %.3e J at the vertices alone\n",
              terms.contact_J, terms0.contact_J);
  ASSERT_GT(terms.contact_J, 2 * terms0.contact_J);
  const Eigen::MatrixXd D = Dense(H.matrix());
  auto flat = [&](const MatrixX3d& x) {
    Eigen::VectorXd f(3 * n);
    for (int v = 0; v < n; ++v) f.segment<3>(3 * v) = x.row(v).transpose();
    return f;
  };
  auto unflat = [&](const Eigen::VectorXd& f) {
    MatrixX3d x(n, 3);
    for (int v = 0; v < n; ++v) x.row(v) = f.segment<3>(3 * v).transpose();
    return x;
  };
  const Eigen::VectorXd f0 = flat(x0);
  const double h = 1e-7;
  double worst_g = 0, worst_h = 0, scale_g = 0, scale_h = 0;
  for (int dof = 0; dof < 3 * n; ++dof) {
    Eigen::VectorXd fp = f0, fm = f0;
    fp[dof] += h;
    fm[dof] -= h;
    Eigen::VectorXd gp, gm;
    const double ep =
        energy.Evaluate(unflat(fp), p.material, &gp, nullptr, HessianMode::kNone).total_J();
    const double em =
        energy.Evaluate(unflat(fm), p.material, &gm, nullptr, HessianMode::kNone).total_J();
    worst_g = std::max(worst_g, std::abs((ep - em) / (2 * h) - g[dof]));
    scale_g = std::max(scale_g, std::abs(g[dof]));
    const Eigen::VectorXd column = (gp - gm) / (2 * h);
    worst_h = std::max(worst_h, (column - D.col(dof)).cwiseAbs().maxCoeff());
    scale_h = std::max(scale_h, D.col(dof).cwiseAbs().maxCoeff());
  }
  std::printf("gradient mismatch %.2e of %.2e N, Hessian mismatch %.2e of %.2e N/m\n", worst_g,
              scale_g, worst_h, scale_h);
  EXPECT_LT(worst_g, 1e-6 * scale_g);
  EXPECT_LT(worst_h, 1e-5 * scale_h);
}

TEST(EdgeContact, AStripHungOverASharpRimDoesNotPassThroughIt) {
  // A segment between two contact points a gap g apart, bent about the rim by at most 90°, sinks
  // at most g / (2√2) below it (points g/2 either side); add the penalty's own penetration.
  double deepest_vertices_only = 0;
  for (int samples : {0, 1, 3, 7, 15}) {
    const Scene s = StripOverRim(samples);
    const DrapeProblem p = BuildDrapeProblem(s);
    const DrapeResult r = SolveDrape(p, {});
    ASSERT_TRUE(r.summary.IsSolutionUsable()) << r.summary.BriefReport();
    const double deepest = MaxEdgePenetration(r.mesh.xyz, r.mesh.triangles, s.obstacles[0]);
    const double gap_m = s.cloth.spacing_m / (samples + 1);
    std::printf(
        "%2d points per edge (%.2f mm apart): deepest edge point %.3f mm inside the disk, "
        "the penalty's own %.3f mm\n",
        samples, 1e3 * gap_m, 1e3 * deepest, 1e3 * r.summary.max_penetration_m);
    if (samples == 0) {
      deepest_vertices_only = deepest;
      EXPECT_GT(deepest, 1e-3);  // the edge across the rim cuts through it
    } else {
      EXPECT_LT(deepest, gap_m / (2 * std::sqrt(2.0)) + r.summary.max_penetration_m);
    }
    if (samples == 15) {
      EXPECT_LT(deepest, 0.2 * deepest_vertices_only);
    }
  }
}

TEST(EdgeContact, TheNumberOfPointsIsChecked) {
  DrapeProblem p = BuildDrapeProblem(StripOverRim(3));
  p.contact_edge_samples = -1;
  EXPECT_THROW(p.Validate(), InputError);
  p.contact_edge_samples = 65;
  EXPECT_THROW(p.Validate(), InputError);
}

}  // namespace
}  // namespace drapelab::sim
