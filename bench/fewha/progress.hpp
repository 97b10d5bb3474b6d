// Progress of a long sweep on stderr: run k of K, the frame, and the estimated time left.
// On a terminal one line is rewritten twice a second; otherwise (a log file) a line every 10 s.
// The time left is estimated per speed class (variant and thread count: their speeds differ by
// 10x and more): the seconds per work unit measured so far for the class of each remaining run,
// or the mean over the classes measured so far for one not yet started.
#pragma once

#include <chrono>
#include <map>
#include <string>
#include <vector>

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
  void finish();               // ends the progress line
  double elapsed_seconds() const;
  double estimated_seconds_left() const;  // < 0 while nothing has been measured

 private:
  void print(bool force);
  double run_seconds() const;  // of the current run so far

  using clock = std::chrono::steady_clock;
  std::vector<PlannedRun> runs_;
  clock::time_point start_ = clock::now(), run_start_ = start_;
  int run_ = -1, frame_ = 0;
  std::map<std::string, double> seconds_, work_;  // finished runs, per speed class
  double last_print_ = -1e30;
  bool tty_ = false, line_open_ = false;
};

}  // namespace fewha::bench
