// FITS image files (cfitsio) for the array inputs and outputs of the programs, next to .npy
// (core/npy.hpp); core/array_file.hpp chooses between them by the file name's extension.
//
// Read: the primary image (or, when the primary HDU holds no data, the first image extension) of
// BITPIX -32 (float32) or -64 (float64), 1 to 32 axes. FITS lists axes fastest first (NAXIS1 is
// the x / column extent), so the C-order shape is the axes reversed: an image written by
// astropy.io.fits.writeto(name, a) reads back as a.shape. Integer images, scaled data
// (BSCALE != 1 or BZERO != 0), tables, compressed images and broken files raise NpyError naming
// the file; NaN values are kept as they are (like read_npy). Written files are one primary image
// of the array's dtype.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "core/npy.hpp"

namespace fewha {

// Reads a FITS file from disk (no cfitsio extended file-name syntax: the name is a path).
NpyArray read_fits(const std::string& path);

// Reads a FITS file held in memory; `name` is used in messages only.
NpyArray parse_fits(const std::string& name, const void* bytes, std::size_t size);

// The bytes of a FITS file holding `shape` values from `data` (C order); NpyError naming `path`
// for a 0-d shape (FITS has no 0-d image) or a cfitsio failure.
std::string fits_bytes(const std::string& path, const std::vector<std::size_t>& shape,
                       const float* data);
std::string fits_bytes(const std::string& path, const std::vector<std::size_t>& shape,
                       const double* data);

}  // namespace fewha
