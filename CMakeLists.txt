cmake_minimum_required(VERSION 3.20)
project(fewha_bench LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# Release is -O3 on purpose (CMake's default is -O3 -DNDEBUG for GCC); keep asserts out of timing.
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

option(FEWHA_NATIVE "Tune the whole build for the build machine (-march=native)" OFF)
option(FEWHA_LIKWID "Build likwid marker regions around the kernels" OFF)
option(FEWHA_BUILD_TESTS "Build the GoogleTest suite" ON)
option(FEWHA_BUILD_BENCH "Build the benchmarks" ON)
option(FEWHA_CCACHE "Compile through ccache when it is installed" ON)
if(FEWHA_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(FEWHA_CCACHE_PROGRAM ccache)
  if(FEWHA_CCACHE_PROGRAM)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${FEWHA_CCACHE_PROGRAM})
  endif()
endif()
include(cmake/sanitizers.cmake)  # FEWHA_SANITIZE, FEWHA_BUILD_FUZZ (docs/reliability.md)

# The default build runs on any x86-64 CPU: vector code gets -mavx2 -mfma per file
# (see variants/) and is chosen at run time.
if(FEWHA_NATIVE)
  add_compile_options(-march=native)
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)

find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HWLOC REQUIRED IMPORTED_TARGET hwloc)
pkg_check_modules(FFTW REQUIRED IMPORTED_TARGET fftw3 fftw3f)
# LAPACK (dsyevd through LAPACKE, on OpenBLAS) for the simulator's least-squares reconstructor.
pkg_check_modules(LAPACKE REQUIRED IMPORTED_TARGET lapacke openblas)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 CONFIG QUIET)
if(NOT CLI11_FOUND)
  find_path(CLI11_INCLUDE_DIR CLI/CLI.hpp REQUIRED)
  add_library(CLI11::CLI11 INTERFACE IMPORTED)
  target_include_directories(CLI11::CLI11 INTERFACE ${CLI11_INCLUDE_DIR})
endif()
find_package(xtensor REQUIRED)
# Boost.Math's Student t quantile (header only) for the simulator's confidence intervals.
find_path(FEWHA_BOOST_MATH_INCLUDE boost/math/distributions/students_t.hpp)
if(NOT FEWHA_BOOST_MATH_INCLUDE)
  message(FATAL_ERROR "Boost.Math headers not found (Debian: libboost-dev; scripts/install-deps.sh)")
endif()

