// fewha_soak's run: the closed-loop driver (Algorithm 1 with the 2-frame command delay line) for
// many frames on a replayed model stream, with resident memory, the solver's residual, the true
// residual every K frames and every frame's time recorded (docs/reliability.md, "Soak").
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/frame_health.hpp"

namespace fewha::soak {

struct SoakOptions {
  std::string config = "maory";
  std::string variant = "auto";  // auto: avx2 where the CPU has it, else scalar
  int threads = 1;
  long long frames = 100000;
  int recorded_frames = 400;        // open-loop frames generated, then played back and forth
  int sample_every = 100;           // resident memory and solver residual
  int true_residual_every = 1000;   // |b - M c| against the recursive r (one extra M, untimed)
  int refresh_interval = 0;         // ReconstructorOptions::residual_refresh_interval
  double slow_factor = 5.0;         // a frame slower than this x the median is reported
  int fault_every = 0;              // a bad WFS every this many frames (tolerant path); 0 = none
  bool streaming = false;           // frames through begin_frame / add_wfs / end_frame
  double saturation_limit = 1000.0; // rad; far above MAORY's slopes (1 arcsec = 30.5 rad)
  std::uint64_t seed = 1;
  // Pass/fail thresholds.
  double max_rss_growth_kib = 1024;       // last-quarter minus first-quarter mean RSS
  double max_recursion_drift = 1e-3;      // max |r - (b - M c)| / |b|
  double max_residual_level_growth = 1.5; // last-quarter / first-quarter mean |r| / |b|
};

struct MemorySample {
  long long frame = 0;
  double rss_kib = 0;
  double residual = 0;   // the PCG's final |r| of that frame
  double rhs = 0;        // |b|
  double frame_ms = 0;
};

struct ResidualSample {
  long long frame = 0;
  double recursive = 0, true_norm = 0, difference = 0, rhs = 0;
  double drift() const { return rhs > 0 ? difference / rhs : 0; }
};

struct SlowFrame {
  long long frame = 0;
  double ms = 0;
  double cpu_ms = 0;  // process CPU time of the frame: far below ms when the OS preempted us
};

struct SoakResult {
  SoakOptions options;
  std::string host, date, cpu_model, commit, cxx_flags;
  int physical_cores = 0, hardware_threads = 0;
  std::size_t n_coeffs = 0, n_slopes = 0, n_actuators = 0;
  double setup_seconds = 0, stream_seconds = 0, loop_seconds = 0;

  std::vector<float> frame_ms;  // every frame, reconstruct_frame alone (wall clock)
  std::vector<float> frame_cpu_ms;  // the same frames in process CPU time
  std::vector<MemorySample> samples;
  std::vector<ResidualSample> checks;
  std::vector<SlowFrame> slow;  // every frame above slow_bound_ms

  double median_ms = 0, p99_ms = 0, max_ms = 0, mean_ms = 0, slow_bound_ms = 0;
  double median_cpu_ms = 0, max_cpu_ms = 0;
  // Slow frames whose CPU time is itself above the bound: the code's own slowness, not the OS's
  // (meaningful for one thread; with more, CPU time adds up the threads).
  int slow_in_cpu_time = 0;
  double rss_before_loop_kib = 0, rss_first_quarter_kib = 0, rss_last_quarter_kib = 0;
  double rss_max_kib = 0;
  double residual_level_first = 0, residual_level_last = 0;  // mean |r| / |b| per quarter
  double drift_max = 0, drift_first = 0, drift_last = 0;     // |r - (b - Mc)| / |b|
  double max_refresh_correction = 0;  // largest drift a periodic refresh removed, / |b|
  long long non_finite_frames = 0;
  int breakdowns = 0, directions_dropped = 0, recoveries = 0, refreshes = 0;
  int faults_injected = 0, frames_with_replaced_wfs = 0, skipped_frames = 0;
  double max_gram_coupling = 0, max_projection_growth = 0;
  FrameHealth health;  // every frame: the health line and --strict-health
  // From the solver's per-iteration monitor: the mean |r_k| / |r_(k-1)| of PCG step k (index
  // k - 1; step 1 starts from the projected residual), the steps that did not shrink |r| (PCG
  // minimises the error's M-norm, so |r| may grow a little; many such steps mean stagnation)
  // and the largest such growth.
  std::vector<double> step_contraction;
  long long stagnant_steps = 0, solver_steps = 0;
  double max_step_growth = 0;

  std::vector<std::string> failures;  // empty: passed
};

// The variant "auto" stands for: avx2 where this CPU runs it, else scalar.
std::string resolve_variant(const std::string& name);

// Runs the soak (prints progress to stderr). Throws std::invalid_argument for bad options.
SoakResult run_soak(const SoakOptions& options);

// Resident set size of this process, KiB (/proc/self/statm).
double resident_kib();

}  // namespace fewha::soak
