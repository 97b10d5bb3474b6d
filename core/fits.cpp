// FITS images through cfitsio (see fits.hpp).
#include "core/fits.hpp"

#include <fitsio.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>

namespace fewha {

namespace {

constexpr int kMaxAxes = 32;           // like numpy
constexpr std::size_t kFitsBlock = 2880;  // FITS files are whole blocks of 2880 bytes

// cfitsio's text for a status, and the first message of its error stack (more specific).
std::string cfitsio_reason(int status) {
  char text[FLEN_STATUS] = {};
  fits_get_errstatus(status, text);
  std::string reason = text;
  char detail[FLEN_ERRMSG] = {};
  if (fits_read_errmsg(detail) && detail[0] != '\0' && reason.find(detail) == std::string::npos)
    reason += " (" + std::string(detail) + ")";
  fits_clear_errmsg();
  return reason;
}

// Closes the file on every path out (the status of closing after an error does not matter).
struct FitsCloser {
  fitsfile* file = nullptr;
  ~FitsCloser() {
    if (file != nullptr) {
      int ignored = 0;
      fits_close_file(file, &ignored);
    }
  }
};

const char* bitpix_name(int bitpix) {
  switch (bitpix) {
    case BYTE_IMG: return "uint8";
    case SHORT_IMG: return "int16";
    case LONG_IMG: return "int32";
    case LONGLONG_IMG: return "int64";
    default: return "integer";
  }
}

// Reads the image of the current HDU (the primary, or the first image extension when the
// primary holds no data).
NpyArray read_image(fitsfile* f, const std::string& name) {
  int status = 0;
  int bitpix = 0, naxis = 0;
  long long naxes[kMaxAxes] = {};
  auto fail = [&](const std::string& what) -> NpyError {
    return NpyError(name + ": " + what + ": " + cfitsio_reason(status));
  };
  if (fits_get_img_paramll(f, kMaxAxes, &bitpix, &naxis, naxes, &status))
    throw fail("not a readable FITS image");
  if (naxis == 0) {
    int hdu_type = 0;
    if (fits_movrel_hdu(f, 1, &hdu_type, &status) || hdu_type != IMAGE_HDU) {
      throw NpyError(name + ": the FITS file holds no image data (the primary HDU has NAXIS = 0 "
                     "and no image extension follows)");
    }
    if (fits_get_img_paramll(f, kMaxAxes, &bitpix, &naxis, naxes, &status))
      throw fail("not a readable FITS image extension");
    if (naxis == 0)
      throw NpyError(name + ": the FITS file holds no image data (NAXIS = 0 in the primary HDU "
                     "and in the first image extension)");
  }
  if (naxis < 0 || naxis > kMaxAxes)
    throw NpyError(name + ": FITS image with NAXIS = " + std::to_string(naxis) +
                   " is not supported (1 to " + std::to_string(kMaxAxes) + " axes)");
  if (bitpix != FLOAT_IMG && bitpix != DOUBLE_IMG) {
    throw NpyError(name + ": FITS image of BITPIX " + std::to_string(bitpix) + " (" +
                   bitpix_name(bitpix) + ") is not supported (need float32, BITPIX -32, or " +
                   "float64, BITPIX -64)");
  }
  // Scaled data would not be the file's values; refuse rather than rescale silently.
  for (const char* key : {"BSCALE", "BZERO"}) {
    double value = 0;
    int key_status = 0;
    if (fits_read_key(f, TDOUBLE, key, &value, nullptr, &key_status) == 0 &&
        value != (std::strcmp(key, "BSCALE") == 0 ? 1.0 : 0.0)) {
      throw NpyError(name + ": scaled FITS data (" + key + " = " + std::to_string(value) +
                     ") is not supported; store the values themselves as float32 or float64");
    }
  }
  NpyArray a;
  a.dtype = bitpix == FLOAT_IMG ? "float32" : "float64";
  std::size_t count = 1;
  const std::size_t limit = std::numeric_limits<std::size_t>::max() / 8;
  for (int i = naxis - 1; i >= 0; --i) {  // C order: slowest axis (NAXISn) first
    if (naxes[i] < 0) throw NpyError(name + ": negative FITS axis length");
    const std::size_t extent = static_cast<std::size_t>(naxes[i]);
    if (extent != 0 && count > limit / extent)
      throw NpyError(name + ": FITS image shape is too large");
    count *= extent;
    a.shape.push_back(extent);
  }
  // The data must be in the file: cfitsio would otherwise report a read past the end.
  a.data.assign(count, 0.0);
  if (count > 0) {
    double null_value = 0;  // 0: no null substitution, NaN stays NaN
    int any_null = 0;
    if (fits_read_img(f, TDOUBLE, 1, static_cast<LONGLONG>(count), &null_value, a.data.data(),
                      &any_null, &status))
      throw fail("cannot read the FITS image data (truncated file?)");
  }
  return a;
}

template <class T>
std::string fits_bytes_typed(const std::string& path, const std::vector<std::size_t>& shape,
                             const T* data) {
  if (shape.empty())
    throw NpyError(path + ": cannot write a 0-d array as FITS (use .npy for a scalar)");
  if (shape.size() > kMaxAxes) throw NpyError(path + ": too many axes for FITS");
  std::vector<long> naxes(shape.rbegin(), shape.rend());  // FITS lists the fastest axis first
  std::size_t count = 1;
  for (std::size_t e : shape) count *= e;
  if (count > 0 && data == nullptr)
    throw NpyError(path + ": cannot write: no data given for shape " + format_shape(shape));

  // cfitsio writes into a malloc'd buffer that it grows with realloc.
  std::size_t capacity = kFitsBlock * 4;
  void* buffer = std::malloc(capacity);
  if (buffer == nullptr) throw NpyError(path + ": cannot write: out of memory");
  std::unique_ptr<void*, void (*)(void**)> owner(&buffer, [](void** b) { std::free(*b); });
  int status = 0;
  fitsfile* f = nullptr;
  auto fail = [&](const char* what) {
    const std::string reason = cfitsio_reason(status);
    if (f != nullptr) {
      int ignored = 0;
      fits_close_file(f, &ignored);
    }
    return NpyError(path + ": cannot write FITS (" + what + "): " + reason);
  };
  if (fits_create_memfile(&f, &buffer, &capacity, kFitsBlock, std::realloc, &status))
    throw fail("memory file");
  const int bitpix = sizeof(T) == 4 ? FLOAT_IMG : DOUBLE_IMG;
  if (fits_create_img(f, bitpix, static_cast<int>(naxes.size()), naxes.data(), &status))
    throw fail("header");
  if (count > 0 &&
      fits_write_img(f, sizeof(T) == 4 ? TFLOAT : TDOUBLE, 1, static_cast<LONGLONG>(count),
                     const_cast<T*>(data), &status))
    throw fail("data");
  LONGLONG head_start = 0, data_start = 0, data_end = 0;
  if (fits_flush_file(f, &status) ||
      fits_get_hduaddrll(f, &head_start, &data_start, &data_end, &status))
    throw fail("size");
  if (fits_close_file(f, &status)) {
    f = nullptr;
    throw fail("close");
  }
  // The file ends at the last data block (data_end is already a block boundary).
  std::size_t size = static_cast<std::size_t>(data_end);
  size = (size + kFitsBlock - 1) / kFitsBlock * kFitsBlock;
  if (size > capacity) size = capacity;
  return std::string(static_cast<const char*>(buffer), size);
}

}  // namespace

NpyArray read_fits(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw NpyError(path + ": cannot read: is a directory, not a FITS file");
  if (!std::filesystem::exists(path, ec))
    throw NpyError(path + ": cannot open: No such file or directory");
  FitsCloser closer;
  int status = 0;
  // diskfile: the name is a plain path (no "[1]" sections, "-" for stdin, compressed names).
  if (fits_open_diskfile(&closer.file, path.c_str(), READONLY, &status)) {
    closer.file = nullptr;
    throw NpyError(path + ": not a FITS file or cannot open it: " + cfitsio_reason(status));
  }
  return read_image(closer.file, path);
}

NpyArray parse_fits(const std::string& name, const void* bytes, std::size_t size) {
  // cfitsio's memory driver may write to the buffer's bookkeeping, never to the bytes we pass
  // in READONLY mode; it still wants a non-const pointer, so it gets a private copy.
  std::vector<char> copy(static_cast<const char*>(bytes), static_cast<const char*>(bytes) + size);
  void* buffer = copy.data();
  std::size_t buffer_size = copy.size();
  FitsCloser closer;
  int status = 0;
  if (size == 0 ||
      fits_open_memfile(&closer.file, "memory.fits", READONLY, &buffer, &buffer_size, 0, nullptr,
                        &status)) {
    closer.file = nullptr;
    throw NpyError(name + ": not a FITS file: " +
                   (size == 0 ? std::string("the file is empty") : cfitsio_reason(status)));
  }
  return read_image(closer.file, name);
}

std::string fits_bytes(const std::string& path, const std::vector<std::size_t>& shape,
                       const float* data) {
  return fits_bytes_typed(path, shape, data);
}

std::string fits_bytes(const std::string& path, const std::vector<std::size_t>& shape,
                       const double* data) {
  return fits_bytes_typed(path, shape, data);
}

}  // namespace fewha
