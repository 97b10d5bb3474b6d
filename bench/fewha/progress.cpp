#include "bench/fewha/progress.hpp"

#include <unistd.h>  // isatty

#include <cstdio>

namespace fewha::bench {

SweepProgress::SweepProgress(std::vector<PlannedRun> runs)
    : runs_(std::move(runs)), tty_(isatty(fileno(stderr)) != 0) {}

double SweepProgress::elapsed_seconds() const {
  return std::chrono::duration<double>(clock::now() - start_).count();
}

double SweepProgress::run_seconds() const {
  return std::chrono::duration<double>(clock::now() - run_start_).count();
}

void SweepProgress::start_run(int index) {
  if (run_ >= 0 && run_ < static_cast<int>(runs_.size())) {
    const PlannedRun& done = runs_[run_];
    seconds_[done.speed_class] += run_seconds();
    work_[done.speed_class] += frame_ * done.work_per_frame;
  }
  run_ = index;
  frame_ = 0;
  run_start_ = clock::now();
  print(!tty_ && elapsed_seconds() - last_print_ > 10.0);
}

void SweepProgress::frame_done(int frame) {
  frame_ = frame + 1;
  print(false);
}

double SweepProgress::estimated_seconds_left() const {
  if (run_ < 0) return -1;
  // Measured rates, the current run included.
  std::map<std::string, double> seconds = seconds_, work = work_;
  const PlannedRun& now = runs_[run_];
  seconds[now.speed_class] += run_seconds();
  work[now.speed_class] += frame_ * now.work_per_frame;
  double rate_sum = 0;
  int rates = 0;
  for (const auto& [v, w] : work)
    if (w > 0) {
      rate_sum += seconds[v] / w;
      ++rates;
    }
  if (rates == 0) return -1;
  auto rate = [&](const std::string& v) {
    const auto it = work.find(v);
    return it != work.end() && it->second > 0 ? seconds[v] / it->second : rate_sum / rates;
  };
  double left = rate(now.speed_class) * (now.frames - frame_) * now.work_per_frame;
  for (std::size_t i = run_ + 1; i < runs_.size(); ++i)
    left += rate(runs_[i].speed_class) * runs_[i].frames * runs_[i].work_per_frame;
  return left;
}

void SweepProgress::print(bool force) {
  if (run_ < 0 || run_ >= static_cast<int>(runs_.size())) return;
  const double elapsed = elapsed_seconds();
  if (!force && elapsed - last_print_ < (tty_ ? 0.5 : 10.0)) return;
  last_print_ = elapsed;
  char left[64] = "estimating the time left";
  const double estimate = estimated_seconds_left();
  if (estimate >= 0) std::snprintf(left, sizeof left, "about %.0f s left", estimate);
  const PlannedRun& r = runs_[run_];
  std::fprintf(stderr, "%srun %d of %zu (%s): frame %d / %d, %.0f s elapsed, %s%s",
               tty_ ? "\r" : "", run_ + 1, runs_.size(), r.label.c_str(), frame_, r.frames,
               elapsed, left, tty_ ? "\033[K" : "\n");
  std::fflush(stderr);
  line_open_ = tty_;
}

void SweepProgress::finish() {
  if (line_open_) std::fputc('\n', stderr);
  line_open_ = false;
}

}  // namespace fewha::bench
