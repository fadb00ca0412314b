# Every find_package of drapelab lives here.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
# OpenCV: the libraries link the components they use by name (opencv_core, ...), never all of
# ${OpenCV_LIBS}: imgcodecs (GDAL, GDCM, ...) is for the tests' comparisons only, videoio
# (GStreamer, FFmpeg, ...) for the video and camera sources.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc calib3d imgcodecs videoio)
# Image files (capture/image_io.h): PNG through libpng, JPEG through libjpeg(-turbo).
find_package(PNG REQUIRED)
find_package(JPEG REQUIRED)
find_package(Ceres 2 REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)

# CHOLMOD (SuiteSparse): Debian ships no CMake config for SuiteSparse 5, so find it directly.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
find_library(SUITESPARSE_CONFIG_LIBRARY suitesparseconfig REQUIRED)
if(NOT TARGET drapelab_ext::cholmod)
  add_library(drapelab_ext::cholmod INTERFACE IMPORTED)
  set_target_properties(drapelab_ext::cholmod PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${CHOLMOD_INCLUDE_DIR}"
    INTERFACE_LINK_LIBRARIES "${CHOLMOD_LIBRARY};${SUITESPARSE_CONFIG_LIBRARY}")
endif()

# libusb-1.0 (device discovery), through pkg-config.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)

if(NOT TARGET drapelab_ext::hdf5)
  add_library(drapelab_ext::hdf5 INTERFACE IMPORTED)
  set_target_properties(drapelab_ext::hdf5 PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${HDF5_INCLUDE_DIRS}"
    INTERFACE_LINK_LIBRARIES "${HDF5_C_LIBRARIES}"
    INTERFACE_COMPILE_DEFINITIONS "${HDF5_DEFINITIONS}")
endif()

if(DRAPELAB_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
if(DRAPELAB_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()
