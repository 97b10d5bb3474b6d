// Interleaved timing of one kernel family in all variants, in one run: the gate's ratios.
//
// Each round times one short sample of every variant (about a millisecond of repetitions) in a
// rotated order (round r starts with variant r mod V), so that all variants are sampled over the
// same stretch of time. On a shared 2-core machine the dominant noise is preemption: another
// process takes the core for whole scheduler slices, which multiplies a sample's wall time by
// 2..20 (measured while two builds ran: the scalar DWT took 0.19 ms per repetition in clean
// samples and up to 3.8 ms in preempted ones), and a threaded variant also waits for a worker
// whose core is taken. A sample during which the working threads (the timing thread for a
// one-thread variant, all threads for a threaded one) waited for a CPU for more than 2 % of it
// (run_delay of /proc/<pid>/task/<tid>/schedstat) is therefore set aside, and the speed-up is the
// ratio of the medians of the clean samples, with a conservative confidence interval from the
// order-statistics intervals of both medians. Rounds continue (up to a cap in rounds and in
// time) until every variant has enough clean samples.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "bench/gate/gate_statistics.hpp"

namespace fewha::gate {

// FEWHA_GATE_SLOWDOWN="dwt:4,frame:2": run the non-scalar variants' work of a family (or of one
// kernel, by its name) `factor` times inside the timed region. This is the gate's proof that it
// can fail; it never touches the scalar reference, the deterministic checks or the library.
class Slowdown {
 public:
  static Slowdown from_environment();       // throws std::invalid_argument on a malformed value
  static Slowdown parse(const std::string& spec);
  int factor(const std::string& family, const std::string& kernel) const;
  bool active() const { return !factors_.empty(); }
  std::string describe() const;             // "dwt x4, frame x2"
  std::vector<std::string> names() const;   // the families and kernels named

 private:
  std::map<std::string, int> factors_;
};

struct TimedVariant {
  std::string variant;
  int threads = 1;            // threads that do the work (decides which preemptions count)
  std::function<void()> run;  // one repetition of the family's work
};

struct KernelBench {
  std::string kernel;       // check name part: "dwt_forward"
  std::string family;       // "dwt"
  std::string description;  // what one repetition does
  std::vector<TimedVariant> variants;  // variants[0] is the scalar reference
  std::vector<std::string> notes;      // variants left out, and why
};

struct TimingSettings {
  int min_rounds = 21, max_rounds = 81;
  double max_seconds = 10;       // of rounds for one bench
  int clean_target = 15;         // stop after min_rounds once every variant has this many
  int clean_minimum = 7;         // fewer clean samples than this: the check cannot be judged
  double sample_seconds = 1e-3;  // target length of one sample
  double confidence = 0.99;      // of the speed-up interval
  Slowdown slowdown;
};

struct SpeedupMeasurement {
  std::string kernel, family, variant;
  int rounds = 0, reps = 0, slowdown = 1;          // reps: of the variant per sample
  int scalar_clean = 0, variant_clean = 0;         // samples without preemption
  bool judgeable = false;                          // both >= clean_minimum
  double scalar_seconds = 0, variant_seconds = 0;  // medians of clean samples, per repetition
  MedianInterval speedup;                          // t_scalar / t_variant
  std::vector<double> scalar_samples, variant_samples;  // seconds per repetition, per round
  std::vector<bool> scalar_is_clean, variant_is_clean;
};

// Times the bench's variants against its scalar reference (one result per non-scalar variant).
std::vector<SpeedupMeasurement> measure_speedups(const KernelBench& bench,
                                                 const TimingSettings& settings);

}  // namespace fewha::gate
