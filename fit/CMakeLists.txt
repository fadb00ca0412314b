# drapelab_fit: Ceres estimation of material parameters. Depends on core, sim; Ceres.
file(GLOB DRAPELAB_FIT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
drapelab_add_library(NAME fit
  SOURCES ${DRAPELAB_FIT_SOURCES}
  PUBLIC_DEPS drapelab::core drapelab::sim
  PRIVATE_DEPS Ceres::ceres nlohmann_json::nlohmann_json)
