// Science PSFs and Strehl ratios by FFT (sim/science.hpp).
//
// The pupil field lives in the n x n corner of the fft_n x fft_n FFT grid, so the 2-D transform
// is split into two passes of 1-D transforms that skip the zero rows (a pruned FFT):
//   1. the n pupil rows (length fft_n, zero beyond column n) -> written transposed, half[kx][i];
//   2. the fft_n rows of `half` (zero beyond column n), a tile of rows at a time -> spectrum
//      rows [kx][ky], whose intensities are taken while the tile is in cache.
// Both passes are out of place, so the zeros of `field` and of `half` beyond column n are written
// once in the constructor and stay (FFTW preserves the input of an out-of-place complex
// transform). The spectrum and the long-exposure sum are therefore stored transposed (x
// frequency major); only long_exposure_psf un-transposes. Measured at MAORY size (fft_n 600,
// n 297, FFTW_ESTIMATE, loaded 2-core machine, CPU time): the two passes ~1.0 ms against ~1.6 ms
// for the plain 2-D plan; tiling pass 2 took a whole add_frame from ~2.5 to ~2.3 ms.
#include "sim/science.hpp"

#include <fftw3.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <mutex>
#include <stdexcept>
#include <string>

namespace fewha::sim {

namespace {

constexpr double kPi = 3.141592653589793238462643;

// FFTW_ESTIMATE gives the same plan on every run (so bit-identical PSFs run to run, as the rest of
// the project's FFT code). FFTW_MEASURE took a MAORY add_frame from ~2.3 to ~2.2 ms (CPU time)
// for ~0.2 s more planning: not worth losing the reproducibility.
constexpr unsigned kPlannerFlags = FFTW_ESTIMATE;

// Spectrum rows per tile of pass 2: 16 x 600 complex = 77 kB in and out, well inside L2.
constexpr int kTileRows = 16;

// FFTW's planner is not thread-safe (fftwf_execute is): serialise this file's plan creation and
// destruction, so that cameras may be built and destroyed from different threads.
std::mutex& planner_mutex() {
  static std::mutex m;
  return m;
}

// The smallest 2^a 3^b 5^c >= m (sizes FFTW handles with its fastest codelets).
int fftw_friendly_size(int m) {
  for (int s = std::max(m, 1);; ++s) {
    int r = s;
    for (int p : {2, 3, 5})
      while (r % p == 0) r /= p;
    if (r == 1) return s;
  }
}

struct FftwfFree {
  void operator()(fftwf_complex* p) const { fftwf_free(p); }
};
using ComplexBuffer = std::unique_ptr<fftwf_complex[], FftwfFree>;

ComplexBuffer allocate_zeroed(std::size_t count) {
  auto* p = static_cast<fftwf_complex*>(fftwf_malloc(sizeof(fftwf_complex) * count));
  if (!p) throw std::bad_alloc();
  std::memset(p, 0, sizeof(fftwf_complex) * count);
  return ComplexBuffer(p);
}

// Intensity |F|^2 of `count` interleaved complex values: its maximum into `peak`, and when `le`
// is given, added to the long-exposure sum (double: float sums of 10^4 frames would lose ~3
// digits) with the maximum of the sum into `le_peak`. `omp simd` lets GCC vectorise the max
// reductions (it does not reorder a float max otherwise); the values are finite and >= 0.
void accumulate_intensity(const float* spectrum, std::ptrdiff_t count, double* le, float& peak,
                          double& le_peak) {
  float p = peak;
  if (le) {
    double lp = le_peak;
#pragma omp simd reduction(max : p, lp)
    for (std::ptrdiff_t q = 0; q < count; ++q) {
      const float intensity =
          spectrum[2 * q] * spectrum[2 * q] + spectrum[2 * q + 1] * spectrum[2 * q + 1];
      p = std::max(p, intensity);
      le[q] += intensity;
      lp = std::max(lp, le[q]);
    }
    le_peak = lp;
  } else {
#pragma omp simd reduction(max : p)
    for (std::ptrdiff_t q = 0; q < count; ++q)
      p = std::max(p, spectrum[2 * q] * spectrum[2 * q] +
                          spectrum[2 * q + 1] * spectrum[2 * q + 1]);
  }
  peak = p;
}

// A contiguous run of pupil nodes in grid row `row`: columns [begin, end).
struct PupilRun {
  int row, begin, end;
};

// One science direction: its own buffers and plans (so directions may run concurrently) and its
// long-exposure sums.
struct Direction {
  ComplexBuffer field;  // n rows x fft_n: the pupil field, zero outside the pupil nodes
  ComplexBuffer half;   // fft_n rows x half_stride: after pass 1, half[kx][i]; zero for i >= n
  ComplexBuffer tile;   // tile_rows x fft_n: spectrum rows kx of one tile, [kx][ky]
  fftwf_plan rows_pass = nullptr;       // pass 1
  fftwf_plan tile_pass = nullptr;       // pass 2 on tile_rows rows of `half`
  fftwf_plan last_tile_pass = nullptr;  // pass 2 on the fft_n % tile_rows remaining rows (or null)
  std::vector<double> le_sum;  // sum of the accumulated frame intensities, [kx][ky]
  double le_peak = 0;          // max of le_sum (tracked while accumulating)
  double variance_sum = 0;     // sum of sigma^2 at the science wavelength over accumulated frames
  int frames = 0;
};

}  // namespace

struct ScienceCamera::Impl {
  PhaseGrid grid;
  int fft_n = 0;
  double phase_scale = 1;  // lambda_ref / wavelength
  double lambda_ref = 0;   // m
  int half_stride = 0;     // row stride of `half`, fft_n rounded up to 8 complex (64 bytes)
  int tile_rows = 0;       // spectrum rows per tile of pass 2
  double diffraction_peak = 0;  // N_p^2
  std::size_t pupil_nodes = 0;  // N_p
  std::vector<PupilRun> runs;
  std::vector<Direction> directions;

