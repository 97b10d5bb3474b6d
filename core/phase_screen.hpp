// Von Karman phase screens and frozen-flow layers for the closed-loop simulation
// (docs/mathematics.md).
//
// A screen is drawn by FFT (FFTW3, double) from the spectrum
//   Phi(kappa) = 0.023 r0^(-5/3) (kappa^2 + L0^-2)^(-11/6)   (kappa in cycles/m)
// (von_karman_spectrum of core/prior.hpp with cn2_fraction 1)
// as a periodic n x n field, optionally plus three levels of subharmonics (Lane et al. 1992,
// Johansson & Gavel 1994) that restore the power below the FFT grid's lowest frequency 1/(n dx);
// with subharmonics the screen is no longer periodic (tile it and the seams show).
// Phase is in radians at the wavelength r0 refers to (500 nm). A seed fixes the screen bit for bit
// (std::mt19937_64 and libstdc++'s std::normal_distribution; FFTW_ESTIMATE plans on aligned data).
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

namespace fewha {

struct PhaseScreen {
  int n = 0;                  // nodes across (square screen)
  double spacing = 0;         // m between nodes
  std::vector<double> phase;  // n * n, row-major [y][x], rad
  // Periodic bilinear interpolation at (x, y), metres from node (0, 0). The wrap is seamless only
  // for a screen without subharmonics; with them, keep samples inside the screen (the caller
  // picks a screen larger than the area a frozen-flow layer sweeps).
  double at(double x, double y) const;
  double side() const { return n * spacing; }
};

// One screen; `subharmonics` adds the three levels of low-frequency compensation.
PhaseScreen make_von_karman_screen(int n, double spacing, double r0, double L0, std::uint64_t seed,
                                   bool subharmonics = true);

// Two independent screens from one complex FFT (its real and imaginary parts), half the cost of
// two calls. first is not the screen make_von_karman_screen returns for the same seed.
std::pair<PhaseScreen, PhaseScreen> make_von_karman_screen_pair(int n, double spacing, double r0,
                                                                double L0, std::uint64_t seed,
                                                                bool subharmonics = true);

// Taylor frozen flow: the screen moves with velocity (vx, vy) m/s.
class FrozenFlowLayer {
 public:
  FrozenFlowLayer(PhaseScreen screen, double vx, double vy);
  // out[i*n + j] = screen.at(origin + j*step - vx*t, origin + i*step - vy*t): an n x n grid of
  // nodes at (origin + j step, origin + i step) in the screen's frame at t = 0.
  void sample(double t, int n, double origin, double step, double* out) const;
  const PhaseScreen& screen() const { return screen_; }
  double vx() const { return vx_; }
  double vy() const { return vy_; }

 private:
  PhaseScreen screen_;
  double vx_, vy_;
};

}  // namespace fewha
