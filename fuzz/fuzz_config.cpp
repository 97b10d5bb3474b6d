// libFuzzer target: the bytes as TOML text for fewha::parse_config (core/config.hpp).
// ConfigError is the expected refusal; everything else that escapes, any sanitizer report and
// a broken dump_toml round trip are findings (fuzz/fuzz_checks.hpp, docs/reliability.md).
#include "fuzz/fuzz_checks.hpp"

#include <cstddef>
#include <cstdint>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  fewha::fuzz::check_config_text(std::string(reinterpret_cast<const char*>(data), size));
  return 0;
}
