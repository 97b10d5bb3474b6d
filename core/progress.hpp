// Progress of a long computation on stderr, one printer for every program (bench_fewha's sweep,
// fewha reconstruct, fewha sim and its least-squares set-up), with one set of rules:
// - on a terminal, one line rewritten at most every 0.5 s, ended by a newline at the finish;
// - otherwise (logs, CI) a line at every 10 % of the total and a final line;
// - every line: done / total, percent, rate, elapsed time and the time left (elapsed / done x what
//   is left unless the caller knows better, e.g. a sweep whose runs differ in speed), then an
//   optional detail (which run, which frame);
// - nothing while disabled or, when silent_seconds > 0, until that long has passed (a short run
//   stays quiet; its final line is then left out too).
#pragma once

#include <chrono>
#include <cstdio>
#include <string>

namespace fewha {

class Progress {
 public:
  Progress(std::string what, long total, bool enabled = true, std::FILE* out = stderr);
  Progress& silent_for(double seconds);  // see above; default 0
  Progress& unit(std::string name);      // in the rate, "frames" -> "12.5 frames/s"

  // done in [0, total] (clamped); seconds_left < 0: estimated from the rate so far.
  void update(long done, const std::string& detail = {}, double seconds_left = -1);
  bool due(long done) const;  // whether update(done) would print now (to skip building detail)
  void finish();              // the final line (idempotent; the destructor calls it)
  // Ends an open terminal line so that other output starts on a line of its own (the next
  // update starts a new one); nothing in a log.
  void break_line();
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  double elapsed_seconds() const;

 private:
  void print(long done, bool final, const std::string& detail, double seconds_left);
  std::string what_, unit_;
  long total_;
  long last_done_ = 0;
  bool enabled_, tty_, finished_ = false, shown_ = false, line_open_ = false;
  double silent_seconds_ = 0;
  std::FILE* out_;
  std::chrono::steady_clock::time_point start_, last_print_;
  int last_decile_ = -1;
};

}  // namespace fewha
