// Sums of the `openmp` variant that are bitwise the same for every thread count (the dot product
// and the tip-tilt means of the noise weighting): a length-n sum is cut into blocks fixed by n
// alone, never by the thread count; the threads fill one partial sum per block and the partials
// are added in block order.
#pragma once

#include <algorithm>
#include <cstddef>

namespace fewha::variant_openmp {

// Sums shorter than this run on the calling thread (break-even of a parallel region on a 2-vCPU
// node, see variants/openmp/vector_ops_openmp.cpp).
constexpr std::size_t kMinParallelSum = 16384;  // elements
constexpr std::size_t kSumBlock = 1024;         // elements per partial sum (ideally)
constexpr std::size_t kMaxBlocks = 256;         // partial sums live on the stack

// [begin, end) of each block of a length-n sum; depends on n only.
struct Partition {
  std::size_t n, blocks, length;
  explicit Partition(std::size_t n_) : n(n_) {
    blocks = std::min(kMaxBlocks, std::max<std::size_t>(1, (n + kSumBlock - 1) / kSumBlock));
    length = (n + blocks - 1) / blocks;
  }
  std::size_t begin(std::size_t b) const { return std::min(n, b * length); }
  std::size_t end(std::size_t b) const { return std::min(n, (b + 1) * length); }
};

// Partial sums added in block order (the fixed combination that makes the result reproducible).
inline double ordered_sum(const double* partial, std::size_t blocks) {
  double sum = 0.0;
  for (std::size_t b = 0; b < blocks; ++b) sum += partial[b];
  return sum;
}

}  // namespace fewha::variant_openmp
