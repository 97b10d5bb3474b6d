#include "sim/closed_loop.hpp"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/progress.hpp"
#include "sim/atmosphere.hpp"
#include "sim/least_squares.hpp"
#include "sim/model_stream.hpp"
#include "sim/science.hpp"
#include "sim/wfs_model.hpp"

namespace fewha::sim {

namespace {

using clock_type = std::chrono::steady_clock;

double seconds_since(clock_type::time_point t) {
  return std::chrono::duration<double>(clock_type::now() - t).count();
}

double median_of(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

double rms(const std::vector<float>& v) {
  double s = 0;
  for (float x : v) s += static_cast<double>(x) * x;
  return v.empty() ? 0 : std::sqrt(s / v.size());
}

// What one controller carries through the run besides its reconstructor.
struct Lane {
  std::unique_ptr<LoopController> controller;
  CommandDelayLine mirror;
  std::unique_ptr<ScienceCamera> camera;
  ControllerRun run;
  std::vector<float> slopes, commands;
  std::vector<double> step_seconds, rms_sum;
  double iteration_sum = 0;
  bool finite = true;
};

void check_options(const Config& cfg, const SimOptions& opt) {
  if (opt.frames < 1)
    throw std::invalid_argument("frames = " + std::to_string(opt.frames) + ", must be >= 1");
  if (opt.frames <= cfg.sim.warmup_frames)
    throw std::invalid_argument("frames = " + std::to_string(opt.frames) +
                                " must exceed sim.warmup_frames = " +
                                std::to_string(cfg.sim.warmup_frames) +
                                " (the frames left out of the long exposure)");
  if (!std::isnan(opt.r0) && !(opt.r0 > 0))
    throw std::invalid_argument("r0 = " + std::to_string(opt.r0) + " m, must be > 0");
  if (!std::isnan(opt.photons) && !(opt.photons > 0))
    throw std::invalid_argument("photons = " + std::to_string(opt.photons) + ", must be > 0");
}

}  // namespace

std::string default_cache_dir() {
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return std::string(x) + "/fewha-bench";
  if (const char* h = std::getenv("HOME"); h && *h) return std::string(h) + "/.cache/fewha-bench";
  return ".fewha-cache";
}

Config seeded_config(const Config& cfg, int seed) {
  if (seed < 0) throw std::invalid_argument("seed index " + std::to_string(seed) + ", must be >= 0");
  Config c = cfg;
  c.atmosphere.seed = cfg.atmosphere.seed + kSeedStride * static_cast<unsigned>(seed);
  c.sim.noise_seed = cfg.sim.noise_seed + kSeedStride * static_cast<unsigned>(seed);
  return c;
}

SimResult run_simulation(const Config& cfg_in, const std::vector<ControllerSpec>& specs,
                         const SimOptions& opt) {
  const auto t_start = clock_type::now();
  Config cfg = seeded_config(cfg_in, opt.seed);
  if (!std::isnan(opt.r0)) cfg.atmosphere.r0 = opt.r0;
  if (!std::isnan(opt.photons)) cfg.lgs.photons = cfg.ngs.photons = opt.photons;
  validate(cfg);
  check_options(cfg, opt);
  if (specs.empty()) throw std::invalid_argument("no reconstructor to simulate");

  // The truth: the physical LGS spot elongation (alpha_eta = 1) in the simulated noise; the
  // reconstructors model it with their own alpha_eta.
  Config truth_cfg = cfg;
  truth_cfg.reconstructor.alpha_eta = 1.0;
  truth_cfg.reconstructor.model_error_lgs = truth_cfg.reconstructor.model_error_ngs = 0.0;
  const System truth = build_system(truth_cfg);
  const PhaseGrid grid = make_phase_grid(truth, cfg.sim.samples_per_subap);
  const int n_wfs = static_cast<int>(truth.wfs.size());
  const int n_sci = static_cast<int>(cfg.science.offsets_arcsec.size());

  SimResult result;
  result.config_name = cfg.name;
  result.r0 = cfg.atmosphere.r0;
  result.L0 = cfg.atmosphere.L0;
  result.lgs_photons = cfg.lgs.photons;
  result.ngs_photons = cfg.ngs.photons;
  result.wavelength = cfg.science.wavelength;
  result.rate_hz = cfg.loop.rate_hz;
  result.frames = opt.frames;
  result.warmup_frames = cfg.sim.warmup_frames;
  result.samples_per_subap = cfg.sim.samples_per_subap;
  result.seed = opt.seed;
  result.atmosphere_seed = cfg.atmosphere.seed;
  result.noise_seed = cfg.sim.noise_seed;
  result.offsets_arcsec = cfg.science.offsets_arcsec;

  // Lines of sight: the WFSs first, then the science directions (along +x).
  std::vector<LineOfSight> sight;
  for (const WavefrontSensor& w : truth.wfs) sight.push_back(line_of_sight(w));
  for (double off : cfg.science.offsets_arcsec) sight.push_back({off * kArcsec, 0.0, kInfiniteHeight});
  double field_radius = 0;
  for (const LineOfSight& s : sight) field_radius = std::max(field_radius, std::hypot(s.theta_x, s.theta_y));

  const std::vector<ProfileLayer> profile = simulation_profile(cfg, &result.profile_name);
  result.profile_layers = static_cast<int>(profile.size());
  AtmosphereGeometry geometry;
  geometry.pupil_diameter = truth.diameter;
  geometry.max_field_radius = field_radius;
  geometry.duration = opt.frames / cfg.loop.rate_hz;
  geometry.spacing = grid.step;
  if (opt.progress)
    std::fprintf(stderr, "sim: %s, %s (%zu layers), r0 = %.4g m, %g photons, %d frames\n",
                 cfg.name.c_str(), result.profile_name.c_str(), profile.size(), cfg.atmosphere.r0,
                 cfg.lgs.photons, opt.frames);
  const Atmosphere atmosphere(profile, cfg.atmosphere.r0, cfg.atmosphere.L0, geometry,
                              cfg.atmosphere.seed, cfg.sim.subharmonics);
  const FineShackHartmann sensor(truth, grid);
  MirrorSurfaces mirrors(truth, grid);
  for (const LineOfSight& s : sight) mirrors.add_line_of_sight(s);
  SlopeNoise noise(truth, cfg.sim.noise_seed,
                   SlopeNoise::tip_tilt_slope_rms(truth, cfg.sim.lgs_tip_tilt_rms_arcsec));

  // The controllers, each with its own mirror (delay line) and science camera.
  std::shared_ptr<const LeastSquaresModel> ls_model;
  std::vector<Lane> lanes;
  lanes.reserve(specs.size());
  for (const ControllerSpec& spec : specs) {
    if (opt.progress) std::fprintf(stderr, "sim: setting up %s\n", spec.label().c_str());
    std::unique_ptr<LoopController> c;
    if (spec.kind == ControllerSpec::Kind::ls) {
      if (!ls_model)
        ls_model = std::make_shared<const LeastSquaresModel>(LeastSquaresModel::load_or_build(
            truth, cfg.sim.samples_per_subap,
            opt.ls_cache_dir.empty() ? default_cache_dir() : opt.ls_cache_dir, opt.progress));
      c = make_least_squares_controller(ls_model, spec, cfg);
    } else {
      c = make_iterative_controller(cfg, spec, cfg.lgs.photons, cfg.ngs.photons, opt.variant);
    }
    Lane lane{std::move(c), CommandDelayLine(truth.n_actuators, cfg.loop.delay_frames), nullptr,
              {}, std::vector<float>(truth.n_slopes), std::vector<float>(truth.n_actuators),
              {}, std::vector<double>(n_sci, 0.0)};
    lane.camera = std::make_unique<ScienceCamera>(truth, grid, cfg.science.wavelength,
                                                  cfg.atmosphere.wavelength, n_sci,
                                                  cfg.sim.psf_padding);
    lane.run.label = lane.controller->label();
    lane.run.spec = spec;
    lanes.push_back(std::move(lane));
  }
  ScienceCamera uncorrected_camera(truth, grid, cfg.science.wavelength, cfg.atmosphere.wavelength,
                                   n_sci, cfg.sim.psf_padding);
  result.fft_n = uncorrected_camera.fft_n();
  result.uncorrected.label = "uncorrected";
  std::vector<double> uncorrected_rms_sum(n_sci, 0.0);
  result.setup_seconds = seconds_since(t_start);

  // Per-frame buffers: the atmosphere along every line of sight, open-loop slopes, noise.
  const std::size_t gsize = grid.size();
  const int n_sight = static_cast<int>(sight.size());
  std::vector<double> atmosphere_phase(static_cast<std::size_t>(n_sight) * gsize);
  std::vector<float> open_loop(truth.n_slopes), frame_noise(truth.n_slopes);
  const int n_lanes = static_cast<int>(lanes.size());
  const int threads = omp_get_max_threads();
  std::vector<double> scratch(static_cast<std::size_t>(threads) * gsize);
  std::vector<float> scratch_slopes(static_cast<std::size_t>(threads) * truth.n_slopes);
  const int warmup = cfg.sim.warmup_frames;

  Progress progress("closed loop", opt.frames, opt.progress);
  progress.unit("frames");
  for (int frame = 0; frame < opt.frames; ++frame) {
    const double t = frame / cfg.loop.rate_hz;
    const bool long_exposure = frame >= warmup;
    auto mark = clock_type::now();
    auto lap = [&mark](double& total) {
      const auto now = clock_type::now();
      total += std::chrono::duration<double>(now - mark).count();
      mark = now;
    };
    // 1. The atmosphere, once for all controllers, and its (noise-free) slopes.
#pragma omp parallel for schedule(dynamic, 1)
    for (int k = 0; k < n_sight; ++k) {
      double* phase = atmosphere_phase.data() + k * gsize;
      atmosphere.sample(t, sight[k].theta_x, sight[k].theta_y, sight[k].height, grid.n,
                        grid.origin, grid.step, phase);
      if (k < n_wfs) sensor.slopes(k, phase, open_loop.data() + truth.wfs[k].slope_offset);
    }
    // The same noise and LGS jitter for every controller (paired comparison).
    std::fill(frame_noise.begin(), frame_noise.end(), 0.f);
    noise.add(frame_noise.data());
    lap(result.atmosphere_seconds);

    // 2. Each controller's measured slopes: atmosphere - its DMs (after the delay) + noise.
#pragma omp parallel for collapse(2) schedule(dynamic, 1)
    for (int c = 0; c < n_lanes; ++c)
      for (int g = 0; g < n_wfs; ++g) {
        Lane& lane = lanes[c];
        double* dm = scratch.data() + omp_get_thread_num() * gsize;
        const WavefrontSensor& w = truth.wfs[g];
        float* dm_slopes = scratch_slopes.data() + omp_get_thread_num() * truth.n_slopes;
        mirrors.phase(g, lane.mirror.applied().data(), dm);
        sensor.slopes(g, dm, dm_slopes);
        for (int i = 0; i < w.n_slopes; ++i) {
          const std::size_t j = w.slope_offset + i;
          lane.slopes[j] = open_loop[j] - dm_slopes[i] + frame_noise[j];
        }
      }
    lap(result.wfs_seconds);
    // The reconstructors (each may run its own OpenMP kernels).
    for (Lane& lane : lanes) {
      lane.run.slope_rms.push_back(rms(lane.slopes));
      lane.controller->step(lane.slopes.data(), lane.commands.data());
      for (float a : lane.commands)
        if (!std::isfinite(a)) lane.finite = false;
      lane.step_seconds.push_back(lane.controller->last_seconds());
      lane.iteration_sum += lane.controller->last_iterations();
    }
    lap(result.reconstructor_seconds);

    // 3. Science: residual = atmosphere - the DMs applied this frame (before the new commands
    // enter the delay line), and the uncorrected atmosphere (lane index n_lanes).
    std::vector<FrameStrehl> centre(n_lanes + 1);
#pragma omp parallel for collapse(2) schedule(dynamic, 1)
    for (int c = 0; c <= n_lanes; ++c)
      for (int k = 0; k < n_sci; ++k) {
        const double* atm = atmosphere_phase.data() + (n_wfs + k) * gsize;
        FrameStrehl fs;
        if (c == n_lanes) {
          fs = uncorrected_camera.add_frame(k, atm, long_exposure);
          if (long_exposure) uncorrected_rms_sum[k] += fs.rms_nm;
        } else {
          Lane& lane = lanes[c];
          double* residual = scratch.data() + omp_get_thread_num() * gsize;
          mirrors.phase(n_wfs + k, lane.mirror.applied().data(), residual);
          for (std::size_t i = 0; i < gsize; ++i) residual[i] = atm[i] - residual[i];
          fs = lane.camera->add_frame(k, residual, long_exposure);
          if (long_exposure) lane.rms_sum[k] += fs.rms_nm;
        }
        if (k == 0) centre[c] = fs;
      }
    for (int c = 0; c <= n_lanes; ++c) {
      ControllerRun& run = c == n_lanes ? result.uncorrected : lanes[c].run;
      const ScienceCamera& cam = c == n_lanes ? uncorrected_camera : *lanes[c].camera;
      run.se_strehl_centre.push_back(centre[c].strehl);
      run.se_marechal_centre.push_back(centre[c].marechal);
      run.rms_nm_centre.push_back(centre[c].rms_nm);
      run.le_strehl_centre.push_back(long_exposure ? cam.long_exposure_strehl(0) : 0.0);
    }
    lap(result.science_seconds);
    // The new commands reach the mirror after the loop delay.
    for (Lane& lane : lanes) lane.mirror.push(lane.commands.data());
    progress.update(frame + 1);
  }
  progress.finish();

  // Long-exposure figures per direction.
  const int le_frames = opt.frames - warmup;
  auto field_of = [&](const ScienceCamera& cam, const std::vector<double>& rms_sum) {
    std::vector<FieldPoint> field;
    for (int k = 0; k < n_sci; ++k)
      field.push_back({cfg.science.offsets_arcsec[k], cam.long_exposure_strehl(k),
                       cam.long_exposure_marechal(k), rms_sum[k] / le_frames});
    return field;
  };
  result.uncorrected.field = field_of(uncorrected_camera, uncorrected_rms_sum);
  for (Lane& lane : lanes) {
    lane.run.field = field_of(*lane.camera, lane.rms_sum);
    lane.run.mean_iterations = lane.iteration_sum / opt.frames;
    lane.run.median_step_ms = 1e3 * median_of(lane.step_seconds);
    lane.run.stable = lane.finite && lane.run.field[0].mean_rms_nm <
                                         0.5 * result.uncorrected.field[0].mean_rms_nm;
    result.runs.push_back(std::move(lane.run));
  }
  result.wall_seconds = seconds_since(t_start);
  return result;
}

}  // namespace fewha::sim
