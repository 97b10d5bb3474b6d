// NumPy .npy reading and writing (see npy.hpp).
//
// Writing uses xtensor's npy writer (xt::dump_npy). Reading does NOT go through xt::load_npy:
// xtensor 0.24.3 reads the header length through signed chars, so every file whose header is
// 128..255 bytes long modulo 256 (numpy writes 182 bytes for arrays of 11 or more dimensions,
// or long shapes) fails with "invalid header", and it never checks that the data was really
// read, so a truncated file comes back as an array of uninitialised values. Both were measured
// on this machine's xtensor-dev 0.24.3. The format is small (NEP 1: magic, version, header
// length, a Python dict literal, raw values), so the reader below parses just that much, checks
// the data size against the file size, and reads the values itself.
#include "core/npy.hpp"
#include "core/npy_stream.hpp"

#include "core/atomic_file.hpp"

#include <xtensor/xadapt.hpp>
#include <xtensor/xnpy.hpp>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <sstream>


#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "read_npy swaps big-endian values and write_npy writes native values as little-endian"
#endif

namespace fewha {

namespace {

constexpr char kMagic[] = "\x93NUMPY";
constexpr std::size_t kMagicLength = 6;

std::string system_reason() { return std::strerror(errno); }

// Product of the extents, or npos on overflow of `limit`.
std::size_t checked_count(const std::vector<std::size_t>& shape, std::size_t limit) {
  // Every non-zero extent must fit even when another extent is 0: the strides of an empty array
  // are still products of the extents (a zero must not hide an overflow; numpy refuses too).
  std::size_t count = 1;
  bool empty = false;
  for (std::size_t extent : shape) {
    if (extent == 0) {
      empty = true;
      continue;
    }
    if (count > limit / extent) return NpyArray::npos;
    count *= extent;
  }
  return empty ? 0 : count;
}

// The three entries of the header dict that NEP 1 requires.
struct NpyHeader {
  std::string descr;            // '<f8' etc., or the raw text of a structured descr list
  bool descr_is_list = false;   // structured dtype: descr is a list of fields
  bool fortran_order = false;
  std::vector<std::size_t> shape;
};

// Minimal parser of the header's Python dict literal, e.g.
//   {'descr': '<f8', 'fortran_order': False, 'shape': (100, 3), }
// Keys may come in any order and quoted with ' or "; shape extents may carry Python 2's 'L'.
class HeaderParser {
 public:
  HeaderParser(const std::string& text, const std::string& file) : text_(text), file_(file) {}

