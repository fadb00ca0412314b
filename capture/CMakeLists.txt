# drapelab_capture: sources, calibration, rectification, matching, validation, segmentation.
# Depends on core; OpenCV; libusb private.
file(GLOB DRAPELAB_CAPTURE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
drapelab_add_library(NAME capture
  SOURCES ${DRAPELAB_CAPTURE_SOURCES}
  PUBLIC_DEPS drapelab::core ${OpenCV_LIBS}
  PRIVATE_DEPS PkgConfig::LIBUSB)
target_include_directories(drapelab_capture SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
