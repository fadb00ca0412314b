# drapelab_measure: grid detection, (i,j) labels, 3D corners, ClothMesh from a capture.
file(GLOB DRAPELAB_MEASURE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
drapelab_add_library(NAME measure
  SOURCES ${DRAPELAB_MEASURE_SOURCES}
  PUBLIC_DEPS drapelab::core drapelab::capture opencv_core opencv_imgproc opencv_calib3d
  PRIVATE_DEPS nlohmann_json::nlohmann_json)
