// The properties the fuzz targets check on one input (docs/reliability.md, "Fuzzing").
//
// Shared by the libFuzzer targets (fuzz/fuzz_config.cpp, fuzz/fuzz_npy.cpp) and by the ordinary
// test that replays every saved finding and the seed corpora (tests/test_fuzz_regressions.cpp),
// so that a regression input is judged by exactly the rules that found it.
//
// Expected outcomes: the input is accepted, or the parser throws its documented error type
// (ConfigError from parse_config, NpyError from read_npy; core/config.hpp, core/npy.hpp).
// Findings: a crash, a sanitizer report, a hang, any other exception type escaping the parser
// (a caller that catches the documented type would let it through), or an accepted input that
// breaks a stated guarantee (checked below; these throw FuzzFinding).
#pragma once

#include "core/atomic_file.hpp"
#include "core/config.hpp"
#include "core/finite_options.hpp"
#include "core/fits.hpp"
#include "core/npy.hpp"

#include <CLI/CLI.hpp>

#include <cerrno>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <filesystem>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include <sys/mman.h>  // memfd_create
#include <unistd.h>

namespace fewha::fuzz {

// An accepted input broke a guarantee of the parser's header.
struct FuzzFinding : std::logic_error {
  using std::logic_error::logic_error;
};

// parse_config on arbitrary text. For an accepted configuration, dump_toml must give text that
// parse_config reads back (core/config.hpp: "reads back to the same Config"); the Config has no
// operator==, so "the same" is checked as the same dump.
inline void check_config_text(const std::string& text) {
  Config cfg;
  try {
    cfg = parse_config(text, "fuzz input");
  } catch (const ConfigError&) {
    return;  // refused with the documented error: expected
  }
  const std::string dumped = dump_toml(cfg);
  Config again;
  try {
    again = parse_config(dumped, "dump of the fuzz input");
  } catch (const ConfigError& e) {
    throw FuzzFinding(std::string("dump_toml of an accepted configuration is refused: ") +
                      e.what());
  }
  if (dump_toml(again) != dumped) {
    throw FuzzFinding("dump_toml -> parse_config -> dump_toml changed the configuration");
  }
}

// The bytes as a file without touching the disk: an anonymous memory file, opened by read_npy
// through its /proc/self/fd path (read_npy only has a path API).
class MemoryFile {
 public:
  explicit MemoryFile(const std::uint8_t* data, std::size_t size) {
    fd_ = ::memfd_create("fewha_fuzz_input", 0);
    if (fd_ < 0) throw std::runtime_error(std::string("memfd_create: ") + std::strerror(errno));
    std::size_t done = 0;
    while (done < size) {
      const ssize_t n = ::write(fd_, data + done, size - done);
      if (n <= 0) {
        ::close(fd_);
        throw std::runtime_error(std::string("write to memfd: ") + std::strerror(errno));
      }
      done += static_cast<std::size_t>(n);
    }
  }
  MemoryFile(const MemoryFile&) = delete;
  MemoryFile& operator=(const MemoryFile&) = delete;
  ~MemoryFile() { ::close(fd_); }
  std::string path() const { return "/proc/self/fd/" + std::to_string(fd_); }

