// The header of a .npy file on its own, for arrays too large to copy into one string (the
// least-squares eigenvectors on MAORY are 0.7 GB): write npy_header(shape) and then the raw C-order
// values through OutputGroup::add_written. The bytes equal the start of npy_bytes (core/npy.hpp).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace fewha {

// float64 = true: '<f8', else '<f4'; C order. NpyError for a shape whose size overflows.
std::string npy_header(const std::vector<std::size_t>& shape, bool float64);

}  // namespace fewha
