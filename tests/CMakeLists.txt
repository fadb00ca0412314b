# GoogleTest suite. Every tests/<module>/<name>_test.cpp becomes the executable
# test_<module>_<name>, registered with ctest as "<module>/<name>" (module ∈ core, sim,
# capture, measure, fit, datasets, apps, e2e). A test file whose name ends in "_slow_test.cpp"
# gets the ctest label "slow" (skip with `ctest -LE slow`).
add_library(drapelab_testing STATIC testing/test_utils.cpp)
target_include_directories(drapelab_testing PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(drapelab_testing PUBLIC drapelab::core GTest::gtest)
target_compile_definitions(drapelab_testing PUBLIC
  DRAPELAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  DRAPELAB_BINARY_DIR="${PROJECT_BINARY_DIR}"
  DRAPELAB_EXECUTABLE="$<TARGET_FILE:drapelab>")

# Tests that assert a target the code does not meet yet. They stay registered and runnable
# (`ctest -L known_failure`), carry the label "known_failure", and scripts/test.sh (CI) leaves
# them out and lists them. Each names the open issue that tracks it.
# None since session 20 (issue 6's corner_fold reached 464/473 found).
set(DRAPELAB_KNOWN_FAILURES)

set(DRAPELAB_ALL_LIBS drapelab::datasets drapelab::fit drapelab::measure drapelab::capture
    drapelab::sim drapelab::core)
# The tests may read and write images with OpenCV's imgcodecs and videoio (to compare with ours
# and to make test videos), and craft PNG and JPEG files with libpng and libjpeg directly; the
# libraries and the CLI link none of them.
set(DRAPELAB_TEST_IMAGE_LIBS opencv_imgcodecs opencv_videoio PNG::PNG JPEG::JPEG)
foreach(module core sim capture measure fit datasets apps e2e)
  file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/*_test.cpp)
  foreach(src ${test_sources})
    get_filename_component(name ${src} NAME_WE)
    string(REGEX REPLACE "_test$" "" name ${name})
    set(labels "")
    if(name MATCHES "_slow$")
      list(APPEND labels slow)
    endif()
    if("${module}/${name}" IN_LIST DRAPELAB_KNOWN_FAILURES)
      list(APPEND labels known_failure)
    endif()
    drapelab_add_test(MODULE ${module} NAME ${name} SOURCES ${src}
      DEPS ${DRAPELAB_ALL_LIBS} ${DRAPELAB_TEST_IMAGE_LIBS} GTest::gmock nlohmann_json::nlohmann_json LABELS ${labels})
  endforeach()
endforeach()