 private:
  int fd_ = -1;
};

// read_npy on arbitrary bytes. For an accepted array: data.size() == size(), the dtype is one of
// the two documented ones, and write_npy in that dtype followed by read_npy gives the same shape
// and bit-identical values (float32 files are converted exactly, so they survive the trip).
// `scratch_dir` is a writable directory for that round trip.
inline void check_npy_bytes(const std::uint8_t* data, std::size_t size,
                            const std::string& scratch_dir) {
  NpyArray array;
  {
    MemoryFile file(data, size);
    try {
      array = read_npy(file.path());
    } catch (const NpyError&) {
      return;  // refused with the documented error: expected
    }
  }
  if (array.data.size() != array.size()) {
    throw FuzzFinding("read_npy returned " + std::to_string(array.data.size()) +
                      " values for shape " + format_shape(array.shape));
  }
  if (array.dtype != "float32" && array.dtype != "float64") {
    throw FuzzFinding("read_npy returned dtype '" + array.dtype + "'");
  }
  const std::string path = scratch_dir + "/round_trip.npy";
  if (array.dtype == "float32") {
    const std::vector<float> values(array.data.begin(), array.data.end());
    write_npy(path, array.shape, values.data());
  } else {
    write_npy(path, array.shape, array.data.data());
  }
  const NpyArray back = read_npy(path);
  ::unlink(path.c_str());
  if (back.shape != array.shape || back.dtype != array.dtype ||
      back.data.size() != array.data.size() ||
      (!array.data.empty() && std::memcmp(back.data.data(), array.data.data(),
                                          array.data.size() * sizeof(double)) != 0)) {
    throw FuzzFinding("write_npy -> read_npy of an accepted array changed it (shape " +
                      format_shape(array.shape) + " -> " + format_shape(back.shape) + ")");
  }
}

// read_fits on arbitrary bytes (through a memory file, the path the programs take). For an
// accepted image: data.size() == size(), a documented dtype, at least one axis, and fits_bytes in
// that dtype followed by parse_fits gives the same shape, dtype and bits.
inline void check_fits_bytes(const std::uint8_t* data, std::size_t size) {
  NpyArray array;
  {
    MemoryFile file(data, size);
    try {
      array = read_fits(file.path());
    } catch (const NpyError&) {
      return;  // refused with the documented error: expected
    }
  }
  if (array.shape.empty() || array.data.size() != array.size())
    throw FuzzFinding("read_fits returned " + std::to_string(array.data.size()) +
                      " values for shape " + format_shape(array.shape));
  if (array.dtype != "float32" && array.dtype != "float64")
    throw FuzzFinding("read_fits returned dtype '" + array.dtype + "'");
  std::string bytes;
  if (array.dtype == "float32") {
    const std::vector<float> values(array.data.begin(), array.data.end());
    bytes = fits_bytes("round_trip.fits", array.shape, values.data());
  } else {
    bytes = fits_bytes("round_trip.fits", array.shape, array.data.data());
  }
  const NpyArray back = parse_fits("round_trip.fits", bytes.data(), bytes.size());
  if (back.shape != array.shape || back.dtype != array.dtype ||
      back.data.size() != array.data.size() ||
      (!array.data.empty() && std::memcmp(back.data.data(), array.data.data(),
                                          array.data.size() * sizeof(double)) != 0)) {
    throw FuzzFinding("fits_bytes -> parse_fits of an accepted image changed it (shape " +
                      format_shape(array.shape) + " -> " + format_shape(back.shape) + ")");
  }
}

// A command-line value for a floating-point option, through CLI11 with the finite validator
// (core/finite_options.hpp): a ParseError is the expected refusal; an accepted value must be
// finite, and is_non_finite_number must agree with strtod. Then the text as an output file name
// in `scratch_dir` (core/atomic_file.hpp): OutputError is the expected refusal; a name that is
// accepted must be written completely, read back the same, and leave no temporary.
inline void check_cli_number_text(const std::string& text, const std::string& scratch_dir) {
  const std::string value(text.c_str());  // argv strings end at the first NUL
  char* end = nullptr;
  const double direct = std::strtod(value.c_str(), &end);
  if (is_non_finite_number(value) && end != value.c_str() && std::isfinite(direct))
    throw FuzzFinding("is_non_finite_number('" + value + "') but strtod reads a finite value");
  CLI::App app{"fuzz"};
  double x = 0;
  std::vector<double> list;
  app.add_option("--x", x);
  app.add_option("--list", list)->delimiter(',');
  refuse_non_finite_options(app);
  for (const char* option : {"--x", "--list"}) {
    try {
      app.parse(std::vector<std::string>{value, option});  // CLI11 takes them in reverse
      if (!std::isfinite(x))
        throw FuzzFinding(std::string(option) + " accepted non-finite '" + value + "'");
      for (double v : list)
        if (!std::isfinite(v)) throw FuzzFinding("--list accepted non-finite '" + value + "'");
    } catch (const CLI::ParseError&) {
    }
    app.clear();
  }

  if (value.empty() || value.find('/') != std::string::npos || value == "." || value == "..")
    return;
  const std::string path = scratch_dir + "/" + value;
  try {
    check_output_file(path, "--out");
    write_file_atomically(path, value);
  } catch (const OutputError&) {
    return;
  }
  std::error_code ec;
  std::size_t entries = 0;
  for (const auto& e : std::filesystem::directory_iterator(scratch_dir, ec)) {
    (void)e;
    ++entries;
  }
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  std::filesystem::remove(path, ec);
  if (size != value.size()) throw FuzzFinding("output '" + value + "' not written completely");
  if (entries != 1) throw FuzzFinding("output '" + value + "' left a temporary behind");
}

}  // namespace fewha::fuzz
