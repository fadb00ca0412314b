# Helpers so that every drapelab target is declared the same way.

set(DRAPELAB_WARNING_FLAGS -Wall -Wextra -Wpedantic -Wno-sign-compare)
if(DRAPELAB_WERROR)
  list(APPEND DRAPELAB_WARNING_FLAGS -Werror)
endif()

function(drapelab_apply_common target)
  target_compile_options(${target} PRIVATE ${DRAPELAB_WARNING_FLAGS})
  if(DRAPELAB_NATIVE)
    target_compile_options(${target} PRIVATE -march=native)
  endif()
  if(DRAPELAB_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=address,undefined -fno-omit-frame-pointer)
    target_link_options(${target} PRIVATE -fsanitize=address,undefined)
  endif()
endfunction()

# drapelab_add_library(NAME name SOURCES ... PUBLIC_DEPS ... PRIVATE_DEPS ...)
# Declares static library drapelab_<name> with alias drapelab::<name>; headers are included
# as "<name>/file.h" from the source root.
function(drapelab_add_library)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  set(target drapelab_${ARG_NAME})
  if(NOT ARG_SOURCES)
    # A module whose sources have not been written yet still links (its dependencies hold).
    file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/${ARG_NAME}_empty.cpp "// no sources yet\n")
    set(ARG_SOURCES ${CMAKE_CURRENT_BINARY_DIR}/${ARG_NAME}_empty.cpp)
  endif()
  add_library(${target} STATIC ${ARG_SOURCES})
  add_library(drapelab::${ARG_NAME} ALIAS ${target})
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${ARG_NAME} OUTPUT_NAME drapelab_${ARG_NAME})
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/drapelab>)
  target_link_libraries(${target} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  drapelab_apply_common(${target})
  install(TARGETS ${target} EXPORT drapelabTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/drapelab/${ARG_NAME}
          FILES_MATCHING PATTERN "*.h")
endfunction()

# drapelab_add_test(MODULE module NAME name SOURCES ... DEPS ... [LABELS ...])
# Builds test executable <module>_<name> and registers it with ctest as "<module>/<name>".
function(drapelab_add_test)
  cmake_parse_arguments(ARG "" "MODULE;NAME;TIMEOUT" "SOURCES;DEPS;LABELS" ${ARGN})
  set(target test_${ARG_MODULE}_${ARG_NAME})
  add_executable(${target} ${ARG_SOURCES})
  target_link_libraries(${target} PRIVATE drapelab_testing ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  drapelab_apply_common(${target})
  add_dependencies(${target} drapelab)  # tests may run the CLI
  add_test(NAME ${ARG_MODULE}/${ARG_NAME} COMMAND ${target})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 600)
  endif()
  set_tests_properties(${ARG_MODULE}/${ARG_NAME} PROPERTIES TIMEOUT ${ARG_TIMEOUT}
    LABELS "${ARG_MODULE};${ARG_LABELS}")
endfunction()

# drapelab_add_benchmark(NAME name SOURCES ... DEPS ...)
function(drapelab_add_benchmark)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;DEPS" ${ARGN})
  set(target bench_${ARG_NAME})
  add_executable(${target} ${ARG_SOURCES})
  target_link_libraries(${target} PRIVATE ${ARG_DEPS} benchmark::benchmark)
  drapelab_apply_common(${target})
endfunction()
