// Progress of a long computation (core/progress.hpp): one rewritten line on a terminal, a line per
// 10 % otherwise.
#include "core/progress.hpp"

#include <unistd.h>

#include <algorithm>
#include <exception>
#include <utility>

namespace fewha {
namespace {

using clock_type = std::chrono::steady_clock;

double seconds_between(clock_type::time_point a, clock_type::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

constexpr double kTerminalInterval = 0.5;  // s between rewrites of the terminal line

}  // namespace

Progress::Progress(std::string what, long total, bool enabled, std::FILE* out)
    : what_(std::move(what)),
      total_(std::max(total, 0L)),
      enabled_(enabled && out != nullptr),
      tty_(enabled_ && isatty(fileno(out)) != 0),
      out_(out),
      start_(clock_type::now()),
      last_print_(start_) {}

Progress& Progress::silent_for(double seconds) {
  silent_seconds_ = std::max(seconds, 0.0);
  return *this;
}

Progress& Progress::unit(std::string name) {
  unit_ = std::move(name);
  return *this;
}

Progress::~Progress() { finish(); }

double Progress::elapsed_seconds() const { return seconds_between(start_, clock_type::now()); }

bool Progress::due(long done) const {
  if (!enabled_ || finished_) return false;
  const auto now = clock_type::now();
  if (silent_seconds_ > 0 && seconds_between(start_, now) < silent_seconds_) return false;
  if (tty_) return seconds_between(last_print_, now) >= kTerminalInterval;
  // Logs: deciles 1 .. 9 here; 100 % is finish()'s line.
  done = std::min(std::max(done, 0L), total_);
  const int decile = total_ > 0 ? static_cast<int>(done * 10 / total_) : 10;
  return decile > last_decile_ && decile >= 1 && decile <= 9;
}

void Progress::update(long done, const std::string& detail, double seconds_left) {
  done = std::min(std::max(done, 0L), total_);
  last_done_ = done;
  if (!due(done)) return;
  last_print_ = clock_type::now();
  if (!tty_) last_decile_ = total_ > 0 ? static_cast<int>(done * 10 / total_) : 10;
  print(done, false, detail, seconds_left);
}

void Progress::finish() {
  if (!enabled_ || finished_) return;
  finished_ = true;
  if (silent_seconds_ > 0 && !shown_) return;  // a short run stays quiet
  if (std::uncaught_exceptions() > 0) {
    // Called from the destructor while an exception unwinds: the run did not complete.
    line_open_ = false;
    std::fprintf(out_, "%s%s: stopped after %.1f s at %ld/%ld%s\n", tty_ ? "\r" : "",
                 what_.c_str(), elapsed_seconds(), last_done_, total_, tty_ ? "\033[K" : "");
    std::fflush(out_);
    return;
  }
  print(total_, true, {}, -1);
}

void Progress::break_line() {
  if (!line_open_) return;
  std::fputc('\n', out_);
  std::fflush(out_);
  line_open_ = false;
}

void Progress::print(long done, bool final, const std::string& detail, double seconds_left) {
  shown_ = true;
  line_open_ = tty_ && !final;
  const double elapsed = elapsed_seconds();
  const double percent = total_ > 0 ? 100.0 * static_cast<double>(done) / total_ : 100.0;
  const double rate = elapsed > 0 ? static_cast<double>(done) / elapsed : 0.0;
  char tail[96];
  if (final) {
    std::snprintf(tail, sizeof tail, "%.1f s total", elapsed);
  } else {
    if (seconds_left < 0 && done > 0)
      seconds_left = elapsed / static_cast<double>(done) * static_cast<double>(total_ - done);
    if (seconds_left >= 0)
      std::snprintf(tail, sizeof tail, "%.1f s elapsed, ~%.1f s left", elapsed, seconds_left);
    else
      std::snprintf(tail, sizeof tail, "%.1f s elapsed", elapsed);
  }
  // On a terminal: back to column 0, rewrite, clear the rest of the old line; a newline only at
  // the end.
  std::fprintf(out_, "%s%s: %ld/%ld (%.1f %%), %.3g %s/s, %s%s%s%s", tty_ ? "\r" : "",
               what_.c_str(), done, total_, percent, rate, unit_.c_str(), tail,
               detail.empty() ? "" : "; ", detail.c_str(),
               tty_ ? (final ? "\033[K\n" : "\033[K") : "\n");
  std::fflush(out_);
}

}  // namespace fewha
