// The diagonal wavelet-domain prior D (docs/mathematics.md, Wavelets W and the prior D;
// core/prior.hpp).
#include "core/prior.hpp"

#include <cmath>
#include <string>

#include "kernels/dwt.hpp"

namespace fewha {

double von_karman_spectrum(double kappa, double r0, double L0, double cn2_fraction) {
  // 0.023 r0^(-5/3) is the Kolmogorov constant of the phase spectrum in cycles/m; a layer with
  // Cn2 fraction gamma has r0_l^(-5/3) = gamma r0^(-5/3).
  return 0.023 * cn2_fraction * std::pow(r0, -5.0 / 3.0) *
         std::pow(kappa * kappa + 1.0 / (L0 * L0), -11.0 / 6.0);
}

std::vector<double> make_prior(const System& sys) {
  const double r0 = sys.config.atmosphere.r0;
  const double L0 = sys.config.atmosphere.L0;
  const double prior_scale = sys.config.reconstructor.prior_scale;
  std::vector<double> d(sys.n_coeffs);
  for (std::size_t l = 0; l < sys.layers.size(); ++l) {
    const LayerGrid& layer = sys.layers[l];
    if (!(layer.cn2_fraction > 0))
      throw ConfigError("layers[" + std::to_string(l) + "].cn2_fraction = " +
                        std::to_string(layer.cn2_fraction) + ": the prior needs a value > 0");
    if (layer.offset + layer.size() > d.size())
      throw ConfigError("make_prior: layer " + std::to_string(l) + " lies beyond n_coeffs");
    const double side = layer.n * layer.spacing;  // L_l
    // One value per scale j = 0 .. J_l - 1 (J_l from n_l = 2^J_l):
    //   D_{l,j} = prior_scale / Phi(2^j / L_l).
    int levels = 0;
    while ((1 << levels) < layer.n) ++levels;
    std::vector<double> per_scale(levels > 0 ? levels : 1);
    for (int j = 0; j < levels; ++j)
      per_scale[j] =
          prior_scale / von_karman_spectrum(std::ldexp(1.0, j) / side, r0, L0, layer.cn2_fraction);
    double* out = d.data() + layer.offset;
    for (int row = 0; row < layer.n; ++row)
      for (int col = 0; col < layer.n; ++col)
        out[static_cast<std::size_t>(row) * layer.n + col] =
            per_scale[kernels::dwt2_scale_of(row, col)];
  }
  return d;
}

}  // namespace fewha
