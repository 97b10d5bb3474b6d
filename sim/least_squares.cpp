// The COMPASS-style least-squares reconstructor (see sim/least_squares.hpp): the interaction
// matrix by windowed pokes through the simulator's WFS model, D^T D, its eigen-decomposition by
// LAPACK dsyevd, the command Gram matrix, and the on-disk cache of the eigen-decomposition.
#include "sim/least_squares.hpp"

#include <cblas.h>
#include <lapacke.h>
#include <omp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cctype>
#include <climits>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "core/atomic_file.hpp"
#include "core/npy.hpp"
#include "core/npy_stream.hpp"
#include "core/progress.hpp"
#include "sim/wfs_model.hpp"

namespace fewha::sim {

namespace {

// Bump when anything that determines the cached eigen-decomposition changes without showing in
// the key's text: the WFS or mirror model (sim/wfs_model.cpp), the tip-tilt removal, the cut.
constexpr int kCacheFormat = 3;  // 3: noise-weighted normal matrix
// Entries with |v| <= kRelativeCut * (column max) are dropped from D (and from the raw pokes):
// rounding residue of the telescoping sums, ~1e-17 relative.
constexpr double kRelativeCut = 1e-12;
// Seconds per n^3 of LAPACK dsyevd with eigenvectors, times threads, measured on this machine
// (2-core AMD EPYC VM, OpenBLAS 0.3.21): only for the "this takes ~X s" message.
constexpr double kDsyevdSecondsPerN3Thread = 3.2e-10;  // MAORY n = 6632: 46.8 s, 2 threads

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

using Entries = std::vector<std::pair<int, double>>;  // (row, value), rows ascending

// ---------------------------------------------------------------------------------------------
// Windowed pokes

// Grid samples [first, last] along one plan axis where a DM node has a non-zero weight.
struct SampleRange {
  int first = INT_MAX, last = -1;
  bool empty() const { return last < first; }
};

std::vector<SampleRange> sample_ranges(const kernels::Interp1D& axis, int n_nodes) {
  std::vector<SampleRange> ranges(static_cast<std::size_t>(n_nodes));
  auto reach = [&](int node, int sample) {
    if (node < 0 || node >= n_nodes) return;
    ranges[node].first = std::min(ranges[node].first, sample);
    ranges[node].last = std::max(ranges[node].last, sample);
  };
  for (int j = 0; j < axis.size(); ++j) {
    if (axis.w0[j] != 0) reach(axis.k[j], j);
    if (axis.w1[j] != 0) reach(axis.k[j] + 1, j);
  }
  return ranges;
}

// Weight of DM node `node` at grid sample j (bilinear_apply_add reads k[j] with w0, k[j]+1 with w1).
double node_weight(const kernels::Interp1D& axis, int j, int node) {
  if (axis.k[j] == node) return axis.w0[j];
  if (axis.k[j] + 1 == node) return axis.w1[j];
  return 0.0;
}

// Everything the pokes share: the simulator's grid, sensors and mirrors (one line of sight per
// WFS) and, per WFS and DM, the grid rows / columns each actuator row / column reaches.
struct PokeGeometry {
  const System& sys;
  PhaseGrid grid;
  MirrorSurfaces mirrors;
  std::vector<std::vector<std::vector<SampleRange>>> reach_x, reach_y;  // [wfs][dm][node]
  std::vector<int> active_index;  // n_sub^2: index among the active subapertures, or -1

