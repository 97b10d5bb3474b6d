#include "bench/latency/latency_run.hpp"

#include <dirent.h>
#include <fcntl.h>
#include <sched.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <optional>
#include <random>
#include <sstream>
#include <stdexcept>

#include "bench/latency/noise_probe.hpp"
#include "bench/soak/replay_stream.hpp"
#include "core/config.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/threads.hpp"
#include "variants/registry.hpp"

namespace fewha::latency {

const char* to_string(Mode m) { return m == Mode::one_shot ? "one-shot" : "streaming"; }

std::vector<int> parse_order(const std::string& spec, int n_wfs) {
  std::vector<int> order(static_cast<std::size_t>(n_wfs));
  std::iota(order.begin(), order.end(), 0);
  if (spec == "ascending" || spec == "random") return order;
  if (spec == "reversed") {
    std::reverse(order.begin(), order.end());
    return order;
  }
  order.clear();
  std::stringstream in(spec);
  std::string item;
  std::vector<bool> seen(static_cast<std::size_t>(n_wfs), false);
  while (std::getline(in, item, ',')) {
    std::size_t used = 0;
    int g = -1;
    try {
      g = std::stoi(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != item.size() || g < 0 || g >= n_wfs)
      throw std::invalid_argument("--order \"" + spec + "\": \"" + item +
                                  "\" is not a WFS index in [0, " + std::to_string(n_wfs) +
                                  ") (or use ascending, reversed, random)");
    if (seen[static_cast<std::size_t>(g)])
      throw std::invalid_argument("--order \"" + spec + "\": WFS " + item + " listed twice");
    seen[static_cast<std::size_t>(g)] = true;
    order.push_back(g);
  }
  if (static_cast<int>(order.size()) != n_wfs)
    throw std::invalid_argument("--order \"" + spec + "\": lists " +
                                std::to_string(order.size()) + " WFSs, the system has " +
                                std::to_string(n_wfs) + " (every WFS once)");
  return order;
}

std::vector<Mode> parse_modes(const std::string& spec) {
  if (spec == "both") return {Mode::one_shot, Mode::streaming};
  if (spec == "one-shot") return {Mode::one_shot};
  if (spec == "streaming") return {Mode::streaming};
  throw std::invalid_argument("--mode \"" + spec + "\": must be both, one-shot or streaming");
}

namespace {

using Clock = std::chrono::steady_clock;
double us_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::micro>(b - a).count();
}

// As the perf gate (bench/gate/gate_timing.cpp) marks its samples: the time the process's
// threads spent runnable but waiting for a CPU (schedstat run delay), else involuntary context
// switches. Read for every thread of the process, the producer included (a late packet is a
// disturbed sample too).
class CpuWaitProbe {
 public:
  void open_threads() {
    close_all();
    if (DIR* d = opendir("/proc/self/task")) {
      while (dirent* e = readdir(d))
        if (e->d_name[0] != '.') {
          const std::string path = std::string("/proc/self/task/") + e->d_name + "/schedstat";
          const int fd = open(path.c_str(), O_RDONLY);
          if (fd >= 0) fds_.push_back(fd);
        }
      closedir(d);
    }
  }
  ~CpuWaitProbe() { close_all(); }
  bool has_schedstat() const { return !fds_.empty(); }
  // Seconds waited by all threads (schedstat), or the involuntary switch count.
  double reading() const {
    if (!has_schedstat()) {
      rusage u{};
      getrusage(RUSAGE_SELF, &u);
      return static_cast<double>(u.ru_nivcsw);
    }
    double sum = 0;
    for (int fd : fds_) {
      char buf[128];
      const ssize_t n = pread(fd, buf, sizeof buf - 1, 0);
      if (n <= 0) continue;
      buf[n] = 0;
      unsigned long long cpu = 0, delay = 0;
      if (std::sscanf(buf, "%llu %llu", &cpu, &delay) == 2) sum += 1e-9 * static_cast<double>(delay);
    }
    return sum;
  }
  bool clean(double before, double after, double span_seconds) const {
    return has_schedstat() ? after - before <= kCleanWaitFraction * span_seconds : after == before;
  }
  static constexpr double kCleanWaitFraction = 0.02;  // the gate's threshold

 private:
  void close_all() {
    for (int fd : fds_) close(fd);
    fds_.clear();
  }
  std::vector<int> fds_;
};

std::vector<int> allowed_cpus() {
  std::vector<int> cpus;
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof set, &set) == 0)
    for (int c = 0; c < CPU_SETSIZE; ++c)
      if (CPU_ISSET(c, &set)) cpus.push_back(c);
  return cpus;
}

