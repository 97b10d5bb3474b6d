// What one bench_fewha run (one variant x thread count x PCG iteration count) measured.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "bench/fewha/statistics.hpp"
#include "core/frame_health.hpp"

namespace fewha::bench {

struct RunResult {
  std::string variant;
  int threads = 1;
  int iterations = 2;
  bool oversubscribed = false;  // more threads than physical cores
  int frames = 0, warmup = 0;   // timed frames, untimed frames before them
  TimeStatistics time;          // of reconstruct_frame alone, timed frames only (seconds)
  std::vector<double> frame_seconds;  // the same times, raw, in frame order
  double frames_per_second = 0; // 1 / mean time per frame: the sustained frame rate
  // |r| / |b| at the end of each timed frame's PCG (r the recursively updated residual).
  double mean_relative_residual = 0, max_relative_residual = 0;
  double mean_pcg_iterations = 0;  // below `iterations` only after a breakdown
  int breakdowns = 0;              // frames whose PCG stopped early (p^T M p <= 0)
  int directions_dropped = 0;      // frames that dropped the stored directions (Gram not SPD)
  double wall_seconds = 0;         // the whole run, slope generation and warm-up included
  std::size_t memory_bytes = 0;    // Reconstructor::memory_report() total of this run
  // Frame balance its static partition predicts (bench/fewha/balance.hpp; 1 for one thread).
  double partition_balance = 1;
  FrameHealth health;  // every frame of the run, warm-up included
};

}  // namespace fewha::bench
