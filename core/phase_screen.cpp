// Von Karman phase screens by FFT plus subharmonics; frozen-flow sampling (core/phase_screen.hpp).
#include "core/phase_screen.hpp"

#include <fftw3.h>

#include <cmath>
#include <complex>
#include <memory>
#include <mutex>
#include <random>
#include <stdexcept>
#include <string>

#include "core/prior.hpp"

namespace fewha {
namespace {

constexpr double kTwoPi = 6.283185307179586476925287;

// FFTW's planner (plan creation and destruction) is not thread-safe; fftw_execute is.
std::mutex& fftw_planner_mutex() {
  static std::mutex m;
  return m;
}

struct FftwFree {
  void operator()(fftw_complex* p) const { fftw_free(p); }
};
using FftwBuffer = std::unique_ptr<fftw_complex[], FftwFree>;

void check_arguments(int n, double spacing, double r0, double L0) {
  if (n < 2 || n % 2 != 0)
    throw std::invalid_argument("phase screen: n must be even and >= 2, got " + std::to_string(n));
  if (!(spacing > 0) || !(r0 > 0) || !(L0 > 0))
    throw std::invalid_argument("phase screen: spacing, r0 and L0 must be positive");
}

// The complex field sum_k a_k exp(2 pi i k.x) with a_k = (g1 + i g2) sqrt(Phi(|k|)) dk, g ~ N(0,1):
// its real and imaginary parts are two independent screens, each with covariance
// sum_k Phi(k) dk^2 cos(2 pi k.r) (the Riemann sum of the von Karman covariance).
std::vector<std::complex<double>> complex_screen(int n, double spacing, double r0, double L0,
                                                 std::uint64_t seed, bool subharmonics) {
  check_arguments(n, spacing, r0, L0);
  const std::size_t size = static_cast<std::size_t>(n) * n;
  const double dk = 1.0 / (n * spacing);  // cycles/m between FFT frequencies
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);

  FftwBuffer buf(fftw_alloc_complex(size));
  if (!buf) throw std::bad_alloc();
  // The amplitude depends on |k| only: tabulate it once per (|ky|, |kx|) index pair, i.e. for a
  // quarter of the modes (one pow each instead of one per mode).
  const int half = n / 2;
  const double k0_2 = 1.0 / (L0 * L0);
  const double amp_scale = std::sqrt(von_karman_spectrum(0.0, r0, L0, 1.0)) *
                           std::pow(k0_2, 11.0 / 12.0) * dk;  // sqrt(0.023 r0^-5/3) dk
  std::vector<double> amp_table(static_cast<std::size_t>(half + 1) * (half + 1));
  for (int ay = 0; ay <= half; ++ay)
    for (int ax = 0; ax <= half; ++ax)
      amp_table[ay * static_cast<std::size_t>(half + 1) + ax] =
          amp_scale * std::pow((double(ay) * ay + double(ax) * ax) * dk * dk + k0_2, -11.0 / 12.0);
  amp_table[0] = 0.0;  // no piston: it does not matter in AO, and the screen gets zero mean
  for (int iy = 0; iy < n; ++iy) {
    const int ay = iy <= half ? iy : n - iy;  // |signed index|; n/2 is the Nyquist frequency
    const double* amp_row = &amp_table[ay * static_cast<std::size_t>(half + 1)];
    fftw_complex* row = buf.get() + iy * static_cast<std::size_t>(n);
    for (int ix = 0; ix < n; ++ix) {
      const double amp = amp_row[ix <= half ? ix : n - ix];
      const double g_re = gauss(rng), g_im = gauss(rng);
      row[ix][0] = amp * g_re;
      row[ix][1] = amp * g_im;
    }
  }
  fftw_plan plan;
  {
    std::lock_guard<std::mutex> lock(fftw_planner_mutex());
    // FFTW_BACKWARD computes sum_k a_k exp(+2 pi i k x / n), unnormalised: what we want.
    plan = fftw_plan_dft_2d(n, n, buf.get(), buf.get(), FFTW_BACKWARD, FFTW_ESTIMATE);
  }
  if (!plan) throw std::runtime_error("phase screen: FFTW planning failed");
  fftw_execute(plan);
  {
    std::lock_guard<std::mutex> lock(fftw_planner_mutex());
    fftw_destroy_plan(plan);
  }
  std::vector<std::complex<double>> field(size);
  for (std::size_t i = 0; i < size; ++i) field[i] = {buf[i][0], buf[i][1]};
  buf.reset();
  if (!subharmonics) return field;

