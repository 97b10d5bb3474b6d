// Progress of a long sweep on stderr through the common printer (core/progress.hpp: a rewritten
// line on a terminal, a line per 10 % of the sweep's frames in a log), with run k of K and its
// frame as the detail. The time left is estimated per speed class (variant and thread count: their speeds differ by
// 10x and more): the seconds per work unit measured so far for the class of each remaining run,
// or the mean over the classes measured so far for one not yet started.
#pragma once

#include <chrono>
#include <map>
#include <string>
#include <vector>

#include "core/progress.hpp"

namespace fewha::bench {

struct PlannedRun {
  std::string speed_class;  // runs of one class (variant and threads) share a speed estimate
  std::string label;    // for the progress line
  int frames = 0;
  double work_per_frame = 1;  // relative cost of a frame (e.g. PCG iterations + 1)
};

class SweepProgress {
 public:
  explicit SweepProgress(std::vector<PlannedRun> runs);

  void start_run(int index);   // 0-based, in the order given
  void frame_done(int frame);  // frame (0-based) of the current run is done
  void finish();               // ends an open terminal line (before other output)
  void complete();             // the sweep's final line
  double elapsed_seconds() const;
  double estimated_seconds_left() const;  // < 0 while nothing has been measured

 private:
  void print();
  double run_seconds() const;  // of the current run so far

  using clock = std::chrono::steady_clock;
  std::vector<PlannedRun> runs_;
  Progress line_;
  clock::time_point run_start_ = clock::now();
  int run_ = -1, frame_ = 0;
  long frames_before_run_ = 0;  // frames of the runs before the current one
  std::map<std::string, double> seconds_, work_;  // finished runs, per speed class
};

}  // namespace fewha::bench
