cmake_minimum_required(VERSION 3.20)
project(reconstruct_maory LANGUAGES CXX)
if(FEWHA_SOURCE_DIR)   # a checkout of FEWHA-bench, built as part of this project
  add_subdirectory(${FEWHA_SOURCE_DIR} fewha)
else()                 # an installed FEWHA-bench: -DCMAKE_PREFIX_PATH=<its prefix>
  find_package(fewha 1.0 REQUIRED)
endif()
add_executable(reconstruct_maory reconstruct_maory.cpp)
target_link_libraries(reconstruct_maory PRIVATE fewha::fewha)
