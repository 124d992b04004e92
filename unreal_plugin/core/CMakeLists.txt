# Engine-free core of the MJTestbed Unreal plugin: JSON, ICD manifest structs and validation,
# interpolation, coordinate conversion, telemetry encoding; the mjtestbed_mirror tool; tests.
#
#   cmake -S unreal_plugin/core -B unreal_plugin/core/build && cmake --build unreal_plugin/core/build -j2
#   ctest --test-dir unreal_plugin/core/build --output-on-failure
cmake_minimum_required(VERSION 3.20)
project(mjtestbed_core LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
# Default: -O1 without debug info, which keeps a clean build well under a minute on 2 cores.
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Quick)
endif()
set(CMAKE_CXX_FLAGS_QUICK "-O1")

# Unreal compiles modules without exceptions or RTTI and treats shadowing as an error; build the
# core the same way here so that what passes here compiles there.
set(MJT_UE_LIKE_FLAGS -fno-exceptions -fno-rtti -Wall -Wextra -Wshadow -Wpedantic -Wundef
    -Wnon-virtual-dtor -Werror)

set(MJT_BRIDGE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../../bridge" CACHE PATH "bridge/ folder (ICD)")

add_library(mjt_core STATIC
  src/json.cpp
  src/interpolation.cpp
  src/coords.cpp
  src/icd.cpp
  src/telemetry.cpp
  src/entity_mirror.cpp
  src/fragment.cpp
)
target_include_directories(mjt_core PUBLIC include)
target_compile_options(mjt_core PRIVATE ${MJT_UE_LIKE_FLAGS})

# Unreal 5.3+ compiles modules as C++20: build the same sources that way too (objects only, -O0).
add_library(mjt_core_cxx20_check OBJECT
  src/json.cpp src/interpolation.cpp src/coords.cpp src/icd.cpp src/telemetry.cpp src/entity_mirror.cpp
  src/fragment.cpp)
target_include_directories(mjt_core_cxx20_check PRIVATE include)
set_target_properties(mjt_core_cxx20_check PROPERTIES CXX_STANDARD 20)
target_compile_options(mjt_core_cxx20_check PRIVATE ${MJT_UE_LIKE_FLAGS} -O0)

add_executable(mjtestbed_mirror tools/mjtestbed_mirror.cpp)
target_link_libraries(mjtestbed_mirror PRIVATE mjt_core)
target_compile_options(mjtestbed_mirror PRIVATE -Wall -Wextra -Wshadow -Werror)

enable_testing()
foreach(suite json interpolation coords icd examples telemetry entity_mirror fragment)
  add_executable(test_${suite} tests/test_${suite}.cpp)
  target_link_libraries(test_${suite} PRIVATE mjt_core)
  target_compile_options(test_${suite} PRIVATE -Wall -Wextra -Werror)
  target_compile_definitions(test_${suite} PRIVATE MJT_BRIDGE_DIR="${MJT_BRIDGE_DIR}")
  add_test(NAME core.${suite} COMMAND test_${suite})
endforeach()

# The same JSON tests against the <charconv>-free number path (what libc++ toolchains use).
add_executable(test_json_fallback tests/test_json.cpp src/json.cpp)
target_include_directories(test_json_fallback PRIVATE include)
target_compile_definitions(test_json_fallback PRIVATE MJT_JSON_NO_FP_CHARCONV=1)
target_compile_options(test_json_fallback PRIVATE ${MJT_UE_LIKE_FLAGS})
add_test(NAME core.json_fallback COMMAND test_json_fallback)
