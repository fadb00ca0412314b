// Uses the installed headers and libraries: core (mesh, units, PLY) and datasets (HDF5).
// Prints "consumer ok <vertices> <triangles>" and exits 0 when everything round-trips.
#include <cstdio>
#include <filesystem>

#include "core/cloth_mesh.h"
#include "core/mesh_io.h"
#include "core/units.h"
#include "datasets/h5_store.h"

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  const std::filesystem::path dir = argv[1];
  const drapelab::ClothMesh mesh = drapelab::ClothMesh::FromRectangle(0.42, 0.5, 0.02);
  drapelab::datasets::WriteMeshFile(dir / "consumer_mesh.h5", mesh);
  const drapelab::ClothMesh back = drapelab::datasets::ReadMeshFile(dir / "consumer_mesh.h5");
  drapelab::WritePly(dir / "consumer_mesh.ply", back);
  const drapelab::ClothMesh ply = drapelab::ReadPly(dir / "consumer_mesh.ply");
  const double b_uNm = drapelab::units::SIBendingToFast(
      drapelab::units::BendingRigidityFromBendingLength(0.168, 0.015));
  const bool ok = ply.num_vertices() == mesh.num_vertices() &&
                  ply.num_triangles() == mesh.num_triangles() && (ply.uv - mesh.uv).norm() == 0 &&
                  b_uNm > 5.55 && b_uNm < 5.57;
  std::printf("consumer %s %d %d\n", ok ? "ok" : "MISMATCH", ply.num_vertices(),
              ply.num_triangles());
  return ok ? 0 : 1;
}