  PokeGeometry(const System& s, int samples)
      : sys(s), grid(make_phase_grid(s, samples)), mirrors(s, grid) {
    reach_x.resize(sys.wfs.size());
    reach_y.resize(sys.wfs.size());
    for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
      const int k = mirrors.add_line_of_sight(line_of_sight(sys.wfs[g]));
      for (std::size_t m = 0; m < sys.dms.size(); ++m) {
        const kernels::BilinearPlan& plan = mirrors.plan(k, static_cast<int>(m));
        reach_x[g].push_back(sample_ranges(plan.x, sys.dms[m].n_act));
        reach_y[g].push_back(sample_ranges(plan.y, sys.dms[m].n_act));
      }
    }
    active_index.assign(static_cast<std::size_t>(sys.n_sub) * sys.n_sub, -1);
    for (int a = 0; a < sys.sh.n_active(); ++a) active_index[sys.sh.active[a]] = a;
  }
};

// Per-thread scratch, full size but zero outside what the current poke touched.
struct PokeScratch {
  std::vector<double> phase;   // grid.size()
  std::vector<double> fine;    // 2 n_active fine slopes [x; y]
  std::vector<double> coarse;  // NGS slopes
  std::vector<int> touched;    // fine active indices written into `fine`
};

// The raw slopes (no tip-tilt removal) of all WFSs for a unit command on actuator `node` of DM m:
// the same arithmetic as MirrorSurfaces::phase + FineShackHartmann::slopes with the full surface,
// evaluated only on the window where the surface is non-zero (every other slope is exactly 0).
void poke_slopes(const PokeGeometry& geo, int m, int node, PokeScratch& ws, Entries& out) {
  const System& sys = geo.sys;
  const int n = geo.grid.n, s = geo.grid.samples, n_sub = sys.n_sub;
  const int n_active = sys.sh.n_active();
  const int kx = node % sys.dms[m].n_act, ky = node / sys.dms[m].n_act;
  out.clear();
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
    const SampleRange cols = geo.reach_x[g][m][kx], rows = geo.reach_y[g][m][ky];
    if (cols.empty() || rows.empty()) continue;
    const kernels::BilinearPlan& plan = geo.mirrors.plan(static_cast<int>(g), m);
    // The surface: a product of the two 1-D weights, as bilinear_apply_add gives for e_a.
    for (int i = rows.first; i <= rows.last; ++i) {
      const double wy = node_weight(plan.y, i, ky);
      if (wy == 0) continue;
      double* row = ws.phase.data() + static_cast<std::size_t>(i) * n;
      for (int j = cols.first; j <= cols.last; ++j) row[j] = wy * node_weight(plan.x, j, kx);
    }
    // Subaperture (i, j) spans grid nodes [i s, i s + s]: those meeting the window.
    const int i0 = std::max(0, (rows.first - 1) / s), i1 = std::min(n_sub - 1, rows.last / s);
    const int j0 = std::max(0, (cols.first - 1) / s), j1 = std::min(n_sub - 1, cols.last / s);
    for (int i = i0; i <= i1; ++i)
      for (int j = j0; j <= j1; ++j) {
        const int a = geo.active_index[static_cast<std::size_t>(i) * n_sub + j];
        if (a < 0) continue;
        // The simulator's mean gradient (sim/wfs_model.hpp), the same function as the full model.
        const double* top = ws.phase.data() + static_cast<std::size_t>(i) * s * n +
                            static_cast<std::size_t>(j) * s;
        double sx, sy;
        subaperture_mean_gradient(top, n, s, sx, sy);
        ws.fine[a] = sx;
        ws.fine[n_active + a] = sy;
        ws.touched.push_back(a);
      }
    const WavefrontSensor& w = sys.wfs[g];
    const int offset = static_cast<int>(w.slope_offset);
    if (w.is_lgs()) {
      for (int a : ws.touched)  // ascending: the window is scanned row-major
        if (ws.fine[a] != 0) out.emplace_back(offset + a, ws.fine[a]);
      for (int a : ws.touched)
        if (ws.fine[n_active + a] != 0) out.emplace_back(offset + n_active + a, ws.fine[n_active + a]);
    } else {
      // The binning sums zeros for the untouched members, so this equals the full-field result.
      kernels::ngs_bin(sys.ngs_binning, ws.fine.data(), ws.coarse.data());
      for (int k = 0; k < w.n_slopes; ++k)
        if (ws.coarse[k] != 0) out.emplace_back(offset + k, ws.coarse[k]);
    }
    // Clear what this WFS wrote.
    for (int a : ws.touched) ws.fine[a] = ws.fine[n_active + a] = 0.0;
    ws.touched.clear();
    for (int i = rows.first; i <= rows.last; ++i)
      std::fill(ws.phase.begin() + static_cast<std::ptrdiff_t>(i) * n + cols.first,
                ws.phase.begin() + static_cast<std::ptrdiff_t>(i) * n + cols.last + 1, 0.0);
  }
}

// Drops |v| <= kRelativeCut * max |v| in place.
void drop_small(Entries& column) {
  double top = 0;
  for (const auto& e : column) top = std::max(top, std::abs(e.second));
  const double cut = kRelativeCut * top;
  column.erase(std::remove_if(column.begin(), column.end(),
                              [cut](const std::pair<int, double>& e) {
                                return !(std::abs(e.second) > cut);
                              }),
               column.end());
}

// Per LGS, the x and the y rows of the slope vector.
struct LgsBlock {
  std::size_t offset;
  int n_active;
};

