#include "core/execution.hpp"

#include <immintrin.h>

#include <algorithm>
#include <thread>

#include "core/threads.hpp"

namespace fewha {

namespace {
thread_local Team* g_current_team = nullptr;

// Spins (about 20 ns each) before a waiting thread starts yielding its core: several barrier
// latencies, far less than a scheduler time slice.
constexpr int kSpins = 4000;

std::size_t blocks_of(std::size_t n) { return (n + kVectorBlock - 1) / kVectorBlock; }
}  // namespace

namespace detail {
TeamMark::TeamMark(Team& team) : previous_(g_current_team) { g_current_team = &team; }
TeamMark::~TeamMark() { g_current_team = previous_; }
}  // namespace detail

Team* current_team() { return g_current_team; }

int team_threads(ParallelStrategy strategy) {
  if (strategy == ParallelStrategy::serial || omp_in_parallel()) return 1;
  return std::max(1, thread_count());
}

void TeamShared::reserve(std::size_t max_n, int dots) {
  const std::size_t size = blocks_of(std::max(max_n, max_n_)) * std::max(1, dots);
  max_n_ = std::max(max_n, max_n_);
  for (auto& p : partials_)
    if (p.size() < size) p.assign(size, 0.0);
}

void SpinBarrier::wait(int team_size) {
  // The generation is read before arriving: it cannot move until this thread has arrived too.
  const unsigned generation = generation_.load(std::memory_order_acquire);
  if (arrived_.fetch_add(1, std::memory_order_acq_rel) == team_size - 1) {
    arrived_.store(0, std::memory_order_relaxed);
    generation_.fetch_add(1, std::memory_order_release);
    return;
  }
  for (int spin = 0; generation_.load(std::memory_order_acquire) == generation; ++spin) {
    if (spin < kSpins)
      _mm_pause();
    else
      std::this_thread::yield();
  }
}

void Team::barrier() const {
  if (size_ > 1) shared_->barrier().wait(size_);
}

std::pair<std::size_t, std::size_t> Team::range(std::size_t n) const {
  const std::size_t blocks = blocks_of(n);
  const std::size_t b0 = blocks * thread_ / size_, b1 = blocks * (thread_ + 1) / size_;
  return {std::min(n, b0 * kVectorBlock), std::min(n, b1 * kVectorBlock)};
}

double Team::combine(std::size_t n) {
  barrier();
  const double* part = shared_->partials(set_);
  set_ ^= 1;
  double sum = 0.0;
  for (std::size_t blk = 0, blocks = blocks_of(n); blk < blocks; ++blk) sum += part[blk];
  return sum;
}

void Team::combine_many(std::size_t n, int count, double* out) {
  barrier();
  const double* part = shared_->partials(set_);
  set_ ^= 1;
  const std::size_t blocks = blocks_of(n);
  for (int d = 0; d < count; ++d) {
    double sum = 0.0;  // the same sum as combine's, dot by dot
    for (std::size_t blk = 0; blk < blocks; ++blk) sum += part[d * blocks + blk];
    out[d] = sum;
  }
}

int Team::dots_per_pass(std::size_t n) const {
  const std::size_t blocks = std::max<std::size_t>(1, blocks_of(n));
  return static_cast<int>(std::max<std::size_t>(1, shared_->partials_per_set() / blocks));
}

}  // namespace fewha