  // Mean and piston-removed variance of the phase over the pupil nodes (two passes in double).
  double variance(const double* phase) const {
    double sum = 0;
    for (const PupilRun& r : runs) {
      const double* row = phase + static_cast<std::size_t>(r.row) * grid.n;
      for (int j = r.begin; j < r.end; ++j) sum += row[j];
    }
    const double mean = sum / static_cast<double>(pupil_nodes);
    double sq = 0;
    for (const PupilRun& r : runs) {
      const double* row = phase + static_cast<std::size_t>(r.row) * grid.n;
      for (int j = r.begin; j < r.end; ++j) sq += (row[j] - mean) * (row[j] - mean);
    }
    return sq / static_cast<double>(pupil_nodes);
  }

  void check_direction(int k, const char* what) const {
    if (k < 0 || k >= static_cast<int>(directions.size()))
      throw std::invalid_argument(std::string("ScienceCamera::") + what + ": direction " +
                                  std::to_string(k) + " outside [0, " +
                                  std::to_string(directions.size()) + ")");
  }
};

ScienceCamera::ScienceCamera(const System& sys, const PhaseGrid& grid, double wavelength,
                             double lambda_ref, int directions, double psf_padding)
    : impl_(std::make_unique<Impl>()) {
  if (!(wavelength > 0) || !std::isfinite(wavelength))
    throw std::invalid_argument("ScienceCamera: wavelength = " + std::to_string(wavelength) +
                                " m, must be > 0");
  if (!(lambda_ref > 0) || !std::isfinite(lambda_ref))
    throw std::invalid_argument("ScienceCamera: lambda_ref = " + std::to_string(lambda_ref) +
                                " m, must be > 0");
  if (directions < 1)
    throw std::invalid_argument("ScienceCamera: directions = " + std::to_string(directions) +
                                ", must be >= 1");
  if (!(psf_padding >= 1) || !std::isfinite(psf_padding))
    throw std::invalid_argument("ScienceCamera: psf_padding = " + std::to_string(psf_padding) +
                                ", must be >= 1");
  if (grid.n < 2 || !(grid.step > 0))
    throw std::invalid_argument("ScienceCamera: empty phase grid (n = " + std::to_string(grid.n) +
                                ")");
  Impl& m = *impl_;
  m.grid = grid;
  m.phase_scale = lambda_ref / wavelength;
  m.lambda_ref = lambda_ref;

  // Pupil mask: the annulus obstruction_ratio D/2 <= r <= D/2 at the grid nodes. The relative
  // tolerance keeps the nodes on the rim (x = +-D/2 up to rounding) symmetric.
  const double outer = 0.5 * sys.diameter * (1 + 1e-9);
  const double inner = 0.5 * sys.diameter * sys.config.telescope.obstruction_ratio * (1 - 1e-9);
  for (int i = 0; i < grid.n; ++i) {
    const double y = grid.origin + i * grid.step;
    int begin = -1;
    for (int j = 0; j <= grid.n; ++j) {
      bool inside = false;
      if (j < grid.n) {
        const double x = grid.origin + j * grid.step, r = std::hypot(x, y);
        inside = r <= outer && r >= inner;
      }
      if (inside && begin < 0) begin = j;
      if (!inside && begin >= 0) {
        m.runs.push_back({i, begin, j});
        m.pupil_nodes += static_cast<std::size_t>(j - begin);
        begin = -1;
      }
    }
  }
  if (m.pupil_nodes == 0)
    throw std::invalid_argument("ScienceCamera: no grid node inside the pupil");
  m.diffraction_peak = static_cast<double>(m.pupil_nodes) * static_cast<double>(m.pupil_nodes);

  m.fft_n = fftw_friendly_size(static_cast<int>(std::ceil(psf_padding * grid.n - 1e-9)));
  fft_n_ = m.fft_n;
  const int N = m.fft_n, n = grid.n;
  const std::size_t area = static_cast<std::size_t>(N) * N;

  // Every row of `half` starts 64-byte aligned, so each tile of pass 2 has the alignment the
  // plan was made for (a requirement of fftwf_execute_dft on other arrays).
  m.half_stride = (N + 7) / 8 * 8;
  m.tile_rows = std::min(N, kTileRows);
  const int S = m.half_stride, T = m.tile_rows, last = N % T;

  m.directions.resize(static_cast<std::size_t>(directions));
  std::lock_guard<std::mutex> lock(planner_mutex());
  for (Direction& d : m.directions) {
    d.field = allocate_zeroed(static_cast<std::size_t>(n) * N);
    d.half = allocate_zeroed(static_cast<std::size_t>(N) * S);
    d.tile = allocate_zeroed(static_cast<std::size_t>(T) * N);
    d.le_sum.assign(area, 0.0);
    const int length[1] = {N};
    // Pass 1: n rows of length N (stride 1, distance N) -> transposed (stride S, distance 1).
    d.rows_pass = fftwf_plan_many_dft(1, length, n, d.field.get(), nullptr, 1, N, d.half.get(),
                                      nullptr, S, 1, FFTW_FORWARD, kPlannerFlags);
    // Pass 2: T rows of `half` (the original columns; stride 1, distance S) -> the tile.
    d.tile_pass = fftwf_plan_many_dft(1, length, T, d.half.get(), nullptr, 1, S, d.tile.get(),
                                      nullptr, 1, N, FFTW_FORWARD, kPlannerFlags);
    if (last > 0)
      d.last_tile_pass = fftwf_plan_many_dft(1, length, last, d.half.get(), nullptr, 1, S,
                                             d.tile.get(), nullptr, 1, N, FFTW_FORWARD,
                                             kPlannerFlags);
    if (!d.rows_pass || !d.tile_pass || (last > 0 && !d.last_tile_pass))
      throw std::runtime_error("ScienceCamera: FFTW could not plan the " + std::to_string(N) +
                               "^2 transform");
  }
}

ScienceCamera::~ScienceCamera() {
  if (!impl_) return;
  std::lock_guard<std::mutex> lock(planner_mutex());
  for (Direction& d : impl_->directions) {
    if (d.rows_pass) fftwf_destroy_plan(d.rows_pass);
    if (d.tile_pass) fftwf_destroy_plan(d.tile_pass);
    if (d.last_tile_pass) fftwf_destroy_plan(d.last_tile_pass);
  }
}

FrameStrehl ScienceCamera::add_frame(int k, const double* residual_phase, bool accumulate) {
  Impl& m = *impl_;
  m.check_direction(k, "add_frame");
  if (!residual_phase) throw std::invalid_argument("ScienceCamera::add_frame: null phase");
  Direction& d = m.directions[static_cast<std::size_t>(k)];
  const int N = m.fft_n, n = m.grid.n;

  // field = P exp(i phi lambda_ref / lambda) on the pupil nodes; everything else stays zero.
  const double scale = m.phase_scale;
  for (const PupilRun& r : m.runs) {
    const double* phase = residual_phase + static_cast<std::size_t>(r.row) * n;
    fftwf_complex* out = d.field.get() + static_cast<std::size_t>(r.row) * N;
    for (int j = r.begin; j < r.end; ++j) {
      float s, c;
      sincosf(static_cast<float>(phase[j] * scale), &s, &c);
      out[j][0] = c;
      out[j][1] = s;
    }
  }
  fftwf_execute(d.rows_pass);

  // Pass 2 tile by tile, each tile's intensities taken while it is in cache.
  float peak = 0;
  double le_peak = d.le_peak;
  const int S = m.half_stride, T = m.tile_rows;
  for (int kx = 0; kx < N; kx += T) {
    const int rows = std::min(T, N - kx);
    fftwf_execute_dft(rows == T ? d.tile_pass : d.last_tile_pass,
                      d.half.get() + static_cast<std::size_t>(kx) * S, d.tile.get());
    accumulate_intensity(reinterpret_cast<const float*>(d.tile.get()),
                         static_cast<std::ptrdiff_t>(rows) * N,
                         accumulate ? d.le_sum.data() + static_cast<std::size_t>(kx) * N : nullptr,
                         peak, le_peak);
  }
  if (accumulate) d.le_peak = le_peak;

  const double variance_ref = m.variance(residual_phase);
  const double sigma2 = variance_ref * scale * scale;
  if (accumulate) {
    d.variance_sum += sigma2;
    ++d.frames;
  }
  FrameStrehl f;
  f.strehl = peak / m.diffraction_peak;
  f.marechal = std::exp(-sigma2);
  f.rms_nm = std::sqrt(variance_ref) * m.lambda_ref / (2 * kPi) * 1e9;
  return f;
}

double ScienceCamera::long_exposure_strehl(int k) const {
  impl_->check_direction(k, "long_exposure_strehl");
  const Direction& d = impl_->directions[static_cast<std::size_t>(k)];
  if (d.frames == 0) return 0;
  return d.le_peak / d.frames / impl_->diffraction_peak;
}

double ScienceCamera::long_exposure_marechal(int k) const {
  impl_->check_direction(k, "long_exposure_marechal");
  const Direction& d = impl_->directions[static_cast<std::size_t>(k)];
  if (d.frames == 0) return 0;
  return std::exp(-d.variance_sum / d.frames);
}

int ScienceCamera::accumulated_frames(int k) const {
  impl_->check_direction(k, "accumulated_frames");
  return impl_->directions[static_cast<std::size_t>(k)].frames;
}

std::vector<float> ScienceCamera::long_exposure_psf(int k) const {
  impl_->check_direction(k, "long_exposure_psf");
  const Direction& d = impl_->directions[static_cast<std::size_t>(k)];
  const int N = fft_n_, c = N / 2;
  const std::size_t area = static_cast<std::size_t>(N) * N;
  std::vector<float> psf(area, 0.0f);
  if (d.frames == 0) return psf;
  const double norm = 1.0 / (d.frames * impl_->diffraction_peak);
  // le_sum is [kx][ky]; the PSF is row-major [y][x] with zero frequency at (N/2, N/2).
  for (int kx = 0; kx < N; ++kx) {
    const int x = (kx + c) % N;
    for (int ky = 0; ky < N; ++ky) {
      const int y = (ky + c) % N;
      psf[static_cast<std::size_t>(y) * N + x] =
          static_cast<float>(d.le_sum[static_cast<std::size_t>(kx) * N + ky] * norm);
    }
  }
  return psf;
}

double ScienceCamera::phase_variance(const double* phase) const {
  if (!phase) throw std::invalid_argument("ScienceCamera::phase_variance: null phase");
  return impl_->variance(phase);
}

void ScienceCamera::reset() {
  for (Direction& d : impl_->directions) {
    std::fill(d.le_sum.begin(), d.le_sum.end(), 0.0);
    d.le_peak = 0;
    d.variance_sum = 0;
    d.frames = 0;
  }
}

}  // namespace fewha::sim
