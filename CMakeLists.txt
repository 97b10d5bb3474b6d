cmake_minimum_required(VERSION 3.20)
project(fewha_bench VERSION 1.0.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# Built on its own or as a consumer's add_subdirectory(): the tests, benchmarks and Python module
# are for this project's own builds and default to off inside another project.
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(FEWHA_TOP_LEVEL ON)
else()
  set(FEWHA_TOP_LEVEL OFF)
endif()
include(GNUInstallDirs)
if(NOT CMAKE_BUILD_TYPE AND FEWHA_TOP_LEVEL)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
# Release is -O3 on purpose (CMake's default is -O3 -DNDEBUG for GCC); keep asserts out of timing.
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

option(FEWHA_NATIVE "Tune the whole build for the build machine (-march=native)" OFF)
option(FEWHA_LIKWID "Build likwid marker regions around the kernels" OFF)
option(FEWHA_BUILD_TESTS "Build the GoogleTest suite" ${FEWHA_TOP_LEVEL})
option(FEWHA_BUILD_BENCH "Build the benchmarks" ${FEWHA_TOP_LEVEL})
option(FEWHA_BUILD_PYTHON "Build the Python module (pybind11) into build/python" ${FEWHA_TOP_LEVEL})
option(FEWHA_CCACHE "Compile through ccache when it is installed" ON)
if(FEWHA_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(FEWHA_CCACHE_PROGRAM ccache)
  if(FEWHA_CCACHE_PROGRAM)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${FEWHA_CCACHE_PROGRAM})
  endif()
endif()
# FEWHA_SANITIZE, FEWHA_BUILD_FUZZ (docs/reliability.md)
include(${PROJECT_SOURCE_DIR}/cmake/sanitizers.cmake)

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
pkg_check_modules(CFITSIO REQUIRED IMPORTED_TARGET cfitsio)  # FITS array files (core/fits.cpp)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 CONFIG QUIET)
if(NOT CLI11_FOUND)
  find_path(CLI11_INCLUDE_DIR CLI/CLI.hpp REQUIRED)
  add_library(CLI11::CLI11 INTERFACE IMPORTED)
  target_include_directories(CLI11::CLI11 INTERFACE ${CLI11_INCLUDE_DIR})
endif()
find_package(xtensor REQUIRED)
# Google Highway: the portable SIMD kernels of variants/highway/ (per-target code, no -m flags).
# Header-only use on purpose: libhwy's own start-up code (its timer set-up) executes an
# instruction valgrind cannot run, which would end every callgrind measurement of the project;
# the CPU check is the registry's own (variants/highway/targets_highway.cpp).
find_path(HWY_INCLUDE_DIR hwy/highway.h
          DOC "Google Highway headers (Debian: libhwy-dev, scripts/install-deps.sh)")
if(NOT HWY_INCLUDE_DIR)
  message(FATAL_ERROR "Google Highway (hwy/highway.h) not found: install libhwy-dev "
                      "(scripts/install-deps.sh) or set HWY_INCLUDE_DIR")
endif()
# Boost.Math's Student t quantile (header only) for the simulator's confidence intervals.
find_path(FEWHA_BOOST_MATH_INCLUDE boost/math/distributions/students_t.hpp)
if(NOT FEWHA_BOOST_MATH_INCLUDE)
  message(FATAL_ERROR "Boost.Math headers not found (Debian: libboost-dev; scripts/install-deps.sh)")
endif()

# Shipped configurations are embedded so that `--config tiny` works from any directory.
# Paths are this project's own (PROJECT_/CMAKE_CURRENT_ dirs), so that a consumer can
# add_subdirectory() this repository.
file(GLOB FEWHA_SHIPPED_CONFIGS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/configs/*.toml)
set(FEWHA_PRESETS_CPP ${PROJECT_BINARY_DIR}/generated/shipped_configs.cpp)
add_custom_command(
  OUTPUT ${FEWHA_PRESETS_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${FEWHA_PRESETS_CPP} -DCONFIG_DIR=${PROJECT_SOURCE_DIR}/configs
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_configs.cmake
  DEPENDS ${FEWHA_SHIPPED_CONFIGS} ${PROJECT_SOURCE_DIR}/cmake/embed_configs.cmake
  COMMENT "Embedding shipped configurations")

# Commit of the source tree for the result metadata, taken at every build (not at configure
# time) with a dirty flag: generated/fewha_build_info.hpp, rewritten only when it changes.
set(FEWHA_BUILD_INFO_HPP ${PROJECT_BINARY_DIR}/generated/fewha_build_info.hpp)
add_custom_target(fewha_build_info
  COMMAND ${CMAKE_COMMAND} -DOUT=${FEWHA_BUILD_INFO_HPP} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
          -P ${PROJECT_SOURCE_DIR}/cmake/build_info.cmake
  BYPRODUCTS ${FEWHA_BUILD_INFO_HPP}
  COMMENT "Recording the source commit"
  VERBATIM)

# ---------------------------------------------------------------------------------------------
# fewha (fewha::fewha): the core library a real-time controller links -- configuration, system,
# kernels, variants, reconstructor. Installed and exported (cmake/fewhaConfig.cmake.in).
# roofline/kernel_costs.cpp belongs here: the schedulers balance work with its FLOP model.
file(GLOB FEWHA_KERNEL_SOURCES CONFIGURE_DEPENDS kernels/*.cpp)
file(GLOB FEWHA_CORE_SOURCES CONFIGURE_DEPENDS core/*.cpp)
file(GLOB FEWHA_VARIANT_SOURCES CONFIGURE_DEPENDS variants/*.cpp variants/scalar/*.cpp
     variants/openmp/*.cpp)
# Only the intrinsic files get the vector ISA flags; the registry checks the CPU at run time before
# any of their functions is called (variants/README.md lists the rules these files follow).
file(GLOB FEWHA_AVX2_SOURCES CONFIGURE_DEPENDS variants/avx2/*.cpp)
set_source_files_properties(${FEWHA_AVX2_SOURCES} PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
# The Highway kernels compile every target Highway builds into per-target namespaces, each with
# target attributes (variants/README.md): no per-file flags.
file(GLOB FEWHA_HIGHWAY_SOURCES CONFIGURE_DEPENDS variants/highway/*.cpp)
add_library(fewha STATIC ${FEWHA_KERNEL_SOURCES} ${FEWHA_CORE_SOURCES} ${FEWHA_VARIANT_SOURCES}
                         ${FEWHA_AVX2_SOURCES} ${FEWHA_HIGHWAY_SOURCES}
                         roofline/kernel_costs.cpp ${FEWHA_PRESETS_CPP})
add_library(fewha::fewha ALIAS fewha)
# Position-independent so that the Python module (a shared object) can link it.
set_target_properties(fewha PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(fewha PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
                                        $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/fewha>)
target_link_libraries(fewha PUBLIC OpenMP::OpenMP_CXX CLI11::CLI11
                            PRIVATE PkgConfig::HWLOC PkgConfig::FFTW PkgConfig::CFITSIO
                                    tomlplusplus::tomlplusplus $<BUILD_INTERFACE:xtensor>)
target_include_directories(fewha SYSTEM PRIVATE ${HWY_INCLUDE_DIR})
if(FEWHA_LIKWID)
  find_library(LIKWID_LIBRARY likwid REQUIRED)
  find_path(LIKWID_INCLUDE_DIR likwid-marker.h REQUIRED)
  target_include_directories(fewha PUBLIC $<BUILD_INTERFACE:${LIKWID_INCLUDE_DIR}>)
  target_link_libraries(fewha PUBLIC $<BUILD_INTERFACE:${LIKWID_LIBRARY}>)
  target_compile_definitions(fewha PUBLIC FEWHA_LIKWID LIKWID_PERFMON)
endif()

# fewha_roofline_lib: FLOP/byte model tools, machine description and run records of the programs,
# and the source directory (core/source_dir.hpp: plot scripts, corpus, baseline). Not installed.
# The source directory is compiled into one generated file, not passed as a definition to every
# file: identical sources then give identical objects in every checkout.
set(FEWHA_SOURCE_DIR_CPP ${PROJECT_BINARY_DIR}/generated/source_dir.cpp)
configure_file(${PROJECT_SOURCE_DIR}/cmake/source_dir.cpp.in ${FEWHA_SOURCE_DIR_CPP} @ONLY)
file(GLOB FEWHA_ROOFLINE_SOURCES CONFIGURE_DEPENDS roofline/*.cpp)
list(REMOVE_ITEM FEWHA_ROOFLINE_SOURCES ${PROJECT_SOURCE_DIR}/roofline/kernel_costs.cpp)
add_library(fewha_roofline_lib STATIC ${FEWHA_ROOFLINE_SOURCES} ${FEWHA_SOURCE_DIR_CPP})
target_include_directories(fewha_roofline_lib PRIVATE ${PROJECT_BINARY_DIR}/generated)
add_dependencies(fewha_roofline_lib fewha_build_info)
target_compile_definitions(fewha_roofline_lib PUBLIC
  FEWHA_CXX_FLAGS="${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_RELEASE}")
target_link_libraries(fewha_roofline_lib PUBLIC fewha Eigen3::Eigen PkgConfig::HWLOC
                                            nlohmann_json::nlohmann_json xtensor)

# fewha_sim: the closed-loop simulator (atmosphere, WFS model, controllers, least squares).
file(GLOB FEWHA_SIM_SOURCES CONFIGURE_DEPENDS sim/*.cpp)
add_library(fewha_sim STATIC ${FEWHA_SIM_SOURCES})
if(NOT FEWHA_BOOST_MATH_INCLUDE STREQUAL "/usr/include")  # never -I a system directory
  target_include_directories(fewha_sim PRIVATE ${FEWHA_BOOST_MATH_INCLUDE})
endif()
target_link_libraries(fewha_sim PUBLIC fewha fewha_roofline_lib Eigen3::Eigen PkgConfig::FFTW
                                       PkgConfig::LAPACKE nlohmann_json::nlohmann_json
                                       tomlplusplus::tomlplusplus)

# Command-line programs.
file(GLOB FEWHA_APP_SOURCES CONFIGURE_DEPENDS apps/fewha/*.cpp)
add_executable(fewha_cli ${FEWHA_APP_SOURCES})
set_target_properties(fewha_cli PROPERTIES OUTPUT_NAME fewha)
target_link_libraries(fewha_cli PRIVATE fewha_sim fewha_roofline_lib fewha)
if(NOT FEWHA_TOP_LEVEL)
  # Inside another project only what it links is built by default.
  set_target_properties(fewha_cli fewha_sim fewha_roofline_lib PROPERTIES EXCLUDE_FROM_ALL ON)
endif()

include(${PROJECT_SOURCE_DIR}/cmake/install.cmake)  # install(), export(), fewhaConfig.cmake (docs/library.md)

if(FEWHA_BUILD_PYTHON)
  add_subdirectory(python)  # the pybind11 module, importable from build/python
endif()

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
