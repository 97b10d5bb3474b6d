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

pybind11_add_module(fewha_python fewha_module.cpp)
set_target_properties(fewha_python PROPERTIES OUTPUT_NAME fewha
                      LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python)
target_compile_definitions(fewha_python PRIVATE FEWHA_VERSION="${PROJECT_VERSION}")
target_link_libraries(fewha_python PRIVATE fewha)

# Per-frame cost of Reconstructor.step() over the C++ call (python/bench_step.py, docs/python.md):
# the C++ side of that comparison.
add_executable(bench_step_cpp bench_step_cpp.cpp)
target_link_libraries(bench_step_cpp PRIVATE fewha)