// The tip-tilt-removed column (I - T) d for a raw column d: each LGS's mean x and mean y slope
// is subtracted from all its x / y rows. A mean below the cut (interior actuators: the slopes
// of a local bump telescope to zero) is not subtracted, so such a block stays sparse.
void remove_tip_tilt(const Entries& raw, const std::vector<LgsBlock>& blocks, Entries& out) {
  double top = 0;
  for (const auto& e : raw) top = std::max(top, std::abs(e.second));
  out.clear();
  std::size_t p = 0;  // next raw entry
  for (const LgsBlock& b : blocks) {
    for (int axis = 0; axis < 2; ++axis) {
      const int begin = static_cast<int>(b.offset) + axis * b.n_active;
      const int end = begin + b.n_active;
      while (p < raw.size() && raw[p].first < begin) out.push_back(raw[p++]);
      std::size_t q = p;
      double sum = 0;
      while (q < raw.size() && raw[q].first < end) sum += raw[q++].second;
      const double mean = sum / b.n_active;
      if (!(std::abs(mean) > kRelativeCut * top)) {
        while (p < q) out.push_back(raw[p++]);
        continue;
      }
      for (int r = begin; r < end; ++r) {
        const double v = (p < q && raw[p].first == r) ? raw[p++].second : 0.0;
        out.emplace_back(r, v - mean);
      }
    }
  }
  while (p < raw.size()) out.push_back(raw[p++]);
  drop_small(out);
}

// Compressed column-major sparse matrix from its columns.
Eigen::SparseMatrix<double> from_columns(std::size_t n_rows, const std::vector<Entries>& columns) {
  Eigen::SparseMatrix<double> m(static_cast<Eigen::Index>(n_rows),
                                static_cast<Eigen::Index>(columns.size()));
  std::size_t nnz = 0;
  for (const Entries& c : columns) nnz += c.size();
  m.resizeNonZeros(static_cast<Eigen::Index>(nnz));
  auto* outer = m.outerIndexPtr();
  auto* inner = m.innerIndexPtr();
  double* values = m.valuePtr();
  std::size_t k = 0;
  for (std::size_t c = 0; c < columns.size(); ++c) {
    outer[c] = static_cast<int>(k);
    for (const auto& e : columns[c]) {
      inner[k] = e.first;
      values[k++] = e.second;
    }
  }
  outer[columns.size()] = static_cast<int>(k);
  return m;
}

// (I - T) D0 from the columns of D0, assembled in place: the tip-tilt blocks make D ~60 times
// denser than D0 at MAORY (45 M non-zeros), so each column is computed twice (once to count,
// once to fill) rather than held in an intermediate copy.
// (Eigen 3.4's SparseMatrix has no move assignment: the result is built in `m`, not returned.)
void tip_tilt_removed(std::size_t n_rows, const std::vector<Entries>& raw,
                      const std::vector<LgsBlock>& blocks, Eigen::SparseMatrix<double>& m) {
  const long n = static_cast<long>(raw.size());
  std::vector<std::size_t> count(raw.size());
#pragma omp parallel
  {
    Entries column;
#pragma omp for schedule(dynamic, 16)
    for (long j = 0; j < n; ++j) {
      remove_tip_tilt(raw[j], blocks, column);
      count[j] = column.size();
    }
  }
  std::size_t nnz = 0;
  for (std::size_t c : count) nnz += c;
  if (nnz > static_cast<std::size_t>(INT_MAX))
    throw std::runtime_error("LeastSquaresModel: interaction matrix has more than 2^31 non-zeros");
  m.resize(static_cast<Eigen::Index>(n_rows), static_cast<Eigen::Index>(n));
  m.resizeNonZeros(static_cast<Eigen::Index>(nnz));
  auto* outer = m.outerIndexPtr();
  outer[0] = 0;
  for (long j = 0; j < n; ++j) outer[j + 1] = outer[j] + static_cast<int>(count[j]);
  auto* inner = m.innerIndexPtr();
  double* values = m.valuePtr();
#pragma omp parallel
  {
    Entries column;
#pragma omp for schedule(dynamic, 16)
    for (long j = 0; j < n; ++j) {
      remove_tip_tilt(raw[j], blocks, column);
      for (std::size_t k = 0; k < column.size(); ++k) {
        inner[outer[j] + k] = column[k].first;
        values[outer[j] + k] = column[k].second;
      }
    }
  }
}

struct Interaction {
  std::vector<LgsBlock> lgs_blocks;
  std::vector<int> valid;
  Eigen::SparseMatrix<double> raw;  // D0: no tip-tilt removal (n_slopes x n_valid)
  Eigen::SparseMatrix<double> D;    // (I - T) D0
  double seconds = 0;
};

