#include "bench/latency/latency_run.hpp"

#include <dirent.h>
#include <fcntl.h>
#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <numeric>
#include <random>
#include <sstream>
#include <stdexcept>
#include <thread>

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

// The WFS packet producer: on its own CPU, releases packet k of a frame at start + release[k]
// (busy-waiting on the clock, so that the release times are exact to a few hundred ns).
class Producer {
 public:
  Producer(std::vector<double> release_us, int cpu)
      : release_us_(std::move(release_us)), times_(release_us_.size()) {
    thread_ = std::thread([this] { loop(); });
    if (cpu >= 0) {
      cpu_set_t set;
      CPU_ZERO(&set);
      CPU_SET(cpu, &set);
      pinned_ = pthread_setaffinity_np(thread_.native_handle(), sizeof set, &set) == 0;
    }
  }
  ~Producer() {
    start_.store(kStop, std::memory_order_release);
    thread_.join();
  }
  Producer(const Producer&) = delete;
  Producer& operator=(const Producer&) = delete;
  bool pinned() const { return pinned_; }

  void start_frame() {
    released_.store(0, std::memory_order_relaxed);
    start_.store(++sequence_, std::memory_order_release);
  }
  // Blocks (spinning) until packet k is out; returns its release time.
  Clock::time_point wait_for(int k) const {
    while (released_.load(std::memory_order_acquire) <= k) cpu_relax();
    return times_[static_cast<std::size_t>(k)];
  }

 private:
  static constexpr long long kStop = -1;
  static void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
  }
  void loop() {
    long long done = 0;
    for (;;) {
      long long s;
      int idle = 0;
      while ((s = start_.load(std::memory_order_acquire)) == done)
        if (++idle > 4096) std::this_thread::yield();  // between frames: let others run
      if (s == kStop) return;
      done = s;
      const Clock::time_point t0 = Clock::now();
      for (std::size_t k = 0; k < release_us_.size(); ++k) {
        const auto due = t0 + std::chrono::duration_cast<Clock::duration>(
                                  std::chrono::duration<double, std::micro>(release_us_[k]));
        Clock::time_point now;
        while ((now = Clock::now()) < due) cpu_relax();
        times_[k] = now;
        released_.store(static_cast<int>(k) + 1, std::memory_order_release);
      }
    }
  }
  std::vector<double> release_us_;
  std::vector<Clock::time_point> times_;
  std::atomic<long long> start_{0};
  std::atomic<int> released_{0};
  long long sequence_ = 0;
  bool pinned_ = false;
  std::thread thread_;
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
  for (int k = 0; k < n; ++k)
    f.arrival_to_command_us[static_cast<std::size_t>(k)] =
        static_cast<float>(us_between(producer.wait_for(k), done));
  return f;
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
  r.setup_seconds = std::chrono::duration<double>(Clock::now() - t_setup).count();

  Producer producer(r.release_us, o.producer_cpu);
  r.producer_binding = producer.pinned() ? "CPU " + std::to_string(o.producer_cpu)
                                         : std::string("unbound (pinning failed)");
  CpuWaitProbe probe;
  std::vector<float> slopes(sys.n_slopes), commands(sys.n_actuators);
  std::mt19937 rng(o.seed);
  std::vector<int> order = r.order;
  const long long total = o.warmup + o.frames;
  const long long progress_every = std::max<long long>(1, total / 10);
  const auto t_loop = Clock::now();
  for (long long i = 0; i < total; ++i) {
    if (i == std::min<long long>(o.warmup, 1)) probe.open_threads();  // the team exists now
    if (o.order == "random") std::shuffle(order.begin(), order.end(), rng);
    for (std::size_t m = 0; m < o.modes.size(); ++m) {
      stream.closed_loop_slopes(i, mirrors[m].applied().data(), slopes.data());
      FrameSample f =
          run_frame(o.modes[m], recs[m], producer, probe, order, slopes, commands);
      mirrors[m].push(commands.data());
      if (i >= o.warmup) r.modes[m].frames.push_back(std::move(f));
    }
    if ((i + 1) % progress_every == 0)
      std::fprintf(stderr, "bench_latency: %lld / %lld frames\n", i + 1, total);
  }
  r.loop_seconds = std::chrono::duration<double>(Clock::now() - t_loop).count();
  r.wait_signal = probe.has_schedstat() ? "schedstat run delay (all threads)"
                                        : "involuntary context switches (getrusage)";
  return r;
}

}  // namespace fewha::latency
