// libFuzzer target: the bytes as an .npy file for fewha::read_npy (core/npy.hpp), passed through
// an anonymous memory file. NpyError is the expected refusal; everything else that escapes, any
// sanitizer report and a broken write/read round trip are findings (fuzz/fuzz_checks.hpp).
#include "fuzz/fuzz_checks.hpp"

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>

#include <unistd.h>

namespace {

// One scratch directory per fuzzing process for the round trip of accepted arrays, removed when
// the process exits normally.
struct ScratchDir {
  std::filesystem::path path = std::filesystem::temp_directory_path() /
                               ("fewha_fuzz_npy_" + std::to_string(::getpid()));
  ScratchDir() { std::filesystem::create_directories(path); }
  ~ScratchDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path, ignored);
  }
};

const std::string& scratch_dir() {
  static const ScratchDir dir;
  static const std::string text = dir.path.string();
  return text;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  fewha::fuzz::check_npy_bytes(data, size, scratch_dir());
  return 0;
}
