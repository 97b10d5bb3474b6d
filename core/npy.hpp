// NumPy .npy files for the command line: `fewha op` and `fewha reconstruct` exchange float32 and
// float64 arrays in C order with Python users (np.save / np.load).
//
// Only float32/float64 C-ordered arrays are accepted (either byte order: big-endian values, as
// np.save writes data from astropy.io.fits, are byte-swapped); everything else is refused
// with an NpyError whose message names the file and says what is wrong and how to fix it.
// No xtensor type appears here: callers see plain std::vector values.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

namespace fewha {

struct NpyError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct NpyArray {
  static constexpr std::size_t npos = static_cast<std::size_t>(-1);  // == std::string::npos

  std::vector<std::size_t> shape;  // empty for a 0-d (scalar) array
  std::vector<double> data;        // C (row-major) order, float32 files converted exactly
  std::string dtype;               // "float32" or "float64", as stored in the file

  // Number of values the shape describes (1 for a 0-d array); equals data.size() after read_npy.
  std::size_t size() const;
};

// Reads a float32 or float64 C-ordered .npy file (format versions 1.0, 2.0, 3.0), little- or
// big-endian ('<f4', '>f8', ...; big-endian values are byte-swapped).
// 0-d arrays (np.save of a scalar) and empty arrays are accepted. NaN/Inf values are kept as they
// are (see first_non_finite). Any other file -- integer/complex/object/structured dtypes,
// Fortran order, truncated or over-long data, not an npy file, missing or
// unreadable file -- raises NpyError naming the file.
NpyArray read_npy(const std::string& path);

// Python-style shape text: "()", "(24576,)", "(100, 3)". In expected shapes -1 prints as "*".
std::string format_shape(const std::vector<std::size_t>& shape);
std::string format_shape(const std::vector<long>& shape);

// Throws NpyError unless a.shape matches `expected` (same number of dimensions; -1 = any extent).
// Message: "<what>: expected shape (24576,) for <purpose>, got (100, 3)"; `what` names the file
// (e.g. "--in x.npy"), `purpose` says what the array is for ("dwt input of config maory") and is
// left out of the message when empty.
void require_shape(const NpyArray& a, const std::vector<long>& expected, const std::string& what,
                   const std::string& purpose = "");

// Write `shape` values from `data` (C order) as float32 / float64 .npy, through
// write_file_atomically (core/atomic_file.hpp): a regular file is replaced only when the new one
// is complete, a device or FIFO is written directly, a symbolic link's target is written. On any
// error nothing new is left at `path` and the NpyError names the path and the system's reason.
void write_npy(const std::string& path, const std::vector<std::size_t>& shape, const float* data);
void write_npy(const std::string& path, const std::vector<std::size_t>& shape, const double* data);

// The bytes write_npy would write (for OutputGroup); NpyError naming `path` for a bad shape.
std::string npy_bytes(const std::string& path, const std::vector<std::size_t>& shape,
                      const float* data);
std::string npy_bytes(const std::string& path, const std::vector<std::size_t>& shape,
                      const double* data);

// Index (C order) of the first NaN or +-Inf in a.data, or NpyArray::npos when all are finite.
std::size_t first_non_finite(const NpyArray& a);

}  // namespace fewha
