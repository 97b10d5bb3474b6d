// libFuzzer target: the bytes as a FITS file for fewha::read_fits (core/fits.hpp), through a
// memory file as the programs read theirs. The reader's refusal is expected; anything else that
// escapes, any sanitizer report, and an accepted image whose write/read round trip changes it are
// findings (fuzz/fuzz_checks.hpp, check_fits_bytes).
#include "fuzz/fuzz_checks.hpp"

#include <cstddef>
#include <cstdint>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  fewha::fuzz::check_fits_bytes(data, size);
  return 0;
}
