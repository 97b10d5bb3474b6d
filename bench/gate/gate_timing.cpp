#include "bench/gate/gate_timing.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <stdexcept>

#include <dirent.h>
#include <fcntl.h>
#include <sys/resource.h>
#include <unistd.h>

namespace fewha::gate {

Slowdown Slowdown::from_environment() {
  const char* spec = std::getenv("FEWHA_GATE_SLOWDOWN");
  return spec ? parse(spec) : Slowdown{};
}

Slowdown Slowdown::parse(const std::string& spec) {
  Slowdown s;
  std::stringstream items(spec);
  std::string item;
  while (std::getline(items, item, ',')) {
    if (item.empty()) continue;
    const std::size_t colon = item.find(':');
    const std::string name = item.substr(0, colon);
    int factor = 0;
    try {
      std::size_t used = 0;
      factor = colon == std::string::npos ? 0 : std::stoi(item.substr(colon + 1), &used);
      if (colon != std::string::npos && colon + 1 + used != item.size()) factor = 0;
    } catch (const std::exception&) {
      factor = 0;
    }
    if (name.empty() || factor < 1 || factor > 1000)
      throw std::invalid_argument("FEWHA_GATE_SLOWDOWN item '" + item +
                                  "': expected FAMILY:FACTOR with an integer factor 1..1000 "
                                  "(e.g. dwt:4)");
    s.factors_[name] = factor;
  }
  return s;
}

int Slowdown::factor(const std::string& family, const std::string& kernel) const {
  int f = 1;
  for (const std::string& key : {family, kernel}) {
    const auto it = factors_.find(key);
    if (it != factors_.end()) f = std::max(f, it->second);
  }
  return f;
}

std::string Slowdown::describe() const {
  std::string text;
  for (const auto& [name, factor] : factors_)
    text += (text.empty() ? "" : ", ") + name + " x" + std::to_string(factor);
  return text;
}

std::vector<std::string> Slowdown::names() const {
  std::vector<std::string> out;
  for (const auto& [name, factor] : factors_) out.push_back(name);
  return out;
}

namespace {

using Clock = std::chrono::steady_clock;

// Time the threads of this process spent runnable but waiting for a CPU (the second field of
// /proc/.../schedstat, nanoseconds): preemption by another process and wake-up latency while the
// other core is taken both show up here. Without /proc, involuntary context switches
// (getrusage) are the fallback signal.
class WaitProbe {
 public:
  WaitProbe() {
    main_ = open_schedstat("/proc/thread-self/schedstat");
    if (DIR* d = opendir("/proc/self/task")) {
      while (dirent* e = readdir(d))
        if (e->d_name[0] != '.') {
          const int fd = open_schedstat(std::string("/proc/self/task/") + e->d_name + "/schedstat");
          if (fd >= 0) tasks_.push_back(fd);
        }
      closedir(d);
    }
  }
  ~WaitProbe() {
    if (main_ >= 0) close(main_);
    for (int fd : tasks_) close(fd);
  }
  WaitProbe(const WaitProbe&) = delete;
  WaitProbe& operator=(const WaitProbe&) = delete;

  bool has_schedstat() const { return main_ >= 0 && !tasks_.empty(); }
  // Waiting time in seconds of the main thread, or of all threads.
  double waited(bool all_threads) const {
    if (!all_threads) return run_delay(main_);
    double sum = 0;
    for (int fd : tasks_) sum += run_delay(fd);
    return sum;
  }

