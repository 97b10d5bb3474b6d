// How the module was built, for the records of its measurements (python/bench_step.py). Kept in
// its own small file: the commit changes at every commit, and only this file then recompiles.
#pragma once

#include <string>

namespace fewha {

std::string python_build_compiler();  // "GCC 12.2.0"
std::string python_build_type();      // CMAKE_BUILD_TYPE, e.g. "Release"
std::string python_build_flags();     // CMAKE_CXX_FLAGS and the build type's flags
std::string python_build_commit();    // source commit at the last build, "unknown" outside git
bool python_build_commit_dirty();     // tracked files differed from that commit

}  // namespace fewha
