#pragma once
/// Total potential energy of a DrapeProblem — the sum of the per-element kernels of
/// sim/energies.h over the mesh (stretch + shear per triangle, bend per interior edge), gravity
/// with lumped masses, obstacle penalties (sim/obstacles.h) and external nodal forces — with its
/// gradient and the Hessian assembled on the free DOFs.
#include <vector>

#include <Eigen/Core>

#include "core/material.h"
#include "core/types.h"
#include "sim/assembler.h"
#include "sim/energies.h"
#include "sim/static_solver.h"
#include "sim/strain.h"

namespace drapelab::sim {

/// The parts of the total energy, J. Gravity and external work are measured from the rest xyz of
/// the problem (E_g = −Σ m_v g·(x_v − x̄_v)) so that the total stays well scaled.
struct EnergyTerms {
  double stretch_shear_J = 0.0;
  double bend_J = 0.0;
  double gravity_J = 0.0;
  double contact_J = 0.0;
  double external_J = 0.0;
  double max_penetration_m = 0.0;
  double total_J() const { return stretch_shear_J + bend_J + gravity_J + contact_J + external_J; }
};

class ClothEnergy {
 public:
  /// Precomputes rest data of triangles and hinges and the lumped areas. `free_slot_of_vertex`
  /// (N, −1 pinned) is the DOF map of the Hessian (HessianAssembler).
  ClothEnergy(const DrapeProblem& problem, std::vector<int> free_slot_of_vertex);

  /// Energy at xyz (N×3, m). When `gradient` is given it receives the full 3N gradient (N,
  /// vertex-major, pinned entries included); when `hessian` is given (mode ≠ kNone) the assembler
  /// is zeroed and receives the Hessian on the free DOFs (N/m).
  EnergyTerms Evaluate(const MatrixX3d& xyz, const Material& material, Eigen::VectorXd* gradient,
                       HessianAssembler* hessian, HessianMode mode, int num_threads = 1) const;

  /// ∂(∇E)/∂θ, full 3N (N per SI unit of θ) at xyz: the elastic gradient with unit stiffness in
  /// parameter θ and all other stiffnesses zero (E is linear in each stiffness).
  Eigen::VectorXd ParameterGradient(const MatrixX3d& xyz, MaterialParameter parameter) const;

  const std::vector<Hinge>& hinges() const { return hinges_; }
  const std::vector<int>& free_slot_of_vertex() const { return free_slot_; }
  /// Lumped rest area per vertex (a third of each incident triangle), m².
  const Eigen::VectorXd& lumped_area_m2() const { return lumped_area_; }
  const DrapeProblem& problem() const { return problem_; }
  /// A new assembler with this energy's pattern.
  HessianAssembler MakeAssembler() const;

 private:
  void EvaluateRange(const MatrixX3d& xyz, const Material& material, int tri_begin, int tri_end,
                     int hinge_begin, int hinge_end, Eigen::VectorXd* gradient, double* values,
                     HessianAssembler* assembler, HessianMode mode, EnergyTerms& terms) const;

  DrapeProblem problem_;
  std::vector<int> free_slot_;
  std::vector<TriangleRest> triangle_rest_;
  std::vector<Hinge> hinges_;
  std::vector<HingeRest> hinge_rest_;
  std::vector<double> hinge_factor_;  ///< ½‖ē‖²/(Ā1+Ā2) per hinge, m⁰ (energy = B·this·θ²)
  Eigen::VectorXd lumped_area_;
  /// Contact points on the edges (DrapeProblem::contact_edge_samples = S, at t = k/(S+1) along
  /// each): each weighs as its two vertices on average, ½(ā_a + ā_b), so that the penalty's
  /// stiffness against a sharp rim, which touches the cloth along a line, does not fall as S rises.
  struct ContactEdge {
    int a = 0, b = 0;  ///< vertices
    int triangle = 0;  ///< a triangle holding the edge, for the Hessian's (a, b) block
    int pair = 0;      ///< that block's index in HessianAssembler::triangle_slots(triangle)
    double point_weight_m2 = 0;  ///< rest area each of its points weighs, m²
  };
  std::vector<ContactEdge> contact_edges_;
  /// Adds the edge points' contact (energy, gradient, Hessian on the free DOFs).
  void AddEdgeContact(const MatrixX3d& xyz, const Eigen::VectorXd& clearance_m, bool projected,
                      Eigen::VectorXd* gradient, HessianAssembler* hessian,
                      EnergyTerms& terms) const;
};

}  // namespace drapelab::sim
