cmake_minimum_required(VERSION 3.25)
project(gpmpc VERSION 0.1.0 LANGUAGES CXX
  DESCRIPTION "Gaussian-process MPC of quadrotors as FMI-style co-simulation components")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# Every library is also linked into the FMU binaries (shared objects).
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GPMPC_BUILD_TESTS "Build the GoogleTest suite" ON)
option(GPMPC_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(GPMPC_BUILD_FUZZERS "Build the libFuzzer targets (clang, with fuzzer-no-link in GPMPC_SANITIZERS: the fuzz preset)" OFF)
option(GPMPC_WARNINGS_AS_ERRORS "Treat compiler warnings as errors" OFF)
set(GPMPC_SANITIZERS "" CACHE STRING "Comma-separated -fsanitize= list, e.g. address,undefined")

include(cmake/GpmpcWarnings.cmake)
include(cmake/GpmpcFmu.cmake)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(SUNDIALS REQUIRED)
find_package(NLopt REQUIRED)
find_package(LibXml2 REQUIRED)
find_package(CLI11 REQUIRED)
# MPI is optional: with it, `mpirun -n K gpmpc run ... --runs N` spreads a study over K
# processes. ON when found (Debian: libopenmpi-dev); the build works without it.
find_package(MPI COMPONENTS CXX QUIET)
option(GPMPC_WITH_MPI "Spread studies over MPI processes (needs MPI)" ${MPI_CXX_FOUND})
if(GPMPC_WITH_MPI AND NOT MPI_CXX_FOUND)
  message(FATAL_ERROR "GPMPC_WITH_MPI is ON but no MPI for C++ was found (Debian: apt-get install libopenmpi-dev openmpi-bin)")
endif()
message(STATUS "gpmpc: studies over MPI: ${GPMPC_WITH_MPI}")
# libzip through pkg-config: Debian 12's libzip CMake package also demands the zipcmp,
# zipmerge and ziptool programs, which live in other packages.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET GLOBAL libzip)

# Every Eigen allocation 64-byte aligned, in every translation unit (it must be the same
# everywhere). The AVX2/AVX-512 kernels peel their reductions to their vector
# alignment; with 16-byte-aligned buffers the summation order, and so the last bits of
# a result, would follow the heap address from run to run. Aligned to 64, it does not.
add_compile_definitions(EIGEN_MAX_ALIGN_BYTES=64)

if(GPMPC_SANITIZERS)
  add_compile_options(-fsanitize=${GPMPC_SANITIZERS} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${GPMPC_SANITIZERS})
endif()

add_subdirectory(components)
add_subdirectory(plant)
add_subdirectory(controllers)

# The command-line program: the generic CLI from components/ plus the registry of
# every built-in component type, which lives in controllers/ (the top layer).
add_executable(gpmpc components/cli/main.cpp)
target_link_libraries(gpmpc PRIVATE gpmpc_cli gpmpc_gp_cli gpmpc_builtin)
gpmpc_set_warnings(gpmpc)
set_target_properties(gpmpc PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})

if(GPMPC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(GPMPC_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
if(GPMPC_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz)
endif()
