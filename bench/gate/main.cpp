// perf_gate: the CI performance gate (docs/perf-gate.md).
//
// In one run it measures the speed-up of every variant over the scalar reference, kernel family
// by kernel family and for the operator M and a whole frame, from interleaved short samples; and
// deterministic figures of a fixed input stream (PCG iterations, residuals, memory footprint,
// FLOP counts). Every check is compared with results/baseline.json; the exit status is 1 when a
// check fails, 2 for a usage or set-up error.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstdio>
#include <fstream>
#include <memory>
#include <set>
#include <sstream>

#include "bench/gate/gate_benches.hpp"
#include "bench/gate/gate_checks.hpp"
#include "core/atomic_file.hpp"
#include "core/config.hpp"
#include "core/source_dir.hpp"
#include "core/finite_options.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/threads.hpp"
#include "roofline/kernel_costs.hpp"
#include "roofline/machine_info.hpp"
#include "variants/registry.hpp"

namespace {

using namespace fewha;
using namespace fewha::gate;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

struct Options {
  bool quick = false;
  std::string baseline = std::string(fewha::source_dir()) + "/results/baseline.json";
  std::string json_out, write_baseline;
  std::string only;
  int threads = 0;
  bool no_pin = false;
  int frames = 20;
  double fraction = 0.5;
  std::string valgrind = "valgrind";
  std::string count_driver = fewha::gate::default_count_driver();
  std::string instruction_config = "maory";
  std::string instruction_variants;  // empty: every available variant
};

// FEWHA_GATE_INJECT_INSTRUCTIONS=PERCENT: the self-check adds that share of each region's
// baseline count inside the region (0 when unset).
double injected_fraction() {
  const char* v = std::getenv("FEWHA_GATE_INJECT_INSTRUCTIONS");
  if (!v || !*v) return 0;
  char* end = nullptr;
  const double p = std::strtod(v, &end);
  if (*end != 0 || !(p > 0 && p <= 100))
    throw std::invalid_argument(std::string("FEWHA_GATE_INJECT_INSTRUCTIONS='") + v +
                                "': expected a percentage in (0, 100], e.g. 5");
  return p / 100;
}

// Rounds and sample lengths: the full run for baselines, --quick for CI.
struct Plan {
  TimingSettings kernels, apply_M, frame;
};

Plan make_plan(const Options& o, const Slowdown& slowdown) {
  Plan p;
  p.kernels.min_rounds = o.quick ? 21 : 41;
  p.kernels.max_rounds = o.quick ? 301 : 601;
  p.kernels.max_seconds = o.quick ? 6 : 15;
  p.kernels.clean_target = o.quick ? 15 : 31;
  p.kernels.sample_seconds = 1e-3;
  p.apply_M = p.kernels;
  p.apply_M.sample_seconds = 1e-3;
  p.frame = p.kernels;
  p.frame.sample_seconds = 0;  // one frame per sample
  for (TimingSettings* s : {&p.kernels, &p.apply_M, &p.frame}) s->slowdown = slowdown;
  return p;
}

std::set<std::string> parse_only(const std::string& text) {
  std::set<std::string> known;
  for (const std::string& f : timing_family_names()) known.insert(f);
  known.insert("deterministic");
  known.insert("instructions");
  std::set<std::string> out;
  std::stringstream items(text);
  std::string item;
  while (std::getline(items, item, ','))
    if (!item.empty()) {
      if (!known.count(item)) {
        std::string list;
        for (const std::string& k : known) list += (list.empty() ? "" : ", ") + k;
        throw CLI::ValidationError("--only", "unknown part '" + item + "' (known: " + list + ")");
      }
      out.insert(item);
    }
  if (out.empty()) out = known;
  return out;
}

void print_speedup(const SpeedupMeasurement& m) {
  std::printf("  %-7s scalar %7.3f ms  variant %7.3f ms  speed-up %6.2fx [%.2f, %.2f]  "
              "clean %d+%d of %d%s%s\n",
              m.variant.c_str(), 1e3 * m.scalar_seconds, 1e3 * m.variant_seconds, m.speedup.median,
              m.speedup.lower, m.speedup.upper, m.scalar_clean, m.variant_clean, m.rounds,
              m.judgeable ? "" : " (too few clean samples)",
              m.slowdown > 1 ? (" (slowed x" + std::to_string(m.slowdown) + ")").c_str() : "");
  std::fflush(stdout);
}

int run(const Options& o) {
  const auto t_start = Clock::now();
  const auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - t_start).count(); };
  const Slowdown slowdown = Slowdown::from_environment();
  const std::set<std::string> parts = parse_only(o.only);
  const Plan plan = make_plan(o, slowdown);
  // Outputs checked before the measurements, not after them.
  if (!o.json_out.empty()) {
    check_output_file(o.json_out, "--json");
    require_different_files(o.json_out, "--json", o.baseline, "--baseline");
  }
  if (!o.write_baseline.empty()) {
    check_output_file(o.write_baseline, "--write-baseline");
    require_different_files(o.write_baseline, "--write-baseline", o.baseline, "--baseline");
  }
  const double inject_fraction = injected_fraction();
  const bool counts_only = parts == std::set<std::string>{"instructions"};
  if (!o.write_baseline.empty() &&
      (slowdown.active() || inject_fraction > 0 || (!o.only.empty() && !counts_only)))
    throw std::invalid_argument(
        "--write-baseline needs a complete run (or --only instructions, which refreshes only the "
        "instruction counts) without FEWHA_GATE_SLOWDOWN or FEWHA_GATE_INJECT_INSTRUCTIONS");

  json baseline = json::object();
  if (std::ifstream in(o.baseline); in) {
    try {
      in >> baseline;
    } catch (const std::exception& e) {
      throw std::invalid_argument("baseline " + o.baseline + " is not valid JSON: " + e.what());
    }
  } else if (o.write_baseline.empty()) {
    throw std::invalid_argument("no baseline at " + o.baseline +
                                " (write one with --write-baseline FILE, docs/perf-gate.md)");
  }

  const json machine = machine_description();
  const int threads = o.threads > 0 ? o.threads : machine_topology().allowed_cores;
  set_pinning(!o.no_pin);
  set_threads(threads);
  std::printf("perf_gate%s: %s, %d cores, %d threads for the threaded variants; commit %s\n",
              o.quick ? " --quick" : "", machine["cpu_model"].get<std::string>().c_str(),
              machine_topology().physical_cores, threads, build_commit().c_str());
  if (baseline.contains("machine")) {
    const json& bm = baseline["machine"];
    std::printf("baseline: %s, %s, commit %s, %s\n", bm.value("cpu_model", "?").c_str(),
                bm.value("compiler", "?").c_str(), bm.value("commit", "?").c_str(),
                bm.value("date_utc", bm.value("date", "?")).c_str());
    if (bm.value("cpu_model", "") != machine["cpu_model"] ||
        bm.value("physical_cores", 0) != machine_topology().physical_cores)
      std::printf("NOTE: the baseline comes from another machine; its speed-up thresholds may "
                  "not apply here (refresh it: docs/perf-gate.md)\n");
  }
  if (inject_fraction > 0)
    std::printf("FEWHA_GATE_INJECT_INSTRUCTIONS active: %.1f%% of each region's baseline count "
                "added inside the region\n", 100 * inject_fraction);
  if (slowdown.active())
    std::printf("FEWHA_GATE_SLOWDOWN active: %s (non-scalar work repeated in the timed region)\n",
                slowdown.describe().c_str());

  Measurements m;
  // The shipped maory: the built-in geometry with the tuned parameters (configs/maory.toml).
  const System maory = build_system(load_config("maory"));
  const bool want_frame = parts.count("frame") > 0;
  const bool want_M = parts.count("apply_M") > 0;

  // Deterministic figures (scalar, fixed stream); the MAORY run also records the input that the
  // frame timing replays.
  std::shared_ptr<std::vector<std::vector<float>>> recorded;
  if (parts.count("deterministic") || want_frame) {
    StreamFigures f = run_fixed_stream(maory, o.frames, want_frame);
    recorded = std::make_shared<std::vector<std::vector<float>>>(std::move(f.recorded_slopes));
    f.recorded_slopes.clear();
    std::printf("[%5.1f s] fixed stream maory: %d frames in %.1f s\n", elapsed(), f.frames, f.seconds);
    if (parts.count("deterministic")) {
      m.streams.push_back(std::move(f));
      const System half = build_system(load_config("elt-half"));
      m.streams.push_back(run_fixed_stream(half, o.frames, false));
      std::printf("[%5.1f s] fixed stream elt-half: %d frames in %.1f s\n", elapsed(), o.frames,
                  m.streams.back().seconds);
      const int iters = maory.config.loop.iterations;
      const KernelCost M = apply_M_cost(maory), frame = frame_cost(maory, iters, iters, true);
      m.costs.push_back({maory.config.name, M.flops, M.bytes, frame.flops, frame.bytes});
    }
  }

  // Instruction counts under callgrind (a child process; deterministic, no timing).
  if (parts.count("instructions")) {
    InstructionSettings is;
    is.valgrind = o.valgrind;
    is.driver = o.count_driver;
    is.config = o.instruction_config;
    is.variants = o.instruction_variants;
    if (inject_fraction > 0) {
      is.inject = injections_from_baseline(baseline, is.config, inject_fraction);
      if (is.inject.empty())
        throw std::invalid_argument("FEWHA_GATE_INJECT_INSTRUCTIONS: the baseline has no "
                                    "instruction counts for " + is.config + " to inject into");
    }
    std::printf("[%5.1f s] instruction counts (callgrind, %s, one thread per variant)...\n",
                elapsed(), is.config.c_str());
    std::fflush(stdout);
    InstructionRun run = run_instruction_counts(is);
    for (const InstructionCount& n : run.counts)
      std::printf("  %-22s %14.0f instructions\n", n.region.c_str(), n.instructions);
    for (const std::string& note : run.notes) std::printf("  (%s)\n", note.c_str());
    std::printf("[%5.1f s] instruction counts done in %.1f s\n", elapsed(), run.seconds);
    m.instructions.push_back(std::move(run));
  }

  // The variants this CPU runs, scalar first.
  std::vector<GateVariant> variants;
  for (const VariantInfo& v : fewha::variants()) {
    if (v.available)
      variants.push_back({v.name, v.kernels,
                          v.kernels->strategy != ParallelStrategy::serial ? threads : 1});
    else
      std::printf("variant %s skipped: this CPU lacks %s\n", v.name.c_str(), v.missing_feature.c_str());
  }

  std::vector<KernelBench> benches;
  std::set<std::string> slowable = {"apply_M", "frame"};
  for (KernelBench& b : kernel_benches(maory, variants)) {
    slowable.insert(b.family);
    slowable.insert(b.kernel);
    if (parts.count(b.family)) benches.push_back(std::move(b));
  }
  for (const std::string& name : slowdown.names())
    if (!slowable.count(name)) {
      std::string list;
      for (const std::string& k : slowable) list += (list.empty() ? "" : ", ") + k;
      throw std::invalid_argument("FEWHA_GATE_SLOWDOWN names '" + name +
                                  "', which the gate does not time (known: " + list + ")");
    }
  std::vector<std::unique_ptr<Reconstructor>> recs;
  if (want_M || want_frame) {
    ReconstructorOptions opt = ReconstructorOptions::from_config(maory.config);
    opt.loop = LoopMode::closed;
    std::vector<Reconstructor*> ptrs;
    for (const GateVariant& v : variants) {
      recs.push_back(std::make_unique<Reconstructor>(maory, *v.kernels, opt));
      ptrs.push_back(recs.back().get());
    }
    std::printf("[%5.1f s] %zu reconstructors set up\n", elapsed(), recs.size());
    if (want_M) benches.push_back(apply_M_bench(ptrs, variants));
    if (want_frame) benches.push_back(frame_bench(ptrs, variants, recorded));
  }

  const auto settings_of = [&](const KernelBench& b) -> const TimingSettings& {
    return b.family == "frame" ? plan.frame : b.family == "apply_M" ? plan.apply_M : plan.kernels;
  };
  for (const KernelBench& b : benches) {
    const TimingSettings& s = settings_of(b);
    std::printf("[%5.1f s] %s: %s\n", elapsed(), b.kernel.c_str(), b.description.c_str());
    for (const std::string& note : b.notes) std::printf("  (%s)\n", note.c_str());
    if (b.variants.size() < 2) continue;
    for (const SpeedupMeasurement& r : measure_speedups(b, s)) {
      print_speedup(r);
      m.speedups.push_back(r);
    }
  }
  // A speed-up below its threshold is measured once more before it counts: a real regression
  // fails twice, a burst of load on the shared machine rarely does.
  for (const KernelBench& b : benches) {
    bool again = false;
    for (const SpeedupMeasurement& r : m.speedups)
      again |= r.kernel == b.kernel && speedup_fails(r, baseline);
    if (!again) continue;
    std::printf("[%5.1f s] %s: below the threshold, measuring again\n", elapsed(), b.kernel.c_str());
    for (const SpeedupMeasurement& r : measure_speedups(b, settings_of(b))) {
      print_speedup(r);
      m.remeasured.push_back(r);
    }
  }

  const std::vector<Check> checks = evaluate(m, baseline);
  std::printf("\n");
  print_table(checks);
  int failed = 0, warned = 0, fresh = 0;
  for (const Check& c : checks) {
    failed += c.status == Status::fail;
    warned += c.status == Status::warn;
    fresh += c.status == Status::no_baseline;
  }
  if (warned) {
    std::printf("\nWarnings (not failures):\n");
    for (const Check& c : checks)
      if (c.status == Status::warn) std::printf("  WARN %s\n", c.failure.c_str());
  }
  if (failed) {
    std::printf("\nFailed checks:\n");
    for (const Check& c : checks)
      if (c.status == Status::fail) std::printf("  FAIL %s\n", c.failure.c_str());
  }
  if (fresh) std::printf("\n%d checks have no baseline value (NEW): refresh results/baseline.json\n", fresh);

  const json run_info = {{"mode", o.quick ? "quick" : "full"},
                         {"threads", threads},
                         {"stream_frames", o.frames},
                         {"min_rounds", plan.kernels.min_rounds},
                         {"max_rounds", plan.kernels.max_rounds},
                         {"clean_target", plan.kernels.clean_target},
                         {"seconds", elapsed()}};
  if (!o.json_out.empty()) {
    json j = measurements_json(m);
    j["machine"] = machine_description();  // again, for the load average at the end
    j["run"] = run_info;
    j["slowdown"] = slowdown.describe();
    j["checks"] = json::array();
    for (const Check& c : checks)
      j["checks"].push_back({{"check", c.name},
                             {"measured", c.measured},
                             {"threshold", c.threshold},
                             {"margin", c.margin},
                             {"result", status_text(c.status)},
                             {"failure", c.failure}});
    write_file_atomically(o.json_out, j.dump(2) + "\n");
    std::printf("measurements written to %s\n", o.json_out.c_str());
  }
  if (!o.write_baseline.empty() && counts_only) {
    write_file_atomically(o.write_baseline,
                          merge_instruction_counts(baseline, m, rules_of_baseline(baseline)).dump(2) + "\n");
    std::printf("baseline written to %s: %s with its instruction counts replaced by this run's; "
                "inspect and commit it\n", o.write_baseline.c_str(), o.baseline.c_str());
  } else if (!o.write_baseline.empty()) {
    Rules rules;
    rules.speedup_fraction = o.fraction;
    write_file_atomically(o.write_baseline, make_baseline(m, rules, run_info).dump(2) + "\n");
    std::printf("baseline written to %s (min speed-up = %.2f x measured); inspect and commit it\n",
                o.write_baseline.c_str(), o.fraction);
  }
  std::printf("\nperf_gate: %zu checks, %d failed, %d warnings, %.1f s\n", checks.size(), failed,
              warned, elapsed());
  return failed ? 1 : 0;
}

}  // namespace

