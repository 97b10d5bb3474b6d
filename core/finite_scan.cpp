// first_non_finite (declared in core/reconstructor.hpp): the bad-data scan of every frame's
// slopes and commands, so it runs over ~46k floats per MAORY frame.
//
// A float is NaN or +-Inf exactly when its 8 exponent bits are all ones. Chunks of kChunk
// values are tested on the integer bits with an OR-reduction and no early exit, a loop the
// compiler vectorises at the baseline ISA (SSE2: and, add, or); only the chunk that holds a
// bad value, and the tail shorter than a chunk, are scanned one value at a time for its index.
#include <cstdint>
#include <cstring>

#include "core/reconstructor.hpp"

namespace fewha {

namespace {

constexpr std::size_t kChunk = 64;
constexpr std::uint32_t kExponentBits = 0x7f800000u;
constexpr std::uint32_t kMagnitudeBits = 0x7fffffffu;   // all but the sign
constexpr std::uint32_t kExponentLowBit = 0x00800000u;  // kSignBit - kExponentBits
constexpr std::uint32_t kSignBit = 0x80000000u;

inline bool is_non_finite(const float* x) {
  std::uint32_t bits;
  std::memcpy(&bits, x, sizeof bits);
  return (bits & kExponentBits) == kExponentBits;
}

// Whether any of x[0 .. kChunk) is NaN or +-Inf (no branch inside). With the sign cleared, a
// value is non-finite exactly when its bits are >= the exponent mask, i.e. when adding the
// exponent's lowest bit carries into bit 31 (no overflow: the sum stays below 2^32). So the
// chunk ORs those sums and tests bit 31: an and, an add and an or per value, where a
// compare-to-bool per value compiled to a select of twice as many instructions.
inline bool chunk_has_non_finite(const float* x) {
  std::uint32_t any = 0;
  for (std::size_t j = 0; j < kChunk; ++j) {
    std::uint32_t bits;
    std::memcpy(&bits, x + j, sizeof bits);
    any |= (bits & kMagnitudeBits) + kExponentLowBit;
  }
  return (any & kSignBit) != 0;
}

}  // namespace

std::size_t first_non_finite(const float* x, std::size_t n) {
  std::size_t i = 0;
  while (i + kChunk <= n && !chunk_has_non_finite(x + i)) i += kChunk;
  for (; i < n; ++i)  // the bad chunk (its first bad value is found within it), or the tail
    if (is_non_finite(x + i)) return i;
  return n;
}

}  // namespace fewha
