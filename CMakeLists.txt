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

# The kernel's instruction set (WBC_KERNEL_ISA):
#   auto       x86-64-v3 (AVX2, FMA, BMI2) when the target is x86-64, the compiler knows the level
#              and the building machine runs it; the compiler's default otherwise. The default: a
#              build from source runs where it is built.
#   baseline   the compiler's default target (a wheel that must run on any x86-64 machine).
#   x86-64-v3  forced.
# The level chosen is written to wbc/_kernel_build.py; importing wbc checks that the processor
# runs it (a clear ImportError instead of an illegal instruction).
set(WBC_KERNEL_ISA "auto" CACHE STRING "Instruction set of the compiled kernel")
set_property(CACHE WBC_KERNEL_ISA PROPERTY STRINGS auto baseline x86-64-v3)
set(_isa_flags "")
set(_isa_name "baseline")
if(WBC_KERNEL_ISA STREQUAL "x86-64-v3")
  set(_isa_name "x86-64-v3")
elseif(WBC_KERNEL_ISA STREQUAL "auto")
  if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$" AND NOT CMAKE_CROSSCOMPILING)
    include(CheckCXXSourceRuns)
    set(CMAKE_REQUIRED_FLAGS "-march=x86-64-v3")
    check_cxx_source_runs("
      int main() {
        __builtin_cpu_init();
        return __builtin_cpu_supports(\"avx2\") && __builtin_cpu_supports(\"fma\")
               && __builtin_cpu_supports(\"bmi2\") ? 0 : 1;
      }" WBC_RUNS_X86_64_V3)
    unset(CMAKE_REQUIRED_FLAGS)
    if(WBC_RUNS_X86_64_V3)
      set(_isa_name "x86-64-v3")
    endif()
  endif()
elseif(NOT WBC_KERNEL_ISA STREQUAL "baseline")
  message(FATAL_ERROR "WBC_KERNEL_ISA=${WBC_KERNEL_ISA}: expected auto, baseline or x86-64-v3")
endif()
if(_isa_name STREQUAL "x86-64-v3")
  # No contraction of a*b + c in the kernel's own scalar code: its rows stay bit-identical to
  # pinocchio's and numpy's (built without FMA). Eigen's products use FMA instructions either way.
  set(_isa_flags "-march=x86-64-v3;-ffp-contract=off")
endif()
message(STATUS "wbc kernel instruction set: ${_isa_name}")
file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/_kernel_build.py"
  "\"\"\"How the compiled kernel was built (written by its CMake build).\"\"\"\n\n"
  "ISA = \"${_isa_name}\"\n")

# NOMINSIZE: optimise for speed (-O3) instead of nanobind's default -Os. Eigen's own threading
# stays off (the kernel spawns no threads).
nanobind_add_module(_kernel NOMINSIZE
  src/module.cpp
  src/gauss.cpp
  src/levels.cpp
  src/level_stage.cpp
  src/rows.cpp
  src/ects.cpp
  src/ects_module.cpp
  src/standard_rows.cpp
  src/collision.cpp
  src/qp_stage.cpp
  src/held_rows.cpp
  src/active_set.cpp
  src/certified.cpp
  src/stage_paths.cpp
  src/pinning.cpp
  src/degenerate.cpp
  src/primal.cpp
  src/tighten.cpp
  src/nnls.cpp)
target_link_libraries(_kernel PRIVATE Eigen3::Eigen)
target_compile_definitions(_kernel PRIVATE EIGEN_DONT_PARALLELIZE)
target_compile_options(_kernel PRIVATE -Wall -Wextra ${_isa_flags})
target_compile_definitions(_kernel PRIVATE WBC_KERNEL_ISA_NAME="${_isa_name}")

# The capped Goldfarb–Idnani solve of the QP stages' regularized path, by eiquadprog (the
# eiquadprog wheel: its shared library and CMake files under the same cmeel prefix). Built for the
# compiler's default target, as eiquadprog is: Eigen objects cross between the two libraries, so
# both must align them alike. At run time the library is found next to the installed package
# (site-packages/cmeel.prefix/lib).
find_package(eiquadprog 1.2 REQUIRED CONFIG)
nanobind_add_module(_goldfarb_idnani NOMINSIZE src/goldfarb_idnani.cpp)
target_link_libraries(_goldfarb_idnani PRIVATE eiquadprog::eiquadprog Eigen3::Eigen)
target_compile_definitions(_goldfarb_idnani PRIVATE EIGEN_DONT_PARALLELIZE)
target_compile_options(_goldfarb_idnani PRIVATE -Wall -Wextra)
set_target_properties(_goldfarb_idnani PROPERTIES
  INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib"
  BUILD_WITH_INSTALL_RPATH ON)

install(TARGETS _kernel _goldfarb_idnani LIBRARY DESTINATION wbc)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/_kernel_build.py" DESTINATION wbc)
