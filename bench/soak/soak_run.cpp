#include "bench/soak/soak_run.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <limits>
#include <stdexcept>

#include "bench/soak/replay_stream.hpp"
#include "core/config.hpp"
#include "core/frame_check.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/threads.hpp"
#include "roofline/machine_info.hpp"
#include "sim/model_stream.hpp"
#include "variants/registry.hpp"

namespace fewha::soak {

namespace {
using Clock = std::chrono::steady_clock;

double process_cpu_ms() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec * 1e3 + t.tv_nsec * 1e-6;
}

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

void validate(const SoakOptions& o) {
  auto need = [](bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument(what);
  };
  need(o.frames >= 8, "--frames must be >= 8");
  need(o.threads >= 1, "--threads must be >= 1");
  need(o.recorded_frames >= 2, "--recorded must be >= 2");
  need(o.sample_every >= 1, "--sample-every must be >= 1");
  need(o.true_residual_every >= 1, "--true-residual-every must be >= 1");
  need(o.refresh_interval >= 0, "--refresh-interval must be >= 0");
  need(o.slow_factor > 1, "--slow-factor must be > 1");
  need(o.fault_every >= 0, "--fault-every must be >= 0");
}

// Mean of f(x) over the elements of v whose frame lies in [lo, hi).
template <class V, class F>
double mean_in(const V& v, long long lo, long long hi, F f) {
  double s = 0;
  int n = 0;
  for (const auto& x : v)
    if (x.frame >= lo && x.frame < hi) {
      s += f(x);
      ++n;
    }
  return n ? s / n : std::numeric_limits<double>::quiet_NaN();
}

// The faults the soak injects in turn (every --fault-every frames) on the tolerant path.
void inject_fault(const System& sys, long long frame, int fault_every, double saturation_limit,
                  float* slopes, FrameValidity& v) {
  const long long k = frame / fault_every;
  const int g = static_cast<int>(k % static_cast<long long>(sys.wfs.size()));
  const WavefrontSensor& w = sys.wfs[g];
  float* s = slopes + w.slope_offset;
  switch (k % 4) {
    case 0: v.mark_missing(g); break;
    case 1: s[w.n_slopes / 2] = std::numeric_limits<float>::quiet_NaN(); break;
    case 2: std::fill(s, s + w.n_slopes, 0.f); break;
    default: s[0] = static_cast<float>(2 * saturation_limit); break;
  }
}

void finish_statistics(SoakResult& r) {
  const SoakOptions& o = r.options;
  std::vector<float> sorted = r.frame_ms;
  std::sort(sorted.begin(), sorted.end());
  const std::size_t n = sorted.size();
  r.median_ms = n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
  r.p99_ms = sorted[std::min(n - 1, static_cast<std::size_t>(std::ceil(0.99 * n)) - 1)];
  r.max_ms = sorted.back();
  double sum = 0;
  for (float t : r.frame_ms) sum += t;
  r.mean_ms = sum / n;
  r.slow_bound_ms = o.slow_factor * r.median_ms;
  for (std::size_t i = 0; i < n; ++i)
    if (r.frame_ms[i] > r.slow_bound_ms) {
      r.slow.push_back({static_cast<long long>(i), r.frame_ms[i], r.frame_cpu_ms[i]});
      r.slow_in_cpu_time += r.frame_cpu_ms[i] > r.slow_bound_ms;
    }
  std::vector<float> cpu = r.frame_cpu_ms;
  std::nth_element(cpu.begin(), cpu.begin() + n / 2, cpu.end());
  r.median_cpu_ms = cpu[n / 2];
  r.max_cpu_ms = *std::max_element(cpu.begin(), cpu.end());

  const long long q = o.frames / 4;
  r.rss_first_quarter_kib = mean_in(r.samples, 0, q, [](const MemorySample& s) { return s.rss_kib; });
  r.rss_last_quarter_kib =
      mean_in(r.samples, o.frames - q, o.frames, [](const MemorySample& s) { return s.rss_kib; });
  for (const MemorySample& s : r.samples) r.rss_max_kib = std::max(r.rss_max_kib, s.rss_kib);
  auto level = [](const MemorySample& s) { return s.rhs > 0 ? s.residual / s.rhs : 0.0; };
  // The first frames converge from c = 0: the residual level is judged after them.
  const long long settle = std::min<long long>(q, 50);
  r.residual_level_first = mean_in(r.samples, settle, q, level);
  r.residual_level_last = mean_in(r.samples, o.frames - q, o.frames, level);
  auto drift = [](const ResidualSample& s) { return s.drift(); };
  r.drift_first = mean_in(r.checks, 0, q, drift);
  r.drift_last = mean_in(r.checks, o.frames - q, o.frames, drift);
  for (const ResidualSample& s : r.checks) r.drift_max = std::max(r.drift_max, s.drift());

  char buf[256];
  if (r.non_finite_frames > 0)
    r.failures.push_back(std::to_string(r.non_finite_frames) +
                         " frames with non-finite commands or state");
  const double growth = r.rss_last_quarter_kib - r.rss_first_quarter_kib;
  if (std::isfinite(growth) && !(growth <= o.max_rss_growth_kib)) {
    std::snprintf(buf, sizeof buf, "resident memory grew by %.0f KiB (bound %.0f KiB)", growth,
                  o.max_rss_growth_kib);
    r.failures.push_back(buf);
  }
  if (!(r.drift_max <= o.max_recursion_drift)) {
    std::snprintf(buf, sizeof buf, "recursive residual drifted: max |r - (b - Mc)|/|b| %.3g (bound %.3g)",
                  r.drift_max, o.max_recursion_drift);
    r.failures.push_back(buf);
  }
  // A check without samples cannot pass: a NaN mean (an empty quarter) or no residual checks
  // at all fail it, naming the options that left it empty.
  if (!std::isfinite(growth))
    r.failures.push_back("memory check has no samples in the first or last quarter (--frames "
                         "too small for --sample-every)");
  if (r.checks.empty())
    r.failures.push_back("drift check has no samples (--true-residual-every larger than "
                         "--frames)");
  if (!std::isfinite(r.residual_level_first) || !std::isfinite(r.residual_level_last))
    r.failures.push_back("residual-level check has no samples in the first or last quarter "
                         "(--frames too small for --sample-every)");
  else if (!(r.residual_level_last <= o.max_residual_level_growth * r.residual_level_first)) {
    std::snprintf(buf, sizeof buf,
                  "solver residual level grew: mean |r|/|b| %.4g in the last quarter vs %.4g in "
                  "the first (bound x%.2f)",
                  r.residual_level_last, r.residual_level_first, o.max_residual_level_growth);
    r.failures.push_back(buf);
  }
}

void describe_machine(SoakResult& r) {
  const MachineTopology& t = machine_topology();
  r.cpu_model = t.cpu_model;
  r.cpu_model.erase(r.cpu_model.find_last_not_of(" \t") + 1);
  r.physical_cores = t.physical_cores;
  r.hardware_threads = t.hardware_threads;
  r.commit = build_commit() + (build_commit_dirty() ? " (dirty)" : "");
  r.cxx_flags = FEWHA_CXX_FLAGS;
  r.host = short_hostname();
  r.date = utc_timestamp();
}
}  // namespace