// (An out-parameter: Interaction holds SparseMatrix members, which Eigen 3.4 cannot move.)
void build_interaction(const System& sys, int samples, bool progress, Interaction& result) {
  if (sys.n_actuators > static_cast<std::size_t>(INT_MAX) ||
      sys.n_slopes > static_cast<std::size_t>(INT_MAX))
    throw std::invalid_argument("LeastSquaresModel: system too large for int indices");
  const Clock::time_point t0 = Clock::now();
  result = Interaction{};
  for (const WavefrontSensor& w : sys.wfs)
    if (w.is_lgs()) result.lgs_blocks.push_back({w.slope_offset, w.n_slopes / 2});

  const PokeGeometry geo(sys, samples);
  const long n_act = static_cast<long>(sys.n_actuators);
  std::vector<int> dm_of(sys.n_actuators);
  for (std::size_t m = 0; m < sys.dms.size(); ++m)
    std::fill(dm_of.begin() + static_cast<std::ptrdiff_t>(sys.dms[m].offset),
              dm_of.begin() + static_cast<std::ptrdiff_t>(sys.dms[m].offset + sys.dms[m].size()),
              static_cast<int>(m));

  // One column per actuator, written by whichever thread pokes it: the result does not depend
  // on the schedule or the thread count.
  std::vector<Entries> raw(sys.n_actuators);
  std::atomic<long> done{0};
  Progress bar("LS interaction matrix", n_act, progress);
#pragma omp parallel
  {
    PokeScratch ws;
    ws.phase.assign(geo.grid.size(), 0.0);
    ws.fine.assign(2 * static_cast<std::size_t>(sys.sh.n_active()), 0.0);
    ws.coarse.assign(2 * static_cast<std::size_t>(sys.ngs_binning.n_big_active()), 0.0);
#pragma omp for schedule(dynamic, 16)
    for (long a = 0; a < n_act; ++a) {
      const int m = dm_of[a];
      poke_slopes(geo, m, static_cast<int>(a - static_cast<long>(sys.dms[m].offset)), ws, raw[a]);
      drop_small(raw[a]);
      const long d = ++done;
      if (omp_get_thread_num() == 0) bar.update(d);
    }
  }
  bar.update(n_act);
  bar.finish();
  const double poke_seconds = seconds_since(t0);

  // Valid actuators: seen by some subaperture.
  std::vector<Entries> raw_valid;
  for (long a = 0; a < n_act; ++a)
    if (!raw[a].empty()) {
      result.valid.push_back(static_cast<int>(a));
      raw_valid.push_back(std::move(raw[a]));
    }
  raw.clear();
  from_columns(sys.n_slopes, raw_valid).swap(result.raw);
  tip_tilt_removed(sys.n_slopes, raw_valid, result.lgs_blocks, result.D);
  result.seconds = seconds_since(t0);
  if (progress)
    std::fprintf(stderr,
                 "LS: interaction matrix %zu x %zu (%zu of %zu actuators valid), %ld non-zeros "
                 "(%ld before the LGS tip-tilt removal), %.2f s (pokes %.2f s, assembly %.2f s)\n",
                 sys.n_slopes, result.valid.size(), result.valid.size(), sys.n_actuators,
                 static_cast<long>(result.D.nonZeros()), static_cast<long>(result.raw.nonZeros()),
                 result.seconds, poke_seconds, result.seconds - poke_seconds);
}

// D^T D for D = (I - T) D0 without forming products of D's dense tip-tilt blocks: (I - T) is an
// orthogonal projector, so D^T D = D0^T D0 - sum over LGS blocks b of S_b^T S_b / n_b, with S_b
// the column sums of D0 over block b (2 per LGS: x and y).
Eigen::MatrixXd normal_matrix(const Interaction& in) {
  const Eigen::SparseMatrix<double>& d0 = in.raw;
  const Eigen::Index n = d0.cols();
  const Eigen::SparseMatrix<double, Eigen::RowMajor> rows = d0;
  Eigen::MatrixXd dtd = Eigen::MatrixXd::Zero(n, n);
  // Column j of D0^T D0 = sum over the non-zeros (r, v) of column j of v * row r of D0; each
  // thread owns whole columns, and (i, j) and (j, i) sum the same rows in the same order.
#pragma omp parallel for schedule(dynamic, 8)
  for (Eigen::Index j = 0; j < n; ++j) {
    double* col = dtd.col(j).data();
    for (Eigen::SparseMatrix<double>::InnerIterator e(d0, j); e; ++e) {
      const double v = e.value();
      for (Eigen::SparseMatrix<double, Eigen::RowMajor>::InnerIterator f(rows, e.index()); f; ++f)
        col[f.index()] += v * f.value();
    }
  }
  Eigen::MatrixXd sums = Eigen::MatrixXd::Zero(2 * static_cast<Eigen::Index>(in.lgs_blocks.size()), n);
  for (Eigen::Index j = 0; j < n; ++j)
    for (Eigen::SparseMatrix<double>::InnerIterator e(d0, j); e; ++e)
      for (std::size_t b = 0; b < in.lgs_blocks.size(); ++b) {
        const LgsBlock& blk = in.lgs_blocks[b];
        const std::ptrdiff_t r = e.index() - static_cast<std::ptrdiff_t>(blk.offset);
        if (r >= 0 && r < 2 * blk.n_active)
          sums(2 * static_cast<Eigen::Index>(b) + (r >= blk.n_active ? 1 : 0), j) +=
              e.value() / std::sqrt(static_cast<double>(blk.n_active));
      }
  dtd.noalias() -= sums.transpose() * sums;
  return dtd;
}

