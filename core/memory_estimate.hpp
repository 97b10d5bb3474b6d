// What a configuration needs in memory before anything is allocated, so that an absurd size
// (100,000 subapertures across, 2^14 x 2^14 layers) is refused with the estimate named instead of
// ending in std::bad_alloc part-way through the set-up.
#pragma once

#include <string>

#include "core/config.hpp"

namespace fewha {

struct MemoryEstimate {
  double bytes = 0;       // the reconstructor's own buffers (a lower bound of the process)
  std::string breakdown;  // "subaperture grid 5.5 MB, slopes 1.2 MB, ..."
};

// From the sizes alone: subaperture grid, slope buffers and noise weights, wavelet coefficients
// (solver vectors, search directions, preconditioner), DM commands and their delay line.
MemoryEstimate estimate_memory(const Config& cfg);

// The machine's physical memory in bytes (0 when unknown).
double physical_memory_bytes();

// Throws ConfigError naming the estimate when it exceeds the physical memory.
void require_memory_fits(const Config& cfg);

// "1.5 GB" style text (decimal units).
std::string byte_text(double bytes);

}  // namespace fewha