double resident_kib() {
  std::ifstream statm("/proc/self/statm");
  long long size = 0, resident = 0;
  statm >> size >> resident;
  return resident * (static_cast<double>(sysconf(_SC_PAGESIZE)) / 1024.0);
}

std::string resolve_variant(const std::string& name) {
  if (name != "auto") return name;
  for (const VariantInfo& v : variants())
    if (v.name == "avx2" && v.available) return "avx2";
  return "scalar";
}

namespace {
// The streaming frame API (core/reconstructor.hpp): the delivered WFSs in an order that changes
// every frame (rotated by the frame index, odd frames reversed), a missing one never added.
FrameReport streamed_frame(Reconstructor& rec, long long frame, const std::vector<float>& slopes,
                           const FrameValidity& validity, std::vector<float>& commands) {
  const System& sys = rec.system();
  const int n = static_cast<int>(sys.wfs.size());
  rec.begin_frame();
  for (int k = 0; k < n; ++k) {
    const int step = frame % 2 ? n - 1 - k : k;
    const int g = static_cast<int>((step + frame) % n);
    if (validity.is_delivered(g)) rec.add_wfs(g, slopes.data() + sys.wfs[g].slope_offset);
  }
  return rec.end_frame(commands.data());
}
}  // namespace

SoakResult run_soak(const SoakOptions& options) {
  validate(options);
  SoakOptions o = options;
  o.variant = resolve_variant(o.variant);
  SoakResult r;
  r.options = o;
  describe_machine(r);
  set_threads(o.threads);

  const auto t_setup = Clock::now();
  const System sys = build_system(load_config(o.config));
  const KernelTable<float>& kernels = select_variant(o.variant);
  ReconstructorOptions ro = ReconstructorOptions::from_config(sys.config);
  ro.bad_frames = BadFramePolicy::predict;  // bitwise strict on clean data (test_bad_frames)
  ro.saturation_limit = o.saturation_limit;
  ro.residual_refresh_interval = o.refresh_interval;
  Reconstructor rec(sys, kernels, ro);
  r.n_coeffs = sys.n_coeffs;
  r.n_slopes = sys.n_slopes;
  r.n_actuators = sys.n_actuators;
  r.setup_seconds = seconds_since(t_setup);

  ModelStreamOptions so;
  so.seed = o.seed;
  ReplayStream stream(sys, so, o.recorded_frames, kernels);
  r.stream_seconds = stream.generation_seconds();
  std::fprintf(stderr, "fewha_soak: %s, %s, %d thread(s): set-up %.1f s, %d frames generated in %.1f s\n",
               o.config.c_str(), o.variant.c_str(), o.threads, r.setup_seconds, o.recorded_frames,
               r.stream_seconds);

  // Everything the loop records is allocated (and touched) before it, so that the memory
  // samples see the reconstructor alone.
  r.frame_ms.assign(static_cast<std::size_t>(o.frames), 0.f);
  r.frame_cpu_ms.assign(static_cast<std::size_t>(o.frames), 0.f);
  r.samples.reserve(static_cast<std::size_t>(o.frames / o.sample_every + 2));
  r.checks.reserve(static_cast<std::size_t>(o.frames / o.true_residual_every + 2));
  CommandDelayLine mirror(sys.n_actuators, sys.config.loop.delay_frames);
  std::vector<float> slopes(sys.n_slopes), commands(sys.n_actuators);
  FrameValidity validity = FrameValidity::all_delivered(sys);
  r.rss_before_loop_kib = resident_kib();

  // The solver's monitor (leader thread, inside the timed frame: a division and a few adds per
  // iteration) records how much every PCG step shrinks |r|.
  std::vector<double> step_sum(static_cast<std::size_t>(ro.iterations), 0.0);
  std::vector<long long> step_count(step_sum.size(), 0);
  double previous_residual = 0;
  rec.set_monitor([&](const PcgIteration& it) {
    if (it.iteration > 0 && previous_residual > 0 &&
        it.iteration <= static_cast<int>(step_sum.size())) {
      const double ratio = it.residual / previous_residual;
      step_sum[it.iteration - 1] += ratio;
      ++step_count[it.iteration - 1];
      ++r.solver_steps;
      if (!(ratio < 1)) {
        ++r.stagnant_steps;
        r.max_step_growth = std::max(r.max_step_growth, ratio);
      }
    }
    previous_residual = it.residual;
  });

  const auto t_loop = Clock::now();
  const long long progress_every = std::max<long long>(1, o.frames / 10);
  for (long long i = 0; i < o.frames; ++i) {
    stream.closed_loop_slopes(i, mirror.applied().data(), slopes.data());
    std::fill(validity.delivered.begin(), validity.delivered.end(), 1);
    const bool fault = o.fault_every > 0 && i % o.fault_every == o.fault_every / 2;
    if (fault) {
      inject_fault(sys, i, o.fault_every, o.saturation_limit, slopes.data(), validity);
      ++r.faults_injected;
    }
    const double cpu0 = process_cpu_ms();
    const auto t0 = Clock::now();
    const FrameReport rep = o.streaming ? streamed_frame(rec, i, slopes, validity, commands)
                                        : rec.reconstruct_frame(slopes.data(), commands.data(),
                                                                &validity);
    const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    r.frame_cpu_ms[static_cast<std::size_t>(i)] = static_cast<float>(process_cpu_ms() - cpu0);
    r.frame_ms[static_cast<std::size_t>(i)] = static_cast<float>(ms);
    mirror.push(commands.data());

    if (first_non_finite(commands.data(), commands.size()) < commands.size() ||
        !std::isfinite(rep.pcg.final_residual))
      ++r.non_finite_frames;
    r.breakdowns += rep.pcg.broke_down();
    r.directions_dropped += rep.pcg.directions_dropped();
    r.recoveries += rep.state_reset || rep.commands_held;
    r.refreshes += rep.residual_refreshed;
    if (rep.residual_refreshed && rep.rhs_norm > 0)
      r.max_refresh_correction =
          std::max(r.max_refresh_correction, rep.residual_correction / rep.rhs_norm);
    r.frames_with_replaced_wfs += rep.replaced_wfs != 0;
    r.skipped_frames += rep.frame_skipped;
    r.health.add(rep);
    r.max_gram_coupling = std::max(r.max_gram_coupling, rep.pcg.gram_coupling);
    r.max_projection_growth = std::max(r.max_projection_growth, rep.pcg.projection_growth);
    if (i % o.sample_every == 0 || i == o.frames - 1)
      r.samples.push_back({i, resident_kib(), rep.pcg.final_residual, rep.rhs_norm, ms});
    if ((i + 1) % o.true_residual_every == 0 || i == o.frames - 1) {
      const ResidualCheck c = rec.check_residual();
      r.checks.push_back({i, c.recursive, c.true_norm, c.difference, c.rhs_norm});
    }
    if ((i + 1) % progress_every == 0)
      std::fprintf(stderr, "  frame %lld / %lld (%.0f s), RSS %.0f KiB\n", i + 1, o.frames,
                   seconds_since(t_loop), resident_kib());
  }
  r.loop_seconds = seconds_since(t_loop);
  rec.set_monitor({});
  for (std::size_t k = 0; k < step_sum.size(); ++k)
    r.step_contraction.push_back(step_count[k] ? step_sum[k] / step_count[k] : 0.0);
  finish_statistics(r);
  return r;
}

}  // namespace fewha::soak
