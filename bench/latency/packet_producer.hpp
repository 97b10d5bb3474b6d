// bench_latency's WFS packet producer (docs/latency.md): a thread that releases packet k of each
// frame at the frame's start + release_us[k], either busy-waiting on the clock (spin: exact to a
// fraction of a microsecond, but it holds its CPU through the readout) or sleeping until each
// release time (sleep: clock_nanosleep TIMER_ABSTIME with a 1 ns timer slack, so the CPU is free
// between packets and a reconstructor thread may share it). Each release's error (actual minus
// scheduled) is recorded.
#pragma once

#include <pthread.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace fewha::latency {

enum class ProducerKind { spin, sleep };
const char* to_string(ProducerKind k);  // "spin", "sleep"
ProducerKind parse_producer_kind(const std::string& spec);  // throws std::invalid_argument

class Producer {
 public:
  using Clock = std::chrono::steady_clock;  // CLOCK_MONOTONIC on Linux (the sleep's clock)

  // cpu < 0: not pinned.
  Producer(std::vector<double> release_us, int cpu, ProducerKind kind);
  ~Producer();
  Producer(const Producer&) = delete;
  Producer& operator=(const Producer&) = delete;
  bool pinned() const { return pinned_; }
  ProducerKind kind() const { return kind_; }
  // Whether the sleeping producer's timer slack was set to 1 ns (read after the first frame).
  bool timer_slack_set() const { return timer_slack_set_.load(std::memory_order_relaxed); }

  // Starts a frame now: this instant is the schedule's zero.
  void start_frame();
  // Blocks (spinning) until packet k of the frame is out; returns its release time.
  Clock::time_point wait_for(int k) const;
  // Release time of packet k minus its scheduled time, us (after wait_for(k)).
  double release_error_us(int k) const;
  // CPU time the producer thread has used so far, s (a spinning producer uses its CPU through
  // the readout, a sleeping one only to wake up); < 0 where the thread's clock is unreadable.
  double cpu_seconds() const;

 private:
  void loop();
  void release_all(Clock::time_point start);

  const std::vector<double> release_us_;
  const ProducerKind kind_;
  std::vector<Clock::time_point> times_, due_;
  std::atomic<long long> sequence_{0};  // frames started; -1: stop
  std::atomic<Clock::rep> start_ticks_{0};
  std::atomic<int> released_{0};
  long long started_ = 0;
  std::mutex mutex_;  // sleep: the producer blocks between frames on `wake_`
  std::condition_variable wake_;
  bool pinned_ = false;
  std::atomic<bool> timer_slack_set_{false};  // sleep: the thread's timer slack set to 1 ns
  std::thread thread_;
  pthread_t handle_{};  // thread_'s, for its CPU-time clock
};

}  // namespace fewha::latency