  NpyHeader parse() {
    NpyHeader header;
    bool seen_descr = false, seen_order = false, seen_shape = false;
    skip_space();
    expect('{');
    while (true) {
      skip_space();
      if (accept('}')) break;
      const std::string key = string_literal();
      skip_space();
      expect(':');
      skip_space();
      if (key == "descr") {
        if (peek() == '[') {
          header.descr = bracketed('[', ']');
          header.descr_is_list = true;
        } else {
          header.descr = string_literal();
        }
        seen_descr = true;
      } else if (key == "fortran_order") {
        const std::string value = identifier();
        if (value != "True" && value != "False") fail("fortran_order is '" + value + "'");
        header.fortran_order = value == "True";
        seen_order = true;
      } else if (key == "shape") {
        header.shape = shape_tuple();
        seen_shape = true;
      } else {
        fail("unexpected key '" + key + "'");
      }
      skip_space();
      if (accept('}')) break;
      expect(',');
    }
    if (!seen_descr) fail("no 'descr' key");
    if (!seen_order) fail("no 'fortran_order' key");
    if (!seen_shape) fail("no 'shape' key");
    skip_space();
    if (pos_ != text_.size()) fail("text after the closing '}'");
    return header;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    std::string shown = text_.substr(0, 120);
    while (!shown.empty() && (shown.back() == ' ' || shown.back() == '\n')) shown.pop_back();
    throw NpyError(file_ + ": not a valid npy file: bad header (" + what + "): " + shown);
  }
  char peek() const { return pos_ < text_.size() ? text_[pos_] : '\0'; }
  void skip_space() {
    while (pos_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
  }
  bool accept(char c) {
    if (peek() != c) return false;
    ++pos_;
    return true;
  }
  void expect(char c) {
    if (!accept(c)) fail(std::string("expected '") + c + "'");
  }
  std::string string_literal() {
    const char quote = peek();
    if (quote != '\'' && quote != '"') fail("expected a quoted string");
    const std::size_t end = text_.find(quote, pos_ + 1);
    if (end == std::string::npos) fail("unterminated string");
    std::string value = text_.substr(pos_ + 1, end - pos_ - 1);
    pos_ = end + 1;
    return value;
  }
  std::string identifier() {
    const std::size_t start = pos_;
    while (std::isalnum(static_cast<unsigned char>(peek())) || peek() == '_') ++pos_;
    return text_.substr(start, pos_ - start);
  }
  // Raw text from an opening bracket to its matching close (quotes are not special: a structured
  // descr is refused anyway, this only has to find where it ends).
  std::string bracketed(char open, char close) {
    const std::size_t start = pos_;
    int depth = 0;
    do {
      if (pos_ >= text_.size()) fail("unbalanced brackets");
      if (text_[pos_] == open) ++depth;
      if (text_[pos_] == close) --depth;
      ++pos_;
    } while (depth > 0);
    return text_.substr(start, pos_ - start);
  }
  std::vector<std::size_t> shape_tuple() {
    std::vector<std::size_t> shape;
    expect('(');
    while (true) {
      skip_space();
      if (accept(')')) break;
      if (!std::isdigit(static_cast<unsigned char>(peek()))) fail("shape extent is not a number");
      std::size_t extent = 0;
      while (std::isdigit(static_cast<unsigned char>(peek()))) {
        const std::size_t digit = static_cast<std::size_t>(text_[pos_++] - '0');
        if (extent > (std::numeric_limits<std::size_t>::max() - digit) / 10)
          fail("shape extent too large");
        extent = extent * 10 + digit;
      }
      accept('L');
      shape.push_back(extent);
      skip_space();
      if (accept(')')) break;
      expect(',');
    }
    return shape;
  }

  const std::string& text_;
  const std::string& file_;
  std::size_t pos_ = 0;
};

// numpy's name for a simple descr: "<i8" -> "int64", "|b1" -> "bool", "|O" -> "object".
std::string numpy_type_name(const std::string& descr) {
  std::size_t at = 0;
  if (!descr.empty() && std::strchr("<>|=", descr[0]) != nullptr) at = 1;
  if (at >= descr.size()) return descr;
  const char kind = descr[at];
  const std::string digits = descr.substr(at + 1);
  const bool numeric_size = !digits.empty() && digits.size() <= 4 &&  // stoul must not overflow
                            digits.find_first_not_of("0123456789") == std::string::npos;
  const std::string bits = numeric_size ? std::to_string(8 * std::stoul(digits)) : "";
  switch (kind) {
    case 'f': return numeric_size ? "float" + bits : descr;
    case 'i': return numeric_size ? "int" + bits : descr;
    case 'u': return numeric_size ? "uint" + bits : descr;
    case 'c': return numeric_size ? "complex" + bits : descr;
    case 'b': return "bool";
    case 'O': return "object";
    case 'U': return "str (" + descr + ")";
    case 'S': return "bytes (" + descr + ")";
    default: return descr;
  }
}

// The value layout a float32/float64 descr gives.
struct ValueLayout {
  std::size_t size = 0;     // bytes per value, 4 or 8
  bool big_endian = false;  // '>' (what astropy / FITS data saved with np.save has): swapped
};

// Checks that the dtype is float32/float64 of either byte order.
ValueLayout float_value_layout(const NpyHeader& header, const std::string& file) {
  if (header.descr_is_list) {
    throw NpyError(file + ": structured dtype " + header.descr +
                   " is not supported (need float32 or float64)");
  }
  const std::string& d = header.descr;
  const bool is_f4 = d.size() == 3 && d.compare(1, 2, "f4") == 0;
  const bool is_f8 = d.size() == 3 && d.compare(1, 2, "f8") == 0;
  if ((is_f4 || is_f8) && (d[0] == '<' || d[0] == '=' || d[0] == '>'))
    return {is_f4 ? std::size_t(4) : std::size_t(8), d[0] == '>'};
  throw NpyError(file + ": dtype " + numpy_type_name(d) +
                 " is not supported (need float32 or float64)");
}

// Closes the FILE on every path out of read_npy.
struct FileCloser {
  std::FILE* file;
  ~FileCloser() {
    if (file != nullptr) std::fclose(file);
  }
};

std::uint32_t little_endian_u32(const unsigned char* bytes, std::size_t n) {
  std::uint32_t value = 0;
  for (std::size_t i = n; i-- > 0;) value = (value << 8) | bytes[i];
  return value;
}

// Reads `count` values of type T (U: the unsigned integer of the same size, for the swap).
template <class T, class U>
void read_values(std::FILE* file, std::size_t count, bool big_endian, const std::string& path,
                 std::vector<double>& out) {
  static_assert(sizeof(T) == sizeof(U), "swap through an integer of the value's size");
  std::vector<U> raw(count);
  if (count > 0 && std::fread(raw.data(), sizeof(U), count, file) != count) {
    throw NpyError(path + ": read error after the header: " + system_reason());
  }
  out.resize(count);
  for (std::size_t i = 0; i < count; ++i) {
    U bits = raw[i];
    if (big_endian) {
      if constexpr (sizeof(U) == 4) bits = __builtin_bswap32(bits);
      else bits = __builtin_bswap64(bits);
    }
    T value;
    std::memcpy(&value, &bits, sizeof value);
    out[i] = value;
  }
}

template <class T>
std::string npy_bytes_typed(const std::string& path, const std::vector<std::size_t>& shape,
                     const T* data) {
  const std::size_t count = checked_count(shape, std::numeric_limits<std::size_t>::max() / sizeof(T));
  if (count == NpyArray::npos) {
    throw NpyError(path + ": cannot write: shape " + format_shape(shape) + " is too large");
  }
  if (count > 0 && data == nullptr) {
    throw NpyError(path + ": cannot write: no data given for shape " + format_shape(shape));
  }
  // xt::adapt views the caller's values without copying; dump_npy formats header and data.
  const auto view = xt::adapt(data, count, xt::no_ownership(), shape);
  return xt::dump_npy(view);
}

}  // namespace

std::string npy_header(const std::vector<std::size_t>& shape, bool float64) {
  const std::size_t value = float64 ? sizeof(double) : sizeof(float);
  if (checked_count(shape, std::numeric_limits<std::size_t>::max() / value) == NpyArray::npos)
    throw NpyError("cannot write: shape " + format_shape(shape) + " is too large");
  // The same formatter as dump_npy (npy_bytes), so that header + values are its bytes exactly.
  std::ostringstream out;
  xt::detail::write_header(out,
                           float64 ? xt::detail::build_typestring<double>()
                                   : xt::detail::build_typestring<float>(),
                           false, shape);
  return out.str();
}

std::size_t NpyArray::size() const {
  std::size_t count = 1;
  for (std::size_t extent : shape) count *= extent;
  return count;
}

NpyArray read_npy(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    throw NpyError(path + ": cannot read: is a directory, not an npy file");
  }
  FileCloser closer{std::fopen(path.c_str(), "rb")};
  std::FILE* file = closer.file;
  if (file == nullptr) throw NpyError(path + ": cannot open: " + system_reason());
  if (std::fseek(file, 0, SEEK_END) != 0) throw NpyError(path + ": cannot seek: " + system_reason());
  const long end = std::ftell(file);
  if (end < 0) throw NpyError(path + ": cannot tell file size: " + system_reason());
  const std::size_t file_size = static_cast<std::size_t>(end);
  std::rewind(file);