# Shipped configurations are embedded so that `--config tiny` works from any directory.
file(GLOB FEWHA_SHIPPED_CONFIGS CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/configs/*.toml)
set(FEWHA_PRESETS_CPP ${CMAKE_BINARY_DIR}/generated/shipped_configs.cpp)
add_custom_command(
  OUTPUT ${FEWHA_PRESETS_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${FEWHA_PRESETS_CPP} -DCONFIG_DIR=${CMAKE_SOURCE_DIR}/configs
          -P ${CMAKE_SOURCE_DIR}/cmake/embed_configs.cmake
  DEPENDS ${FEWHA_SHIPPED_CONFIGS} ${CMAKE_SOURCE_DIR}/cmake/embed_configs.cmake
  COMMENT "Embedding shipped configurations")

# Commit of the source tree for the result metadata, taken at every build (not at configure
# time) with a dirty flag: generated/fewha_build_info.hpp, rewritten only when it changes.
set(FEWHA_BUILD_INFO_HPP ${CMAKE_BINARY_DIR}/generated/fewha_build_info.hpp)
add_custom_target(fewha_build_info
  COMMAND ${CMAKE_COMMAND} -DOUT=${FEWHA_BUILD_INFO_HPP} -DSOURCE_DIR=${CMAKE_SOURCE_DIR}
          -P ${CMAKE_SOURCE_DIR}/cmake/build_info.cmake
  BYPRODUCTS ${FEWHA_BUILD_INFO_HPP}
  COMMENT "Recording the source commit"
  VERBATIM)

file(GLOB FEWHA_KERNEL_SOURCES CONFIGURE_DEPENDS kernels/*.cpp)
file(GLOB FEWHA_CORE_SOURCES CONFIGURE_DEPENDS core/*.cpp)
file(GLOB FEWHA_VARIANT_SOURCES CONFIGURE_DEPENDS variants/*.cpp variants/scalar/*.cpp
     variants/openmp/*.cpp)
# Only the intrinsic files get the vector ISA flags; the registry checks the CPU at run time before
# any of their functions is called (variants/README.md lists the rules these files follow).
file(GLOB FEWHA_AVX2_SOURCES CONFIGURE_DEPENDS variants/avx2/*.cpp)
set_source_files_properties(${FEWHA_AVX2_SOURCES} PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
file(GLOB FEWHA_SIM_SOURCES CONFIGURE_DEPENDS sim/*.cpp roofline/*.cpp)
# The source directory is compiled into one generated file (core/source_dir.hpp), not passed as a
# definition to every file: identical sources then give identical objects in every checkout.
set(FEWHA_SOURCE_DIR_CPP ${CMAKE_BINARY_DIR}/generated/source_dir.cpp)
configure_file(${CMAKE_SOURCE_DIR}/cmake/source_dir.cpp.in ${FEWHA_SOURCE_DIR_CPP} @ONLY)
add_library(fewha STATIC ${FEWHA_KERNEL_SOURCES} ${FEWHA_CORE_SOURCES} ${FEWHA_VARIANT_SOURCES}
                         ${FEWHA_AVX2_SOURCES} ${FEWHA_SIM_SOURCES} ${FEWHA_PRESETS_CPP}
                         ${FEWHA_SOURCE_DIR_CPP})
target_include_directories(fewha PUBLIC ${CMAKE_SOURCE_DIR})
target_include_directories(fewha PRIVATE ${CMAKE_BINARY_DIR}/generated)
if(NOT FEWHA_BOOST_MATH_INCLUDE STREQUAL "/usr/include")  # never -I a system directory
  target_include_directories(fewha PRIVATE ${FEWHA_BOOST_MATH_INCLUDE})
endif()
add_dependencies(fewha fewha_build_info)
target_compile_definitions(fewha PUBLIC
  FEWHA_CXX_FLAGS="${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_RELEASE}")
target_link_libraries(fewha PUBLIC OpenMP::OpenMP_CXX Eigen3::Eigen PkgConfig::HWLOC PkgConfig::FFTW
                                   PkgConfig::LAPACKE
                                   tomlplusplus::tomlplusplus nlohmann_json::nlohmann_json
                                   CLI11::CLI11 xtensor)
if(FEWHA_LIKWID)
  find_library(LIKWID_LIBRARY likwid REQUIRED)
  find_path(LIKWID_INCLUDE_DIR likwid-marker.h REQUIRED)
  target_include_directories(fewha PUBLIC ${LIKWID_INCLUDE_DIR})
  target_link_libraries(fewha PUBLIC ${LIKWID_LIBRARY})
  target_compile_definitions(fewha PUBLIC FEWHA_LIKWID LIKWID_PERFMON)
endif()

# Command-line programs.
file(GLOB FEWHA_APP_SOURCES CONFIGURE_DEPENDS apps/fewha/*.cpp)
add_executable(fewha_cli ${FEWHA_APP_SOURCES})
set_target_properties(fewha_cli PROPERTIES OUTPUT_NAME fewha)
target_link_libraries(fewha_cli PRIVATE fewha)

if(FEWHA_BUILD_BENCH)
  add_subdirectory(bench)
  add_subdirectory(roofline)
endif()

if(FEWHA_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(FEWHA_BUILD_FUZZ)
  add_subdirectory(fuzz)  # libFuzzer targets, clang only (fuzz/CMakeLists.txt)
endif()
