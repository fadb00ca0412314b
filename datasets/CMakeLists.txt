# drapelab_datasets: HDF5 store, synthetic drape + stereo renderer, bundled samples.
# Depends on core, sim, capture, measure; HDF5 private.
file(GLOB DRAPELAB_DATASETS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
drapelab_add_library(NAME datasets
  SOURCES ${DRAPELAB_DATASETS_SOURCES}
  PUBLIC_DEPS drapelab::core drapelab::sim drapelab::capture drapelab::measure
  PRIVATE_DEPS drapelab_ext::hdf5 nlohmann_json::nlohmann_json)
target_compile_definitions(drapelab_datasets PRIVATE
  DRAPELAB_DATASETS_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
