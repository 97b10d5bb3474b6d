// The execution layer between the mathematics (core/tomography, core/augmented_pcg) and the
// threads: a team of OpenMP threads that runs a whole solve inside one parallel region, with
// barriers between phases instead of new regions, and the PCG vector operations split over the
// same threads.
//
// Vectors are split into blocks of kVectorBlock elements, thread t taking a contiguous run of
// blocks. Element-wise operations on the same partition need no synchronisation between them; a
// dot product sums one partial per block (computed by whichever thread owns the block) in block
// order, so its value does not depend on the thread count, and every thread gets the same value.
#pragma once

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <utility>
#include <vector>

#include "kernels/kernel_table.hpp"

namespace fewha {

inline constexpr std::size_t kVectorBlock = 256;  // elements per dot partial and per vector tile
// Elements per kernel call of the fused operations (whole blocks): fewer calls than one per
// block, while the step's six vectors of a run (24 KiB) still fit in L1 for the dot after it.
inline constexpr std::size_t kFusedRun = 4 * kVectorBlock;

// The team's barrier: a counter and a generation number, spinning briefly and then yielding.
// OpenMP's own barrier (libgomp) costs 1.5 us between the two cores of this project's machines
// against a 0.5 us cache-line round trip (docs/parallel-execution.md), and a MAORY frame crosses
// about 60 barriers; this one costs about one round trip. Yielding after the spin keeps
// oversubscribed teams (more threads than cores) moving.
class SpinBarrier {
 public:
  SpinBarrier() = default;
  SpinBarrier(const SpinBarrier&) {}  // a copy is a fresh barrier
  SpinBarrier& operator=(const SpinBarrier&) { return *this; }
  void wait(int team_size);

 private:
  alignas(64) std::atomic<int> arrived_{0};
  alignas(64) std::atomic<unsigned> generation_{0};
};

// What the threads of one team share: the barrier and the dot-product partials (two sets, used
// alternately, so that a thread can start the next dot while another still reads the last one).
class TeamShared {
 public:
  // Room for dot products of up to max_n elements, and for `dots` of them at once (Team::dots).
  explicit TeamShared(std::size_t max_n = 0, int dots = 1) { reserve(max_n, dots); }
  void reserve(std::size_t max_n, int dots = 1);
  double* partials(int set) { return partials_[set].data(); }
  std::size_t max_n() const { return max_n_; }
  std::size_t partials_per_set() const { return partials_[0].size(); }
  SpinBarrier& barrier() { return barrier_; }

 private:
  std::size_t max_n_ = 0;
  std::vector<double> partials_[2];
  SpinBarrier barrier_;
};

// One thread's view of the team it runs in. Every thread of the team calls the same sequence of
// team operations (SPMD); the serial team (one thread) runs the same code without barriers.
class Team {
 public:
  Team(int thread, int size, TeamShared& shared) : thread_(thread), size_(size), shared_(&shared) {}

  int thread() const { return thread_; }
  int size() const { return size_; }
  bool leader() const { return thread_ == 0; }
  void barrier() const;

  // This thread's element range of an n-vector: whole blocks, contiguous.
  std::pair<std::size_t, std::size_t> range(std::size_t n) const;

  // Vector operations on this thread's range (no barrier: the next one uses the same ranges).
  template <class T>
  void axpy(const KernelTable<T>& k, std::size_t n, T a, const T* x, T* y) const {
    const auto [b, e] = range(n);
    if (e > b) k.axpy(e - b, a, x + b, y + b);
  }
  // y += a[j] x[j] for j < count in turn (one pass over y).
  template <class T>
  void axpys(const KernelTable<T>& k, std::size_t n, int count, const T* a, const T* const* x,
             T* y) const {
    const auto [b, e] = range(n);
    if (e > b && count > 0) k.axpys(b, e, count, a, x, y);
  }
  template <class T>
  void xpay(const KernelTable<T>& k, std::size_t n, const T* x, T a, T* y) const {
    const auto [b, e] = range(n);
    if (e > b) k.xpay(e - b, x + b, a, y + b);
  }
  template <class T>
  void copy(const KernelTable<T>& k, std::size_t n, const T* x, T* y) const {
    const auto [b, e] = range(n);
    if (e > b) k.copy(e - b, x + b, y + b);
  }
  template <class T>
  void fill(std::size_t n, T value, T* y) const {
    const auto [b, e] = range(n);
    for (std::size_t i = b; i < e; ++i) y[i] = value;
  }
  // x^T y over the team: one barrier; the same value on every thread, for any team size.
  template <class T>
  double dot(const KernelTable<T>& k, std::size_t n, const T* x, const T* y) {
    const auto [b, e] = range(n);
    if (e > b) k.block_dots(b, e, kVectorBlock, x, 1, &y, partials_at(b), blocks_of(n));
    return combine(n);
  }
  // z = d .* r and r^T z in one pass, a run of blocks at a time so that z is still in L1 when
  // the dot reads it back (the PCG's z = J^-1 r).
  template <class T>
  double precondition_dot(const KernelTable<T>& k, std::size_t n, const T* d, const T* r, T* z) {
    const T* zs[1] = {z};
    const auto [b, e] = range(n);
    for (std::size_t i = b; i < e; i += kFusedRun) {
      const std::size_t len = std::min(kFusedRun, e - i);
      k.pointwise_mult(len, d + i, r + i, z + i);
      k.block_dots(i, i + len, kVectorBlock, r, 1, zs, partials_at(i), blocks_of(n));
    }
    return combine(n);
  }