std::string resolve_variant(const std::string& name) {
  if (name != "auto") return name;
  for (const VariantInfo& v : variants())
    if (v.name == "avx2" && v.available) return "avx2";
  return "scalar";
}

void validate(const LatencyOptions& o) {
  auto need = [](bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument(what);
  };
  need(o.threads >= 0, "--threads " + std::to_string(o.threads) + ": must be >= 1 (0: automatic)");
  need(o.iterations >= 1, "--iterations " + std::to_string(o.iterations) + ": must be >= 1");
  need(o.frames >= 1, "--frames " + std::to_string(o.frames) + ": must be >= 1");
  need(o.warmup >= 0, "--warmup " + std::to_string(o.warmup) + ": must be >= 0");
  need(o.recorded_frames >= 2,
       "--recorded " + std::to_string(o.recorded_frames) + ": must be >= 2");
  need(o.readout_us >= 0 && o.readout_us <= 1e6,
       "--readout-us " + std::to_string(o.readout_us) + ": must be in [0, 1e6]");
  need(!o.modes.empty(), "no mode to run");
  need(o.noise_probe_repeats >= 0, "--noise-probe-repeats " +
                                       std::to_string(o.noise_probe_repeats) +
                                       ": must be >= 1 (0: automatic)");
}

// One frame of `mode`: releases the packets and consumes them as it must.
FrameSample run_frame(Mode mode, Reconstructor& rec, Producer& producer, const CpuWaitProbe& probe,
                      const std::vector<int>& order, const std::vector<float>& slopes,
                      std::vector<float>& commands) {
  const System& sys = rec.system();
  const int n = static_cast<int>(order.size());
  FrameSample f;
  const double wait0 = probe.reading();
  producer.start_frame();
  double compute = 0;
  Clock::time_point first{}, last{};
  if (mode == Mode::one_shot) {
    first = producer.wait_for(0);
    last = producer.wait_for(n - 1);
    const Clock::time_point t0 = Clock::now();
    rec.reconstruct_frame(slopes.data(), commands.data());
    compute = f.finish_us = us_between(t0, Clock::now());
  } else {
    rec.begin_frame();
    for (int k = 0; k < n; ++k) {
      const Clock::time_point at = producer.wait_for(k);
      if (k == 0) first = at;
      if (k == n - 1) last = at;
      const int g = order[static_cast<std::size_t>(k)];
      const Clock::time_point t0 = Clock::now();
      rec.add_wfs(g, slopes.data() + sys.wfs[static_cast<std::size_t>(g)].slope_offset);
      const double share = us_between(t0, Clock::now());
      compute += share;
      if (k == n - 1) f.last_share_us = share;
    }
    const Clock::time_point t0 = Clock::now();
    rec.end_frame(commands.data());
    f.finish_us = us_between(t0, Clock::now());
    compute += f.finish_us;
  }
  const Clock::time_point done = Clock::now();
  f.latency_us = us_between(last, done);
  f.compute_us = compute;
  f.span_us = us_between(first, done);
  f.clean = probe.clean(wait0, probe.reading(), 1e-6 * f.span_us);
  f.arrival_to_command_us.resize(static_cast<std::size_t>(n));
  f.release_error_us.resize(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    f.arrival_to_command_us[static_cast<std::size_t>(k)] =
        static_cast<float>(us_between(producer.wait_for(k), done));
    f.release_error_us[static_cast<std::size_t>(k)] =
        static_cast<float>(producer.release_error_us(k));
  }
  return f;
}