struct Decomposition {
  Eigen::VectorXd lambda;
  Eigen::MatrixXd V;
  double gram_seconds = 0, eigen_seconds = 0;
};

Decomposition decompose(const Interaction& in, bool progress) {
  Decomposition out;
  const Eigen::Index n = in.raw.cols();
  Clock::time_point t0 = Clock::now();
  out.V = normal_matrix(in);
  out.gram_seconds = seconds_since(t0);
  const int threads = std::max(1, openblas_get_num_threads());
  if (progress) {
    const double estimate =
        kDsyevdSecondsPerN3Thread * std::pow(static_cast<double>(n), 3) / threads;
    std::fprintf(stderr,
                 "LS: D^T D %ld x %ld in %.2f s; eigen-decomposition of %ld x %ld (LAPACK dsyevd, "
                 "%d threads, no progress reported; this takes ~%.0f s)\n",
                 static_cast<long>(n), static_cast<long>(n), out.gram_seconds,
                 static_cast<long>(n), static_cast<long>(n), threads, std::max(1.0, estimate));
  }
  out.lambda.resize(n);
  t0 = Clock::now();
  if (n > 0) {
    const lapack_int info = LAPACKE_dsyevd(LAPACK_COL_MAJOR, 'V', 'L', static_cast<lapack_int>(n),
                                           out.V.data(), static_cast<lapack_int>(n),
                                           out.lambda.data());
    if (info != 0)
      throw std::runtime_error("LeastSquaresModel: LAPACKE_dsyevd failed, info = " +
                               std::to_string(info));
  }
  out.eigen_seconds = seconds_since(t0);
  if (progress)
    std::fprintf(stderr, "LS: eigen-decomposition done in %.2f s (lambda max %.6g, min %.6g)\n",
                 out.eigen_seconds, n > 0 ? out.lambda(n - 1) : 0.0, n > 0 ? out.lambda(0) : 0.0);
  return out;
}

// ---------------------------------------------------------------------------------------------
// Cache

std::string fnv1a_hex(const std::string& text) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

