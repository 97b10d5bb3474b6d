// Progress of a long run (sim/progress.hpp): one rewritten line on a terminal, a line per 10 %
// otherwise.
#include "sim/progress.hpp"

#include <unistd.h>

#include <algorithm>
#include <exception>
#include <utility>

namespace fewha::sim {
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

Progress::~Progress() { finish(); }

double Progress::elapsed_seconds() const { return seconds_between(start_, clock_type::now()); }

void Progress::update(long done) {
  if (!enabled_ || finished_) return;
  done = std::min(std::max(done, 0L), total_);
  if (tty_) {
    const auto now = clock_type::now();
    if (seconds_between(last_print_, now) < kTerminalInterval) return;
    last_print_ = now;
    print(done, false);
    return;
  }
  // Logs: deciles 1 .. 9 here; 100 % is finish()'s line.
  const int decile = total_ > 0 ? static_cast<int>(done * 10 / total_) : 10;
  if (decile <= last_decile_ || decile < 1 || decile > 9) return;
  last_decile_ = decile;
  print(done, false);
}

void Progress::finish() {
  if (!enabled_ || finished_) return;
  finished_ = true;
  if (std::uncaught_exceptions() > 0) {
    // Called from the destructor while an exception unwinds: the run did not complete.
    std::fprintf(out_, "%s%s: stopped after %.1f s%s\n", tty_ ? "\r" : "", what_.c_str(),
                 elapsed_seconds(), tty_ ? "\033[K" : "");
    std::fflush(out_);
    return;
  }
  print(total_, true);
}

void Progress::print(long done, bool final) {
  const double elapsed = elapsed_seconds();
  const double percent = total_ > 0 ? 100.0 * static_cast<double>(done) / total_ : 100.0;
  const double rate = elapsed > 0 ? static_cast<double>(done) / elapsed : 0.0;
  char tail[96];
  if (final) {
    std::snprintf(tail, sizeof tail, "%.1f s total", elapsed);
  } else if (done > 0) {
    const double left = elapsed / static_cast<double>(done) * static_cast<double>(total_ - done);
    std::snprintf(tail, sizeof tail, "%.1f s elapsed, ~%.1f s left", elapsed, left);
  } else {
    std::snprintf(tail, sizeof tail, "%.1f s elapsed", elapsed);
  }
  // On a terminal: back to column 0, rewrite, clear the rest of the old line; a newline only at
  // the end.
  std::fprintf(out_, "%s%s: %ld/%ld (%.1f %%), %.3g /s, %s%s", tty_ ? "\r" : "", what_.c_str(),
               done, total_, percent, rate, tail,
               tty_ ? (final ? "\033[K\n" : "\033[K") : "\n");
  std::fflush(out_);
}

}  // namespace fewha::sim
