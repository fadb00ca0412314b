cmake_minimum_required(VERSION 3.20)
project(drapelab VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Measure a real cloth from stereo images and estimate its material parameters")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DRAPELAB_BUILD_TESTS "Build the GoogleTest suite" ON)
option(DRAPELAB_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(DRAPELAB_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(DRAPELAB_WERROR "Treat compiler warnings as errors" OFF)
option(DRAPELAB_NATIVE "Optimise for this machine's CPU (-march=native)" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
  set(CMAKE_C_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
# Before the modules: their install() rules use CMAKE_INSTALL_INCLUDEDIR/LIBDIR, which must be
# set already on the first configure of a fresh build folder.
include(GNUInstallDirs)
include(Dependencies)
include(DrapelabHelpers)

# Modules, in layering order (ARCHITECTURE.md).
add_subdirectory(core)
add_subdirectory(sim)
add_subdirectory(capture)
add_subdirectory(measure)
add_subdirectory(fit)
add_subdirectory(datasets)
add_subdirectory(apps)

if(DRAPELAB_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DRAPELAB_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

# Installable, exported CMake package: find_package(drapelab) then drapelab::core etc.
include(CMakePackageConfigHelpers)
install(EXPORT drapelabTargets NAMESPACE drapelab:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/drapelab)
configure_package_config_file(cmake/drapelabConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/drapelabConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/drapelab)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/drapelabConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/drapelabConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/drapelabConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/drapelab)
