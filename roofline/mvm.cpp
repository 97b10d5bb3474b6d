#include "roofline/mvm.hpp"

#include <omp.h>

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <stdexcept>

#include "core/atomic_file.hpp"
#include "core/progress.hpp"
#include "core/prior.hpp"
#include "core/tomography.hpp"
#include "kernels/bilinear.hpp"
#include "roofline/machine_info.hpp"

namespace fewha {

namespace {

using clock_type = std::chrono::steady_clock;
double seconds_since(clock_type::time_point t0) {
  return std::chrono::duration<double>(clock_type::now() - t0).count();
}

constexpr char kMagic[8] = {'F', 'E', 'W', 'H', 'A', 'M', 'V', 'M'};
constexpr std::uint32_t kVersion = 1;
constexpr std::size_t kHeaderBytes = 512;
// Header layout (byte offsets); text fields are NUL-padded.
constexpr std::size_t kOffVersion = 8, kOffHeaderBytes = 12, kOffRows = 16, kOffCols = 24,
                      kOffFingerprint = 32, kOffThreads = 40, kOffTimings = 48,
                      kOffConfigName = 88, kOffCommit = 152, kOffFlags = 216;
constexpr std::size_t kNameBytes = 64, kCommitBytes = 64, kFlagsBytes = 256;

template <class V>
void put(char* header, std::size_t offset, V value) {
  std::memcpy(header + offset, &value, sizeof(V));
}
template <class V>
V get(const char* header, std::size_t offset) {
  V value;
  std::memcpy(&value, header + offset, sizeof(V));
  return value;
}
void put_text(char* header, std::size_t offset, std::size_t size, const std::string& text) {
  std::memcpy(header + offset, text.data(), std::min(size - 1, text.size()));
}
std::string get_text(const char* header, std::size_t offset, std::size_t size) {
  const char* p = header + offset;
  return std::string(p, strnlen(p, size - 1));
}

std::string build_flags() {
  return std::string(FEWHA_CXX_FLAGS) + " (Eigen SIMD: " + Eigen::SimdInstructionSetsInUse() + ")";
}

// One float64 reference operator per OpenMP thread (Tomography keeps internal buffers).
std::vector<std::unique_ptr<Tomography<double>>> operators_per_thread(const System& sys) {
  const std::vector<double> prior = make_prior(sys);
  std::vector<std::unique_ptr<Tomography<double>>> ops;
  for (int t = 0; t < omp_get_max_threads(); ++t)
    ops.push_back(std::make_unique<Tomography<double>>(sys, prior, sys.config.reconstructor.alpha,
                                                       reference_kernels<double>()));
  return ops;
}

// Runs body(thread, j) for j in [0, count) over the OpenMP threads, reporting progress from
// thread 0 (the counter is shared).
template <class Body>
void parallel_for_with_progress(std::size_t count, const char* phase,
                                const MvmProgressFn& progress, Body body) {
  std::atomic<std::size_t> done{0};
  const long long n = static_cast<long long>(count);
#pragma omp parallel for schedule(dynamic, 8)
  for (long long j = 0; j < n; ++j) {
    body(omp_get_thread_num(), static_cast<std::size_t>(j));
    const std::size_t d = ++done;
    if (progress && omp_get_thread_num() == 0) progress(phase, static_cast<double>(d), n);
  }
  if (progress) progress(phase, static_cast<double>(n), static_cast<double>(n));
}

// The rows of thread t of `threads` (the same static partition in apply and first touch).
std::pair<std::size_t, std::size_t> row_range(std::size_t rows, int t, int threads) {
  return {rows * t / threads, rows * (t + 1) / threads};
}

}  // namespace

double cholesky_flops(double n) { return n * n * n / 3.0; }
double triangular_solves_flops(double n, double rhs) { return 2.0 * n * n * rhs; }

MvmProgressFn mvm_progress_printer() {
  // One line of the common printer (core/progress.hpp) per phase; work in the phase's units.
  struct State {
    std::string phase;
    std::unique_ptr<Progress> line;
  };
  auto state = std::make_shared<State>();
  return [state](const std::string& phase, double done, double total) {
    if (phase != state->phase || !state->line) {
      state->line.reset();  // finishes the previous phase's line
      state->phase = phase;
      state->line = std::make_unique<Progress>("[mvm] " + phase, std::llround(total));
    }
    state->line->update(std::llround(done));
    if (done >= total) state->line->finish();
  };
}

std::uint64_t config_fingerprint(const Config& cfg) {
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a 64
  for (unsigned char ch : dump_toml(cfg)) {
    h ^= ch;
    h *= 1099511628211ull;
  }
  return h;
}

void blocked_cholesky_lower(Eigen::MatrixXd& a, int block, const MvmProgressFn& progress) {
  using Eigen::Index;
  const Index n = a.rows();
  if (a.cols() != n) throw std::invalid_argument("blocked_cholesky_lower: matrix is not square");
  if (block < 1) throw std::invalid_argument("blocked_cholesky_lower: block must be >= 1");
  const double total = cholesky_flops(static_cast<double>(n));
  const Index tile = 256;  // columns per task of the trailing update
  for (Index k = 0; k < n; k += block) {
    const Index kb = std::min<Index>(block, n - k), m = n - k - kb;
    // Diagonal block: A11 = L11 L11^T.
    Eigen::Ref<Eigen::MatrixXd> a11 = a.block(k, k, kb, kb);
    Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>> llt(a11);
    if (llt.info() != Eigen::Success)
      throw std::runtime_error("blocked_cholesky_lower: not positive definite (block at column " +
                               std::to_string(k) + ")");
    if (m > 0) {
      // Panel: L21 = A21 L11^-T, row chunks in parallel.
      const Index row_chunk = 512, chunks = (m + row_chunk - 1) / row_chunk;
#pragma omp parallel for schedule(dynamic, 1)
      for (Index c = 0; c < chunks; ++c) {
        const Index r0 = c * row_chunk, h = std::min(row_chunk, m - r0);
        Eigen::Ref<Eigen::MatrixXd> panel = a.block(k + kb + r0, k, h, kb);
        a11.triangularView<Eigen::Lower>().transpose().solveInPlace<Eigen::OnTheRight>(panel);
      }
      // Trailing update of the lower part: A22 -= L21 L21^T, one GEMM per column tile (rows
      // from the tile's diagonal down; Eigen's GEMM runs serially inside the parallel loop).
      const auto l21 = a.block(k + kb, k, m, kb);
      const Index tiles = (m + tile - 1) / tile;
#pragma omp parallel for schedule(dynamic, 1)
      for (Index t = 0; t < tiles; ++t) {
        const Index c0 = t * tile, w = std::min(tile, m - c0);
        a.block(k + kb + c0, k + kb + c0, m - c0, w).noalias() -=
            l21.middleRows(c0, m - c0) * l21.middleRows(c0, w).transpose();
      }
    }
    if (progress) progress("Cholesky M = L L^T", total - cholesky_flops(static_cast<double>(m)), total);
  }
}

void solve_cholesky_multiple_rhs(const Eigen::MatrixXd& l, Eigen::MatrixXd& rhs, int chunk,
                                 const MvmProgressFn& progress) {
  if (l.rows() != l.cols() || rhs.rows() != l.rows())
    throw std::invalid_argument("solve_cholesky_multiple_rhs: shapes do not match");
  const std::size_t m = rhs.cols(), w = std::max(1, chunk), chunks = (m + w - 1) / w;
  parallel_for_with_progress(chunks, "solves Y = M^-1 H", progress, [&](int, std::size_t c) {
    const std::size_t c0 = c * w, width = std::min(w, m - c0);
    Eigen::Ref<Eigen::MatrixXd> block = rhs.middleCols(c0, width);
    // Rows above the block's first non-zero stay zero in L z = h, so the forward solve starts
    // there (an actuator of DM l only reaches layer l's coefficients).
    Eigen::Index first = block.rows();
    for (Eigen::Index j = 0; j < block.cols(); ++j)
      for (Eigen::Index i = 0; i < first; ++i)
        if (block(i, j) != 0.0) {
          first = i;
          break;
        }
    if (first < block.rows()) {
      const Eigen::Index tail = block.rows() - first;
      Eigen::Ref<Eigen::MatrixXd> lower_rows = block.bottomRows(tail);
      l.bottomRightCorner(tail, tail).triangularView<Eigen::Lower>().solveInPlace(lower_rows);
    }                                                                   // L z = h
    l.triangularView<Eigen::Lower>().transpose().solveInPlace(block);  // L^T y = z
  });
}

MvmReconstructor MvmReconstructor::build(const System& sys, const MvmProgressFn& progress) {
  const std::size_t n = sys.n_coeffs, n_act = sys.n_actuators, n_s = sys.n_slopes;
  if (sys.dms.size() != sys.layers.size())
    throw std::invalid_argument("MvmReconstructor: F needs one DM per layer");
  MvmReconstructor r;
  r.rows_ = n_act;
  r.cols_ = n_s;
  r.fingerprint_ = config_fingerprint(sys.config);
  r.config_name_ = sys.config.name;
  r.built_commit_ = build_commit();
  r.built_flags_ = build_flags();
  r.built_threads_ = omp_get_max_threads();
  auto ops = operators_per_thread(sys);

  // 1. M column by column: M e_j.
  auto t0 = clock_type::now();
  Eigen::MatrixXd m_dense(n, n);
  {
    std::vector<std::vector<double>> unit(ops.size(), std::vector<double>(n, 0.0));
    parallel_for_with_progress(n, "assemble M (n x apply_M)", progress,
                               [&](int t, std::size_t j) {
                                 unit[t][j] = 1.0;
                                 ops[t]->apply_M(unit[t].data(), m_dense.col(j).data());
                                 unit[t][j] = 0.0;
                               });
  }
  r.timings_.assemble_M = seconds_since(t0);

  // 2. M = L L^T.
  t0 = clock_type::now();
  blocked_cholesky_lower(m_dense, 384, progress);
  r.timings_.cholesky = seconds_since(t0);

  // 3. H = W^-T F^T: column k is the adjoint fitting of actuator k's unit command.
  t0 = clock_type::now();
  Eigen::MatrixXd h(n, n_act);
  {
    std::vector<std::vector<double>> nodal(ops.size(), std::vector<double>(n, 0.0));
    std::vector<std::vector<double>> unit(ops.size(), std::vector<double>(n_act, 0.0));
    parallel_for_with_progress(n_act, "right-hand sides W^-T F^T", progress,
                               [&](int t, std::size_t k) {
                                 std::size_t l = 0;
                                 while (l + 1 < sys.dms.size() && sys.dms[l + 1].offset <= k) ++l;
                                 const LayerGrid& layer = sys.layers[l];
                                 double* f = nodal[t].data();
                                 unit[t][k] = 1.0;
                                 kernels::bilinear_adjoint_add(sys.layer_to_dm[l],
                                                               unit[t].data() + sys.dms[l].offset,
                                                               f + layer.offset);
                                 unit[t][k] = 0.0;
                                 ops[t]->nodal_to_wavelet(f, h.col(k).data());
                                 std::fill(f + layer.offset, f + layer.offset + layer.size(), 0.0);
                               });
  }
  r.timings_.rhs = seconds_since(t0);

  // 4. Y = L^-T L^-1 H.
  t0 = clock_type::now();
  solve_cholesky_multiple_rhs(m_dense, h, 64, progress);
  r.timings_.solve = seconds_since(t0);
  m_dense.resize(0, 0);  // free L before R is allocated

  // 5. Row k of R = (C^-1 A W^-1 y_k)^T, in float32.
  t0 = clock_type::now();
  r.allocate_first_touch();
  {
    std::vector<std::vector<double>> nodal(ops.size(), std::vector<double>(n));
    std::vector<std::vector<double>> slopes(ops.size(), std::vector<double>(n_s));
    parallel_for_with_progress(n_act, "rows of R = C^-1 A W^-1 Y", progress,
                               [&](int t, std::size_t k) {
                                 ops[t]->wavelet_to_nodal(h.col(k).data(), nodal[t].data());
                                 ops[t]->tomography(nodal[t].data(), slopes[t].data());
                                 ops[t]->noise_weight(slopes[t].data(), slopes[t].data());
                                 float* row = r.matrix_.get() + k * n_s;
                                 for (std::size_t i = 0; i < n_s; ++i)
                                   row[i] = static_cast<float>(slopes[t][i]);
                               });
  }
  r.timings_.rows = seconds_since(t0);
  return r;
}

void MvmReconstructor::allocate_first_touch() {
  // Uninitialised allocation, then each thread touches the rows it will multiply (first-touch
  // page placement on multi-socket nodes).
  matrix_.reset(new float[rows_ * cols_]);
  const int threads = omp_get_max_threads();
#pragma omp parallel num_threads(threads)
  {
    const auto [r0, r1] = row_range(rows_, omp_get_thread_num(), threads);
    std::fill(matrix_.get() + r0 * cols_, matrix_.get() + r1 * cols_, 0.f);
  }
}

void MvmReconstructor::save(const std::string& path) const {
  char header[kHeaderBytes] = {};
  std::memcpy(header, kMagic, sizeof kMagic);
  put<std::uint32_t>(header, kOffVersion, kVersion);
  put<std::uint32_t>(header, kOffHeaderBytes, static_cast<std::uint32_t>(kHeaderBytes));
  put<std::uint64_t>(header, kOffRows, rows_);
  put<std::uint64_t>(header, kOffCols, cols_);
  put<std::uint64_t>(header, kOffFingerprint, fingerprint_);
  put<std::int32_t>(header, kOffThreads, built_threads_);
  const double t[5] = {timings_.assemble_M, timings_.cholesky, timings_.rhs, timings_.solve,
                       timings_.rows};
  std::memcpy(header + kOffTimings, t, sizeof t);
  put_text(header, kOffConfigName, kNameBytes, config_name_);
  put_text(header, kOffCommit, kCommitBytes, built_commit_);
  put_text(header, kOffFlags, kFlagsBytes, built_flags_);
  // Streamed (the matrix is gigabytes on MAORY) through the shared output helper.
  OutputGroup out;
  out.add_written(path, [&](int fd) {
    return write_all(fd, header, kHeaderBytes) &&
           write_all(fd, matrix_.get(), rows_ * cols_ * sizeof(float));
  });
  out.commit();
}

MvmReconstructor MvmReconstructor::load(const std::string& path, const System& sys) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot open the MVM cache " + path);
  char header[kHeaderBytes];
  in.read(header, kHeaderBytes);
  if (!in || std::memcmp(header, kMagic, sizeof kMagic) != 0)
    throw std::runtime_error(path + " is not an MVM cache (bad magic)");
  if (get<std::uint32_t>(header, kOffVersion) != kVersion ||
      get<std::uint32_t>(header, kOffHeaderBytes) != kHeaderBytes)
    throw std::runtime_error(path + ": MVM cache version " +
                             std::to_string(get<std::uint32_t>(header, kOffVersion)) +
                             ", this build reads version " + std::to_string(kVersion));
  MvmReconstructor r;
  r.rows_ = get<std::uint64_t>(header, kOffRows);
  r.cols_ = get<std::uint64_t>(header, kOffCols);
  r.fingerprint_ = get<std::uint64_t>(header, kOffFingerprint);
  r.config_name_ = get_text(header, kOffConfigName, kNameBytes);
  if (r.rows_ != sys.n_actuators || r.cols_ != sys.n_slopes)
    throw std::runtime_error(path + ": cached R is " + std::to_string(r.rows_) + " x " +
                             std::to_string(r.cols_) + " (config \"" + r.config_name_ +
                             "\"), the system needs " + std::to_string(sys.n_actuators) + " x " +
                             std::to_string(sys.n_slopes));
  const std::uint64_t want = config_fingerprint(sys.config);
  if (r.fingerprint_ != want)
    throw std::runtime_error(path + ": cached R was built for another configuration (\"" +
                             r.config_name_ + "\", fingerprint " + std::to_string(r.fingerprint_) +
                             "; this one is \"" + sys.config.name + "\", " +
                             std::to_string(want) + ")");
  r.built_threads_ = get<std::int32_t>(header, kOffThreads);
  double t[5];
  std::memcpy(t, header + kOffTimings, sizeof t);
  r.timings_ = {t[0], t[1], t[2], t[3], t[4]};
  r.built_commit_ = get_text(header, kOffCommit, kCommitBytes);
  r.built_flags_ = get_text(header, kOffFlags, kFlagsBytes);
  r.allocate_first_touch();
  in.read(reinterpret_cast<char*>(r.matrix_.get()),
          static_cast<std::streamsize>(r.rows_ * r.cols_ * sizeof(float)));
  if (!in) throw std::runtime_error(path + ": MVM cache is truncated");
  return r;
}

void MvmReconstructor::apply(const float* slopes, float* commands) const {
  using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const Eigen::Map<const RowMajor> r(matrix_.get(), rows_, cols_);
  const Eigen::Map<const Eigen::VectorXf> s(slopes, cols_);
  const int threads = omp_get_max_threads();
#pragma omp parallel num_threads(threads) if (threads > 1)
  {
    const auto [r0, r1] = row_range(rows_, omp_get_thread_num(), omp_get_num_threads());
    Eigen::Map<Eigen::VectorXf> a(commands + r0, r1 - r0);
    a.noalias() = r.middleRows(r0, r1 - r0) * s;
  }
}

}  // namespace fewha
