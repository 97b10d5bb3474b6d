#include "bench/fewha/progress.hpp"

#include <cstdio>

namespace fewha::bench {

namespace {

long total_frames(const std::vector<PlannedRun>& runs) {
  long n = 0;
  for (const PlannedRun& r : runs) n += r.frames;
  return n;
}

}  // namespace

SweepProgress::SweepProgress(std::vector<PlannedRun> runs)
    : runs_(std::move(runs)), line_("bench_fewha sweep", total_frames(runs_)) {
  line_.unit("frames");
}

double SweepProgress::elapsed_seconds() const { return line_.elapsed_seconds(); }

double SweepProgress::run_seconds() const {
  return std::chrono::duration<double>(clock::now() - run_start_).count();
}

void SweepProgress::start_run(int index) {
  if (run_ >= 0 && run_ < static_cast<int>(runs_.size())) {
    const PlannedRun& done = runs_[run_];
    seconds_[done.speed_class] += run_seconds();
    work_[done.speed_class] += frame_ * done.work_per_frame;
  }
  frames_before_run_ = 0;
  for (int i = 0; i < index && i < static_cast<int>(runs_.size()); ++i)
    frames_before_run_ += runs_[i].frames;
  run_ = index;
  frame_ = 0;
  run_start_ = clock::now();
  print();
}

void SweepProgress::frame_done(int frame) {
  frame_ = frame + 1;
  print();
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

void SweepProgress::print() {
  if (run_ < 0 || run_ >= static_cast<int>(runs_.size())) return;
  const long done = frames_before_run_ + frame_;
  if (!line_.due(done)) return;  // the detail and the estimate only when a line is printed
  const PlannedRun& r = runs_[run_];
  char detail[256];
  std::snprintf(detail, sizeof detail, "run %d of %zu (%s): frame %d / %d", run_ + 1, runs_.size(),
                r.label.c_str(), frame_, r.frames);
  // Until a frame is measured the estimate is < 0 and the printer falls back to its own rate.
  line_.update(done, detail, estimated_seconds_left());
}

void SweepProgress::finish() { line_.break_line(); }

void SweepProgress::complete() { line_.finish(); }

}  // namespace fewha::bench
