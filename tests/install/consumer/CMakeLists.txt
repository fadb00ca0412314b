# A minimal project that uses an installed drapelab through find_package (tests/apps/install_test.cpp
# installs drapelab to a temporary prefix, then configures, builds and runs this).
cmake_minimum_required(VERSION 3.20)
project(drapelab_consumer LANGUAGES C CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(drapelab REQUIRED)

add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE drapelab::datasets drapelab::core)
