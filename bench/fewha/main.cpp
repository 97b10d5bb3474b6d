// bench_fewha: the main job. Runs the per-frame driver (Algorithm 1, closed loop) on a stream of
// slopes from frozen-flow von Karman layers measured through the model with noise, and reports
// the time per frame and the solver residuals.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "sim/model_stream.hpp"

namespace {

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t i = std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1) + 0.5));
  return v[i];
}

int run(const std::string& config_name, int frames, int warmup, int iterations) {
  using clock = std::chrono::steady_clock;
  const fewha::Config cfg = fewha::load_config(config_name);
  std::printf("config %s: building the system...\n", cfg.name.c_str());
  const fewha::System sys = fewha::build_system(cfg);
  fewha::ReconstructorOptions opt = fewha::ReconstructorOptions::from_config(cfg);
  if (iterations > 0) opt.iterations = iterations;
  opt.loop = fewha::LoopMode::closed;
  const auto t0 = clock::now();
  fewha::Reconstructor rec(sys, fewha::reference_kernels<float>(), opt);
  const double setup = std::chrono::duration<double>(clock::now() - t0).count();
  std::printf("%zu unknowns, %zu slopes, %zu actuators; set-up %.2f s (preconditioner %.2f s)\n",
              sys.n_coeffs, sys.n_slopes, sys.n_actuators, setup,
              rec.preconditioner().setup_seconds());

  fewha::ModelSlopeStream stream(sys, fewha::ModelStreamOptions{});
  fewha::CommandDelayLine mirror(sys.n_actuators, cfg.loop.delay_frames);
  std::vector<float> slopes(sys.n_slopes), commands(sys.n_actuators);
  std::vector<double> times;
  double residual_sum = 0, rhs_sum = 0;
  const int total = warmup + frames;
  for (int i = 0; i < total; ++i) {
    stream.closed_loop_slopes(i, mirror.applied().data(), slopes.data());
    const auto start = clock::now();
    const fewha::FrameReport r = rec.reconstruct_frame(slopes.data(), commands.data());
    const double dt = std::chrono::duration<double>(clock::now() - start).count();
    mirror.push(commands.data());
    if (i >= warmup) {
      times.push_back(dt);
      residual_sum += r.pcg.final_residual;
      rhs_sum += r.rhs_norm;
    }
    if ((i + 1) % 50 == 0 || i + 1 == total)
      std::fprintf(stderr, "\rframe %d / %d", i + 1, total);
  }
  std::fprintf(stderr, "\n");
  std::printf("%d frames (after %d warm-up), %d PCG iterations, variant scalar, 1 thread\n",
              frames, warmup, opt.iterations);
  std::printf("time per frame: median %.3f ms, p99 %.3f ms, max %.3f ms\n",
              1e3 * percentile(times, 0.5), 1e3 * percentile(times, 0.99),
              1e3 * percentile(times, 1.0));
  std::printf("mean final residual |r| %.4g, relative to mean |b| %.4g\n",
              residual_sum / frames, residual_sum / std::max(rhs_sum, 1e-300));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"bench_fewha: time the FEWHA per-frame reconstruction (Algorithm 1, closed loop)"};
  std::string config = "maory";
  int frames = 300, warmup = 20, iterations = 0;
  app.add_option("--config", config, "Shipped configuration name or TOML file")
      ->capture_default_str();
  app.add_option("--frames", frames, "Timed frames")->check(CLI::Range(1, 100000000))
      ->capture_default_str();
  app.add_option("--warmup", warmup, "Untimed frames first")->check(CLI::Range(0, 1000000))
      ->capture_default_str();
  app.add_option("--iters", iterations, "PCG iterations per frame (default: the configuration's)")
      ->check(CLI::Range(1, 50));
  CLI11_PARSE(app, argc, argv);
  try {
    return run(config, frames, warmup, iterations);
  } catch (const fewha::ConfigError& e) {
    std::fprintf(stderr, "bench_fewha: configuration error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_fewha: error: %s\n", e.what());
    return 1;
  }
}
