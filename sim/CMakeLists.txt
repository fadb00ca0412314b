# drapelab_sim: Baraff–Witkin energies, solvers, scenes. Depends on core; CHOLMOD private.
file(GLOB DRAPELAB_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
drapelab_add_library(NAME sim
  SOURCES ${DRAPELAB_SIM_SOURCES}
  PUBLIC_DEPS drapelab::core
  PRIVATE_DEPS drapelab_ext::cholmod nlohmann_json::nlohmann_json Threads::Threads)
