# drapelab_capture: sources, calibration, rectification, matching, validation, segmentation.
# Depends on core; OpenCV; libusb, libpng and libjpeg private.
file(GLOB DRAPELAB_CAPTURE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
drapelab_add_library(NAME capture
  SOURCES ${DRAPELAB_CAPTURE_SOURCES}
  PUBLIC_DEPS drapelab::core opencv_core opencv_imgproc opencv_calib3d opencv_videoio
  PRIVATE_DEPS PkgConfig::LIBUSB PNG::PNG JPEG::JPEG)
target_include_directories(drapelab_capture SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
