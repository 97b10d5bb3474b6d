#include "bench/soak/soak_report.hpp"

#include "core/atomic_file.hpp"

#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "roofline/machine_info.hpp"

namespace fewha::soak {

namespace {
using nlohmann::json;

std::string fmt(const char* f, double x) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, x);
  return buf;
}

json summary_json(const SoakResult& r) {
  const SoakOptions& o = r.options;
  // The JSON lists the first 200 slow frames; the CSV has them all.
  json slow = json::array();
  for (const SlowFrame& s : r.slow)
    if (slow.size() < 200) slow.push_back({{"frame", s.frame}, {"ms", s.ms}, {"cpu_ms", s.cpu_ms}});
  return {
      {"machine", machine_json()},
      {"run",
       {{"config", o.config},
        {"variant", o.variant},
        {"threads", o.threads},
        {"frames", o.frames},
        {"recorded_frames", o.recorded_frames},
        {"replay", "open-loop slopes of recorded_frames frames played back and forth"},
        {"sample_every", o.sample_every},
        {"true_residual_every", o.true_residual_every},
        {"refresh_interval", o.refresh_interval},
        {"fault_every", o.fault_every},
        {"streaming", o.streaming},
        {"seed", o.seed},
        {"n_coeffs", r.n_coeffs},
        {"n_slopes", r.n_slopes},
        {"n_actuators", r.n_actuators},
        {"setup_seconds", r.setup_seconds},
        {"stream_seconds", r.stream_seconds},
        {"loop_seconds", r.loop_seconds}}},
      {"frame_time_ms",
       {{"timed", "Reconstructor::reconstruct_frame only"},
        {"median", r.median_ms},
        {"mean", r.mean_ms},
        {"p99", r.p99_ms},
        {"max", r.max_ms},
        {"slow_factor", o.slow_factor},
        {"slow_bound", r.slow_bound_ms},
        {"slow_count", r.slow.size()},
        {"slow_frames_listed_here", std::min<std::size_t>(r.slow.size(), 200)},
        {"median_cpu", r.median_cpu_ms},
        {"max_cpu", r.max_cpu_ms},
        {"slow_in_cpu_time_too", r.slow_in_cpu_time},
        {"slow_frames", slow}}},
      {"memory_kib",
       {{"before_loop", r.rss_before_loop_kib},
        {"first_quarter_mean", r.rss_first_quarter_kib},
        {"last_quarter_mean", r.rss_last_quarter_kib},
        {"growth", r.rss_last_quarter_kib - r.rss_first_quarter_kib},
        {"max", r.rss_max_kib},
        {"bound", o.max_rss_growth_kib}}},
      {"residual",
       {{"level_first_quarter", r.residual_level_first},
        {"level_last_quarter", r.residual_level_last},
        {"level_growth_bound", o.max_residual_level_growth},
        {"recursion_drift_max", r.drift_max},
        {"recursion_drift_first_quarter", r.drift_first},
        {"recursion_drift_last_quarter", r.drift_last},
        {"recursion_drift_bound", o.max_recursion_drift},
        {"residual_refreshes", r.refreshes},
        {"max_drift_removed_by_a_refresh", r.max_refresh_correction}}},
      {"solver",
       {{"breakdowns", r.breakdowns},
        {"directions_dropped", r.directions_dropped},
        {"state_resets_or_held_commands", r.recoveries},
        {"residual_refreshes", r.refreshes},
        {"max_gram_coupling", r.max_gram_coupling},
        {"max_projection_growth", r.max_projection_growth},
        {"step_contraction", r.step_contraction},
        {"pcg_steps", r.solver_steps},
        {"stagnant_steps", r.stagnant_steps},
        {"max_step_growth", r.max_step_growth}}},
      {"bad_frames",
       {{"faults_injected", r.faults_injected},
        {"frames_with_replaced_wfs", r.frames_with_replaced_wfs},
        {"skipped_frames", r.skipped_frames},
        {"non_finite_frames", r.non_finite_frames}}},
      {"passed", r.failures.empty()},
      {"failures", r.failures}};
}

