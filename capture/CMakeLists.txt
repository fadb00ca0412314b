# drapelab_capture: sources, calibration, rectification, matching, validation, segmentation.
# Depends on core; OpenCV (core, imgproc, calib3d); libusb, libpng, libjpeg private. OpenCV's
# videoio is not linked: the video and camera sources reach it through the plugin below,
# opened with dlopen when they are first used (capture/video_plugin.h).
file(GLOB DRAPELAB_CAPTURE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
drapelab_add_library(NAME capture
  SOURCES ${DRAPELAB_CAPTURE_SOURCES}
  PUBLIC_DEPS drapelab::core opencv_core opencv_imgproc opencv_calib3d
  PRIVATE_DEPS PkgConfig::LIBUSB PNG::PNG JPEG::JPEG ${CMAKE_DL_LIBS})
target_include_directories(drapelab_capture SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})

# The video plugin drapelab_video.so: a module (never linked, only dlopen'ed), built next to the
# drapelab executable and installed in <libdir>/drapelab/. LoadVideoPlugin looks there, relative
# to the running executable, at the install prefix, and at the build tree's copy.
set(DRAPELAB_VIDEO_PLUGIN_DIR ${CMAKE_INSTALL_LIBDIR}/drapelab)
add_library(drapelab_video MODULE ${CMAKE_CURRENT_SOURCE_DIR}/video/drapelab_video.cpp)
set_target_properties(drapelab_video PROPERTIES
  PREFIX ""
  OUTPUT_NAME drapelab_video
  LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/apps
  CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON)
target_include_directories(drapelab_video PRIVATE ${PROJECT_SOURCE_DIR})
target_include_directories(drapelab_video SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(drapelab_video PRIVATE opencv_core opencv_imgcodecs opencv_videoio)
if(NOT DRAPELAB_SANITIZE)  # the sanitizers' symbols come from the executable
  target_link_options(drapelab_video PRIVATE -Wl,--no-undefined)
endif()
drapelab_apply_common(drapelab_video)
install(TARGETS drapelab_video LIBRARY DESTINATION ${DRAPELAB_VIDEO_PLUGIN_DIR})

set(DRAPELAB_VIDEO_PLUGIN_FULL_DIR ${CMAKE_INSTALL_FULL_LIBDIR}/drapelab)
file(RELATIVE_PATH DRAPELAB_VIDEO_PLUGIN_FROM_BINDIR ${CMAKE_INSTALL_FULL_BINDIR}
     ${DRAPELAB_VIDEO_PLUGIN_FULL_DIR})
target_compile_definitions(drapelab_capture PRIVATE
  DRAPELAB_VIDEO_PLUGIN_FROM_BINDIR="${DRAPELAB_VIDEO_PLUGIN_FROM_BINDIR}"
  DRAPELAB_VIDEO_PLUGIN_INSTALLED="${DRAPELAB_VIDEO_PLUGIN_FULL_DIR}/drapelab_video.so"
  DRAPELAB_VIDEO_PLUGIN_BUILT="$<TARGET_FILE:drapelab_video>")
