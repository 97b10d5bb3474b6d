// The simulated atmosphere of the closed-loop simulator: the configured turbulence profile (the
// ESO 35-layer median profile by default, or a compressed version of it for quick runs) as
// frozen-flow von Karman layers (core/phase_screen.hpp), sampled along any line of sight with
// the LGS cone effect.
//
// This is the truth the reconstructors never see: 35 layers at their own altitudes against the
// reconstructor's 3, on a grid d / samples_per_subap fine (sim.samples_per_subap).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/phase_screen.hpp"

namespace fewha::sim {

struct ProfileLayer {
  double altitude = 0;      // m
  double cn2_fraction = 0;  // of the total, the fractions sum to 1
  double wind_speed = 0;    // m/s
};

// The [atmosphere] profile with its fractions normalised to sum to 1 (ConfigError if the three
// lists differ in length or a value is invalid).
std::vector<ProfileLayer> turbulence_profile(const AtmosphereConfig& atm);

// A profile compressed to `n_layers` (1 <= n_layers <= profile.size()): consecutive layers in
// altitude order are grouped into n_layers bins of about equal Cn2; each bin becomes one layer
// with the summed fraction, the Cn2-weighted altitude (h^(5/3)-weighted mean, which keeps the
// isoplanatic angle of the bin) and the Cn2-weighted wind speed (v^(5/3)-weighted mean, which
// keeps the coherence time). n_layers == profile.size() returns the profile unchanged.
std::vector<ProfileLayer> compress_profile(const std::vector<ProfileLayer>& profile, int n_layers);

// The profile a run uses: the full one for sim.profile_layers == 0, otherwise compressed, with
// a name for reports: "eso35" or "eso35-compressed-10".
std::vector<ProfileLayer> simulation_profile(const Config& cfg, std::string* name = nullptr);

struct AtmosphereGeometry {
  double pupil_diameter = 0;     // m
  double max_field_radius = 0;   // rad: the largest off-axis angle any line of sight uses
  double duration = 0;           // s of frozen flow the screens must cover
  double spacing = 0;            // m between screen nodes (the simulator's phase grid step)
};

class Atmosphere {
 public:
  // One screen per profile layer, r0_l = r0 gamma_l^(-3/5), square, a power of two or 3 x a power
  // of two nodes across, large enough that every line of sight within max_field_radius sees only
  // screen points during `duration` (no wrap); wind directions uniform in [0, 2 pi) from `seed`,
  // screens seeded from `seed` and the layer index. `subharmonics` as in make_von_karman_screen.
  Atmosphere(const std::vector<ProfileLayer>& profile, double r0, double L0,
             const AtmosphereGeometry& geometry, std::uint64_t seed, bool subharmonics = true);

  // Phase (rad at the wavelength r0 refers to) at time t along the line of sight of direction
  // (theta_x, theta_y) rad from a source at `height` m (kInfiniteHeight for stars), on the n x n
  // pupil grid x_j = origin + j step, y_i = origin + i step (row-major [i][j]). A layer at
  // altitude h is sampled at x (1 - h / height) + theta_x h (the cone effect for an LGS).
  // out is overwritten. Throws std::out_of_range if a sample leaves a screen (t beyond duration
  // or an angle beyond max_field_radius).
  void sample(double t, double theta_x, double theta_y, double height, int n, double origin,
              double step, double* out) const;
  // The same for one layer only (out overwritten).
  void sample_layer(std::size_t layer, double t, double theta_x, double theta_y, double height,
                    int n, double origin, double step, double* out) const;

  std::size_t n_layers() const { return layers_.size(); }
  const ProfileLayer& profile_layer(std::size_t l) const { return profile_[l]; }
  const FrozenFlowLayer& layer(std::size_t l) const { return layers_[l]; }
  std::size_t bytes() const;  // screen memory

 private:
  std::vector<ProfileLayer> profile_;
  std::vector<FrozenFlowLayer> layers_;
  AtmosphereGeometry geometry_;
};

// Theoretical von Karman phase structure function D(r) = <(phi(x + r) - phi(x))^2> in rad^2 for
// Fried parameter r0 and outer scale L0 (both m), by numerical quadrature of
//   D(r) = 2 int_0^inf (1 - J0(2 pi k r)) Phi(k) 2 pi k dk, Phi = 0.023 r0^(-5/3) (k^2 + L0^-2)^(-11/6).
double von_karman_structure_function(double r, double r0, double L0);

}  // namespace fewha::sim