std::string markdown(const SoakResult& r, const std::string& stem) {
  const SoakOptions& o = r.options;
  std::ostringstream md;
  md << "# Soak: " << o.frames << " " << o.config << " frames, " << o.variant << ", " << o.threads
     << " thread(s)\n\n"
     << "Machine: " << machine_markdown() << ".\n\n"
     << "Closed loop (Algorithm 1, 2-frame command delay line) on the model stream: the open-loop "
        "slopes of "
     << o.recorded_frames
     << " frames (frozen flow with noise) generated once and played back and forth; only "
        "`reconstruct_frame` is timed. Set-up "
     << fmt("%.1f", r.setup_seconds) << " s, stream " << fmt("%.1f", r.stream_seconds)
     << " s, loop " << fmt("%.1f", r.loop_seconds) << " s.\n\n"
     << "| figure | value | bound |\n|---|---|---|\n"
     << "| frame time median / mean / p99 / max | " << fmt("%.3f", r.median_ms) << " / "
     << fmt("%.3f", r.mean_ms) << " / " << fmt("%.3f", r.p99_ms) << " / " << fmt("%.2f", r.max_ms)
     << " ms | |\n"
     << "| frames slower than " << fmt("%.1f", o.slow_factor) << " x median ("
     << fmt("%.2f", r.slow_bound_ms) << " ms) | " << r.slow.size() << " (listed in `" << stem
     << "-slow-frames.csv`) | reported |\n"
     << "| of these, slow in process CPU time too | " << r.slow_in_cpu_time
     << " (CPU time median " << fmt("%.3f", r.median_cpu_ms) << ", max "
     << fmt("%.2f", r.max_cpu_ms) << " ms) | the rest: preempted |\n"
     << "| resident memory before the loop | " << fmt("%.0f", r.rss_before_loop_kib)
     << " KiB | |\n"
     << "| resident memory, first / last quarter mean | " << fmt("%.0f", r.rss_first_quarter_kib)
     << " / " << fmt("%.0f", r.rss_last_quarter_kib) << " KiB | |\n"
     << "| memory growth (last - first quarter) | "
     << fmt("%.0f", r.rss_last_quarter_kib - r.rss_first_quarter_kib) << " KiB | <= "
     << fmt("%.0f", o.max_rss_growth_kib) << " KiB |\n"
     << "| solver residual level mean \\|r\\|/\\|b\\|, first / last quarter | "
     << fmt("%.4g", r.residual_level_first) << " / " << fmt("%.4g", r.residual_level_last)
     << " | last <= " << fmt("%.2f", o.max_residual_level_growth) << " x first |\n"
     << "| recursion drift \\|r - (b - Mc)\\|/\\|b\\| every " << o.true_residual_every
     << " frames: max (first / last quarter mean) | " << fmt("%.3g", r.drift_max) << " ("
     << fmt("%.3g", r.drift_first) << " / " << fmt("%.3g", r.drift_last) << ") | <= "
     << fmt("%.3g", o.max_recursion_drift) << " |\n"
     << "| residual refresh interval | "
     << (o.refresh_interval ? std::to_string(o.refresh_interval) + " frames (" +
                                  std::to_string(r.refreshes) + " refreshes, largest drift removed " +
                                  fmt("%.3g", r.max_refresh_correction) + " \\|b\\|)"
                            : std::string("off"))
     << " | |\n"
     << "| breakdowns / dropped directions / resets | " << r.breakdowns << " / "
     << r.directions_dropped << " / " << r.recoveries << " | |\n"
     << "| max Gram coupling / projection growth | " << fmt("%.3g", r.max_gram_coupling) << " / "
     << fmt("%.3g", r.max_projection_growth) << " | 0.9 / 10 |\n"
     << "| faults injected / frames with a replaced WFS / skipped | " << r.faults_injected
     << " / " << r.frames_with_replaced_wfs << " / " << r.skipped_frames << " | |\n"
     << "| frames with non-finite commands or state | " << r.non_finite_frames << " | 0 |\n\n"
     << "Result: **" << (r.failures.empty() ? "passed" : "FAILED") << "**.\n";
  for (const std::string& f : r.failures) md << "- " << f << "\n";
  const std::size_t shown = std::min<std::size_t>(r.slow.size(), 20);
  if (shown) {
    md << "\nFrames above the bound (first " << shown << " of " << r.slow.size()
       << ", wall / CPU ms): ";
    for (std::size_t i = 0; i < shown; ++i)
      md << (i ? ", " : "") << r.slow[i].frame << " (" << fmt("%.2f", r.slow[i].ms) << " / "
         << fmt("%.2f", r.slow[i].cpu_ms) << ")";
    md << ".\n";
  }
  md << "\nFiles: `" << stem << ".csv` (every " << o.sample_every
     << " frames: memory, solver residual, frame time), `" << stem
     << "-true-residual.csv`, `" << stem << "-slow-frames.csv`, `" << stem << ".json`.\n";
  return md.str();
}
}  // namespace

