# FEWHA_SANITIZE: run-time sanitizers for every target of the build (docs/reliability.md).
#   ""                   none (default)
#   "address,undefined"  AddressSanitizer + UndefinedBehaviorSanitizer; any UB report aborts the
#                        process (-fno-sanitize-recover) so that the test that hit it fails
#   "thread"             ThreadSanitizer; needs clang, whose -fopenmp links LLVM's libomp: with
#                        the Archer tool (libarcher.so, loaded through OMP_TOOL_LIBRARIES) TSan
#                        sees libomp's barriers and reductions. GCC's libgomp is not instrumented
#                        and its barriers are invisible to TSan (every parallel region reports).
# Included from the top CMakeLists.txt before any target is created, so add_compile_options /
# add_link_options reach the library, the CLI, the tests, the benchmarks and the fuzz targets.
set(FEWHA_SANITIZE "" CACHE STRING
    "Sanitizers for every target: empty, \"address,undefined\" or \"thread\"")
set_property(CACHE FEWHA_SANITIZE PROPERTY STRINGS "" "address,undefined" "thread")

if(FEWHA_SANITIZE)
  set(fewha_known_sanitizers "address,undefined" "undefined,address" "address" "undefined"
                             "thread")
  if(NOT FEWHA_SANITIZE IN_LIST fewha_known_sanitizers)
    message(FATAL_ERROR "FEWHA_SANITIZE=${FEWHA_SANITIZE}: use \"\", \"address,undefined\" or "
                        "\"thread\" (TSan cannot be combined with ASan)")
  endif()
  if(FEWHA_SANITIZE STREQUAL "thread" AND NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "FEWHA_SANITIZE=thread needs clang (configure with "
                        "-DCMAKE_CXX_COMPILER=clang++-14): GCC's libgomp is not understood by "
                        "ThreadSanitizer and every OpenMP region would report false races")
  endif()
  set(fewha_sanitizer_flags -fsanitize=${FEWHA_SANITIZE} -fno-omit-frame-pointer)
  if(FEWHA_SANITIZE MATCHES "undefined")
    list(APPEND fewha_sanitizer_flags -fno-sanitize-recover=undefined)
  endif()
  add_compile_options(${fewha_sanitizer_flags})
  add_link_options(${fewha_sanitizer_flags})
  message(STATUS "FEWHA_SANITIZE: ${fewha_sanitizer_flags}")
endif()

# FEWHA_BUILD_FUZZ: the libFuzzer targets in fuzz/ (clang only; scripts/fuzz.sh). Their code
# under test gets -fsanitize=fuzzer-no-link coverage in fuzz/CMakeLists.txt; combine with
# FEWHA_SANITIZE=address,undefined so that memory errors and UB are findings too.
option(FEWHA_BUILD_FUZZ "Build the libFuzzer targets (clang)" OFF)
if(FEWHA_BUILD_FUZZ AND NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "FEWHA_BUILD_FUZZ needs clang's libFuzzer (-DCMAKE_CXX_COMPILER=clang++-14)")
endif()