  // Preamble: magic (6), version (2), header length (2 for version 1, 4 for versions 2 and 3).
  unsigned char preamble[12] = {};
  const std::size_t got = std::fread(preamble, 1, std::min<std::size_t>(12, file_size), file);
  if (got < kMagicLength || std::memcmp(preamble, kMagic, kMagicLength) != 0) {
    std::string why = file_size == 0 ? "the file is empty"
                                     : "it does not start with the \\x93NUMPY magic string";
    if (got >= 2 && preamble[0] == 'P' && preamble[1] == 'K') {
      why += "; it looks like a zip/.npz archive, which is not supported (save one array with np.save)";
    }
    throw NpyError(path + ": not an npy file: " + why);
  }
  if (got < 8) throw NpyError(path + ": file is truncated inside the npy preamble");
  const unsigned major = preamble[6], minor = preamble[7];
  if (!((major == 1 || major == 2 || major == 3) && minor == 0)) {
    throw NpyError(path + ": npy format version " + std::to_string(major) + "." +
                   std::to_string(minor) + " is not supported (1.0, 2.0 and 3.0 are)");
  }
  const std::size_t length_bytes = major == 1 ? 2 : 4;
  const std::size_t header_start = 8 + length_bytes;
  if (got < header_start) throw NpyError(path + ": file is truncated inside the npy preamble");
  const std::size_t header_length = little_endian_u32(preamble + 8, length_bytes);
  if (header_start + header_length > file_size) {
    throw NpyError(path + ": file is truncated: header length says " +
                   std::to_string(header_length) + " header bytes, found " +
                   std::to_string(file_size - header_start));
  }
  std::string header_text(header_length, '\0');
  if (std::fseek(file, static_cast<long>(header_start), SEEK_SET) != 0 ||
      std::fread(header_text.data(), 1, header_length, file) != header_length) {
    throw NpyError(path + ": read error in the header: " + system_reason());
  }
  const NpyHeader header = HeaderParser(header_text, path).parse();

