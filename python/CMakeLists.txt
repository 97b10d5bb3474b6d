# The `fewha` Python module (pybind11; docs/python.md), built into build/python so that
# PYTHONPATH=build/python imports it. The Python used is the first python3 on PATH that has
# NumPy (so that a pyenv shim without it does not win over the system's), unless
# -DPython_EXECUTABLE=... names one.
if(NOT DEFINED Python_EXECUTABLE)
  find_program(fewha_path_python python3)
  foreach(candidate ${fewha_path_python} /usr/bin/python3)
    execute_process(COMMAND ${candidate} -c "import numpy" RESULT_VARIABLE no_numpy
                    OUTPUT_QUIET ERROR_QUIET)
    if(no_numpy EQUAL 0)
      set(Python_EXECUTABLE ${candidate} CACHE FILEPATH "Python for the fewha module and its tests")
      break()
    endif()
  endforeach()
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.6 CONFIG REQUIRED)

pybind11_add_module(fewha_python fewha_module.cpp build_info.cpp)
set_target_properties(fewha_python PROPERTIES OUTPUT_NAME fewha
                      LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python)
target_compile_definitions(fewha_python PRIVATE FEWHA_VERSION="${PROJECT_VERSION}")
target_link_libraries(fewha_python PRIVATE fewha)

# fewha.build_info(): compiler, flags and commit for the records of python/bench_step.py. Only
# build_info.cpp sees them (and the generated commit header), so a new commit recompiles it alone.
string(TOUPPER "${CMAKE_BUILD_TYPE}" fewha_py_build_type)
set(fewha_py_compiler "${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}")
string(REPLACE "GNU " "GCC " fewha_py_compiler "${fewha_py_compiler}")
string(STRIP "${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${fewha_py_build_type}}" fewha_py_flags)
set_source_files_properties(build_info.cpp PROPERTIES COMPILE_DEFINITIONS
  "FEWHA_PY_COMPILER=\"${fewha_py_compiler}\";FEWHA_PY_BUILD_TYPE=\"${CMAKE_BUILD_TYPE}\";FEWHA_PY_FLAGS=\"${fewha_py_flags}\"")
target_include_directories(fewha_python PRIVATE ${PROJECT_BINARY_DIR}/generated)
add_dependencies(fewha_python fewha_build_info)
