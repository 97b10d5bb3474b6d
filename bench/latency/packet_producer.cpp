#include "bench/latency/packet_producer.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/prctl.h>
#include <time.h>

#include <cerrno>
#include <stdexcept>

namespace fewha::latency {

const char* to_string(ProducerKind k) { return k == ProducerKind::spin ? "spin" : "sleep"; }

ProducerKind parse_producer_kind(const std::string& spec) {
  if (spec == "spin") return ProducerKind::spin;
  if (spec == "sleep") return ProducerKind::sleep;
  throw std::invalid_argument("--producer \"" + spec + "\": must be spin or sleep");
}

namespace {
constexpr long long kStop = -1;

void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

// Sleeps until `due` on CLOCK_MONOTONIC (steady_clock's clock on Linux), resuming after signals.
void sleep_until(Producer::Clock::time_point due) {
  const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(due.time_since_epoch());
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(ns.count() / 1000000000LL);
  ts.tv_nsec = static_cast<long>(ns.count() % 1000000000LL);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}
}  // namespace

Producer::Producer(std::vector<double> release_us, int cpu, ProducerKind kind)
    : release_us_(std::move(release_us)),
      kind_(kind),
      times_(release_us_.size()),
      due_(release_us_.size()) {
  thread_ = std::thread([this] { loop(); });
  handle_ = thread_.native_handle();
  if (cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    pinned_ = pthread_setaffinity_np(thread_.native_handle(), sizeof set, &set) == 0;
  }
}

Producer::~Producer() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    sequence_.store(kStop, std::memory_order_release);
  }
  wake_.notify_one();
  thread_.join();
}

void Producer::start_frame() {
  released_.store(0, std::memory_order_relaxed);
  start_ticks_.store(Clock::now().time_since_epoch().count(), std::memory_order_relaxed);
  if (kind_ == ProducerKind::spin) {
    sequence_.store(++started_, std::memory_order_release);
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    sequence_.store(++started_, std::memory_order_release);
  }
  wake_.notify_one();
}

Producer::Clock::time_point Producer::wait_for(int k) const {
  while (released_.load(std::memory_order_acquire) <= k) cpu_relax();
  return times_[static_cast<std::size_t>(k)];
}

double Producer::release_error_us(int k) const {
  const auto i = static_cast<std::size_t>(k);
  return std::chrono::duration<double, std::micro>(times_[i] - due_[i]).count();
}

double Producer::cpu_seconds() const {
  clockid_t clock;
  timespec ts{};
  if (pthread_getcpuclockid(handle_, &clock) != 0 ||
      clock_gettime(clock, &ts) != 0)
    return -1;
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

void Producer::loop() {
  // The kernel delays a normal thread's timer wake-ups by up to its timer slack (50 us by
  // default) to batch them; a release schedule wants them on time.
  if (kind_ == ProducerKind::sleep) timer_slack_set_ = prctl(PR_SET_TIMERSLACK, 1UL) == 0;
  long long done = 0;
  for (;;) {
    long long s;
    if (kind_ == ProducerKind::spin) {
      int idle = 0;
      while ((s = sequence_.load(std::memory_order_acquire)) == done)
        if (++idle > 4096) std::this_thread::yield();  // between frames: let others run
    } else {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [&] { return sequence_.load(std::memory_order_acquire) != done; });
      s = sequence_.load(std::memory_order_acquire);
    }
    if (s == kStop) return;
    done = s;
    release_all(Clock::time_point(Clock::duration(start_ticks_.load(std::memory_order_relaxed))));
  }
}

void Producer::release_all(Clock::time_point start) {
  for (std::size_t k = 0; k < release_us_.size(); ++k) {
    const Clock::time_point due =
        start + std::chrono::duration_cast<Clock::duration>(
                    std::chrono::duration<double, std::micro>(release_us_[k]));
    due_[k] = due;
    Clock::time_point now = Clock::now();
    if (kind_ == ProducerKind::spin) {
      while (now < due) {
        cpu_relax();
        now = Clock::now();
      }
    } else if (now < due) {
      sleep_until(due);
      now = Clock::now();
    }
    times_[k] = now;
    released_.store(static_cast<int>(k) + 1, std::memory_order_release);
  }
}

}  // namespace fewha::latency