  const ValueLayout layout = float_value_layout(header, path);
  const std::size_t value_size = layout.size;
  if (header.fortran_order && header.shape.size() >= 2) {
    throw NpyError(path + ": Fortran-ordered arrays are not supported; save with "
                   "np.ascontiguousarray");
  }
  const std::size_t count =
      checked_count(header.shape, std::numeric_limits<std::size_t>::max() / value_size);
  if (count == NpyArray::npos) {
    throw NpyError(path + ": shape " + format_shape(header.shape) + " is too large");
  }
  const std::size_t data_start = header_start + header_length;
  const std::size_t data_bytes = file_size - data_start;
  if (data_bytes < count * value_size) {
    throw NpyError(path + ": file is truncated: header says " + std::to_string(count) +
                   " values, found " + std::to_string(data_bytes / value_size));
  }
  if (data_bytes > count * value_size) {
    throw NpyError(path + ": file has " + std::to_string(data_bytes - count * value_size) +
                   " bytes after the " + std::to_string(count) +
                   " values its header describes (not a plain np.save file?)");
  }

  NpyArray array;
  array.shape = header.shape;
  array.dtype = value_size == 4 ? "float32" : "float64";
  if (value_size == 4) {
    read_values<float, std::uint32_t>(file, count, layout.big_endian, path, array.data);
  } else {
    read_values<double, std::uint64_t>(file, count, layout.big_endian, path, array.data);
  }
  return array;
}

std::string format_shape(const std::vector<std::size_t>& shape) {
  std::ostringstream out;
  out << '(';
  for (std::size_t i = 0; i < shape.size(); ++i) out << (i ? ", " : "") << shape[i];
  out << (shape.size() == 1 ? ",)" : ")");
  return out.str();
}

std::string format_shape(const std::vector<long>& shape) {
  std::ostringstream out;
  out << '(';
  for (std::size_t i = 0; i < shape.size(); ++i) {
    out << (i ? ", " : "");
    if (shape[i] < 0) {
      out << '*';
    } else {
      out << shape[i];
    }
  }
  out << (shape.size() == 1 ? ",)" : ")");
  return out.str();
}

void require_shape(const NpyArray& a, const std::vector<long>& expected, const std::string& what,
                   const std::string& purpose) {
  bool matches = a.shape.size() == expected.size();
  for (std::size_t i = 0; matches && i < expected.size(); ++i) {
    matches = expected[i] < 0 || a.shape[i] == static_cast<std::size_t>(expected[i]);
  }
  if (matches) return;
  throw NpyError(what + ": expected shape " + format_shape(expected) +
                 (purpose.empty() ? "" : " for " + purpose) + ", got " + format_shape(a.shape));
}

std::string npy_bytes(const std::string& path, const std::vector<std::size_t>& shape,
                      const float* data) {
  return npy_bytes_typed(path, shape, data);
}

std::string npy_bytes(const std::string& path, const std::vector<std::size_t>& shape,
                      const double* data) {
  return npy_bytes_typed(path, shape, data);
}

namespace {
template <class T>
void write_npy_typed(const std::string& path, const std::vector<std::size_t>& shape,
                     const T* data) {
  const std::string bytes = npy_bytes(path, shape, data);
  try {
    write_file_atomically(path, bytes);
  } catch (const OutputError& e) {
    throw NpyError(e.what());
  }
}
}  // namespace

void write_npy(const std::string& path, const std::vector<std::size_t>& shape, const float* data) {
  write_npy_typed(path, shape, data);
}

void write_npy(const std::string& path, const std::vector<std::size_t>& shape, const double* data) {
  write_npy_typed(path, shape, data);
}

std::size_t first_non_finite(const NpyArray& a) {
  for (std::size_t i = 0; i < a.data.size(); ++i) {
    if (!std::isfinite(a.data[i])) return i;
  }
  return NpyArray::npos;
}

}  // namespace fewha