int main(int argc, char** argv) {
  fewha::begin_run_record("perf_gate", argc, argv);
  CLI::App app{
      "perf_gate: the CI performance gate. Measures, in one run, the speed-up of every variant\n"
      "over the scalar reference (interleaved rounds of short samples; medians of the samples\n"
      "that no other process interrupted, with order-statistics confidence intervals) for the\n"
      "DWT, P, P^T, Gamma, Gamma^T, the noise weight, the operator M\n"
      "and a whole closed-loop frame on MAORY, and deterministic figures of a fixed input\n"
      "stream (PCG iterations and residuals on maory and elt-half, memory footprint, FLOP\n"
      "counts), and callgrind instruction counts of one frame and one apply_M per variant\n"
      "(perf_gate_count under valgrind; FAIL above +3 %), and compares each with the\n"
      "baseline. Exit status 1 when a check fails.\n"
      "FEWHA_GATE_INJECT_INSTRUCTIONS=PERCENT adds that share of the baseline counts inside\n"
      "the counted regions, to prove that the instruction checks fail.\n"
      "FEWHA_GATE_SLOWDOWN=FAMILY:FACTOR[,...] (e.g. dwt:4) slows the non-scalar variants of a\n"
      "family on purpose, to prove that the gate fails. See docs/perf-gate.md."};
  Options o;
  app.add_flag("--quick", o.quick, "fewer rounds (the CI call)");
  app.add_option("--baseline", o.baseline, "baseline to compare with")->capture_default_str();
  app.add_option("--json", o.json_out, "write the measurements and checks to this JSON file");
  app.add_option("--write-baseline", o.write_baseline,
                 "write a new baseline from this run (a complete run, no slowdown; with --only "
                 "instructions: a copy of --baseline with only the instruction counts replaced)");
  app.add_option("--fraction", o.fraction,
                 "with --write-baseline: min speed-up = fraction x measured speed-up")
      ->capture_default_str()
      ->check(CLI::Range(0.05, 1.0));
  app.add_option("--only", o.only,
                 "comma-separated parts: dwt, bilinear, shack_hartmann, noise_weight, apply_M, "
                 "frame, deterministic, instructions (default: all)");
  app.add_option("--threads", o.threads,
                 "threads of openmp and hybrid, pinned to the cores this process may use "
                 "(default: those cores)")
      ->check(CLI::Range(1, 256));
  app.add_flag("--no-pin", o.no_pin,
               "do not pin the threads (left to the OpenMP runtime anyway when OMP_PLACES or "
               "OMP_PROC_BIND is set)");
  app.add_option("--valgrind", o.valgrind, "valgrind program for the instruction counts")
      ->capture_default_str();
  app.add_option("--count-driver", o.count_driver,
                 "perf_gate_count program that valgrind runs (default: next to perf_gate)");
  app.add_option("--instruction-config", o.instruction_config,
                 "configuration of the counted frame and apply_M")
      ->capture_default_str();
  app.add_option("--instruction-variants", o.instruction_variants,
                 "comma-separated variants to count (default: every variant valgrind's CPU runs)");
  app.add_option("--frames", o.frames, "frames of the fixed input stream")
      ->capture_default_str()
      ->check(CLI::Range(2, 1000));
  fewha::refuse_non_finite_options(app);
  CLI11_PARSE(app, argc, argv);
  fewha::install_interrupt_cleanup("perf_gate");
  try {
    return run(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "perf_gate: error: %s\n", e.what());
    return 2;
  }
}
