// perf_gate_count: the program that perf_gate runs under callgrind to count the instructions of
// one closed-loop frame and one apply_M per variant (docs/perf-gate.md, "Instruction counts").
//
// Every variant runs on one thread. Set-up and warm-up frames run with callgrind's
// instrumentation off; each measured region is bracketed by callgrind client requests and
// dumped under its own name ("frame/avx2", "apply_M/avx2"), so one callgrind run yields every
// count. Outside valgrind the client requests do nothing and the program just runs the frames.
#include <valgrind/callgrind.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/finite_options.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/threads.hpp"
#include "sim/model_stream.hpp"
#include "variants/registry.hpp"

namespace {

using namespace fewha;

struct Options {
  std::string config = "maory";
  std::string variants;              // comma-separated; default every available variant
  int warmup = 3;                    // frames before the measured one (stored directions)
  std::vector<std::string> inject;   // REGION=INSTRUCTIONS, the gate's self-check
  bool list = false;
};

// About `count` extra instructions (2 per loop trip: dec and jnz) inside the collected region.
void burn_instructions(long count) {
  long trips = count / 2;
  if (trips <= 0) return;
  asm volatile("1:\n\tdec %0\n\tjnz 1b" : "+r"(trips) : : "cc");
}

std::map<std::string, long> parse_injections(const std::vector<std::string>& items) {
  std::map<std::string, long> out;
  for (const std::string& item : items) {
    const auto eq = item.find('=');
    long n = -1;
    if (eq != std::string::npos) {
      try {
        std::size_t used = 0;
        n = std::stol(item.substr(eq + 1), &used);
        if (used != item.size() - eq - 1) n = -1;
      } catch (const std::exception&) {
        n = -1;
      }
    }
    if (eq == std::string::npos || eq == 0 || n < 0)
      throw std::invalid_argument("--inject '" + item + "': expected REGION=COUNT, e.g. frame/avx2=1000000");
    out[item.substr(0, eq)] = n;
  }
  return out;
}

// Runs f with callgrind collecting, then dumps the counts under `region`.
template <class F>
void measured(const std::string& region, long inject, F&& f) {
  CALLGRIND_START_INSTRUMENTATION;
  CALLGRIND_ZERO_STATS;
  CALLGRIND_TOGGLE_COLLECT;
  f();
  burn_instructions(inject);
  CALLGRIND_TOGGLE_COLLECT;
  CALLGRIND_DUMP_STATS_AT(region.c_str());
  CALLGRIND_STOP_INSTRUMENTATION;
  std::printf("measured %s\n", region.c_str());
  std::fflush(stdout);
}

int run(const Options& o) {
  const std::map<std::string, long> inject = parse_injections(o.inject);
  std::set<std::string> wanted;
  {
    std::stringstream items(o.variants);
    std::string item;
    while (std::getline(items, item, ','))
      if (!item.empty()) wanted.insert(item);
  }
  std::vector<VariantInfo> chosen;
  std::set<std::string> unknown = wanted;
  for (const VariantInfo& v : fewha::variants()) {
    if (!wanted.empty() && !wanted.count(v.name)) continue;
    unknown.erase(v.name);
    if (!v.available) {
      std::printf("unavailable %s (%s)\n", v.name.c_str(), v.missing_feature.c_str());
      continue;
    }
    chosen.push_back(v);
  }
  if (!unknown.empty())
    throw std::invalid_argument("--variants: unknown variant '" + *unknown.begin() + "'");
  if (o.list) {
    for (const VariantInfo& v : chosen) std::printf("available %s\n", v.name.c_str());
    return 0;
  }
  set_threads(1);  // openmp and hybrid at one thread: counts independent of scheduling
  const System sys = build_system(load_config(o.config));
  ReconstructorOptions opt = ReconstructorOptions::from_config(sys.config);
  opt.loop = LoopMode::closed;
  const auto injected = [&](const std::string& region) {
    const auto it = inject.find(region);
    return it == inject.end() ? 0L : it->second;
  };
  // Set up once (the costly part under valgrind), copied into each variant's reconstructor.
  const JacobiPreconditioner jacobi = make_reconstructor_preconditioner(sys);
  for (const VariantInfo& v : chosen) {
    Reconstructor rec(sys, *v.kernels, opt, jacobi);
    ModelStreamOptions so;
    so.seed = 1;
    so.noise = true;
    ModelSlopeStream stream(sys, so);
    CommandDelayLine mirror(sys.n_actuators, opt.delay_frames);
    std::vector<float> slopes(sys.n_slopes), commands(sys.n_actuators);
    for (int i = 0; i <= o.warmup; ++i) {
      stream.closed_loop_slopes(i, mirror.applied().data(), slopes.data());
      if (i == o.warmup) {
        measured("frame/" + v.name, injected("frame/" + v.name),
                 [&] { rec.reconstruct_frame(slopes.data(), commands.data()); });
      } else {
        rec.reconstruct_frame(slopes.data(), commands.data());
      }
      mirror.push(commands.data());
    }
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(-1.f, 1.f);
    std::vector<float> c(sys.n_coeffs), out(sys.n_coeffs);
    for (float& x : c) x = u(rng);
    rec.tomography().apply_M(c.data(), out.data());  // warm: partitions and buffers exist
    measured("apply_M/" + v.name, injected("apply_M/" + v.name),
             [&] { rec.tomography().apply_M(c.data(), out.data()); });
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "perf_gate_count: one closed-loop frame and one apply_M per variant, each in its own\n"
      "callgrind region (client requests; dumped as frame/<variant> and apply_M/<variant>), for\n"
      "perf_gate's instruction-count checks. Run it under\n"
      "  valgrind --tool=callgrind --instr-atstart=no --collect-atstart=no perf_gate_count\n"
      "(perf_gate does; docs/perf-gate.md). All variants on one thread."};
  Options o;
  app.add_option("--config", o.config, "configuration")->capture_default_str();
  app.add_option("--variants", o.variants,
                 "comma-separated variants (default: every variant this CPU, or valgrind's "
                 "emulated CPU, runs)");
  app.add_option("--warmup", o.warmup, "uncounted frames before the counted one")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000));
  app.add_option("--inject", o.inject,
                 "REGION=COUNT: add about COUNT instructions inside that region (the gate's "
                 "self-check); repeatable");
  app.add_flag("--list", o.list, "print the variants that would be measured, then exit");
  fewha::refuse_non_finite_options(app);
  CLI11_PARSE(app, argc, argv);
  try {
    return run(o);
  } catch (const fewha::ConfigError& e) {
    std::fprintf(stderr, "perf_gate_count: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "perf_gate_count: error: %s\n", e.what());
    return 2;
  }
}
