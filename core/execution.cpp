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

void TeamShared::reserve(std::size_t max_n) {
  if (max_n <= max_n_) return;
  max_n_ = max_n;
  for (auto& p : partials_) p.assign(blocks_of(max_n), 0.0);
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

}  // namespace fewha
