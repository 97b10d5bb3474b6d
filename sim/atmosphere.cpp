// The simulated atmosphere: turbulence profile, its compression, frozen-flow von Karman layers
// sampled along lines of sight with the LGS cone effect, and the theoretical structure function
// (sim/atmosphere.hpp; the ESO 35-layer profile is docs/mathematics.md, The MAORY default
// configuration).
#include "sim/atmosphere.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <map>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace fewha::sim {
namespace {

constexpr double kPi = 3.14159265358979323846264338;
constexpr double kTwoPi = 2 * kPi;
constexpr double kFiveThirds = 5.0 / 3.0;
// Nodes kept free on every side of the swept area: the bilinear stencil needs the node after the
// last sample, and the corner coordinates are computed with rounding.
constexpr int kMarginNodes = 2;

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(10);
  s << v;
  return s.str();
}

std::string item(const char* key, std::size_t i) {
  return std::string(key) + "[" + std::to_string(i) + "]";
}

// SplitMix64 finaliser: decorrelates the screen seeds of neighbouring layer indices.
std::uint64_t mix_seed(std::uint64_t seed, std::uint64_t index) {
  std::uint64_t z = seed + 0x9E3779B97F4A7C15ull * (index + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// The smallest FFT-friendly size (2^k or 3 x 2^k, even) of at least `needed` nodes.
int fft_friendly_size(double needed) {
  if (!(needed < 1 << 28)) throw std::invalid_argument("Atmosphere: screen of " + fmt(needed) +
                                                       " nodes across is too large");
  // In increasing order: 2, 4, 6, 8, 12, 16, 24, ... (3 p / 2 lies between p and 2 p).
  for (long long p = 2;; p *= 2) {
    if (p >= needed) return static_cast<int>(p);
    if (p >= 4 && 3 * p / 2 >= needed) return static_cast<int>(3 * p / 2);
  }
}

// The power mean (sum c x^(5/3) / sum c)^(3/5) of a bin; the plain mean for a bin without Cn2.
double five_thirds_mean(const std::vector<ProfileLayer>& layers, std::size_t begin,
                        std::size_t end, double ProfileLayer::*value) {
  if (end - begin == 1) return layers[begin].*value;  // exactly, not through pow's rounding
  double weight = 0, sum = 0, plain = 0;
  double lo = layers[begin].*value, hi = lo;
  for (std::size_t i = begin; i < end; ++i) {
    weight += layers[i].cn2_fraction;
    sum += layers[i].cn2_fraction * std::pow(layers[i].*value, kFiveThirds);
    plain += layers[i].*value;
    lo = std::min(lo, layers[i].*value);
    hi = std::max(hi, layers[i].*value);
  }
  const double mean = weight > 0 ? std::pow(sum / weight, 0.6)
                                 : plain / static_cast<double>(end - begin);
  return std::min(std::max(mean, lo), hi);  // a mean lies in the range, also after rounding
}

// Screen placement along one axis. A layer at altitude h is sampled at screen coordinate
//   s = x (1 - h / H) + theta h - v t + offset,  |x| <= D/2, |theta| <= R, t in [0, T];
// this spans a width D + 2 R h + |v| T. The offset puts that interval in the middle of the
// screen's usable range [0, (n - 1) spacing] with the t = 0 footprint on the upwind side.
double swept_width(const AtmosphereGeometry& g, double altitude, double v) {
  return g.pupil_diameter + 2 * g.max_field_radius * altitude + std::abs(v) * g.duration;
}

double axis_offset(const AtmosphereGeometry& g, double altitude, double v, int n) {
  const double usable = (n - 1) * g.spacing;
  const double lowest = 0.5 * (usable - swept_width(g, altitude, v));
  return lowest + 0.5 * g.pupil_diameter + g.max_field_radius * altitude +
         std::max(v * g.duration, 0.0);
}

void check_geometry(const AtmosphereGeometry& g) {
  auto positive = [](const char* what, double v) {
    if (!(v > 0) || !std::isfinite(v))
      throw std::invalid_argument(std::string("Atmosphere: ") + what + " must be positive, got " +
                                  fmt(v));
  };
  auto non_negative = [](const char* what, double v) {
    if (!(v >= 0) || !std::isfinite(v))
      throw std::invalid_argument(std::string("Atmosphere: ") + what +
                                  " must be non-negative, got " + fmt(v));
  };
  positive("pupil_diameter", g.pupil_diameter);
  positive("spacing", g.spacing);
  non_negative("max_field_radius", g.max_field_radius);
  non_negative("duration", g.duration);
}

// Node index and weight of every sample of an affine coordinate s_k = (first + k * step) / spacing,
// k < count, for bilinear interpolation on nodes 0 .. n_nodes - 1. Throws std::out_of_range when
// a sample leaves the screen (no wrap: a screen with subharmonics is not periodic).
void locate_axis(double first, double step, double spacing, int count, int n_nodes,
                 const char* axis, std::size_t layer, std::vector<int>& index,
                 std::vector<double>& weight) {
  index.resize(count);
  weight.resize(count);
  const double last_node = n_nodes - 1;
  // The end points of the affine run: every other sample lies between them.
  const double u_first = first / spacing, u_last = (first + (count - 1) * step) / spacing;
  if (!(std::min(u_first, u_last) >= 0) || !(std::max(u_first, u_last) <= last_node))
    throw std::out_of_range("Atmosphere: layer " + std::to_string(layer) + " sampled at " + axis +
                            " = " + fmt(std::min(u_first, u_last) * spacing) + " .. " +
                            fmt(std::max(u_first, u_last) * spacing) +
                            " m, outside its screen [0, " + fmt(last_node * spacing) +
                            "] m (time beyond the duration or angle beyond the field radius)");
  for (int k = 0; k < count; ++k) {
    const double u = (first + k * step) / spacing;
    // The clamp only absorbs rounding next to the checked end points.
    const int i0 = std::min(std::max(static_cast<int>(u), 0), n_nodes - 2);
    index[k] = i0;
    weight[k] = std::min(std::max(u - i0, 0.0), 1.0);
  }
}

// One layer's share of a sample() call: bilinear interpolation made separable. The column
// indices and weights are computed once per call; every screen row the grid touches is
// interpolated along x once, into one of two cached rows (consecutive output rows mostly share a
// screen row); an output row is then a blend of two cached rows (contiguous, vectorised).
class LayerSampler {
 public:
  LayerSampler(const FrozenFlowLayer& layer, double altitude, double ox, double oy,
               std::size_t l, double t, double theta_x, double theta_y, double height, int n,
               double origin, double step)
      : screen_(layer.screen()), n_(n) {
    if (n < 1) throw std::invalid_argument("Atmosphere: grid size must be positive");
    if (!(height > 0)) throw std::invalid_argument("Atmosphere: source height must be positive");
    const double cone = 1.0 - altitude / height;  // 1 for a star (height infinite)
    if (!(cone > 0))
      throw std::invalid_argument("Atmosphere: layer " + std::to_string(l) + " at " +
                                  fmt(altitude) + " m is not below the source at " +
                                  fmt(height) + " m");
    const double sstep = step * cone;
    const double x_first = origin * cone + theta_x * altitude - layer.vx() * t + ox;
    const double y_first = origin * cone + theta_y * altitude - layer.vy() * t + oy;
    locate_axis(x_first, sstep, screen_.spacing, n, screen_.n, "x", l, col_, wcol_);
    locate_axis(y_first, sstep, screen_.spacing, n, screen_.n, "y", l, row_, wrow_);
    // Grid step equal to the screen spacing (stars, no cone): consecutive columns, plain loads.
    for (int j = 1; j < n && consecutive_; ++j) consecutive_ = col_[j] == col_[0] + j;
    cache_.resize(2 * static_cast<std::size_t>(n));
  }

  // o[j] += the layer on output row i (rows in any order; increasing is the fast one).
  void accumulate_row(int i, double* o) {
    // Never evict the other row this output row needs.
    const int top_slot = slot_of(row_[i], cached_row_[0] == row_[i] + 1 ? 1 : 0);
    const int bottom_slot = slot_of(row_[i] + 1, 1 - top_slot);
    const double* top = &cache_[top_slot * static_cast<std::size_t>(n_)];
    const double* bottom = &cache_[bottom_slot * static_cast<std::size_t>(n_)];
    const double wy = wrow_[i];
    for (int j = 0; j < n_; ++j) o[j] += top[j] + wy * (bottom[j] - top[j]);
  }

 private:
  // The cache slot holding screen row r, interpolated now into `free_slot` if not cached.
  int slot_of(int r, int free_slot) {
    for (int k = 0; k < 2; ++k)
      if (cached_row_[k] == r) return k;
    cached_row_[free_slot] = r;
    double* h = &cache_[free_slot * static_cast<std::size_t>(n_)];
    const double* a = screen_.phase.data() + r * static_cast<std::size_t>(screen_.n);
    const int* c = col_.data();
    const double* wx = wcol_.data();
    if (consecutive_) {
      const double* a0 = a + c[0];
      for (int j = 0; j < n_; ++j) h[j] = a0[j] + wx[j] * (a0[j + 1] - a0[j]);
    } else {
      for (int j = 0; j < n_; ++j) h[j] = a[c[j]] + wx[j] * (a[c[j] + 1] - a[c[j]]);
    }
    return free_slot;
  }

  const PhaseScreen& screen_;
  int n_;
  std::vector<int> col_, row_;
  std::vector<double> wcol_, wrow_, cache_;
  bool consecutive_ = true;
  int cached_row_[2] = {-1, -1};
};

// 1 - J0(x) without cancellation for small x (series to x^6; relative error < 1e-12 there).
double one_minus_j0(double x) {
  if (std::abs(x) < 1e-2) {
    const double q = 0.25 * x * x;
    return q * (1.0 - q * (0.25 - q / 36.0));
  }
  return 1.0 - std::cyl_bessel_j(0.0, x);
}

// Composite Simpson rule of f over [a, b] with `intervals` (made even) subintervals.
template <class F>
double simpson(F&& f, double a, double b, int intervals) {
  if (intervals % 2) ++intervals;
  const double h = (b - a) / intervals;
  double sum = f(a) + f(b);
  for (int i = 1; i < intervals; ++i) sum += (i % 2 ? 4.0 : 2.0) * f(a + i * h);
  return sum * h / 3.0;
}

}  // namespace

std::vector<ProfileLayer> turbulence_profile(const AtmosphereConfig& atm) {
  const std::size_t n = atm.altitudes.size();
  if (n == 0)
    throw ConfigError("atmosphere.altitudes is empty: at least one turbulent layer is needed");
  auto check_length = [n](const char* key, std::size_t size) {
    if (size != n)
      throw ConfigError(std::string(key) + " has " + std::to_string(size) +
                        " entries but atmosphere.altitudes has " + std::to_string(n) +
                        ": must be equal");
  };
  check_length("atmosphere.cn2_percent", atm.cn2_percent.size());
  check_length("atmosphere.wind_speeds", atm.wind_speeds.size());
  auto check_value = [](const char* key, std::size_t i, double v) {
    if (!(v >= 0) || !std::isfinite(v))
      throw ConfigError(item(key, i) + " = " + fmt(v) + ": must be finite and >= 0");
  };
  double total = 0;
  for (std::size_t i = 0; i < n; ++i) {
    check_value("atmosphere.altitudes", i, atm.altitudes[i]);
    check_value("atmosphere.cn2_percent", i, atm.cn2_percent[i]);
    check_value("atmosphere.wind_speeds", i, atm.wind_speeds[i]);
    total += atm.cn2_percent[i];
  }
  if (!(total > 0))
    throw ConfigError("atmosphere.cn2_percent sums to " + fmt(total) + ": must be positive");
  std::vector<ProfileLayer> profile(n);
  for (std::size_t i = 0; i < n; ++i)
    profile[i] = {atm.altitudes[i], atm.cn2_percent[i] / total, atm.wind_speeds[i]};
  return profile;
}

std::vector<ProfileLayer> compress_profile(const std::vector<ProfileLayer>& profile, int n_layers) {
  const int m = static_cast<int>(profile.size());
  if (n_layers < 1 || n_layers > m)
    throw std::invalid_argument("compress_profile: n_layers = " + std::to_string(n_layers) +
                                " must be in [1, " + std::to_string(m) + "]");
  if (n_layers == m) return profile;
  std::vector<ProfileLayer> sorted = profile;
  std::stable_sort(sorted.begin(), sorted.end(), [](const ProfileLayer& a, const ProfileLayer& b) {
    return a.altitude < b.altitude;
  });
  // Bins of about equal Cn2: the partition of the sorted layers into n_layers consecutive,
  // non-empty bins that minimises sum over bins (fraction - total / n_layers)^2, by dynamic
  // programming (cost[k][i]: the best first k bins over the first i layers).
  std::vector<double> prefix(m + 1, 0.0);
  for (int i = 0; i < m; ++i) prefix[i + 1] = prefix[i] + sorted[i].cn2_fraction;
  const double target = prefix[m] / n_layers;
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<std::vector<double>> cost(n_layers + 1, std::vector<double>(m + 1, inf));
  std::vector<std::vector<int>> split(n_layers + 1, std::vector<int>(m + 1, 0));
  cost[0][0] = 0;
  for (int k = 1; k <= n_layers; ++k) {
    for (int i = k; i <= m - (n_layers - k); ++i) {
      for (int s = k - 1; s < i; ++s) {
        if (cost[k - 1][s] == inf) continue;
        const double dev = prefix[i] - prefix[s] - target;
        const double c = cost[k - 1][s] + dev * dev;
        if (c < cost[k][i]) {
          cost[k][i] = c;
          split[k][i] = s;
        }
      }
    }
  }
  std::vector<int> ends(n_layers + 1);
  ends[n_layers] = m;
  for (int k = n_layers; k >= 1; --k) ends[k - 1] = split[k][ends[k]];
  std::vector<ProfileLayer> out(n_layers);
  for (int k = 0; k < n_layers; ++k) {
    const std::size_t b = ends[k], e = ends[k + 1];
    out[k].cn2_fraction = prefix[e] - prefix[b];
    out[k].altitude = five_thirds_mean(sorted, b, e, &ProfileLayer::altitude);
    out[k].wind_speed = five_thirds_mean(sorted, b, e, &ProfileLayer::wind_speed);
  }
  return out;
}

std::vector<ProfileLayer> simulation_profile(const Config& cfg, std::string* name) {
  std::vector<ProfileLayer> profile = turbulence_profile(cfg.atmosphere);
  const int m = static_cast<int>(profile.size());
  const int k = cfg.sim.profile_layers;
  if (k < 0 || k > m)
    throw ConfigError("sim.profile_layers = " + std::to_string(k) + ": must be in [0, " +
                      std::to_string(m) + "] (0 = the full profile)");
  const std::string base = m == 35 ? "eso35" : "profile" + std::to_string(m);
  if (k == 0 || k == m) {
    if (name) *name = base;
    return profile;
  }
  if (name) *name = base + "-compressed-" + std::to_string(k);
  return compress_profile(profile, k);
}

Atmosphere::Atmosphere(const std::vector<ProfileLayer>& profile, double r0, double L0,
                       const AtmosphereGeometry& geometry, std::uint64_t seed, bool subharmonics)
    : profile_(profile), geometry_(geometry) {
  if (profile_.empty()) throw std::invalid_argument("Atmosphere: the profile has no layer");
  if (!(r0 > 0) || !(L0 > 0) || !std::isfinite(r0) || !std::isfinite(L0))
    throw std::invalid_argument("Atmosphere: r0 and L0 must be positive, got " + fmt(r0) + ", " +
                                fmt(L0));
  check_geometry(geometry_);
  const std::size_t count = profile_.size();
  for (std::size_t l = 0; l < count; ++l) {
    const ProfileLayer& p = profile_[l];
    if (!(p.altitude >= 0) || !(p.cn2_fraction >= 0) || !(p.wind_speed >= 0) ||
        !std::isfinite(p.altitude) || !std::isfinite(p.cn2_fraction) ||
        !std::isfinite(p.wind_speed))
      throw std::invalid_argument("Atmosphere: layer " + std::to_string(l) +
                                  " has a negative or non-finite value");
  }

  // Wind directions first, in layer order, so that they do not depend on the screen sizes.
  std::mt19937_64 rng(seed);
  std::vector<double> vx(count), vy(count);
  std::vector<int> size(count);
  for (std::size_t l = 0; l < count; ++l) {
    const double u = static_cast<double>(rng() >> 11) * 0x1.0p-53;  // uniform [0, 1), portable
    const double direction = kTwoPi * u;
    vx[l] = profile_[l].wind_speed * std::cos(direction);
    vy[l] = profile_[l].wind_speed * std::sin(direction);
    const double width =
        std::max(swept_width(geometry_, profile_[l].altitude, vx[l]),
                 swept_width(geometry_, profile_[l].altitude, vy[l]));
    // Usable range (n - 1) spacing >= width plus the margin on both sides.
    size[l] = fft_friendly_size(width / geometry_.spacing + 2 * kMarginNodes + 1);
  }

  // Screens two at a time from one complex FFT where two layers share a size. They are drawn for
  // the total r0 and scaled by sqrt(gamma_l): the spectrum is proportional to r0^(-5/3), so this
  // is the screen of r0_l = r0 gamma_l^(-3/5). A pair is seeded by its first layer's index.
  std::vector<std::pair<std::size_t, std::size_t>> pairs;  // second == count: single
  {
    std::map<int, std::size_t> waiting;  // size -> a layer without partner yet
    for (std::size_t l = 0; l < count; ++l) {
      auto it = waiting.find(size[l]);
      if (it == waiting.end()) {
        waiting.emplace(size[l], l);
      } else {
        pairs.emplace_back(it->second, l);
        waiting.erase(it);
      }
    }
    for (const auto& w : waiting) pairs.emplace_back(w.second, count);
    std::sort(pairs.begin(), pairs.end());
  }
  std::vector<PhaseScreen> screens(count);
  const long n_pairs = static_cast<long>(pairs.size());
  std::exception_ptr failure;
#pragma omp parallel for schedule(dynamic, 1)
  for (long p = 0; p < n_pairs; ++p) {
    try {
      const auto [first, second] = pairs[p];
      auto pair = make_von_karman_screen_pair(size[first], geometry_.spacing, r0, L0,
                                              mix_seed(seed, first), subharmonics);
      auto scale = [](PhaseScreen& s, double fraction) {
        const double f = std::sqrt(fraction);
        for (double& v : s.phase) v *= f;
      };
      scale(pair.first, profile_[first].cn2_fraction);
      screens[first] = std::move(pair.first);
      if (second < count) {
        scale(pair.second, profile_[second].cn2_fraction);
        screens[second] = std::move(pair.second);
      }
    } catch (...) {
#pragma omp critical(fewha_atmosphere_failure)
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
  layers_.reserve(count);
  for (std::size_t l = 0; l < count; ++l) layers_.emplace_back(std::move(screens[l]), vx[l], vy[l]);
}

void Atmosphere::sample_layer(std::size_t layer, double t, double theta_x, double theta_y,
                              double height, int n, double origin, double step,
                              double* out) const {
  if (layer >= layers_.size())
    throw std::out_of_range("Atmosphere: layer " + std::to_string(layer) + " of " +
                            std::to_string(layers_.size()));
  const FrozenFlowLayer& f = layers_[layer];
  const double h = profile_[layer].altitude;
  LayerSampler sampler(f, h, axis_offset(geometry_, h, f.vx(), f.screen().n),
                       axis_offset(geometry_, h, f.vy(), f.screen().n), layer, t, theta_x,
                       theta_y, height, n, origin, step);
  std::fill(out, out + static_cast<std::size_t>(n) * n, 0.0);
  for (int i = 0; i < n; ++i) sampler.accumulate_row(i, out + static_cast<std::size_t>(i) * n);
}

void Atmosphere::sample(double t, double theta_x, double theta_y, double height, int n,
                        double origin, double step, double* out) const {
  // All layers' plans first (the range checks throw before out is touched), then row by row
  // through all layers: the output row stays in L1 instead of streaming the whole n x n output
  // through the cache once per layer.
  std::vector<LayerSampler> samplers;
  samplers.reserve(layers_.size());
  for (std::size_t l = 0; l < layers_.size(); ++l) {
    const FrozenFlowLayer& f = layers_[l];
    const double h = profile_[l].altitude;
    samplers.emplace_back(f, h, axis_offset(geometry_, h, f.vx(), f.screen().n),
                          axis_offset(geometry_, h, f.vy(), f.screen().n), l, t, theta_x, theta_y,
                          height, n, origin, step);
  }
  for (int i = 0; i < n; ++i) {
    double* o = out + static_cast<std::size_t>(i) * n;
    std::fill(o, o + n, 0.0);
    for (auto& sampler : samplers) sampler.accumulate_row(i, o);
  }
}

std::size_t Atmosphere::bytes() const {
  std::size_t total = 0;
  for (const auto& l : layers_) total += l.screen().phase.size() * sizeof(double);
  return total;
}

double von_karman_structure_function(double r, double r0, double L0) {
  if (!(r >= 0) || !(r0 > 0) || !(L0 > 0) || !std::isfinite(r) || !std::isfinite(r0) ||
      !std::isfinite(L0))
    throw std::invalid_argument("von_karman_structure_function: r >= 0, r0 > 0 and L0 > 0 needed");
  if (r == 0) return 0.0;
  const double c = 0.023 * std::pow(r0, -kFiveThirds);
  const double a2 = 1.0 / (L0 * L0);
  // D = 2 int (1 - J0(2 pi k r)) Phi(k) 2 pi k dk in three parts:
  //  1. k in [k_lo, 1/r] on a log grid (the integrand varies over decades of k there; below
  //     k_lo it is ~ k^3 (r k)^2 and negligible);
  //  2. k in [1/r, K] on a linear grid resolving the J0 oscillation (period 1/r in k), 32 steps a
  //     period;
  //  3. k > K = 257 / r analytically: with g(k) = 2 Phi(k) 2 pi k, the "1" term is
  //     int_K^inf g = 2 c 2 pi (3/5) (K^2 + L0^-2)^(-5/6), and the J0 term, by parts
  //     (d/dk (k J1(b k)) = b k J0(b k), b = 2 pi r), is -g(K) J1(b K) / b to a relative
  //     O(1 / (b K)) = 6e-4 (without it the error is 4e-6 of D for r >> L0).
  auto integrand_k = [&](double k) {
    return 2.0 * one_minus_j0(kTwoPi * k * r) * c * std::pow(k * k + a2, -11.0 / 6.0) * kTwoPi * k;
  };
  const double k_mid = 1.0 / r;
  const double k_lo = 1e-6 * std::min(1.0 / r, 1.0 / L0);
  const double s_lo = std::log(k_lo), s_mid = std::log(k_mid);
  const int log_intervals = static_cast<int>(std::ceil((s_mid - s_lo) / 0.02));
  const double low =
      simpson([&](double s) { const double k = std::exp(s); return integrand_k(k) * k; }, s_lo,
              s_mid, log_intervals);
  constexpr int kPeriods = 256, kStepsPerPeriod = 32;
  const double k_hi = (1 + kPeriods) / r;
  const double mid = simpson(integrand_k, k_mid, k_hi, kPeriods * kStepsPerPeriod);
  const double b = kTwoPi * r;
  const double g_hi = 2.0 * c * std::pow(k_hi * k_hi + a2, -11.0 / 6.0) * kTwoPi * k_hi;
  const double tail = 2.0 * c * kTwoPi * 0.6 * std::pow(k_hi * k_hi + a2, -5.0 / 6.0) +
                      g_hi * std::cyl_bessel_j(1.0, b * k_hi) / b;
  return low + mid + tail;
}

}  // namespace fewha::sim
