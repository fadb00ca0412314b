# GoogleTest suite: tests/<module>/<file>_test.cpp mirrors <module>/<file>.h; ctest names
# "<module>/<name>". Slow tests carry the label "slow".
add_library(drapelab_testing STATIC testing/test_utils.cpp)
target_include_directories(drapelab_testing PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(drapelab_testing PUBLIC drapelab::core GTest::gtest)
target_compile_definitions(drapelab_testing PUBLIC
  DRAPELAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  DRAPELAB_BINARY_DIR="${PROJECT_BINARY_DIR}"
  DRAPELAB_EXECUTABLE="$<TARGET_FILE:drapelab>")

foreach(module core sim capture measure fit datasets apps e2e)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