std::string exact(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

struct CacheFiles {
  std::string json, eigenvectors, eigenvalues, valid;  // full paths
  std::string stem;                                    // ls-<key>
};

CacheFiles cache_files(const std::string& dir, const std::string& key) {
  CacheFiles f;
  // Named by the key alone: configurations with the same geometry and WFS model (maory,
  // maory-high-flux, maory-low-flux) share one model; the JSON records the configuration name.
  f.stem = "ls-" + key;
  const std::filesystem::path base = std::filesystem::path(dir) / f.stem;
  f.json = base.string() + ".json";
  f.eigenvectors = base.string() + ".npy";
  f.eigenvalues = base.string() + "-eigenvalues.npy";
  f.valid = base.string() + "-valid.npy";
  return f;
}

std::string file_name(const std::string& path) {
  return std::filesystem::path(path).filename().string();
}

// Reads the cached decomposition; returns false with `why` on any mismatch or read error.
bool read_cache(const CacheFiles& files, const std::string& key, std::size_t n_slopes,
                const std::vector<int>& valid, Decomposition& out, std::string& why) {
  try {
    if (!std::filesystem::exists(files.json)) {
      why = "no cache file " + files.json;
      return false;
    }
    std::ifstream in(files.json);
    const nlohmann::json j = nlohmann::json::parse(in);
    if (j.at("format").get<int>() != kCacheFormat) {
      why = "cache format " + std::to_string(j.at("format").get<int>()) + ", expected " +
            std::to_string(kCacheFormat);
      return false;
    }
    if (j.at("key").get<std::string>() != key) {
      why = "cache key " + j.at("key").get<std::string>() + " != " + key;
      return false;
    }
    const std::size_t n = valid.size();
    if (j.at("n_valid").get<std::size_t>() != n || j.at("n_slopes").get<std::size_t>() != n_slopes) {
      why = "cache sizes (n_valid " + std::to_string(j.at("n_valid").get<std::size_t>()) +
            ", n_slopes " + std::to_string(j.at("n_slopes").get<std::size_t>()) +
            ") differ from the rebuilt interaction matrix (" + std::to_string(n) + ", " +
            std::to_string(n_slopes) + ")";
      return false;
    }
    const long ln = static_cast<long>(n);
    const NpyArray cached_valid = read_npy(files.valid);
    require_shape(cached_valid, {ln}, files.valid, "valid actuators");
    for (std::size_t i = 0; i < n; ++i)
      if (cached_valid.data[i] != valid[i]) {
        why = "cached valid actuator " + std::to_string(i) + " is " +
              exact(cached_valid.data[i]) + ", the rebuilt one " + std::to_string(valid[i]);
        return false;
      }
    const NpyArray values = read_npy(files.eigenvalues);
    require_shape(values, {ln}, files.eigenvalues, "eigenvalues");
    NpyArray vectors = read_npy(files.eigenvectors);
    require_shape(vectors, {ln, ln}, files.eigenvectors, "eigenvectors");
    if (values.dtype != "float64" || vectors.dtype != "float64") {
      why = "cached eigen-decomposition is not float64";
      return false;
    }
    if (first_non_finite(values) != NpyArray::npos || first_non_finite(vectors) != NpyArray::npos) {
      why = "cached eigen-decomposition has a non-finite value";
      return false;
    }
    for (std::size_t i = 1; i < n; ++i)
      if (values.data[i] < values.data[i - 1]) {
        why = "cached eigenvalues are not ascending";
        return false;
      }
    out.lambda = Eigen::Map<const Eigen::VectorXd>(values.data.data(), ln);
    // Row k of the file is eigenvector k: the file's C order is V's column-major order.
    out.V = Eigen::Map<const Eigen::MatrixXd>(vectors.data.data(), ln, ln);
    return true;
  } catch (const std::exception& e) {
    why = std::string("cache unreadable: ") + e.what();
    return false;
  }
}

void write_cache(const CacheFiles& files, const std::string& key, const System& sys, int samples,
                 const std::vector<int>& valid, std::size_t nnz, double interaction_seconds,
                 const Decomposition& dec) {
  const std::size_t n = valid.size();
  const std::vector<double> valid_d(valid.begin(), valid.end());
  // One group (core/atomic_file.hpp): unique temporaries, removed on an error or a signal, all
  // renamed at commit, the description last.
  OutputGroup group;
  group.add(files.valid, npy_bytes(files.valid, {n}, valid_d.data()));
  group.add(files.eigenvalues, npy_bytes(files.eigenvalues, {n}, dec.lambda.data()));
  // Row k = eigenvector k (of eigenvalue k): V's column-major data as a C-order array, streamed
  // from V without a copy (0.7 GB on MAORY).
  const std::string header = npy_header({n, n}, true);
  const double* v = dec.V.data();
  group.add_written(files.eigenvectors, [&header, v, n](int fd) {
    return write_all(fd, header.data(), header.size()) && write_all(fd, v, n * n * sizeof(double));
  });
  nlohmann::json j;
  j["format"] = kCacheFormat;
  j["key"] = key;
  j["config"] = sys.config.name;
  j["samples_per_subap"] = samples;
  j["n_slopes"] = sys.n_slopes;
  j["n_actuators"] = sys.n_actuators;
  j["n_valid"] = n;
  j["nnz"] = nnz;
  j["interaction_seconds"] = interaction_seconds;
  j["gram_seconds"] = dec.gram_seconds;
  j["eigen_seconds"] = dec.eigen_seconds;
  j["eigenvector_layout"] = "row k of the eigenvectors file is the eigenvector of eigenvalue k";
  j["files"] = {{"eigenvectors", file_name(files.eigenvectors)},
                {"eigenvalues", file_name(files.eigenvalues)},
                {"valid", file_name(files.valid)}};
  group.add(files.json, j.dump(2) + "\n");
  // A reader between the renames finds no description and rebuilds instead of mixing files.
  std::error_code ec;
  std::filesystem::remove(files.json, ec);
  group.commit();
}

}  // namespace

