#include "sim/model_stream.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "core/prior.hpp"

namespace fewha {

namespace {
int next_power_of_two(int n) {
  int p = 1;
  while (p < n) p *= 2;
  return p;
}

// Wind speed of the profile layer nearest in altitude.
double profile_wind(const AtmosphereConfig& atm, double altitude) {
  double best = atm.wind_speeds.empty() ? 10.0 : atm.wind_speeds[0];
  double dist = 1e300;
  for (std::size_t i = 0; i < atm.altitudes.size() && i < atm.wind_speeds.size(); ++i) {
    if (std::abs(atm.altitudes[i] - altitude) < dist) {
      dist = std::abs(atm.altitudes[i] - altitude);
      best = atm.wind_speeds[i];
    }
  }
  return best;
}
}  // namespace

ModelSlopeStream::ModelSlopeStream(const System& sys, ModelStreamOptions opt)
    : sys_(sys),
      opt_(opt),
      model_(sys, std::vector<double>(sys.n_coeffs, 0.0), 0.0, reference_kernels<double>()),
      rng_(opt.seed) {
  const AtmosphereConfig& atm = sys.config.atmosphere;
  std::uniform_real_distribution<double> direction(0.0, 2.0 * M_PI);
  for (std::size_t l = 0; l < sys.layers.size(); ++l) {
    const LayerGrid& g = sys.layers[l];
    // A layer with Cn2 fraction gamma has r0_l = r0 gamma^(-3/5).
    const double r0_l = atm.r0 * std::pow(std::max(g.cn2_fraction, 1e-6), -0.6);
    const int n = next_power_of_two(opt.screen_factor * g.n);
    // Without subharmonics the screen is periodic, so long runs wrap around it without seams.
    PhaseScreen screen =
        make_von_karman_screen(n, g.spacing, r0_l, atm.L0, opt.seed * 1000 + l, false);
    const double speed = profile_wind(atm, g.altitude), angle = direction(rng_);
    wind_.emplace_back(speed * std::cos(angle), speed * std::sin(angle));
    layers_.emplace_back(std::move(screen), wind_.back().first, wind_.back().second);
  }
  nodal_.resize(sys.n_coeffs);
  slopes_.resize(sys.n_slopes);
  actuators_.resize(sys.n_actuators);
  dm_slopes_.resize(sys.n_slopes);
  // Noise covariance per LGS subaperture at unit sigma: the inverse of the stored inverse.
  chol_ = sim::lgs_noise_cholesky(sys);
}

CommandDelayLine::CommandDelayLine(std::size_t n_actuators, int delay_frames)
    : queue_(std::max(1, delay_frames), std::vector<float>(n_actuators, 0.f)) {}

void CommandDelayLine::push(const float* commands) {
  std::vector<float> next = std::move(queue_.front());
  queue_.pop_front();
  next.assign(commands, commands + next.size());
  queue_.push_back(std::move(next));
}

void ModelSlopeStream::true_layers(int frame, double* layers) {
  const double t = frame / sys_.config.loop.rate_hz;
  for (std::size_t l = 0; l < sys_.layers.size(); ++l) {
    const LayerGrid& g = sys_.layers[l];
    layers_[l].sample(t, g.n, g.origin(), g.spacing, layers + g.offset);
  }
}

void ModelSlopeStream::add_noise(float* slopes) {
  std::normal_distribution<double> normal(0.0, 1.0);
  std::size_t lgs_subap = 0;
  for (const WavefrontSensor& w : sys_.wfs) {
    float* s = slopes + w.slope_offset;
    const int n = w.noise.n_active;
    double tip = 0, tilt = 0;
    if (w.is_lgs() && opt_.lgs_tip_tilt_rms > 0) {
      tip = opt_.lgs_tip_tilt_rms * normal(rng_);
      tilt = opt_.lgs_tip_tilt_rms * normal(rng_);
    }
    for (int i = 0; i < n; ++i) {
      double ex = 0, ey = 0;
      if (opt_.noise) {
        const double u = normal(rng_), v = normal(rng_);
        if (w.noise.wxx.empty()) {
          ex = w.sigma * u;
          ey = w.sigma * v;
        } else {
          const std::size_t k = lgs_subap + i;
          ex = w.sigma * chol_.xx[k] * u;
          ey = w.sigma * (chol_.xy[k] * u + chol_.yy[k] * v);
        }
      }
      s[i] += static_cast<float>(ex + tip);
      s[n + i] += static_cast<float>(ey + tilt);
    }
    if (!w.noise.wxx.empty()) lgs_subap += n;
  }
}

void ModelSlopeStream::open_loop_slopes(int frame, float* slopes) {
  true_layers(frame, nodal_.data());
  model_.tomography(nodal_.data(), slopes_.data());
  for (std::size_t i = 0; i < sys_.n_slopes; ++i) slopes[i] = static_cast<float>(slopes_[i]);
  add_noise(slopes);
}

void ModelSlopeStream::closed_loop_slopes(int frame, const float* applied_commands,
                                          float* slopes) {
  true_layers(frame, nodal_.data());
  model_.tomography(nodal_.data(), slopes_.data());
  for (std::size_t i = 0; i < sys_.n_actuators; ++i) actuators_[i] = applied_commands[i];
  model_.dm_slopes(actuators_.data(), dm_slopes_.data());
  for (std::size_t i = 0; i < sys_.n_slopes; ++i)
    slopes[i] = static_cast<float>(slopes_[i] - dm_slopes_[i]);
  add_noise(slopes);
}

RecordedSlopeStream::RecordedSlopeStream(const System& sys, ModelStreamOptions opt, int frames,
                                         const KernelTable<float>& dm_kernels)
    : sys_(sys),
      frames_(frames),
      dm_model_(sys, std::vector<double>(sys.n_coeffs, 0.0), 0.0, dm_kernels),
      dm_slopes_(sys.n_slopes) {
  if (frames < 1)
    throw std::invalid_argument("RecordedSlopeStream: frames = " + std::to_string(frames) +
                                ", must be >= 1");
  open_loop_.resize(static_cast<std::size_t>(frames) * sys.n_slopes);
  ModelSlopeStream stream(sys, opt);
  // In frame order: the noise generator then gives frame i the draws it gets from `stream`.
  for (int i = 0; i < frames; ++i)
    stream.open_loop_slopes(i, open_loop_.data() + static_cast<std::size_t>(i) * sys.n_slopes);
}

const float* RecordedSlopeStream::open_loop_slopes(int frame) const {
  if (frame < 0 || frame >= frames_)
    throw std::out_of_range("RecordedSlopeStream: frame " + std::to_string(frame) +
                            " outside the recorded 0.." + std::to_string(frames_ - 1));
  return open_loop_.data() + static_cast<std::size_t>(frame) * sys_.n_slopes;
}

void RecordedSlopeStream::closed_loop_slopes(int frame, const float* applied_commands,
                                             float* slopes) {
  const float* s_ol = open_loop_slopes(frame);
  dm_model_.dm_slopes(applied_commands, dm_slopes_.data());
  for (std::size_t i = 0; i < sys_.n_slopes; ++i) slopes[i] = s_ol[i] - dm_slopes_[i];
}

}  // namespace fewha