std::vector<std::string> write_soak_report(const SoakResult& r, const std::string& dir,
                                           const std::string& stem) {
  check_output_directory(dir, "--out", true);
  const std::string base = dir + "/" + stem;
  std::ostringstream csv, residual, slow;
  csv << "frame,rss_kib,residual,rhs_norm,residual_level,frame_ms\n";
  for (const MemorySample& s : r.samples)
    csv << s.frame << "," << s.rss_kib << "," << s.residual << "," << s.rhs << ","
        << (s.rhs > 0 ? s.residual / s.rhs : 0) << "," << s.frame_ms << "\n";
  residual << "frame,recursive_residual,true_residual,difference,rhs_norm,drift\n";
  for (const ResidualSample& s : r.checks)
    residual << s.frame << "," << s.recursive << "," << s.true_norm << "," << s.difference << ","
             << s.rhs << "," << s.drift() << "\n";
  slow << "frame,ms,cpu_ms,bound_ms\n";
  for (const SlowFrame& s : r.slow)
    slow << s.frame << "," << s.ms << "," << s.cpu_ms << "," << r.slow_bound_ms << "\n";
  // All five files from this run or none of them (core/atomic_file.hpp).
  const std::vector<std::pair<std::string, std::string>> files = {
      {base + ".csv", csv.str()},
      {base + "-true-residual.csv", residual.str()},
      {base + "-slow-frames.csv", slow.str()},
      {base + ".json", summary_json(r).dump(2) + "\n"},
      {base + ".md", markdown(r, stem)}};
  OutputGroup group;
  std::vector<std::string> paths;
  for (const auto& [path, text] : files) {
    group.add(path, text);
    paths.push_back(path);
  }
  group.commit();
  return paths;
}

std::string soak_summary(const SoakResult& r) {
  std::ostringstream s;
  s << "frames " << r.options.frames << ": median " << fmt("%.3f", r.median_ms) << " ms, max "
    << fmt("%.2f", r.max_ms) << " ms, " << r.slow.size() << " slower than "
    << fmt("%.2f", r.slow_bound_ms) << " ms (" << r.slow_in_cpu_time << " in CPU time too)\n"
    << "memory: first quarter " << fmt("%.0f", r.rss_first_quarter_kib) << " KiB, last quarter "
    << fmt("%.0f", r.rss_last_quarter_kib) << " KiB (growth "
    << fmt("%.0f", r.rss_last_quarter_kib - r.rss_first_quarter_kib) << " KiB)\n"
    << "residual level |r|/|b|: " << fmt("%.4g", r.residual_level_first) << " -> "
    << fmt("%.4g", r.residual_level_last) << "; recursion drift max " << fmt("%.3g", r.drift_max)
    << "\n"
    << "solver: " << r.breakdowns << " breakdowns, " << r.directions_dropped
    << " dropped, " << r.recoveries << " resets, " << r.stagnant_steps << " of "
    << r.solver_steps << " PCG steps without |r| decrease; bad frames: " << r.faults_injected
    << " injected, " << r.frames_with_replaced_wfs << " replaced, " << r.non_finite_frames
    << " non-finite\n"
    << (r.failures.empty() ? "soak passed" : "soak FAILED") << "\n";
  for (const std::string& f : r.failures) s << "  " << f << "\n";
  return s.str();
}

}  // namespace fewha::soak