  // Subharmonics (Lane et al. 1992; three levels as in Johansson & Gavel 1994, without their
  // reweighting of the innermost FFT modes): level p splits the cell around k = 0 into 3 x 3 cells
  // of size dk / 3^p and adds the 8 outer ones as single modes at (a, b) dk / 3^p, a, b in
  // {-1, 0, 1}. The modes are separable: exp(2 pi i (fx x + fy y)) = ex_a(x) ey_b(y).
  constexpr int kLevels = 3;
  std::complex<double> coeff[kLevels][3][3];  // [level][b + 1][a + 1]
  for (int p = 0; p < kLevels; ++p) {
    const double dkp = dk / std::pow(3.0, p + 1);
    for (int b = -1; b <= 1; ++b) {
      for (int a = -1; a <= 1; ++a) {
        const double g_re = gauss(rng), g_im = gauss(rng);
        const double amp =
            (a == 0 && b == 0)
                ? 0.0  // the centre cell: split by the next level (dropped after the last)
                : std::sqrt(von_karman_spectrum(dkp * std::hypot(a, b), r0, L0, 1.0)) * dkp;
        coeff[p][b + 1][a + 1] = amp * std::complex<double>(g_re, g_im);
      }
    }
  }
  // ex[p][ix] = exp(2 pi i dk_p x) (the a = +1 mode; a = -1 is its conjugate, a = 0 is 1).
  std::vector<std::complex<double>> ex(kLevels * static_cast<std::size_t>(n));
  for (int p = 0; p < kLevels; ++p) {
    const double dkp = dk / std::pow(3.0, p + 1);
    for (int i = 0; i < n; ++i) ex[p * n + i] = std::polar(1.0, kTwoPi * dkp * i * spacing);
  }
  // The FFT part has zero mean exactly; remove the subharmonics' piston over the screen too. Its
  // mean is separable: sum_ab coeff[p][b][a] mean_y(ey_b) mean_x(ex_a).
  std::complex<double> low_mean = 0.0;
  for (int p = 0; p < kLevels; ++p) {
    std::complex<double> e_mean = 0.0;
    for (int i = 0; i < n; ++i) e_mean += ex[p * n + i];
    e_mean /= static_cast<double>(n);
    const std::complex<double> m[3] = {std::conj(e_mean), 1.0, e_mean};  // a or b = -1, 0, 1
    for (int b = 0; b < 3; ++b)
      for (int a = 0; a < 3; ++a) low_mean += coeff[p][b][a] * m[b] * m[a];
  }
  for (int iy = 0; iy < n; ++iy) {
    // Row factors u[p][a] = sum_b coeff[p][b][a] ey_b(y).
    std::complex<double> u[kLevels][3];
    for (int p = 0; p < kLevels; ++p) {
      const std::complex<double> ey = ex[p * n + iy];  // same frequencies and spacing on y
      for (int a = 0; a < 3; ++a)
        u[p][a] = coeff[p][0][a] * std::conj(ey) + coeff[p][1][a] + coeff[p][2][a] * ey;
    }
    std::complex<double>* row = field.data() + iy * static_cast<std::size_t>(n);
    for (int ix = 0; ix < n; ++ix) {
      std::complex<double> v = -low_mean;
      for (int p = 0; p < kLevels; ++p) {
        const std::complex<double> e = ex[p * n + ix];
        v += u[p][0] * std::conj(e) + u[p][1] + u[p][2] * e;
      }
      row[ix] += v;
    }
  }
  return field;
}

PhaseScreen empty_screen(int n, double spacing) {
  PhaseScreen s;
  s.n = n;
  s.spacing = spacing;
  s.phase.resize(static_cast<std::size_t>(n) * n);
  return s;
}

}  // namespace

