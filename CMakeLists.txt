# msol: Multitask Soft Option Learning in C++ (library, CLI, tests, benches).
cmake_minimum_required(VERSION 3.20)
project(msol VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

# The compiler cache (ccache, installed by scripts/setup.sh) when it is there: a rebuild of unchanged units, in any
# build directory of any clone, is a cache hit. The precompiled headers below are found by -include, which ccache
# follows with this sloppiness (its documented condition for PCH); MSOL_CCACHE=OFF compiles without it.
option(MSOL_CCACHE "Compile through ccache when it is installed" ON)
find_program(MSOL_CCACHE_PROGRAM ccache)
if(MSOL_CCACHE AND MSOL_CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env
    CCACHE_SLOPPINESS=pch_defines,time_macros,include_file_mtime,include_file_ctime CCACHE_BASEDIR=${CMAKE_SOURCE_DIR}
    ${MSOL_CCACHE_PROGRAM})
endif()

option(MSOL_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MSOL_BUILD_TESTS "Build the GoogleTest suite" ON)
option(MSOL_BUILD_BENCH "Build the Google Benchmark benches" ON)

set(MSOL_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wconversion -Wno-sign-conversion)
if(MSOL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Torch REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(fmt REQUIRED)
find_package(ZLIB REQUIRED)
find_package(Threads REQUIRED)
# MuJoCo (Debian's libmujoco-dev 2.2.2) for the continuous-control families. Its CMake config lists
# /usr/include/libqhull_r/ among the target's include directories although the package installs no qhull header
# and needs none; CMake refuses a target with a missing include directory, so keep only those that exist.
find_package(mujoco 2.2 REQUIRED CONFIG)
get_target_property(MSOL_MUJOCO_INCLUDES mujoco::mujoco INTERFACE_INCLUDE_DIRECTORIES)
set(MSOL_MUJOCO_EXISTING_INCLUDES "")
foreach(dir IN LISTS MSOL_MUJOCO_INCLUDES)
  if(EXISTS "${dir}")
    list(APPEND MSOL_MUJOCO_EXISTING_INCLUDES "${dir}")
  endif()
endforeach()
set_target_properties(mujoco::mujoco PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${MSOL_MUJOCO_EXISTING_INCLUDES}")

# Environments: plain C++, no torch (fast to compile, usable on their own).
file(GLOB MSOL_ENV_SOURCES CONFIGURE_DEPENDS src/envs/*.cpp)
add_library(msol_envs STATIC ${MSOL_ENV_SOURCES})
target_include_directories(msol_envs PUBLIC src)
target_compile_options(msol_envs PRIVATE ${MSOL_WARNINGS})
target_link_libraries(msol_envs PUBLIC fmt::fmt nlohmann_json::nlohmann_json PRIVATE mujoco::mujoco)
# The MJCF models of the MuJoCo families (assets/): found at run time near the executable, in the current
# directory or under MSOL_ASSETS_DIR (envs/mujoco_model.h); this build's source tree is the last resort.
set_source_files_properties(src/envs/mujoco_model.cpp PROPERTIES
  COMPILE_DEFINITIONS MSOL_ASSETS_FALLBACK="${CMAKE_SOURCE_DIR}/assets")

# Files and formats: the config, the checkpoint envelope, metrics, TensorBoard events, progress, atomic writes. No
# torch either, so no precompiled torch header to load (about 8 s per file here).
file(GLOB MSOL_IO_SOURCES CONFIGURE_DEPENDS src/io/*.cpp)
add_library(msol_io STATIC ${MSOL_IO_SOURCES})
target_include_directories(msol_io PUBLIC src)
target_compile_options(msol_io PRIVATE ${MSOL_WARNINGS})
target_link_libraries(msol_io PUBLIC nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus fmt::fmt ZLIB::ZLIB)

# Everything that learns, bottom up: models, algos, diag (option diagnostics), dist (collectives), train (the loop,
# checkpoint, the registry's interface), methods (one file each, the registry's table), inspect (a trained run's replay and maps), perf (the bench).
file(GLOB MSOL_CORE_SOURCES CONFIGURE_DEPENDS src/models/*.cpp src/algos/*.cpp src/diag/*.cpp src/dist/*.cpp
  src/train/*.cpp src/methods/*.cpp src/inspect/*.cpp src/perf/*.cpp)
add_library(msol_core STATIC ${MSOL_CORE_SOURCES})
target_include_directories(msol_core PUBLIC src)
# Torch headers trip -Wshadow/-Wconversion; keep ours strict but silence theirs via SYSTEM includes.
target_include_directories(msol_core SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
target_compile_options(msol_core PRIVATE ${MSOL_WARNINGS})
# <torch/torch.h> alone costs about 13 s of compile time per file on this machine: parse it once.
target_precompile_headers(msol_core PRIVATE <torch/torch.h>)
target_link_libraries(msol_core PUBLIC msol_envs msol_io ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json
  tomlplusplus::tomlplusplus fmt::fmt ZLIB::ZLIB Threads::Threads ${CMAKE_DL_LIBS})
# One run across processes (dist/distributed.cpp, the only file that includes the c10d headers): c10d's
# ProcessGroupGloo is in Debian's libtorch_cpu (Torch's targets already define USE_C10D_GLOO and
# USE_DISTRIBUTED), the Gloo transport in libgloo (libgloo-dev).
find_library(MSOL_GLOO_LIBRARY gloo REQUIRED)
target_link_libraries(msol_core PUBLIC ${MSOL_GLOO_LIBRARY})
# The state layers' matrix products (models/gemm.cpp): oneDNN's sgemm (libdnnl-dev; LibTorch links libdnnl too).
find_path(MSOL_DNNL_INCLUDE oneapi/dnnl/dnnl.h REQUIRED)
find_library(MSOL_DNNL_LIBRARY dnnl REQUIRED)
target_include_directories(msol_core SYSTEM PRIVATE ${MSOL_DNNL_INCLUDE})
target_link_libraries(msol_core PUBLIC ${MSOL_DNNL_LIBRARY})

# Experiments: planning, the local launcher and aggregation (no torch in these files; they use the config and
# the registry of msol_core).
file(GLOB MSOL_EXP_SOURCES CONFIGURE_DEPENDS src/exp/*.cpp)
add_library(msol_exp STATIC ${MSOL_EXP_SOURCES})
target_compile_options(msol_exp PRIVATE ${MSOL_WARNINGS})
target_link_libraries(msol_exp PUBLIC msol_core)

file(GLOB MSOL_APP_SOURCES CONFIGURE_DEPENDS apps/*.cpp)
add_executable(msol ${MSOL_APP_SOURCES})
target_compile_options(msol PRIVATE ${MSOL_WARNINGS})
target_include_directories(msol PRIVATE .)
target_link_libraries(msol PRIVATE msol_exp msol_core CLI11::CLI11)
target_compile_definitions(msol PRIVATE MSOL_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

if(MSOL_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  # One CTest test per GoogleTest suite, registered when CTest runs (cmake/gtest_suites.cmake); the long suite's
  # tests (tests/long_tests.cmake) apart, labelled `long`.
  function(msol_add_gtest_suites target timeout)
    set(script "${CMAKE_BINARY_DIR}/${target}_suites.cmake")
    file(GENERATE OUTPUT "${script}" CONTENT
         "set(MSOL_GTEST_BINARY [==[$<TARGET_FILE:${target}>]==])\nset(MSOL_GTEST_TIMEOUT ${timeout})\n\
set(MSOL_GTEST_WORKDIR [==[${CMAKE_BINARY_DIR}]==])\ninclude([==[${CMAKE_SOURCE_DIR}/cmake/gtest_suites.cmake]==])\n")
    set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES "${script}")
  endfunction()
  # Test code is glue around the library (built optimised): compiled without optimisation it builds about 40%
  # faster (a core test 10.5 s against 16.8 s at -O3, its precompiled header 31 s against 40 s) and computes the
  # same floats (no contraction into FMA either way); MSOL_TEST_OPT=-O3 for optimised tests.
  set(MSOL_TEST_OPT "-O0" CACHE STRING "Optimisation flag of the test executables")
  file(GLOB MSOL_ENV_TESTS CONFIGURE_DEPENDS tests/envs/*.cpp)
  add_executable(msol_env_tests ${MSOL_ENV_TESTS})
  target_link_libraries(msol_env_tests PRIVATE msol_envs mujoco::mujoco GTest::gtest_main)  # the ant model test reads mjModel
  target_compile_options(msol_env_tests PRIVATE ${MSOL_WARNINGS} ${MSOL_TEST_OPT})
  msol_add_gtest_suites(msol_env_tests 900)

  file(GLOB MSOL_CORE_TESTS CONFIGURE_DEPENDS tests/core/*.cpp tests/io/*.cpp)
  add_executable(msol_core_tests ${MSOL_CORE_TESTS})
  target_link_libraries(msol_core_tests PRIVATE msol_core GTest::gtest_main)
  target_precompile_headers(msol_core_tests PRIVATE <torch/torch.h> <gtest/gtest.h>)
  target_compile_options(msol_core_tests PRIVATE ${MSOL_WARNINGS} ${MSOL_TEST_OPT})
  target_compile_definitions(msol_core_tests PRIVATE MSOL_SOURCE_DIR="${CMAKE_SOURCE_DIR}" MSOL_BINARY="$<TARGET_FILE:msol>")
  add_dependencies(msol_core_tests msol)
  msol_add_gtest_suites(msol_core_tests 900)

  file(GLOB MSOL_EXP_TESTS CONFIGURE_DEPENDS tests/exp/*.cpp)
  add_executable(msol_exp_tests ${MSOL_EXP_TESTS})
  target_link_libraries(msol_exp_tests PRIVATE msol_exp GTest::gtest_main)
  target_compile_options(msol_exp_tests PRIVATE ${MSOL_WARNINGS} ${MSOL_TEST_OPT})
  target_compile_definitions(msol_exp_tests PRIVATE MSOL_SOURCE_DIR="${CMAKE_SOURCE_DIR}" MSOL_BINARY="$<TARGET_FILE:msol>")
  add_dependencies(msol_exp_tests msol)
  msol_add_gtest_suites(msol_exp_tests 900)
  # Unity builds of the tests: each torch test unit pays about 6 s for the precompiled header alone, so six files
  # per unit build in about a third of the time. A test file's helpers must then have names of their own (the
  # build fails on a clash, as a redefinition).
  option(MSOL_UNITY_TESTS "Build the tests six files per compiler call" ON)
  if(MSOL_UNITY_TESTS)
    set_target_properties(msol_core_tests msol_exp_tests msol_env_tests PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 6)
  endif()
endif()

if(MSOL_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  file(GLOB MSOL_BENCH_SOURCES CONFIGURE_DEPENDS bench/*.cpp)
  if(MSOL_BENCH_SOURCES)
    add_executable(msol_bench ${MSOL_BENCH_SOURCES})
    target_link_libraries(msol_bench PRIVATE msol_core benchmark::benchmark)
    target_compile_options(msol_bench PRIVATE ${MSOL_WARNINGS})
  endif()
endif()

# Python API (issue 14): the _msol extension and the msol package, built into build/python/msol (python/).
# Debian's Python 3 (python3-dev, with python3-numpy and python3-torch) is preferred over an interpreter on PATH.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
find_package(pybind11 CONFIG QUIET)
if(Python3_FOUND AND pybind11_FOUND)
  set(MSOL_PYTHON_DEFAULT ON)
else()
  set(MSOL_PYTHON_DEFAULT OFF)
endif()
option(MSOL_PYTHON "Build the Python module (needs pybind11-dev and python3-dev)" ${MSOL_PYTHON_DEFAULT})
if(MSOL_PYTHON)
  if(NOT (Python3_FOUND AND pybind11_FOUND))
    message(FATAL_ERROR "MSOL_PYTHON needs Python 3 (python3-dev) and pybind11 (pybind11-dev)")
  endif()
  # The extension is a shared object: the static libraries it links must be position independent. No symbol of
  # ours is ever interposed, so keep the compiler's inlining as without -fPIC.
  set_target_properties(msol_envs msol_io msol_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_compile_options(msol_envs PRIVATE -fno-semantic-interposition)
  target_compile_options(msol_io PRIVATE -fno-semantic-interposition)
  target_compile_options(msol_core PRIVATE -fno-semantic-interposition)
  add_subdirectory(python)
endif()