// Noise weighting (a deviation from COMPASS's unweighted LS, docs/simulation.md): the rows of WFS
// g are weighted by (sigma_ref / sigma_g)^2 in D^T W D and D^T W s, sigma_ref the first WFS's.
// Unweighted, the NGSs' few tip-tilt rows are some 1e-4 of D^T D's largest eigenvalue at MAORY
// (an NGS spot is 60 x smaller than an LGS spot), so every cut that keeps the noise down also
// removes the tip-tilt modes and LS left about 640 nm rms of tip-tilt uncorrected.
std::vector<double> slope_noise_weights(const System& sys) {
  std::vector<double> w(sys.n_slopes, 1.0);
  if (sys.wfs.empty() || !(sys.wfs[0].sigma > 0)) return w;
  const double ref = sys.wfs[0].sigma;
  for (const WavefrontSensor& g : sys.wfs) {
    const double r = g.sigma > 0 ? ref / g.sigma : 1.0;
    std::fill(w.begin() + static_cast<std::ptrdiff_t>(g.slope_offset),
              w.begin() + static_cast<std::ptrdiff_t>(g.slope_offset + g.n_slopes), r * r);
  }
  return w;
}

// The decomposition of D^T W D: the tip-tilt formula of normal_matrix holds for W^(1/2) D0, since
// W is constant on every LGS block and so commutes with (I - T).
Decomposition decompose_weighted(const Interaction& in, const std::vector<double>& weights,
                                 bool progress) {
  Interaction weighted;
  weighted.lgs_blocks = in.lgs_blocks;
  Eigen::VectorXd root(static_cast<Eigen::Index>(weights.size()));
  for (std::size_t i = 0; i < weights.size(); ++i) root(static_cast<Eigen::Index>(i)) = std::sqrt(weights[i]);
  weighted.raw = root.asDiagonal() * in.raw;
  return decompose(weighted, progress);
}

// ---------------------------------------------------------------------------------------------

LeastSquaresModel::LeastSquaresModel(const System& sys, int samples_per_subap, bool progress) {
  Interaction in;
  build_interaction(sys, samples_per_subap, progress, in);
  weights_ = slope_noise_weights(sys);
  Decomposition dec = decompose_weighted(in, weights_, progress);
  n_slopes_ = sys.n_slopes;
  n_actuators_ = sys.n_actuators;
  for (const LgsBlock& b : in.lgs_blocks) lgs_blocks_.emplace_back(b.offset, b.n_active);
  valid_ = std::move(in.valid);
  D_.swap(in.D);
  raw_.swap(in.raw);
  lambda_ = std::move(dec.lambda);
  V_ = std::move(dec.V);
}

LeastSquaresModel LeastSquaresModel::load_or_build(const System& sys, int samples_per_subap,
                                                   const std::string& cache_dir, bool progress,
                                                   bool* from_cache) {
  if (from_cache) *from_cache = false;
  // D is rebuilt every time (seconds even at MAORY); only its eigen-decomposition is cached.
  Interaction in;
  build_interaction(sys, samples_per_subap, progress, in);
  LeastSquaresModel model;
  model.n_slopes_ = sys.n_slopes;
  model.n_actuators_ = sys.n_actuators;
  for (const LgsBlock& b : in.lgs_blocks) model.lgs_blocks_.emplace_back(b.offset, b.n_active);
  model.valid_ = in.valid;
  model.weights_ = slope_noise_weights(sys);
  model.D_.swap(in.D);  // decompose() below needs only in.raw
  model.raw_ = in.raw;

  const std::string key = cache_key(sys, samples_per_subap);
  const CacheFiles files = cache_files(cache_dir, key);
  bool cache_usable = !cache_dir.empty();
  if (cache_usable) {
    std::error_code ec;
    std::filesystem::create_directories(cache_dir, ec);
    if (ec || !std::filesystem::is_directory(cache_dir)) {
      std::fprintf(stderr, "LS: warning: cannot create the cache directory %s (%s); continuing "
                   "without a cache\n", cache_dir.c_str(), ec.message().c_str());
      cache_usable = false;
    }
  }
  Decomposition dec;
  if (cache_usable) {
    const Clock::time_point t0 = Clock::now();
    std::string why;
    if (read_cache(files, key, sys.n_slopes, model.valid_, dec, why)) {
      if (progress)
        std::fprintf(stderr, "LS: eigen-decomposition of %zu x %zu loaded from %s in %.2f s\n",
                     model.valid_.size(), model.valid_.size(), files.eigenvectors.c_str(),
                     seconds_since(t0));
      model.lambda_ = std::move(dec.lambda);
      model.V_ = std::move(dec.V);
      if (from_cache) *from_cache = true;
      return model;
    }
    if (progress) std::fprintf(stderr, "LS: %s; building the eigen-decomposition\n", why.c_str());
  }
  dec = decompose_weighted(in, model.weights_, progress);
  if (cache_usable) {
    const Clock::time_point t0 = Clock::now();
    try {
      write_cache(files, key, sys, samples_per_subap, model.valid_,
                  static_cast<std::size_t>(model.D_.nonZeros()), in.seconds, dec);
      if (progress)
        std::fprintf(stderr, "LS: cache written to %s (%.2f s)\n", files.json.c_str(),
                     seconds_since(t0));
    } catch (const std::exception& e) {
      std::fprintf(stderr, "LS: warning: cannot write the cache (%s); continuing without it\n",
                   e.what());
    }
  }
  model.lambda_ = std::move(dec.lambda);
  model.V_ = std::move(dec.V);
  return model;
}