// One sample of the noise-floor probe, marked clean by the frames' rule over its duration.
ProbeSample run_probe_sample(NoiseProbe& noise, const CpuWaitProbe& probe) {
  ProbeSample s;
  const double wait0 = probe.reading();
  const Clock::time_point t0 = Clock::now();
  noise.run();
  s.duration_us = us_between(t0, Clock::now());
  s.clean = probe.clean(wait0, probe.reading(), 1e-6 * s.duration_us);
  noise.check_output();
  return s;
}

double median_of(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// The probe's fixed input: the coefficients of a reconstructor of its own after a few frames
// of the stream (realistic magnitudes, no denormals), so that M does what it does in a frame.
std::vector<float> probe_input(Reconstructor& rec, soak::ReplayStream& stream) {
  const System& sys = rec.system();
  CommandDelayLine mirror(sys.n_actuators, rec.options().delay_frames);
  std::vector<float> slopes(sys.n_slopes), commands(sys.n_actuators);
  for (long long i = 0; i < 4; ++i) {
    stream.closed_loop_slopes(i, mirror.applied().data(), slopes.data());
    rec.reconstruct_frame(slopes.data(), commands.data());
    mirror.push(commands.data());
  }
  return rec.coefficients();
}

}  // namespace

LatencyResult run_latency(const LatencyOptions& options) {
  validate(options);
  LatencyResult r;
  r.options = options;
  LatencyOptions& o = r.options;
  o.variant = resolve_variant(o.variant);
  const std::vector<int> cpus = allowed_cpus();
  if (o.producer_cpu >= 0 &&
      std::find(cpus.begin(), cpus.end(), o.producer_cpu) == cpus.end())
    throw std::invalid_argument("--producer-cpu " + std::to_string(o.producer_cpu) +
                                ": not a CPU this process may run on");
  if (o.producer_cpu < 0 && !cpus.empty()) o.producer_cpu = cpus.back();
  if (o.threads == 0) o.threads = std::max(1, machine_topology().allowed_cores - 1);

  const auto t_setup = Clock::now();
  const System sys = build_system(load_config(o.config));
  const int n_wfs = static_cast<int>(sys.wfs.size());
  r.order = parse_order(o.order, n_wfs);
  for (const WavefrontSensor& w : sys.wfs) r.wfs_labels.push_back(w.label);
  for (int k = 0; k < n_wfs; ++k) r.release_us.push_back(o.readout_us * (k + 1) / n_wfs);
  const KernelTable<float>& kernels = select_variant(o.variant);
  const std::vector<std::string> binding = set_threads(o.threads);
  for (const std::string& b : binding) r.thread_binding += (r.thread_binding.empty() ? "" : "; ") + b;
  ReconstructorOptions ro = ReconstructorOptions::from_config(sys.config);
  ro.iterations = o.iterations;
  ro.loop = LoopMode::closed;
  const JacobiPreconditioner jacobi = make_reconstructor_preconditioner(sys);
  ModelStreamOptions so;
  so.seed = o.seed;
  soak::ReplayStream stream(sys, so, o.recorded_frames, kernels);
  // One reconstructor and mirror per mode; the modes alternate frame by frame, so that both see
  // the same machine state over the run.
  std::vector<Reconstructor> recs;
  std::vector<CommandDelayLine> mirrors;
  for (Mode m : o.modes) {
    recs.emplace_back(sys, kernels, ro, jacobi);
    mirrors.emplace_back(sys.n_actuators, ro.delay_frames);
    r.modes.push_back({m, {}});
    r.modes.back().frames.reserve(static_cast<std::size_t>(o.frames));
  }

  // The noise-floor probe: M of a reconstructor of its own (the modes' state stays untouched).
  std::optional<Reconstructor> probe_rec;
  std::optional<NoiseProbe> noise;
  if (o.noise_probe) {
    probe_rec.emplace(sys, kernels, ro, jacobi);
    noise.emplace(probe_rec->tomography(), probe_input(*probe_rec, stream));
    r.noise_probe.enabled = true;
    r.noise_probe.samples.reserve(static_cast<std::size_t>(o.frames));
    if (o.noise_probe_repeats > 0) {
      noise->set_repeats(o.noise_probe_repeats);
      r.noise_probe.calibration = "--noise-probe-repeats";
    } else if (o.warmup == 0) {
      noise->set_repeats(o.iterations + 1);  // the work model's frame: iterations + 1 M
      r.noise_probe.calibration = "no warm-up: iterations + 1 (the work model's frame)";
    }
  }
  // The probe's duration target: the streaming end_frame (else the one-shot frame), whose
  // warm-up median calibrates the repeat count when it is automatic.
  std::size_t target_mode = 0;
  for (std::size_t m = 0; m < o.modes.size(); ++m)
    if (o.modes[m] == Mode::streaming) target_mode = m;
  std::vector<double> warmup_finish, warmup_probe;
  r.setup_seconds = std::chrono::duration<double>(Clock::now() - t_setup).count();

  Producer producer(r.release_us, o.producer_cpu, o.producer);
  r.producer_binding = producer.pinned() ? "CPU " + std::to_string(o.producer_cpu)
                                         : std::string("unbound (pinning failed)");
  CpuWaitProbe probe;
  std::vector<float> slopes(sys.n_slopes), commands(sys.n_actuators);
  std::mt19937 rng(o.seed);
  std::vector<int> order = r.order;
  const long long total = o.warmup + o.frames;
  const long long progress_every = std::max<long long>(1, total / 10);
  const auto t_loop = Clock::now();
  const double producer_cpu0 = producer.cpu_seconds();
  for (long long i = 0; i < total; ++i) {
    if (i == std::min<long long>(o.warmup, 1)) probe.open_threads();  // the team exists now
    if (o.order == "random") std::shuffle(order.begin(), order.end(), rng);
    for (std::size_t m = 0; m < o.modes.size(); ++m) {
      stream.closed_loop_slopes(i, mirrors[m].applied().data(), slopes.data());
      FrameSample f =
          run_frame(o.modes[m], recs[m], producer, probe, order, slopes, commands);
      mirrors[m].push(commands.data());
      if (i < o.warmup && m == target_mode) warmup_finish.push_back(f.finish_us);
      if (i >= o.warmup) r.modes[m].frames.push_back(std::move(f));
    }
    if (noise) {
      const ProbeSample p = run_probe_sample(*noise, probe);
      if (i >= o.warmup) r.noise_probe.samples.push_back(p);
      else warmup_probe.push_back(p.duration_us);
      if (i + 1 == o.warmup && o.noise_probe_repeats == 0) {
        // Warm-up samples are single M applications: as many as fill the target's median.
        const double per_m = median_of(warmup_probe);
        const double target = median_of(warmup_finish);
        const double ratio = per_m > 0 ? std::min(1e4, target / per_m) : 1.0;
        noise->set_repeats(std::max(1, static_cast<int>(std::lround(ratio))));
        char buf[160];
        std::snprintf(buf, sizeof buf, "warm-up medians: %s %.1f us / one M %.1f us",
                      o.modes[target_mode] == Mode::streaming ? "end_frame" : "reconstruct_frame",
                      target, per_m);
        r.noise_probe.calibration = buf;
      }
    }
    if ((i + 1) % progress_every == 0)
      std::fprintf(stderr, "bench_latency: %lld / %lld frames\n", i + 1, total);
  }
  r.loop_seconds = std::chrono::duration<double>(Clock::now() - t_loop).count();
  const double producer_cpu1 = producer.cpu_seconds();
  if (producer_cpu0 >= 0 && producer_cpu1 >= 0)
    r.producer_cpu_seconds = producer_cpu1 - producer_cpu0;
  if (noise) {
    r.noise_probe.repeats = noise->repeats();
    r.noise_probe.output_identical = noise->output_identical();
  }
  if (o.producer == ProducerKind::sleep && !producer.timer_slack_set())
    r.producer_binding += " (timer slack not settable: wake-ups up to 50 us late)";
  r.wait_signal = probe.has_schedstat() ? "schedstat run delay (all threads)"
                                        : "involuntary context switches (getrusage)";
  return r;
}

}  // namespace fewha::latency
