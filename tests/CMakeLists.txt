find_package(GTest REQUIRED)
include(GoogleTest)
# One executable per test source (tests/test_*.cpp); every test is registered with ctest.
file(GLOB FEWHA_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${FEWHA_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE fewha GTest::gtest GTest::gtest_main)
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
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_default_output.sh ${CMAKE_SOURCE_DIR}
                   ${CMAKE_BINARY_DIR})
  set_tests_properties(default_output_outside_source PROPERTIES TIMEOUT 600)
endif()

# No tracked file refers to a path outside the repository (design notes, the shared paper folder,
# absolute paths of a development machine):
# scripts/check-self-contained.sh. It lists every offending line when it fails; label
# `self_contained` (ctest -L self_contained).
add_test(NAME self_contained_repository
         COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/check-self-contained.sh ${CMAKE_SOURCE_DIR})
set_tests_properties(self_contained_repository PROPERTIES LABELS self_contained TIMEOUT 60)