 private:
  static int open_schedstat(const std::string& path) { return open(path.c_str(), O_RDONLY); }
  static double run_delay(int fd) {
    char buf[128];
    const ssize_t n = pread(fd, buf, sizeof buf - 1, 0);
    if (n <= 0) return 0;
    buf[n] = 0;
    unsigned long long cpu = 0, delay = 0;
    if (std::sscanf(buf, "%llu %llu", &cpu, &delay) != 2) return 0;
    return 1e-9 * static_cast<double>(delay);
  }
  int main_ = -1;
  std::vector<int> tasks_;
};

long involuntary_switches(bool whole_process) {
  rusage u{};
  getrusage(whole_process ? RUSAGE_SELF : RUSAGE_THREAD, &u);
  return u.ru_nivcsw;
}

struct Sample {
  double seconds = 0;  // per repetition
  bool clean = false;  // the working threads hardly waited for a CPU
};

// A sample is clean when its working threads waited for a CPU less than 2 % of its length.
constexpr double kCleanWaitFraction = 0.02;

Sample sample_of(const WaitProbe& probe, const TimedVariant& v, int reps, int factor) {
  const bool all = v.threads > 1;
  const long switches = involuntary_switches(all);
  const double waited = probe.has_schedstat() ? probe.waited(all) : 0;
  const auto t0 = Clock::now();
  for (int r = 0; r < reps; ++r)
    for (int f = 0; f < factor; ++f) v.run();
  const double s = std::chrono::duration<double>(Clock::now() - t0).count();
  const bool clean = probe.has_schedstat() ? probe.waited(all) - waited <= kCleanWaitFraction * s
                                           : involuntary_switches(all) == switches;
  return {s / reps, clean};
}

std::vector<double> clean_values(const std::vector<Sample>& v) {
  std::vector<double> out;
  for (const Sample& s : v)
    if (s.clean) out.push_back(s.seconds);
  return out;
}

}  // namespace

std::vector<SpeedupMeasurement> measure_speedups(const KernelBench& bench,
                                                 const TimingSettings& settings) {
  const std::size_t n_var = bench.variants.size();
  if (n_var < 2 || bench.variants[0].variant != "scalar")
    throw std::logic_error("bench " + bench.kernel + ": needs the scalar reference first and a variant");
  std::vector<int> factor(n_var, 1);
  for (std::size_t v = 1; v < n_var; ++v) factor[v] = settings.slowdown.factor(bench.family, bench.kernel);

  // Warm-up (page faults, OpenMP thread start, caches), then each variant's repetitions per
  // sample from the fastest of five repetitions, so that every sample lasts about
  // sample_seconds (a fast variant's sample is not lost in timer noise). The slowdown factor is
  // part of the work, as a real regression would be.
  std::vector<int> reps(n_var, 1);
  for (const TimedVariant& v : bench.variants) v.run();  // starts the OpenMP threads, if any
  const WaitProbe probe;                                  // ... so that it sees them
  for (std::size_t v = 0; v < n_var; ++v) {
    double once = 1e30;
    for (int i = 0; i < 5; ++i) once = std::min(once, sample_of(probe, bench.variants[v], 1, factor[v]).seconds);
    reps[v] = std::max(1, static_cast<int>(std::lround(settings.sample_seconds / (once * factor[v]))));
  }

  std::vector<std::vector<Sample>> samples(n_var);
  std::vector<int> clean(n_var, 0);
  int rounds = 0;
  const auto start = Clock::now();
  while (rounds < settings.max_rounds &&
         std::chrono::duration<double>(Clock::now() - start).count() < settings.max_seconds) {
    for (std::size_t i = 0; i < n_var; ++i) {
      const std::size_t v = (rounds + i) % n_var;  // rotated order: no variant always runs first
      samples[v].push_back(sample_of(probe, bench.variants[v], reps[v], factor[v]));
      clean[v] += samples[v].back().clean;
    }
    ++rounds;
    if (rounds >= settings.min_rounds &&
        *std::min_element(clean.begin(), clean.end()) >= settings.clean_target)
      break;
  }

  // Each median's interval at sqrt(confidence): both hold together with >= `confidence`.
  const double each = std::sqrt(settings.confidence);
  const auto interval = [&](const std::vector<Sample>& s) {
    std::vector<double> c = clean_values(s);
    if (c.empty())
      for (const Sample& x : s) c.push_back(x.seconds);  // nothing clean: shown, never judged
    return median_interval(c, each);
  };
  const MedianInterval scalar = interval(samples[0]);
  std::vector<SpeedupMeasurement> out;
  for (std::size_t v = 1; v < n_var; ++v) {
    const MedianInterval var = interval(samples[v]);
    SpeedupMeasurement m;
    m.kernel = bench.kernel;
    m.family = bench.family;
    m.variant = bench.variants[v].variant;
    m.rounds = rounds;
    m.reps = reps[v];
    m.slowdown = factor[v];
    m.scalar_clean = clean[0];
    m.variant_clean = clean[v];
    m.judgeable = clean[0] >= settings.clean_minimum && clean[v] >= settings.clean_minimum;
    m.scalar_seconds = scalar.median;
    m.variant_seconds = var.median;
    m.speedup.median = scalar.median / var.median;
    m.speedup.lower = scalar.lower / var.upper;
    m.speedup.upper = scalar.upper / var.lower;
    m.speedup.coverage = scalar.coverage * var.coverage;
    for (const Sample& s : samples[0]) {
      m.scalar_samples.push_back(s.seconds);
      m.scalar_is_clean.push_back(s.clean);
    }
    for (const Sample& s : samples[v]) {
      m.variant_samples.push_back(s.seconds);
      m.variant_is_clean.push_back(s.clean);
    }
    out.push_back(m);
  }
  return out;
}

}  // namespace fewha::gate
