drapelab_add_library(NAME core
  SOURCES
    atomic_file.cpp
    cloth_mesh.cpp
    error.cpp
    grid_spec.cpp
    material.cpp
    memory_policy.cpp
    mesh_io.cpp
    stereo_calibration.cpp
    shadow.cpp
    units.cpp
  PUBLIC_DEPS Eigen3::Eigen)
