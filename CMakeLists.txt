cmake_minimum_required(VERSION 3.18...3.31)
project(ects_wbc_kernel LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)

# Eigen comes from the cmeel-eigen wheel of the build environment: its CMake prefix is given by
# `python -m cmeel cmake`.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
  OUTPUT_VARIABLE CMEEL_PREFIX
  OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE CMEEL_RESULT)
if(CMEEL_RESULT EQUAL 0)
  list(APPEND CMAKE_PREFIX_PATH "${CMEEL_PREFIX}")
endif()
find_package(Eigen3 3.4 REQUIRED NO_MODULE)

execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE nanobind_ROOT
  OUTPUT_STRIP_TRAILING_WHITESPACE
  COMMAND_ERROR_IS_FATAL ANY)
find_package(nanobind CONFIG REQUIRED)

# NOMINSIZE: optimise for speed (-O3) instead of nanobind's default -Os. No -march=native: the
# wheel must run on any x86-64 machine. Eigen's own threading stays off (the kernel spawns no
# threads).
nanobind_add_module(_kernel NOMINSIZE
  src/module.cpp
  src/gauss.cpp
  src/levels.cpp
  src/rows.cpp
  src/ects.cpp
  src/ects_module.cpp
  src/standard_rows.cpp
  src/collision.cpp
  src/qp_stage.cpp
  src/held_rows.cpp
  src/active_set.cpp
  src/degenerate.cpp
  src/primal.cpp
  src/tighten.cpp
  src/nnls.cpp)
target_link_libraries(_kernel PRIVATE Eigen3::Eigen)
target_compile_definitions(_kernel PRIVATE EIGEN_DONT_PARALLELIZE)
target_compile_options(_kernel PRIVATE -Wall -Wextra)

install(TARGETS _kernel LIBRARY DESTINATION wbc)
