// bench_latency's measurement (docs/latency.md): WFS packets released on a schedule by a producer
// thread, the reconstructor consuming them, one-shot and streaming frames interleaved.
#pragma once

#include <string>
#include <vector>

#include "bench/latency/packet_producer.hpp"

namespace fewha::latency {

enum class Mode { one_shot, streaming };
const char* to_string(Mode m);  // "one-shot", "streaming"

struct LatencyOptions {
  std::string config = "maory";
  std::string variant = "auto";  // auto: avx2 where the CPU has it, else scalar
  int threads = 0;               // reconstructor threads; 0: allowed cores - 1 (at least 1)
  int iterations = 2;
  long long frames = 100000;     // per mode
  int warmup = 200;              // per mode, not recorded
  int recorded_frames = 200;     // open-loop frames generated, then played back and forth
  double readout_us = 500;       // all packets released within this time after the frame start
  std::string order = "ascending";  // ascending, reversed, random, or WFS indices "8,0,1,..."
  std::vector<Mode> modes{Mode::one_shot, Mode::streaming};
  int producer_cpu = -1;         // CPU of the producer thread; -1: the last allowed CPU
  ProducerKind producer = ProducerKind::spin;
  bool noise_probe = true;       // time the fixed-work probe after each frame pair
  int noise_probe_repeats = 0;   // M applications per probe sample; 0: match end_frame's time
  unsigned seed = 1;
};

// One frame of one mode. Times in microseconds, from the release of packets.
struct FrameSample {
  double latency_us = 0;  // last packet released -> commands written
  double compute_us = 0;  // time inside reconstructor calls
  // The critical path after the last packet: its add_wfs (streaming only) and end_frame (the
  // whole reconstruct_frame for one-shot).
  double last_share_us = 0, finish_us = 0;
  double span_us = 0;     // first packet released -> commands
  bool clean = true;      // no thread of the process waited for a CPU (beyond 2 % of the span)
  std::vector<float> arrival_to_command_us;  // per packet, in release order
  std::vector<float> release_error_us;       // per packet: actual minus scheduled release
};

// One sample of the noise-floor probe: the same work every time.
struct ProbeSample {
  double duration_us = 0;
  bool clean = true;  // as FrameSample::clean, against the sample's duration
};

struct ProbeResult {
  bool enabled = false;
  int repeats = 0;          // M applications per sample
  std::string calibration;  // how `repeats` was chosen
  bool output_identical = true;  // every sample's output equal to the first bit for bit
  std::vector<ProbeSample> samples;
};

struct ModeResult {
  Mode mode = Mode::one_shot;
  std::vector<FrameSample> frames;
};

struct LatencyResult {
  LatencyOptions options;  // with auto values resolved
  std::vector<int> order;  // WFS index of each packet (for "random": the first frame's)
  std::vector<std::string> wfs_labels;
  std::vector<double> release_us;  // release time of each packet after the frame start
  std::vector<ModeResult> modes;
  ProbeResult noise_probe;
  std::string wait_signal;  // "schedstat run delay" or "involuntary context switches"
  std::string producer_binding, thread_binding;
  double producer_cpu_seconds = -1;  // the producer thread's CPU time over the frames; < 0: unknown
  double setup_seconds = 0, loop_seconds = 0;
};

// The packet order for `spec` (n_wfs WFSs); throws std::invalid_argument naming what is wrong.
std::vector<int> parse_order(const std::string& spec, int n_wfs);
std::vector<Mode> parse_modes(const std::string& spec);  // "both", "one-shot", "streaming"

// Targets of the latency benchmark (2-core machine, quiet): clean-sample RMS jitter and
// p99.9 / median of the latency.
constexpr double kJitterTargetUs = 20;
constexpr double kTailTargetRatio = 1.5;

// Runs the benchmark; progress goes to stderr. Throws std::invalid_argument for bad options.
LatencyResult run_latency(const LatencyOptions& options);

}  // namespace fewha::latency
