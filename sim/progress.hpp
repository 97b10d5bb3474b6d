// Progress of a long run on stderr: done / total, the rate, elapsed time and an estimate of the
// time left. On a terminal one line is rewritten at most every 0.5 s; otherwise (logs, CI) a line
// is printed at every 10 %. Silent when disabled.
#pragma once

#include <chrono>
#include <cstdio>
#include <string>

namespace fewha::sim {

class Progress {
 public:
  Progress(std::string what, long total, bool enabled = true, std::FILE* out = stderr);
  void update(long done);  // done in [0, total]
  void finish();           // the final line (idempotent; the destructor calls it)
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  double elapsed_seconds() const;

 private:
  void print(long done, bool final);
  std::string what_;
  long total_;
  bool enabled_, tty_, finished_ = false;
  std::FILE* out_;
  std::chrono::steady_clock::time_point start_, last_print_;
  int last_decile_ = -1;
};

}  // namespace fewha::sim
