// Array files by extension: names ending in .fits, .fit or .fts (any case) are FITS images
// (core/fits.hpp), every other name is .npy (core/npy.hpp). Both give the same NpyArray (shape in
// C order, values as double, dtype "float32" or "float64"), so that every shape and dtype check
// of the programs applies to either format; errors of both are NpyError naming the file.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "core/npy.hpp"

namespace fewha {

bool is_fits_path(const std::string& path);

// read_fits or read_npy, by extension.
NpyArray read_array(const std::string& path);

// fits_bytes or npy_bytes, by extension (for OutputGroup, core/atomic_file.hpp).
std::string array_bytes(const std::string& path, const std::vector<std::size_t>& shape,
                        const float* data);
std::string array_bytes(const std::string& path, const std::vector<std::size_t>& shape,
                        const double* data);

// "FITS" or ".npy" for messages and help texts.
const char* array_format_name(const std::string& path);

}  // namespace fewha
