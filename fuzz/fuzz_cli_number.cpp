// libFuzzer target: the bytes as the value of a floating-point command-line option (CLI11 with
// core/finite_options.hpp) and as an output file name (core/atomic_file.hpp). ParseError and
// OutputError are the expected refusals; anything else escaping, a non-finite value accepted,
// or a broken write is a finding (fuzz/fuzz_checks.hpp).
#include "fuzz/fuzz_checks.hpp"

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>

#include <unistd.h>

namespace {

// One scratch directory per fuzzing process for the output names, removed at exit.
struct ScratchDir {
  std::filesystem::path path = std::filesystem::temp_directory_path() /
                               ("fewha_fuzz_cli_number_" + std::to_string(::getpid()));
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
  fewha::fuzz::check_cli_number_text(std::string(reinterpret_cast<const char*>(data), size),
                                     scratch_dir());
  return 0;
}
