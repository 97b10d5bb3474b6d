find_package(benchmark REQUIRED)
add_executable(bench_fewha bench_fewha.cpp)
target_link_libraries(bench_fewha PRIVATE fewha)
