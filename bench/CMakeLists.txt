find_package(benchmark REQUIRED)

# bench_fewha: the main job (Algorithm 1 on a frozen-flow stream; sweeps over variants, threads,
# iterations). Sources in bench/fewha/.
file(GLOB FEWHA_BENCH_FEWHA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fewha/*.cpp)
add_executable(bench_fewha ${FEWHA_BENCH_FEWHA_SOURCES})
target_link_libraries(bench_fewha PRIVATE fewha_sim)

# bench_kernels: Google Benchmark micro-benchmarks of every kernel family x variant.
file(GLOB FEWHA_BENCH_KERNEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/*.cpp)
if(FEWHA_BENCH_KERNEL_SOURCES)
  add_executable(bench_kernels ${FEWHA_BENCH_KERNEL_SOURCES})
  target_link_libraries(bench_kernels PRIVATE fewha_sim benchmark::benchmark)
endif()

# perf_gate: the CI performance gate (ratios measured in one run, deterministic figures) against
# results/baseline.json. Sources in bench/gate/.
file(GLOB FEWHA_PERF_GATE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/gate/*.cpp)
if(FEWHA_PERF_GATE_SOURCES)
  add_executable(perf_gate ${FEWHA_PERF_GATE_SOURCES})
  target_link_libraries(perf_gate PRIVATE fewha_sim)
endif()

# fewha_soak: the long closed-loop run (memory growth, residual drift, slow frames;
# docs/reliability.md, scripts/soak.sh). Sources in bench/soak/.
file(GLOB FEWHA_SOAK_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/soak/*.cpp)
if(FEWHA_SOAK_SOURCES)
  add_executable(fewha_soak ${FEWHA_SOAK_SOURCES})
  target_link_libraries(fewha_soak PRIVATE fewha_sim)
endif()

# bench_latency: latency and jitter from the last WFS packet to the commands, one-shot against
# the streaming frame (docs/latency.md). Sources in bench/latency/ (and the soak's replay stream).
file(GLOB FEWHA_LATENCY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/latency/*.cpp)
if(FEWHA_LATENCY_SOURCES)
  add_executable(bench_latency ${FEWHA_LATENCY_SOURCES}
                               ${CMAKE_CURRENT_SOURCE_DIR}/soak/replay_stream.cpp)
  target_link_libraries(bench_latency PRIVATE fewha_sim)
endif()

# perf_gate_count: one frame and one apply_M per variant in callgrind regions, for perf_gate's
# instruction-count checks (run under valgrind by perf_gate). Needs valgrind/callgrind.h.
find_path(FEWHA_CALLGRIND_INCLUDE_DIR valgrind/callgrind.h)
if(FEWHA_CALLGRIND_INCLUDE_DIR AND TARGET perf_gate)
  add_executable(perf_gate_count ${CMAKE_CURRENT_SOURCE_DIR}/gate_count/main.cpp)
  target_include_directories(perf_gate_count PRIVATE ${FEWHA_CALLGRIND_INCLUDE_DIR})
  target_link_libraries(perf_gate_count PRIVATE fewha_sim)
  add_dependencies(perf_gate perf_gate_count)  # perf_gate runs it
else()
  message(STATUS "valgrind/callgrind.h not found: perf_gate_count (instruction-count checks) not built")
endif()
