cmake_minimum_required(VERSION 3.22)
project(dualgrid VERSION 0.1.0 LANGUAGES CXX)

# Never force a build type: the Makefile passes one; a bare cmake call gets RelWithDebInfo.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(DG_BUILD_TESTS "Build the unit and integration tests" ON)
option(DG_WERROR "Treat compiler warnings as errors" OFF)
option(DG_ASAN "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(DG_TSAN "Build with ThreadSanitizer" OFF)
option(DG_BENCH "Build benchmarks and optional peer comparisons (Open3D, PCL)" OFF)
option(DG_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only; docs/reliability.md)" OFF)
set(DG_SHARED_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder with the real datasets (kitti-06-stereo-51, 7scenes-redkitchen-500, ...); tests skip when absent")

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)  # -std=c++17 appears in compile_commands.json for clang-tidy
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/lib)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_program(DG_CCACHE ccache)
if(DG_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${DG_CCACHE})
endif()

# libFuzzer: coverage instrumentation + ASan/UBSan on every library; tests/fuzz adds the main.
if(DG_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "DG_FUZZ needs clang: -DCMAKE_CXX_COMPILER=clang++-14 "
                        "-DCMAKE_C_COMPILER=clang-14 (scripts/install-deps.sh --fuzz)")
  endif()
  if(DG_ASAN OR DG_TSAN)
    message(FATAL_ERROR "DG_FUZZ already enables ASan + UBSan; leave DG_ASAN / DG_TSAN off")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()

list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
include(DgTargets)
include(DgDependencies)

add_subdirectory(core)
add_subdirectory(io)
add_subdirectory(tracking)
add_subdirectory(mapping)
add_subdirectory(optimization)
add_subdirectory(eval)
add_subdirectory(app)
if(DG_BENCH)
  add_subdirectory(bench)
endif()
if(DG_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DG_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