double PhaseScreen::at(double x, double y) const {
  // Periodic bilinear interpolation between the four surrounding nodes.
  const double u = x / spacing, v = y / spacing;
  const double fu = std::floor(u), fv = std::floor(v);
  const double wx = u - fu, wy = v - fv;
  auto wrap = [this](double k) {
    long long i = static_cast<long long>(k) % n;
    return static_cast<int>(i < 0 ? i + n : i);
  };
  const int x0 = wrap(fu), y0 = wrap(fv);
  const int x1 = x0 + 1 == n ? 0 : x0 + 1, y1 = y0 + 1 == n ? 0 : y0 + 1;
  const double* r0 = &phase[static_cast<std::size_t>(y0) * n];
  const double* r1 = &phase[static_cast<std::size_t>(y1) * n];
  return (1 - wy) * ((1 - wx) * r0[x0] + wx * r0[x1]) + wy * ((1 - wx) * r1[x0] + wx * r1[x1]);
}

PhaseScreen make_von_karman_screen(int n, double spacing, double r0, double L0, std::uint64_t seed,
                                   bool subharmonics) {
  const auto field = complex_screen(n, spacing, r0, L0, seed, subharmonics);
  PhaseScreen s = empty_screen(n, spacing);
  for (std::size_t i = 0; i < field.size(); ++i) s.phase[i] = field[i].real();
  return s;
}

std::pair<PhaseScreen, PhaseScreen> make_von_karman_screen_pair(int n, double spacing, double r0,
                                                                double L0, std::uint64_t seed,
                                                                bool subharmonics) {
  const auto field = complex_screen(n, spacing, r0, L0, seed, subharmonics);
  std::pair<PhaseScreen, PhaseScreen> s{empty_screen(n, spacing), empty_screen(n, spacing)};
  for (std::size_t i = 0; i < field.size(); ++i) {
    s.first.phase[i] = field[i].real();
    s.second.phase[i] = field[i].imag();
  }
  return s;
}

FrozenFlowLayer::FrozenFlowLayer(PhaseScreen screen, double vx, double vy)
    : screen_(std::move(screen)), vx_(vx), vy_(vy) {
  if (screen_.n < 1 || screen_.phase.size() != static_cast<std::size_t>(screen_.n) * screen_.n)
    throw std::invalid_argument("FrozenFlowLayer: screen phase size is not n * n");
}

void FrozenFlowLayer::sample(double t, int n, double origin, double step, double* out) const {
  // The grid is separable: column j's node index and weight do not depend on the row, and v.v.
  const PhaseScreen& s = screen_;
  std::vector<int> col0(n), col1(n), row0(n), row1(n);
  std::vector<double> wcol(n), wrow(n);
  auto locate = [&s](double coord, int& i0, int& i1, double& w) {
    const double u = coord / s.spacing;
    const double fu = std::floor(u);
    w = u - fu;
    long long i = static_cast<long long>(fu) % s.n;
    i0 = static_cast<int>(i < 0 ? i + s.n : i);
    i1 = i0 + 1 == s.n ? 0 : i0 + 1;
  };
  for (int j = 0; j < n; ++j) locate(origin + j * step - vx_ * t, col0[j], col1[j], wcol[j]);
  for (int i = 0; i < n; ++i) locate(origin + i * step - vy_ * t, row0[i], row1[i], wrow[i]);
  for (int i = 0; i < n; ++i) {
    const double* a = &s.phase[static_cast<std::size_t>(row0[i]) * s.n];
    const double* b = &s.phase[static_cast<std::size_t>(row1[i]) * s.n];
    const double wy = wrow[i];
    double* o = out + static_cast<std::size_t>(i) * n;
    for (int j = 0; j < n; ++j) {
      const double wx = wcol[j];
      o[j] = (1 - wy) * ((1 - wx) * a[col0[j]] + wx * a[col1[j]]) +
             wy * ((1 - wx) * b[col0[j]] + wx * b[col1[j]]);
    }
  }
}

}  // namespace fewha
