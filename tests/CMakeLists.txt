find_package(GTest REQUIRED)
include(GoogleTest)
# One executable per test source (tests/test_*.cpp); every test is registered with ctest.
file(GLOB FEWHA_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${FEWHA_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE fewha_sim GTest::gtest GTest::gtest_main)
  # Paths only where a test uses them, so that the other tests compile to the same objects in
  # every checkout (ccache).
  file(READ ${src} test_text)
  if(test_text MATCHES "FEWHA_TEST_DATA")
    target_compile_definitions(${name} PRIVATE FEWHA_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data")
  endif()
  if(test_text MATCHES "FEWHA_CLI")
    target_compile_definitions(${name} PRIVATE FEWHA_CLI="$<TARGET_FILE:fewha_cli>")
  endif()
  if(name STREQUAL "test_cli" OR name STREQUAL "test_sim_cli" OR name STREQUAL "test_config")
    add_dependencies(${name} fewha_cli)  # runs the real binary
  endif()
  if(name STREQUAL "test_soak_monitor" AND TARGET fewha_soak)
    add_dependencies(${name} fewha_soak)  # runs the real binary
    target_compile_definitions(${name} PRIVATE FEWHA_SOAK="$<TARGET_FILE:fewha_soak>")
  endif()
  if(name STREQUAL "test_cli_reliability")
    add_dependencies(${name} fewha_cli)  # runs the real binaries
    foreach(tool fewha_soak fewha_roofline perf_gate)
      if(TARGET ${tool})
        add_dependencies(${name} ${tool})
        string(TOUPPER ${tool} macro)
        if(tool STREQUAL "perf_gate")
          set(macro FEWHA_PERF_GATE)
        endif()
        target_compile_definitions(${name} PRIVATE ${macro}="$<TARGET_FILE:${tool}>")
      endif()
    endforeach()
  endif()
  if(name STREQUAL "test_perf_gate_instructions" AND TARGET perf_gate_count)
    add_dependencies(${name} perf_gate perf_gate_count)  # runs the real binaries
    target_compile_definitions(${name} PRIVATE FEWHA_PERF_GATE="$<TARGET_FILE:perf_gate>")
  endif()
  if(name STREQUAL "test_bench_fewha" AND TARGET bench_fewha)
    add_dependencies(${name} bench_fewha fewha_cli)  # runs the real binary
  endif()
  if(name STREQUAL "test_pinning")
    add_dependencies(${name} fewha_cli)  # runs the real binaries
    if(TARGET bench_fewha)
      add_dependencies(${name} bench_fewha)
    endif()
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endforeach()

# Without --out, every program writes to fewha-results/<host>/ in the current directory, never
# into the source tree (tests/check_default_output.sh).
if(TARGET bench_fewha AND TARGET fewha_roofline)
  add_test(NAME default_output_outside_source
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_default_output.sh ${PROJECT_SOURCE_DIR}
                   ${PROJECT_BINARY_DIR})
  set_tests_properties(default_output_outside_source PROPERTIES TIMEOUT 600)
endif()

# No tracked file refers to a path outside the repository (design notes, the shared paper folder,
# absolute paths of a development machine):
# scripts/check-self-contained.sh. It lists every offending line when it fails; label
# `self_contained` (ctest -L self_contained).
add_test(NAME self_contained_repository
         COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/check-self-contained.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(self_contained_repository PROPERTIES LABELS self_contained TIMEOUT 60)

# bench_latency runs briefly and writes what it should (tests/check_bench_latency.sh).
if(TARGET bench_latency)
  add_test(NAME bench_latency_outputs
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_bench_latency.sh
                   $<TARGET_FILE:bench_latency>)
  set_tests_properties(bench_latency_outputs PROPERTIES TIMEOUT 600)
endif()

# fewha_soak --streaming passes and matches the one-shot soak (tests/check_soak_streaming.sh).
if(TARGET fewha_soak)
  add_test(NAME soak_streaming_matches_one_shot
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_soak_streaming.sh
                   $<TARGET_FILE:fewha_soak>)
  set_tests_properties(soak_streaming_matches_one_shot PROPERTIES TIMEOUT 600)
endif()

# The plots' shared colours and markers (plotting/plot_style.py): distinct per variant, stable for
# unknown ones, and used by all three plot scripts.
find_program(FEWHA_PYTHON3 python3)
if(FEWHA_PYTHON3)
  add_test(NAME plot_style COMMAND ${FEWHA_PYTHON3} ${PROJECT_SOURCE_DIR}/plotting/test_plot_style.py)
  set_tests_properties(plot_style PROPERTIES TIMEOUT 60)
endif()

# The Python module's tests (tests/python, pytest): against `fewha op`, `fewha reconstruct`,
# `fewha geometry`, PyWavelets, and the README's Python example. No bytecode or pytest cache is
# written into the source tree.
if(TARGET fewha_python)
  add_test(NAME python_module
           COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider
                   ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(python_module PROPERTIES TIMEOUT 900 ENVIRONMENT
    "PYTHONPATH=${PROJECT_BINARY_DIR}/python;PYTHONDONTWRITEBYTECODE=1;FEWHA_CLI=$<TARGET_FILE:fewha_cli>;FEWHA_README=${PROJECT_SOURCE_DIR}/README.md")
endif()

# The CMake package: the consumer example (examples/consumer, with the README's CMake text)
# built against `cmake --install` of this build (scripts/check-package.sh; .ci/run also builds
# it through add_subdirectory).
# Not in a sanitizer build: its instrumented library is not what a consumer installs, and the
# consumer is built without the sanitizer runtime.
if(NOT FEWHA_SANITIZE)
  add_test(NAME cmake_package_install
           COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/check-package.sh ${PROJECT_BINARY_DIR} install)
  set_tests_properties(cmake_package_install PROPERTIES TIMEOUT 900)
endif()

# bench/compare_variants.py (the README's portable-SIMD table from a bench_kernels JSON) on a
# synthetic report.
if(FEWHA_PYTHON3)
  add_test(NAME compare_variants_script
           COMMAND ${FEWHA_PYTHON3} ${PROJECT_SOURCE_DIR}/bench/test_compare_variants.py)
  set_tests_properties(compare_variants_script PROPERTIES TIMEOUT 60)
endif()
