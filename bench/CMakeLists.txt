# Google Benchmark programs, one per stage: bench_<stage>. Run them all with scripts/bench.sh.
file(GLOB DRAPELAB_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cpp)
foreach(src ${DRAPELAB_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  string(REGEX REPLACE "_bench$" "" name ${name})
  # keep_freed_memory.cpp: the CLI's memory policy (core/memory_policy.h), set before main.
  drapelab_add_benchmark(NAME ${name} SOURCES ${src} ${CMAKE_CURRENT_SOURCE_DIR}/keep_freed_memory.cpp
    DEPS drapelab::datasets drapelab::fit drapelab::measure drapelab::capture drapelab::sim drapelab::core)
  # The bundled scenes (datasets/scenes/*.json) some benchmarks drape and render.
  target_compile_definitions(bench_${name} PRIVATE DRAPELAB_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()
