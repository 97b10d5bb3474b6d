// The C++ side of python/bench_step.py: times Reconstructor::reconstruct_frame over a fixed
// sequence of frames, with the same slopes (seeded) and options as the Python loop, and prints
// the per-frame minimum and median in microseconds as one JSON line. The Python module's
// per-frame overhead is the difference of the two programs' figures (docs/python.md).
#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>
#include <vector>

#include "core/config.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/threads.hpp"
#include "variants/registry.hpp"

int main(int argc, char** argv) {
  CLI::App app{"Per-frame time of the C++ reconstructor (the reference of python/bench_step.py)"};
  std::string config = "maory", variant = "scalar";
  int frames = 200, threads = 1, warmup = 20;
  unsigned seed = 1;
  app.add_option("--config", config, "Shipped configuration name or TOML file")
      ->capture_default_str();
  app.add_option("--variant", variant, "Kernel variant")->capture_default_str();
  app.add_option("--frames", frames, "Timed frames")->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  app.add_option("--warmup", warmup, "Untimed frames first")->check(CLI::Range(0, 1000000))
      ->capture_default_str();
  app.add_option("--threads", threads, "OpenMP threads")->check(CLI::Range(1, 1024))
      ->capture_default_str();
  app.add_option("--seed", seed, "Seed of the slopes (the same as bench_step.py's)")
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  try {
    const fewha::Config cfg = fewha::load_config(config);
    const fewha::System sys = fewha::build_system(cfg);
    fewha::set_pinning(false);
    fewha::set_threads(threads);
    fewha::Reconstructor rec(sys, fewha::select_variant(variant),
                             fewha::ReconstructorOptions::from_config(cfg));
    std::mt19937 rng(seed);
    std::normal_distribution<float> noise(0.0f, 0.1f);
    std::vector<float> slopes(sys.n_slopes), commands(sys.n_actuators);
    for (float& s : slopes) s = noise(rng);
    std::vector<double> us;
    for (int f = 0; f < warmup + frames; ++f) {
      const auto t0 = std::chrono::steady_clock::now();
      rec.reconstruct_frame(slopes.data(), commands.data());
      const double t = std::chrono::duration<double, std::micro>(
                           std::chrono::steady_clock::now() - t0).count();
      if (f >= warmup) us.push_back(t);
    }
    std::sort(us.begin(), us.end());
    std::printf("{\"config\": \"%s\", \"frames\": %d, \"min_us\": %.3f, \"median_us\": %.3f}\n",
                cfg.name.c_str(), frames, us.front(), us[us.size() / 2]);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_step_cpp: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
