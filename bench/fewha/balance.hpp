// The load balance that the static partitions of the parallel variants predict (core/
// frame_balance.hpp), for the thread counts of the sweep and for the node sizes a user would
// check (up to 16): computed from the partitions with the FLOP model, never from a timing, so a
// 2-core machine can predict a 16-core node.
#pragma once

#include <string>
#include <vector>

#include "bench/fewha/tables.hpp"
#include "core/frame_balance.hpp"
#include "core/system.hpp"

namespace fewha::bench {

struct BalanceRow {
  std::string variant;
  int threads = 1;
  int iterations = 2;
  FrameBalance balance;
  // The least balanced phase that carries at least 5 % of the frame's FLOPs.
  std::string worst_phase;
  double worst_phase_balance = 0;
};

// The thread counts the balance table covers: the sweep's and 2, 4, 8, 9, 12, 16.
std::vector<int> balance_thread_counts(const std::vector<int>& sweep_threads);

// One row per parallel variant (strategy other than serial) and thread count.
std::vector<BalanceRow> partition_balances(const System& sys, const std::vector<std::string>& variants,
                                           const std::vector<int>& threads, int iterations);

// The frame balance of `variant` at `threads` from rows (1 for serial variants or one thread).
double frame_balance_of(const std::vector<BalanceRow>& rows, const std::string& variant, int threads);

// threads / frame balance is the speed-up bound this balance allows (memory bandwidth, caches
// and barriers come on top).
Table balance_table(const std::vector<BalanceRow>& rows, int physical_cores);

}  // namespace fewha::bench
