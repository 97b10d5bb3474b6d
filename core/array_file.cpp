#include "core/array_file.hpp"

#include <algorithm>
#include <cctype>

#include "core/fits.hpp"

namespace fewha {

bool is_fits_path(const std::string& path) {
  const std::size_t dot = path.find_last_of('.');
  if (dot == std::string::npos || path.find('/', dot) != std::string::npos) return false;
  std::string ext = path.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext == "fits" || ext == "fit" || ext == "fts";
}

NpyArray read_array(const std::string& path) {
  return is_fits_path(path) ? read_fits(path) : read_npy(path);
}

std::string array_bytes(const std::string& path, const std::vector<std::size_t>& shape,
                        const float* data) {
  return is_fits_path(path) ? fits_bytes(path, shape, data) : npy_bytes(path, shape, data);
}

std::string array_bytes(const std::string& path, const std::vector<std::size_t>& shape,
                        const double* data) {
  return is_fits_path(path) ? fits_bytes(path, shape, data) : npy_bytes(path, shape, data);
}

const char* array_format_name(const std::string& path) {
  return is_fits_path(path) ? "FITS" : ".npy";
}

}  // namespace fewha