std::string LeastSquaresModel::cache_key(const System& sys, int samples_per_subap) {
  std::ostringstream t;
  t << "fewha least-squares cache format " << kCacheFormat << "\n";
  t << "samples_per_subap " << samples_per_subap << "\n";
  t << "diameter " << exact(sys.diameter) << " n_sub " << sys.n_sub << " obstruction "
    << exact(sys.config.telescope.obstruction_ratio) << "\n";
  t << "active";
  for (int a : sys.sh.active) t << " " << a;
  t << "\n";
  for (const WavefrontSensor& w : sys.wfs)
    t << "wfs " << (w.is_lgs() ? "lgs" : "ngs") << " " << exact(w.theta_x) << " "
      << exact(w.theta_y) << " " << exact(w.height) << " " << w.n_slopes << " " << w.slope_offset
      << "\n";
  for (const DmGrid& d : sys.dms)
    t << "dm " << exact(d.altitude) << " " << d.n_act << " " << exact(d.pitch) << "\n";
  t << "ngs n_sub " << sys.config.ngs.n_sub << "\n";
  // The relative weights, not the sigmas: the same flux ratio shares one model.
  t << "noise weights";
  for (const WavefrontSensor& w : sys.wfs)
    t << " " << exact(w.sigma > 0 && sys.wfs[0].sigma > 0
                          ? (sys.wfs[0].sigma / w.sigma) * (sys.wfs[0].sigma / w.sigma)
                          : 1.0);
  t << "\n";
  return fnv1a_hex(t.str());
}

int LeastSquaresModel::modes_kept(double condition) const {
  if (!(condition >= 1))
    throw std::invalid_argument("LeastSquaresModel: condition " + exact(condition) +
                                " must be >= 1");
  const Eigen::Index n = lambda_.size();
  if (n == 0 || !(lambda_(n - 1) > 0)) return 0;
  const double floor = lambda_(n - 1) / condition;
  int kept = 0;
  for (Eigen::Index i = 0; i < n; ++i)
    if (lambda_(i) >= floor) ++kept;
  return kept;
}

Eigen::MatrixXf LeastSquaresModel::command_gram(double condition) const {
  const int kept = modes_kept(condition);
  const Eigen::Index n = lambda_.size();
  if (kept == 0) return Eigen::MatrixXf::Zero(n, n);
  // G = W W^T with W = V_kept diag(1/sqrt(lambda)): the kept modes are the last `kept` columns.
  Eigen::MatrixXd w = V_.rightCols(kept);
  for (int k = 0; k < kept; ++k) w.col(k) /= std::sqrt(lambda_(n - kept + k));
  Eigen::MatrixXd g(n, n);
  cblas_dsyrk(CblasColMajor, CblasLower, CblasNoTrans, static_cast<int>(n), kept, 1.0, w.data(),
              static_cast<int>(n), 0.0, g.data(), static_cast<int>(n));
  Eigen::MatrixXf out(n, n);
  for (Eigen::Index j = 0; j < n; ++j)
    for (Eigen::Index i = j; i < n; ++i) out(i, j) = out(j, i) = static_cast<float>(g(i, j));
  return out;
}

void LeastSquaresModel::apply_noise_weights(float* slopes) const {
  for (std::size_t i = 0; i < weights_.size(); ++i) slopes[i] *= static_cast<float>(weights_[i]);
}

void LeastSquaresModel::remove_lgs_tip_tilt(float* slopes) const {
  for (const auto& [offset, n_active] : lgs_blocks_)
    for (int axis = 0; axis < 2; ++axis) {
      float* s = slopes + offset + static_cast<std::size_t>(axis) * n_active;
      double sum = 0;
      for (int i = 0; i < n_active; ++i) sum += s[i];
      const float mean = static_cast<float>(sum / n_active);
      for (int i = 0; i < n_active; ++i) s[i] -= mean;
    }
}

}  // namespace fewha::sim
