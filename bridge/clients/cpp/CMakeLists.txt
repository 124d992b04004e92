# Reference lockstep SUT client in C++17 (ZeroMQ's C API + nlohmann/json, both from Debian:
# libzmq3-dev, nlohmann-json3-dev). Leaves the executable `sut_client` in the build folder.
#
#   cmake -S bridge/clients/cpp -B bridge/clients/cpp/build && cmake --build bridge/clients/cpp/build
#   bridge/clients/cpp/build/sut_client tcp://127.0.0.1:5600
cmake_minimum_required(VERSION 3.20)
project(mjtestbed_sut_client LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(ZMQ REQUIRED IMPORTED_TARGET libzmq)
find_package(nlohmann_json 3.2 REQUIRED)

add_executable(sut_client sut_client.cpp)
target_link_libraries(sut_client PRIVATE PkgConfig::ZMQ nlohmann_json::nlohmann_json)
# No fused multiply-add: the follower's arithmetic must round exactly as the testbed's Python.
target_compile_options(sut_client PRIVATE -Wall -Wextra -Werror -ffp-contract=off)
