#include "python/build_info.hpp"

#include "fewha_build_info.hpp"  // generated at every build (cmake/build_info.cmake)

namespace fewha {

std::string python_build_compiler() { return FEWHA_PY_COMPILER; }
std::string python_build_type() { return FEWHA_PY_BUILD_TYPE; }
std::string python_build_flags() { return FEWHA_PY_FLAGS; }
std::string python_build_commit() { return FEWHA_BUILD_COMMIT; }
bool python_build_commit_dirty() { return FEWHA_BUILD_COMMIT_DIRTY != 0; }

}  // namespace fewha
