#include "bench/fewha/bench_report.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "bench/fewha/ranges.hpp"
#include "bench/fewha/tables.hpp"
#include "core/threads.hpp"
#include "roofline/machine_info.hpp"

namespace fewha::bench {

std::size_t memory_total_bytes(const MemoryReport& m) {
  std::size_t total = 0;
  for (const auto& [name, bytes] : m) total += bytes;
  return total;
}

namespace {

constexpr double kMB = 1024.0 * 1024.0;

// A configuration name as a file-name part: letters, digits, '.', '_' and '-' only.
std::string file_safe(const std::string& name) {
  std::string s;
  for (char c : name)
    s += (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-') ? c
                                                                                          : '_';
  return s.empty() ? "config" : s;
}

// The CSV columns, in order: the run, then its statistics (times in ms).
const char* const kCsvHeader =
    "config,variant,threads,iterations,oversubscribed,physical_cores,frames,warmup,"
    "median_ms,p99_ms,max_ms,min_ms,mean_ms,stddev_ms,frames_per_second,"
    "mean_relative_residual,max_relative_residual,mean_pcg_iterations,breakdowns,"
    "directions_dropped,memory_bytes,in_iterations_table,in_threads_table,run_wall_s,"
    "partition_balance";

bool in_iterations_table(const SweepPlan& p, const RunResult& r) {
  return r.threads == p.iterations_table_threads &&
         std::find(p.iterations.begin(), p.iterations.end(), r.iterations) != p.iterations.end();
}

bool in_threads_table(const SweepPlan& p, const RunResult& r) {
  const auto& k = p.threads_table_iterations;
  return std::find(k.begin(), k.end(), r.iterations) != k.end();
}

std::string g(double v) { return format_general(v, 9); }

}  // namespace

std::string output_path(const BenchReport& r, const std::string& suffix) {
  return (std::filesystem::path(r.options.out_dir) /
          ("bench_fewha_" + file_safe(r.config.name) + suffix))
      .string();
}

std::string csv_text(const BenchReport& r) {
  std::string s = std::string(kCsvHeader) + "\n";
  for (const RunResult& x : r.runs) {
    s += file_safe(r.config.name) + "," + x.variant + "," + std::to_string(x.threads) + "," +
         std::to_string(x.iterations) + "," + (x.oversubscribed ? "1" : "0") + "," +
         std::to_string(r.plan.physical_cores) + "," + std::to_string(x.frames) + "," +
         std::to_string(x.warmup) + "," + g(1e3 * x.time.median) + "," + g(1e3 * x.time.p99) +
         "," + g(1e3 * x.time.max) + "," + g(1e3 * x.time.min) + "," + g(1e3 * x.time.mean) + "," +
         g(1e3 * x.time.stddev) + "," + g(x.frames_per_second) + "," +
         g(x.mean_relative_residual) + "," + g(x.max_relative_residual) + "," +
         g(x.mean_pcg_iterations) + "," + std::to_string(x.breakdowns) + "," +
         std::to_string(x.directions_dropped) + "," + std::to_string(x.memory_bytes) + "," +
         (in_iterations_table(r.plan, x) ? "1" : "0") + "," +
         (in_threads_table(r.plan, x) ? "1" : "0") + "," + g(x.wall_seconds) + "," +
         g(x.partition_balance) + "\n";
  }
  return s;
}

std::string json_text(const BenchReport& r) {
  using nlohmann::json;
  json bindings = json::object();
  for (const auto& [threads, lines] : r.bindings) bindings[std::to_string(threads)] = lines;
  json memory = json::array();
  for (const auto& [name, bytes] : r.memory) memory.push_back({{"component", name}, {"bytes", bytes}});
  const std::size_t total = memory_total_bytes(r.memory);
  json unavailable = json::array();
  for (const auto& [name, feature] : r.options.unavailable)
    unavailable.push_back({{"variant", name}, {"missing_cpu_feature", feature}});

  json runs = json::array();
  for (const RunResult& x : r.runs) {
    runs.push_back({{"variant", x.variant},
                    {"threads", x.threads},
                    {"iterations", x.iterations},
                    {"oversubscribed", x.oversubscribed},
                    {"frames", x.frames},
                    {"warmup", x.warmup},
                    {"time_per_frame_ms",
                     {{"median", 1e3 * x.time.median},
                      {"p99", 1e3 * x.time.p99},
                      {"max", 1e3 * x.time.max},
                      {"min", 1e3 * x.time.min},
                      {"mean", 1e3 * x.time.mean},
                      {"stddev", 1e3 * x.time.stddev}}},
                    {"frames_per_second", x.frames_per_second},
                    {"mean_relative_residual", x.mean_relative_residual},
                    {"max_relative_residual", x.max_relative_residual},
                    {"mean_pcg_iterations", x.mean_pcg_iterations},
                    {"breakdowns", x.breakdowns},
                    {"directions_dropped", x.directions_dropped},
                    {"memory_bytes", x.memory_bytes},
                    {"in_iterations_table", in_iterations_table(r.plan, x)},
                    {"in_threads_table", in_threads_table(r.plan, x)},
                    {"run_wall_seconds", x.wall_seconds},
                    {"partition_balance", x.partition_balance},
                    {"frame_times_ms", [&] {
                       std::vector<double> ms;
                       for (double t : x.frame_seconds) ms.push_back(1e3 * t);
                       return ms;
                     }()}});
  }
  json balance = json::array();
  for (const BalanceRow& b : r.balance) {
    json phases = json::array();
    for (const PhaseLoad& p : b.balance.phases)
      phases.push_back({{"phase", p.name},
                        {"calls_per_frame", p.calls},
                        {"largest_thread_flops", p.largest},
                        {"mean_thread_flops", p.mean},
                        {"balance", p.balance()}});
    balance.push_back({{"variant", b.variant},
                       {"threads", b.threads},
                       {"iterations", b.iterations},
                       {"frame_balance", b.balance.frame()},
                       {"least_balanced_large_phase", b.worst_phase},
                       {"least_balanced_large_phase_balance", b.worst_phase_balance},
                       {"phases", phases}});
  }

  json j = {
      {"tool", "bench_fewha"},
      {"machine", machine_json()},  // the run record (roofline/machine_info.hpp)
      {"config", r.config.name},
      {"config_toml", dump_toml(r.config)},
      {"problem",
       {{"unknowns", r.n_coeffs}, {"slopes", r.n_slopes}, {"actuators", r.n_actuators},
        {"delay_frames", r.config.loop.delay_frames}, {"loop_gain", r.config.loop.gain}}},
      {"sweep",
       {{"variants", r.plan.variants},
        {"unavailable_variants", unavailable},
        {"threads", r.plan.threads},
        {"iterations", r.plan.iterations},
        {"frames", r.options.given.frames},
        {"warmup", r.options.given.warmup},
        {"seed", r.options.given.seed},
        {"iterations_table_threads", r.plan.iterations_table_threads},
        {"iterations_table_threads_reason", r.plan.iterations_table_threads_reason},
        {"threads_table_iterations", r.plan.threads_table_iterations},
        {"timed", "Reconstructor::reconstruct_frame only; slopes generated outside"},
        {"p99", "nearest rank"},
        {"frames_per_second", "1 / mean time per frame"}}},
      {"setup_seconds",
       {{"system", r.system_setup_seconds},
        {"preconditioner", r.preconditioner_setup_seconds},
        {"input_stream", r.stream_seconds}}},
      {"input_stream_bytes", r.stream_bytes},
      {"memory",
       {{"components", memory},
        {"total_bytes", total},
        {"total_mb", total / kMB},
        {"paper_maory_mb", kPaperMaoryMemoryMB}}},
      {"thread_bindings", bindings},
      {"runs", runs},
      {"partition_balance",
       {{"definition",
         "per phase: FLOPs of the most loaded thread / mean FLOPs per thread (FLOP model of "
         "roofline/kernel_costs.hpp over the static partition); frame: sum over phases of calls x "
         "largest / sum of calls x mean"},
        {"rows", balance}}},
      {"wall_seconds", r.wall_seconds}};
  return j.dump(2) + "\n";
}

std::string memory_text(const BenchReport& r) {
  Table t;
  t.title = "Memory of the reconstructor (" + r.config.name + ", Reconstructor::memory_report)";
  t.header = {"component", "bytes", "MB"};
  t.right_aligned = {false, true, true};
  for (const auto& [name, bytes] : r.memory)
    t.rows.push_back({name, std::to_string(bytes), format_fixed(bytes / kMB, 2)});
  const std::size_t total = memory_total_bytes(r.memory);
  t.rows.push_back({"total", std::to_string(total), format_fixed(total / kMB, 2)});
  return format_text_table(t) + "(the paper reports 16 MB for FEWHA on MAORY)\n";
}

std::string markdown_text(const BenchReport& r) {
  std::string s = "# bench_fewha: " + r.config.name + " on " + short_host_name() + "\n\n";
  s += "- " + machine_markdown() + "\n";
  s += "- " + std::to_string(r.options.given.frames) + " timed frames per run after " +
       std::to_string(r.options.given.warmup) +
       " warm-up frames, closed loop (delay " + std::to_string(r.config.loop.delay_frames) +
       " frames); only reconstruct_frame is timed\n";
  s += "- times in ms per frame: median, p99 (nearest rank), max; fps = 1 / mean; |r|/|b| = "
       "mean final relative PCG residual\n";
  const std::size_t total = memory_total_bytes(r.memory);
  s += "- reconstructor memory " + format_fixed(total / kMB, 2) +
       " MB (the paper: 16 MB on MAORY); preconditioner set-up " +
       format_fixed(r.preconditioner_setup_seconds, 3) + " s\n\n";
  s += format_markdown_table(iterations_table(r.plan, r.runs)) + "\n";
  s += format_markdown_table(threads_table(r.plan, r.runs));
  if (!r.balance.empty())
    s += "\n" + format_markdown_table(balance_table(r.balance, r.plan.physical_cores));
  return s;
}

std::string cpu_model_text() {
  const std::string model = range_detail::trim(machine_topology().cpu_model);
  return model.empty() ? "unknown CPU" : model;
}

}  // namespace fewha::bench
