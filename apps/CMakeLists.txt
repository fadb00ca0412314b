# The drapelab executable: one thin file per subcommand.
file(GLOB DRAPELAB_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(drapelab ${DRAPELAB_APP_SOURCES})
target_include_directories(drapelab PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(drapelab PRIVATE DRAPELAB_VERSION="${PROJECT_VERSION}"
  DRAPELAB_DATASETS_DIR="${PROJECT_SOURCE_DIR}/datasets")
target_link_libraries(drapelab PRIVATE
  drapelab::datasets drapelab::fit drapelab::measure drapelab::capture drapelab::sim drapelab::core
  CLI11::CLI11 nlohmann_json::nlohmann_json)
drapelab_apply_common(drapelab)
add_dependencies(drapelab drapelab_video)  # opened at run time from this folder (capture/video_plugin.h)
install(TARGETS drapelab EXPORT drapelabTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