  // Fused operations, bitwise equal to the unfused sequence of team operations: on each run
  // [i, i + len) of up to kFusedRun elements (whole blocks) of this thread's range,
  // update(i, len) runs the element-wise operations of that run (kernel calls on the run, as the
  // whole-range calls would compute each element), and the run's dot partials follow while it
  // is still in L1. The partials are the same block_dots on the same blocks as in dot(), summed
  // in the same block order.
  //
  // update_dot: update, then x^T y.
  // each_block: the update alone (no dot, so no barrier).
  template <class Update>
  void each_block(std::size_t n, Update&& update) const {
    const auto [b, e] = range(n);
    for (std::size_t i = b; i < e; i += kFusedRun) update(i, std::min(kFusedRun, e - i));
  }
  template <class T, class Update>
  double update_dot(const KernelTable<T>& k, std::size_t n, Update&& update, const T* x,
                    const T* y) {
    const auto [b, e] = range(n);
    for (std::size_t i = b; i < e; i += kFusedRun) {
      const std::size_t len = std::min(kFusedRun, e - i);
      update(i, len);
      k.block_dots(i, i + len, kVectorBlock, x, 1, &y, partials_at(i), blocks_of(n));
    }
    return combine(n);
  }
  // update_dots: update, then out[d] = x[d]^T y[d] for d < count (a multi-dot: each block of
  // each vector is read from memory once for all the dots that use it, and consecutive dots with
  // the same x share one block_dots call, which widens x once for all their y). As many dots
  // per pass as TeamShared has room for (one barrier per pass); update runs in the first pass.
  template <class T, class Update>
  void update_dots(const KernelTable<T>& k, std::size_t n, Update&& update, int count,
                   const T* const* x, const T* const* y, double* out) {
    if (count <= 0) return each_block(n, update);
    const auto [b, e] = range(n);
    const int per_pass = dots_per_pass(n);
    const std::size_t blocks = blocks_of(n);
    for (int first = 0; first < count; first += per_pass) {
      const int last = std::min(count, first + per_pass);
      for (std::size_t i = b; i < e; i += kFusedRun) {
        const std::size_t len = std::min(kFusedRun, e - i);
        if (first == 0) update(i, len);
        for (int d = first, next = first; d < last; d = next) {
          while (next < last && x[next] == x[d]) ++next;  // the run of dots sharing x[d]
          k.block_dots(i, i + len, kVectorBlock, x[d], next - d, y + d,
                       partials_at(i) + (d - first) * blocks, blocks);
        }
      }
      combine_many(n, last - first, out + first);
    }
  }
  // out[d] = x[d]^T y[d] for d < count.
  template <class T>
  void dots(const KernelTable<T>& k, std::size_t n, int count, const T* const* x,
            const T* const* y, double* out) {
    update_dots(k, n, [](std::size_t, std::size_t) {}, count, x, y, out);
  }

 private:
  double combine(std::size_t n);  // barrier, then the block partials in block order
  // barrier, then out[d] = the block partials of dot d (at d * blocks) in block order
  void combine_many(std::size_t n, int count, double* out);
  int dots_per_pass(std::size_t n) const;  // how many n-element dots the partials hold at once
  static std::size_t blocks_of(std::size_t n) { return (n + kVectorBlock - 1) / kVectorBlock; }
  // The current partial set from the block holding element i on.
  double* partials_at(std::size_t i) { return shared_->partials(set_) + i / kVectorBlock; }

  int thread_, size_;
  TeamShared* shared_;
  int set_ = 0;  // which partial set the next dot uses (the same on every thread)
};

// The team that the calling thread runs in (inside run_team's body), else nullptr.
Team* current_team();

// The thread count a team of `strategy` gets now: 1 for the serial strategy or inside a
// parallel region that is not ours (the simulator runs controllers in parallel: no nesting),
// else the OpenMP thread count of core/threads.hpp.
int team_threads(ParallelStrategy strategy);

// Runs body(Team&) on `threads` threads in one parallel region (in the calling thread when
// threads == 1). `shared` must have room for the team's dot products.
template <class Body>
void run_team(int threads, TeamShared& shared, Body&& body);

// ---- implementation of run_team ------------------------------------------------------------
namespace detail {
class TeamMark {  // makes `team` the calling thread's current_team() for its lifetime
 public:
  explicit TeamMark(Team& team);
  ~TeamMark();
  TeamMark(const TeamMark&) = delete;
  TeamMark& operator=(const TeamMark&) = delete;

 private:
  Team* previous_;
};
}  // namespace detail

template <class Body>
void run_team(int threads, TeamShared& shared, Body&& body) {
  if (threads <= 1) {
    Team team(0, 1, shared);
    detail::TeamMark mark(team);
    body(team);
    return;
  }
#pragma omp parallel num_threads(threads)
  {
    Team team(omp_get_thread_num(), omp_get_num_threads(), shared);
    detail::TeamMark mark(team);
    body(team);
  }
}

}  // namespace fewha
