# libFuzzer targets for the two readers of outside input (docs/reliability.md, "Fuzzing"):
#   fuzz_config  TOML text  -> fewha::parse_config
#   fuzz_npy     .npy bytes -> fewha::read_npy
#   fuzz_fits    FITS bytes -> fewha::read_fits (cfitsio itself is Debian's, not instrumented)
#   fuzz_cli_number  a command-line value -> CLI11 + refuse_non_finite_options, and an output
#                    file name -> check_output_file / write_file_atomically
# Configure with clang, FEWHA_BUILD_FUZZ=ON and FEWHA_SANITIZE=address,undefined; scripts/fuzz.sh
# does that and runs both for a bounded time on the seed corpora in fuzz/corpus/.
#
# Only the code under test is compiled here (config.cpp, npy.cpp and the embedded shipped
# configurations), with libFuzzer's coverage instrumentation; building the whole fewha library
# for this would cost minutes of CI for code the targets never reach.
set(fuzz_shipped_configs ${CMAKE_CURRENT_BINARY_DIR}/generated/shipped_configs.cpp)
add_custom_command(
  OUTPUT ${fuzz_shipped_configs}
  COMMAND ${CMAKE_COMMAND} -DOUT=${fuzz_shipped_configs} -DCONFIG_DIR=${PROJECT_SOURCE_DIR}/configs
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_configs.cmake
  DEPENDS ${FEWHA_SHIPPED_CONFIGS} ${PROJECT_SOURCE_DIR}/cmake/embed_configs.cmake
  COMMENT "Embedding shipped configurations for the fuzz targets")

add_library(fewha_fuzz_inputs STATIC ${PROJECT_SOURCE_DIR}/core/config.cpp
                                     ${PROJECT_SOURCE_DIR}/core/config_keys.cpp
                                     ${PROJECT_SOURCE_DIR}/core/npy.cpp
                                     ${PROJECT_SOURCE_DIR}/core/fits.cpp
                                     ${PROJECT_SOURCE_DIR}/core/atomic_file.cpp
                                     ${PROJECT_SOURCE_DIR}/core/finite_options.cpp
                                     ${fuzz_shipped_configs})
target_include_directories(fewha_fuzz_inputs PUBLIC ${PROJECT_SOURCE_DIR})
# Debian's toml++ is a prebuilt shared library (TOML_HEADER_ONLY=0), which libFuzzer can neither
# see into nor sanitize. The same toml++ version is compiled here header-only instead, so that
# the TOML parser our loader runs is instrumented like our own code.
get_target_property(fuzz_toml_includes tomlplusplus::tomlplusplus INTERFACE_INCLUDE_DIRECTORIES)
target_include_directories(fewha_fuzz_inputs SYSTEM PUBLIC ${fuzz_toml_includes})
# toml++ 3.3 has debug-only precondition asserts that malformed input can reach before the parser
# reports its ordinary parse_error (e.g. parse_key after "[" + NUL; upstream marzer/tomlplusplus
# PR 301). Debian's library is built with NDEBUG, where they are off, so they are off here too --
# as no-ops, not as NDEBUG's __builtin_assume, which would let the optimiser rely on them.
target_compile_definitions(fewha_fuzz_inputs PUBLIC TOML_HEADER_ONLY=1)
target_compile_options(fewha_fuzz_inputs PRIVATE
                       -include ${CMAKE_CURRENT_SOURCE_DIR}/toml_asserts_off.hpp
                       -fsanitize-ignorelist=${CMAKE_CURRENT_SOURCE_DIR}/ubsan_ignorelist.txt)
target_link_libraries(fewha_fuzz_inputs PUBLIC xtensor CLI11::CLI11 PkgConfig::CFITSIO)
target_compile_options(fewha_fuzz_inputs PRIVATE -fsanitize=fuzzer-no-link)

foreach(name fuzz_config fuzz_npy fuzz_fits fuzz_cli_number)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE fewha_fuzz_inputs)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endforeach()
