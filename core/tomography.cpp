#include "core/tomography.hpp"

#include <algorithm>
#include <cstring>

#include "core/markers.hpp"
#include "roofline/kernel_costs.hpp"

namespace fewha {

namespace {

template <class T>
void scale_rows(int n, int r0, int r1, T factor, T* out) {
  const std::size_t b = static_cast<std::size_t>(r0) * n, e = static_cast<std::size_t>(r1) * n;
  for (std::size_t i = b; i < e; ++i) out[i] *= factor;
}

}  // namespace

template <class T>
Tomography<T>::Tomography(const System& sys, std::vector<double> prior, double alpha,
                          const KernelTable<T>& kernels)
    : sys_(sys), k_(kernels), prior_(prior.begin(), prior.end()), alpha_(alpha) {
  nodal_.resize(sys.n_coeffs);
  gathered_.resize(sys.n_coeffs);
  scratch_slopes_.resize(2 * static_cast<std::size_t>(sys.sh.n_active()));
  scratch_fine_.resize(2 * static_cast<std::size_t>(sys.sh.n_active()));
  slopes_.resize(sys.n_slopes);
  pupil_.assign(sys.wfs.size(), AlignedVector<T>(sys.pupil_size()));
  fine_slopes_.resize(sys.wfs.size());
  for (std::size_t g = 0; g < sys.wfs.size(); ++g)
    if (!sys.wfs[g].is_lgs()) fine_slopes_[g].resize(2 * static_cast<std::size_t>(sys.sh.n_active()));
  for (const LayerGrid& l : sys.layers) dwt_work_.emplace_back(kernels::dwt2_work_size(l.n));
  shared_.reserve(std::max(sys.n_coeffs, sys.n_slopes));
}

// ---- the schedule ----------------------------------------------------------------------------

template <class T>
OperatorSchedule Tomography<T>::build_schedule(int threads) const {
  OperatorSchedule s;
  s.threads = threads;
  const Split rows = row_split(k_.strategy);
  const int n_layers = static_cast<int>(sys_.layers.size());
  const int n_wfs = static_cast<int>(sys_.wfs.size());
  std::vector<WorkUnit> u;
  auto phase = [&](const char* name, Split split) {
    PhasePartition p = partition_phase(name, u, threads, split);
    u.clear();
    return p;
  };

  // DWTs. Coarse levels m < kSplitFrom of a layer: 24 m^2 FLOPs per level.
  int max_n = 1;
  for (const LayerGrid& l : sys_.layers) max_n = std::max(max_n, l.n);
  for (int m = kSplitFrom; m <= max_n; m *= 2) s.fine_levels.push_back(m);
  for (int l = 0; l < n_layers; ++l) {
    double flops = 0;
    for (int m = std::min(sys_.layers[l].n, kSplitFrom / 2); m >= 2; m /= 2) flops += 24.0 * m * m;
    u.push_back({l, 0, flops});
  }
  s.inverse_coarse = phase("W^-1 coarse levels", Split::by_sequence);
  s.forward_coarse = s.inverse_coarse;
  s.forward_coarse.name = "W^-T coarse levels";
  for (int m : s.fine_levels) {
    const std::string level = " m=" + std::to_string(m);
    auto pass = [&](const char* name, bool pairs) {
      for (int l = 0; l < n_layers; ++l)
        if (sys_.layers[l].n >= m)
          for (int y = 0; y < (pairs ? m / 2 : m); ++y)
            u.push_back({l, y, dwt_pass_row_flops(m, pairs)});
      return phase((name + level).c_str(), rows);
    };
    s.inverse_columns.push_back(pass("W^-1 columns", false));
    s.inverse_rows.push_back(pass("W^-1 rows", false));
    s.forward_rows.push_back(pass("W^-T rows", false));
    s.forward_columns.push_back(pass("W^-T columns", true));
  }
  // The coefficient vector in blocks: 3 FLOPs an element (scaling and prior term).
  for (std::size_t b = 0; b * kVectorBlock < sys_.n_coeffs; ++b)
    u.push_back({0, static_cast<int>(b),
                 3.0 * std::min(kVectorBlock, sys_.n_coeffs - b * kVectorBlock)});
  s.coefficients = phase("coefficients (1/delta, alpha D c)", Split::by_sequence);

  // WFSs: pupil rows, subaperture rows, whole WFSs, corner rows.
  auto pupil_units = [&](bool from_dms) {
    for (int g = 0; g < n_wfs; ++g) {
      std::vector<double> row(sys_.pupil_n, 0.0);
      for (const auto& plan : from_dms ? sys_.dm_to_pupil[g] : sys_.layer_to_pupil[g]) {
        const std::vector<double> r = bilinear_row_flops(plan);
        for (int i = 0; i < sys_.pupil_n; ++i) row[i] += r[i];
      }
      for (int i = 0; i < sys_.pupil_n; ++i) u.push_back({g, i, row[i]});
    }
  };
  pupil_units(false);
  std::vector<double> wfs_cost(n_wfs, 0.0);  // the fused pass's units: a whole WFS each
  for (const WorkUnit& w : u) wfs_cost[w.item] += w.cost;
  s.pupils = phase("P (pupils from layers)", rows);
  pupil_units(true);
  s.dm_pupils = phase("P (pupils from DMs)", rows);
  const std::vector<double> sh_rows = shack_hartmann_row_flops(sys_.sh);
  for (int g = 0; g < n_wfs; ++g)
    for (int i = 0; i < sys_.sh.n_sub; ++i) u.push_back({g, i, sh_rows[i]});
  for (const WorkUnit& w : u) wfs_cost[w.item] += w.cost;
  s.slopes = phase("Gamma", rows);
  for (int g = 0; g < n_wfs; ++g) {
    double flops = noise_weight_cost(sys_.wfs[g].noise).flops;
    if (!sys_.wfs[g].is_lgs())
      flops += ngs_bin_cost(sys_.ngs_binning).flops + ngs_bin_adjoint_cost(sys_.ngs_binning).flops;
    u.push_back({g, 0, flops});
    wfs_cost[g] += flops;
  }
  s.weights = phase("C^-1 (and NGS binning)", Split::by_sequence);
  for (int g = 0; g < n_wfs; ++g)
    if (!sys_.wfs[g].is_lgs()) u.push_back({g, 0, ngs_bin_cost(sys_.ngs_binning).flops});
  s.binning = phase("NGS binning", Split::by_sequence);
  const std::vector<double> corner_rows = shack_hartmann_adjoint_row_flops(sys_.sh);
  for (int g = 0; g < n_wfs; ++g)
    for (int i = 0; i <= sys_.sh.n_sub; ++i) u.push_back({g, i, corner_rows[i]});
  for (const WorkUnit& w : u) wfs_cost[w.item] += w.cost;
  s.pupil_adjoints = phase("Gamma^T", rows);
  for (int g = 0; g < n_wfs; ++g) u.push_back({g, 0, wfs_cost[g]});
  s.fused_wfs = phase("P, Gamma, C^-1, Gamma^T fused per WFS", Split::by_sequence);
  // Whole WFSs balance worse than row tiles once there are not many WFSs per thread; the fused
  // pass is taken while its most loaded thread carries at most kFusedLoadMargin more FLOPs than
  // the four phases' most loaded threads together (docs/parallel-execution.md).
  const double phased = s.pupils.largest() + s.slopes.largest() + s.weights.largest() +
                        s.pupil_adjoints.largest();
  s.fuse_data_term = s.fused_wfs.largest() <= (1.0 + kFusedLoadMargin) * phased;
  // Layer rows, each gathering from every WFS.
  for (int l = 0; l < n_layers; ++l) {
    std::vector<double> row(sys_.layers[l].n, 0.0);
    for (int g = 0; g < n_wfs; ++g) {
      const std::vector<double> r = bilinear_adjoint_row_flops(sys_.layer_to_pupil[g][l]);
      for (std::size_t y = 0; y < row.size(); ++y) row[y] += r[y];
    }
    for (int y = 0; y < sys_.layers[l].n; ++y) u.push_back({l, y, row[y]});
  }
  s.layer_adjoints = phase("P^T (layers from pupils)", rows);
  for (std::size_t m = 0; m < sys_.dms.size(); ++m) {
    const std::vector<double> r = bilinear_row_flops(sys_.layer_to_dm[m]);
    for (int i = 0; i < sys_.dms[m].n_act; ++i) u.push_back({static_cast<int>(m), i, r[i]});
  }
  s.fitting = phase("F (fitting)", rows);
  return s;
}

template <class T>
const OperatorSchedule& Tomography<T>::schedule(int threads) {
  for (const OperatorSchedule& s : schedules_)
    if (s.threads == threads) return s;
  schedules_.push_back(build_schedule(threads));
  int max_n = 1;
  for (const LayerGrid& l : sys_.layers) max_n = std::max(max_n, l.n);
  if (static_cast<int>(lines_.size()) < threads)
    lines_.resize(threads, AlignedVector<T>(kernels::dwt_line_size(max_n)));
  return schedules_.back();
}

template <class T>
const OperatorSchedule& Tomography<T>::schedule_in_team(const Team& team) {
  // Normally prepared before the region (prepare); otherwise the leader builds it while the
  // others wait (every thread sees the same answer to the look-up, nothing is built meanwhile).
  bool have = false;
  for (const OperatorSchedule& s : schedules_) have = have || s.threads == team.size();
  if (!have) {
    team.barrier();
    if (team.leader()) schedule(team.size());
    team.barrier();
  }
  for (const OperatorSchedule& s : schedules_)
    if (s.threads == team.size()) return s;
  return schedules_.front();  // not reached
}

template <class T>
template <class Body>
void Tomography<T>::run(Body&& body) {
  if (Team* team = current_team()) {  // the caller's team (the reconstructor's whole solve)
    body(*team, schedule_in_team(*team));
    return;
  }
  const int threads = team_threads(k_.strategy);
  const OperatorSchedule& s = schedule(threads);
  run_team(threads, shared_, [&](Team& team) { body(team, s); });
}

// ---- phases ------------------------------------------------------------------------------------

template <class T>
void Tomography<T>::inverse_dwt(const Team& t, const OperatorSchedule& s, const T* c, T* f) {
  FEWHA_REGION(markers::kWaveletInverse);
  // Level m reads its details straight from c and its approximation from the level m/2's output
  // in f (at m = 2 from c): nothing is copied into f first.
  T* line = lines_[t.thread()].data();
  for (const Tile& tile : s.inverse_coarse.tiles[t.thread()]) {
    const LayerGrid& g = sys_.layers[tile.item];
    const T* in = c + g.offset;
    T* out = f + g.offset;
    T* work = dwt_work_[tile.item].data();
    if (g.n == 1) out[0] = in[0];
    for (int m = 2; m <= std::min(g.n, kSplitFrom / 2); m *= 2) {
      k_.dwt_synthesise_columns(m, m == 2 ? in : out, in, g.n, work, 0, m);
      k_.dwt_synthesise_rows(m, work, out, g.n, 0, m, line);
    }
    if (g.n < kSplitFrom) scale_rows(g.n, 0, g.n, static_cast<T>(1.0 / g.spacing), out);
  }
  t.barrier();
  for (std::size_t level = 0; level < s.fine_levels.size(); ++level) {
    const int m = s.fine_levels[level];
    for (const Tile& tile : s.inverse_columns[level].tiles[t.thread()]) {
      const LayerGrid& g = sys_.layers[tile.item];
      k_.dwt_synthesise_columns(m, f + g.offset, c + g.offset, g.n, dwt_work_[tile.item].data(),
                                tile.begin, tile.end);
    }
    t.barrier();
    for (const Tile& tile : s.inverse_rows[level].tiles[t.thread()]) {
      const LayerGrid& g = sys_.layers[tile.item];
      T* out = f + g.offset;
      k_.dwt_synthesise_rows(m, dwt_work_[tile.item].data(), out, g.n, tile.begin, tile.end, line);
      // W^-1 = W^T / delta_l (docs/mathematics.md): the last level's rows are final here.
      if (m == g.n) scale_rows(g.n, tile.begin, tile.end, static_cast<T>(1.0 / g.spacing), out);
    }
    t.barrier();
  }
}

template <class T>
void Tomography<T>::forward_dwt(const Team& t, const OperatorSchedule& s, const T* f, T* out) {
  FEWHA_REGION(markers::kWaveletTranspose);
  T* line = lines_[t.thread()].data();
  for (std::size_t level = s.fine_levels.size(); level-- > 0;) {
    const int m = s.fine_levels[level];
    for (const Tile& tile : s.forward_rows[level].tiles[t.thread()]) {
      const LayerGrid& g = sys_.layers[tile.item];
      const T* src = m == g.n ? f + g.offset : out + g.offset;
      k_.dwt_analyse_rows(m, src, g.n, dwt_work_[tile.item].data(), tile.begin, tile.end, line);
    }
    t.barrier();
    for (const Tile& tile : s.forward_columns[level].tiles[t.thread()]) {
      const LayerGrid& g = sys_.layers[tile.item];
      k_.dwt_analyse_columns(m, dwt_work_[tile.item].data(), out + g.offset, g.n, tile.begin,
                             tile.end);
    }
    t.barrier();
  }
  for (const Tile& tile : s.forward_coarse.tiles[t.thread()]) {
    const LayerGrid& g = sys_.layers[tile.item];
    T* work = dwt_work_[tile.item].data();
    if (g.n == 1) out[g.offset] = f[g.offset];
    for (int m = std::min(g.n, kSplitFrom / 2); m >= 2; m /= 2) {
      const T* src = m == g.n ? f + g.offset : out + g.offset;
      k_.dwt_analyse_rows(m, src, g.n, work, 0, m, line);
      k_.dwt_analyse_columns(m, work, out + g.offset, g.n, 0, m / 2);
    }
  }
  t.barrier();
}

template <class T>
void Tomography<T>::finish_coefficients(const Team& t, const OperatorSchedule& s, const T* c,
                                        T* out) {
  FEWHA_REGION(markers::kWaveletTranspose);
  // W^-T = W / delta_l, then + alpha D c (paper eq. 10), one pass over this thread's blocks.
  const T a = static_cast<T>(alpha_);
  for (const Tile& tile : s.coefficients.tiles[t.thread()]) {
    const std::size_t b = tile.begin * kVectorBlock;
    const std::size_t e = std::min(sys_.n_coeffs, tile.end * kVectorBlock);
    for (const LayerGrid& g : sys_.layers) {
      const std::size_t lb = std::max(b, g.offset), le = std::min(e, g.offset + g.size());
      const T inv_delta = static_cast<T>(1.0 / g.spacing);
      if (c) {
        for (std::size_t i = lb; i < le; ++i) out[i] = out[i] * inv_delta + a * prior_[i] * c[i];
      } else {
        for (std::size_t i = lb; i < le; ++i) out[i] *= inv_delta;
      }
    }
  }
  t.barrier();
}

// ---- the kernels of one WFS: the phases run them on row tiles, the fused pass on whole WFSs --

template <class T>
typename Tomography<T>::WfsBuffers Tomography<T>::buffers(int g, T* slopes) {
  return {pupil_[g].data(), slopes + sys_.wfs[g].slope_offset, fine_slopes_[g].data()};
}

template <class T>
void Tomography<T>::wfs_pupil_rows(int g, const T* x, bool from_dms, T* pupil, int begin,
                                   int end) {
  // The wavefront in guide star g's direction: the sum over layers of P_{g,l} f_l (paper
  // eqs. 3-4), or over the DMs of P_{g,m} a_m. The first term overwrites: no zero pass.
  if (from_dms) {
    for (std::size_t m = 0; m < sys_.dms.size(); ++m)
      (m == 0 ? k_.bilinear_apply_rows : k_.bilinear_apply_add_rows)(
          sys_.dm_to_pupil[g][m], x + sys_.dms[m].offset, pupil, begin, end);
  } else {
    for (std::size_t l = 0; l < sys_.layers.size(); ++l)
      (l == 0 ? k_.bilinear_apply_rows : k_.bilinear_apply_add_rows)(
          sys_.layer_to_pupil[g][l], x + sys_.layers[l].offset, pupil, begin, end);
  }
}

template <class T>
void Tomography<T>::wfs_slope_rows(int g, const WfsBuffers& b, int begin, int end) {
  k_.shack_hartmann_rows(sys_.sh, b.pupil, sys_.wfs[g].is_lgs() ? b.slopes : b.fine, begin, end);
}

template <class T>
void Tomography<T>::wfs_weight(int g, const T* in_g, const WfsBuffers& b, bool with_binning) {
  const WavefrontSensor& wfs = sys_.wfs[g];
  if (!wfs.is_lgs() && with_binning) {
    k_.ngs_bin(sys_.ngs_binning, b.fine, b.slopes);
    k_.noise_weight(wfs.noise, b.slopes, b.slopes);
  } else {
    k_.noise_weight(wfs.noise, in_g, b.slopes);
  }
  if (!wfs.is_lgs()) k_.ngs_bin_adjoint(sys_.ngs_binning, b.slopes, b.fine);
}

template <class T>
void Tomography<T>::wfs_pupil_adjoint_rows(int g, const WfsBuffers& b, int begin, int end) {
  k_.shack_hartmann_adjoint_rows(sys_.sh, sys_.wfs[g].is_lgs() ? b.slopes : b.fine, b.pupil,
                                 begin, end);
}

// ---- phases over all WFSs ----------------------------------------------------------------------

template <class T>
void Tomography<T>::pupils_from(const Team& t, const PhasePartition& p, const T* x, bool from_dms,
                                int only_wfs) {
  FEWHA_REGION(markers::kPropagation);
  for (const Tile& tile : p.tiles[t.thread()])
    if (only_wfs < 0 || tile.item == only_wfs)
      wfs_pupil_rows(tile.item, x, from_dms, pupil_[tile.item].data(), tile.begin, tile.end);
  t.barrier();
}

template <class T>
void Tomography<T>::slopes_from_pupils(const Team& t, const OperatorSchedule& s, T* slopes,
                                       int only_wfs) {
  FEWHA_REGION(markers::kShackHartmann);
  for (const Tile& tile : s.slopes.tiles[t.thread()])
    if (only_wfs < 0 || tile.item == only_wfs)
      wfs_slope_rows(tile.item, buffers(tile.item, slopes), tile.begin, tile.end);
  t.barrier();
}

template <class T>
void Tomography<T>::bin_ngs(const Team& t, const OperatorSchedule& s, T* slopes, int only_wfs) {
  FEWHA_REGION(markers::kShackHartmann);
  for (const Tile& tile : s.binning.tiles[t.thread()])
    if (only_wfs < 0 || tile.item == only_wfs)
      k_.ngs_bin(sys_.ngs_binning, fine_slopes_[tile.item].data(),
                 slopes + sys_.wfs[tile.item].slope_offset);
  t.barrier();
}

template <class T>
void Tomography<T>::weight_slopes(const Team& t, const OperatorSchedule& s, const T* in, T* w,
                                  bool with_binning, int only_wfs) {
  FEWHA_REGION(markers::kNoiseWeight);
  for (const Tile& tile : s.weights.tiles[t.thread()])
    if (only_wfs < 0 || tile.item == only_wfs)
      wfs_weight(tile.item, in + sys_.wfs[tile.item].slope_offset, buffers(tile.item, w),
                 with_binning);
  t.barrier();
}

template <class T>
void Tomography<T>::pupils_adjoint(const Team& t, const OperatorSchedule& s, const T* w,
                                   int only_wfs) {
  FEWHA_REGION(markers::kShackHartmannAdjoint);
  for (const Tile& tile : s.pupil_adjoints.tiles[t.thread()])
    if (only_wfs < 0 || tile.item == only_wfs)
      wfs_pupil_adjoint_rows(tile.item, buffers(tile.item, const_cast<T*>(w)), tile.begin,
                             tile.end);
  t.barrier();
}

template <class T>
void Tomography<T>::layers_adjoint(const Team& t, const OperatorSchedule& s, T* f) {
  FEWHA_REGION(markers::kPropagationAdjoint);
  // f_l = sum_g P_{g,l}^T pupil_g on this thread's rows of layer l, WFSs in ascending order.
  // The first WFS's term overwrites: no zero pass.
  for (const Tile& tile : s.layer_adjoints.tiles[t.thread()]) {
    T* f_l = f + sys_.layers[tile.item].offset;
    for (std::size_t g = 0; g < sys_.wfs.size(); ++g)
      add_wfs_to_layer_rows(static_cast<int>(g), tile.item, pupil_[g].data(), f_l, tile.begin,
                            tile.end);
  }
  t.barrier();
}

template <class T>
void Tomography<T>::add_wfs_to_layer_rows(int g, int l, const T* pupil, T* f_l, int begin,
                                          int end) {
  // layers_adjoint's sum for one WFS: WFS 0 sets the rows (no zero pass), each later WFS adds in
  // ascending order, so that a caller going g = 0, 1, ... gives layers_adjoint's bits.
  (g == 0 ? k_.bilinear_adjoint_rows : k_.bilinear_adjoint_add_rows)(
      sys_.layer_to_pupil[g][l], pupil, f_l, begin, end);
}

template <class T>
void Tomography<T>::data_term_fused(const Team& t, const OperatorSchedule& s, const T* f,
                                    T* slopes, T* gathered) {
  // Gamma_g^T C_g^-1 Gamma_g P_g f for each of this thread's whole WFSs in turn, while its pupil
  // (pupil_n^2 values) and slopes stay in L1/L2: the kernels of the four phases above on all
  // rows of the WFS, so every value is bitwise the phased one. The regions switch per kernel,
  // so likwid still reports each phase under its own name.
  // With `gathered` (a team of one thread, which goes through the WFSs in ascending order),
  // P_g^T of the pupil follows at once into `gathered` (f is still being read), in
  // layers_adjoint's order of additions; the pupil and slopes are then dead after each WFS,
  // so every WFS reuses one scratch set (working set: docs/parallel-execution.md).
  for (const Tile& tile : s.fused_wfs.tiles[t.thread()]) {
    const int g = tile.item;
    const WfsBuffers b = gathered ? WfsBuffers{pupil_[0].data(), scratch_slopes_.data(),
                                               scratch_fine_.data()}
                                  : buffers(g, slopes);
    {
      FEWHA_REGION(markers::kPropagation);
      wfs_pupil_rows(g, f, false, b.pupil, 0, sys_.pupil_n);
    }
    {
      FEWHA_REGION(markers::kShackHartmann);
      wfs_slope_rows(g, b, 0, sys_.sh.n_sub);
    }
    {
      FEWHA_REGION(markers::kNoiseWeight);
      wfs_weight(g, b.slopes, b, true);
    }
    {
      FEWHA_REGION(markers::kShackHartmannAdjoint);
      wfs_pupil_adjoint_rows(g, b, 0, sys_.sh.n_sub + 1);
    }
    if (gathered) {
      FEWHA_REGION(markers::kPropagationAdjoint);
      for (std::size_t l = 0; l < sys_.layers.size(); ++l)
        add_wfs_to_layer_rows(g, static_cast<int>(l), b.pupil, gathered + sys_.layers[l].offset,
                              0, sys_.layers[l].n);
    }
  }
  t.barrier();
}

// ---- operators ---------------------------------------------------------------------------------

template <class T>
void Tomography<T>::wavelet_to_nodal(const T* c, T* f) {
  run([&](Team& t, const OperatorSchedule& s) {
    t.barrier();  // c may have been written by other threads of the caller's team
    inverse_dwt(t, s, c, f);
  });
}

template <class T>
void Tomography<T>::nodal_to_wavelet(const T* f, T* c) {
  run([&](Team& t, const OperatorSchedule& s) {
    t.barrier();
    forward_dwt(t, s, f, c);
    finish_coefficients(t, s, nullptr, c);
  });
}

template <class T>
void Tomography<T>::slopes_from(const T* x, T* s, bool from_dms) {
  run([&](Team& t, const OperatorSchedule& sc) {
    t.barrier();
    pupils_from(t, from_dms ? sc.dm_pupils : sc.pupils, x, from_dms);
    slopes_from_pupils(t, sc, s);
    bin_ngs(t, sc, s);
  });
}

template <class T>
void Tomography<T>::tomography(const T* f, T* s) {
  slopes_from(f, s, false);
}

template <class T>
void Tomography<T>::dm_slopes(const T* a, T* s) {
  slopes_from(a, s, true);
}

template <class T>
void Tomography<T>::tomography_adjoint(const T* s, T* f) {
  run([&](Team& t, const OperatorSchedule& sc) {
    t.barrier();
    for (const Tile& tile : sc.binning.tiles[t.thread()])  // B^T of every NGS
      k_.ngs_bin_adjoint(sys_.ngs_binning, s + sys_.wfs[tile.item].slope_offset,
                         fine_slopes_[tile.item].data());
    t.barrier();
    pupils_adjoint(t, sc, s);
    layers_adjoint(t, sc, f);
  });
}

template <class T>
void Tomography<T>::noise_weight(const T* s, T* w) {
  FEWHA_REGION(markers::kNoiseWeight);
  for (const WavefrontSensor& g : sys_.wfs)
    k_.noise_weight(g.noise, s + g.slope_offset, w + g.slope_offset);
}

template <class T>
void Tomography<T>::fit_dms(const T* f, T* a) {
  run([&](Team& t, const OperatorSchedule& s) {
    t.barrier();
    FEWHA_REGION(markers::kFitting);
    for (const Tile& tile : s.fitting.tiles[t.thread()]) {
      const DmGrid& dm = sys_.dms[tile.item];
      k_.bilinear_apply_rows(sys_.layer_to_dm[tile.item], f + sys_.layers[tile.item].offset,
                             a + dm.offset, tile.begin, tile.end);
    }
    t.barrier();
  });
}

template <class T>
void Tomography<T>::apply_operator(const T* c, T* out, bool with_prior) {
  run([&](Team& t, const OperatorSchedule& s) {
    t.barrier();
    inverse_dwt(t, s, c, nodal_.data());                        // W^-1 c
    const T* layers = nodal_.data();                            // A^T C^-1 A W^-1 c
    if (fuses_data_term(s) && t.size() == 1) {                  // all of it per WFS
      data_term_fused(t, s, nodal_.data(), slopes_.data(), gathered_.data());
      layers = gathered_.data();
    } else {
      if (fuses_data_term(s)) {                                 // Gamma^T C^-1 Gamma P per WFS
        data_term_fused(t, s, nodal_.data(), slopes_.data(), nullptr);
      } else {
        pupils_from(t, s.pupils, nodal_.data(), false);         // A W^-1 c
        slopes_from_pupils(t, s, slopes_.data());
        weight_slopes(t, s, slopes_.data(), slopes_.data(), true);  // C^-1 A W^-1 c
        pupils_adjoint(t, s, slopes_.data());                   // Gamma^T C^-1 ...
      }
      layers_adjoint(t, s, nodal_.data());                      // P^T gathered by layer rows
    }
    forward_dwt(t, s, layers, out);                             // W^-T ... + alpha D c
    finish_coefficients(t, s, with_prior ? c : nullptr, out);
  });
}

template <class T>
void Tomography<T>::apply_data_term(const T* c, T* out) {
  apply_operator(c, out, false);
}

template <class T>
void Tomography<T>::apply_M(const T* c, T* out) {
  apply_operator(c, out, true);
}

template <class T>
void Tomography<T>::rhs(const T* s, T* b) {
  run([&](Team& t, const OperatorSchedule& sc) {
    t.barrier();
    weight_slopes(t, sc, s, slopes_.data(), false);  // C^-1 s
    pupils_adjoint(t, sc, slopes_.data());           // A^T C^-1 s
    layers_adjoint(t, sc, nodal_.data());
    forward_dwt(t, sc, nodal_.data(), b);            // W^-T A^T C^-1 s
    finish_coefficients(t, sc, nullptr, b);
  });
}

// ---- the right-hand side one WFS at a time -----------------------------------------------------

template <class T>
void Tomography<T>::rhs_wfs(int g, const T* s) {
  run([&](Team& t, const OperatorSchedule& sc) {
    t.barrier();
    weight_slopes(t, sc, s, slopes_.data(), false, g);  // C_g^-1 s_g
    pupils_adjoint(t, sc, slopes_.data(), g);           // Gamma_g^T C_g^-1 s_g
  });
}

template <class T>
void Tomography<T>::rhs_gather_wfs(int g) {
  // layers_adjoint's tiles and additions, one WFS of its loop at a time.
  run([&](Team& t, const OperatorSchedule& sc) {
    t.barrier();
    for (const Tile& tile : sc.layer_adjoints.tiles[t.thread()])
      add_wfs_to_layer_rows(g, tile.item, pupil_[g].data(),
                            nodal_.data() + sys_.layers[tile.item].offset, tile.begin, tile.end);
    t.barrier();
  });
}

template <class T>
void Tomography<T>::rhs_from_layers(T* b) {
  run([&](Team& t, const OperatorSchedule& sc) {
    t.barrier();
    forward_dwt(t, sc, nodal_.data(), b);
    finish_coefficients(t, sc, nullptr, b);
  });
}

// ---- one WFS in the calling thread -------------------------------------------------------------

template <class T>
void Tomography<T>::wfs_forward_serial(int g, const T* f, T* slopes_g) {
  T* pupil = pupil_[g].data();
  std::fill(pupil, pupil + sys_.pupil_size(), T(0));
  for (std::size_t l = 0; l < sys_.layers.size(); ++l)
    k_.bilinear_apply_add(sys_.layer_to_pupil[g][l], f + sys_.layers[l].offset, pupil);
  if (sys_.wfs[g].is_lgs()) {
    k_.shack_hartmann(sys_.sh, pupil, slopes_g);
  } else {
    k_.shack_hartmann(sys_.sh, pupil, fine_slopes_[g].data());
    k_.ngs_bin(sys_.ngs_binning, fine_slopes_[g].data(), slopes_g);
  }
}

template <class T>
void Tomography<T>::tomography_wfs(int g, const T* f, T* slopes_g) {
  wfs_forward_serial(g, f, slopes_g);
}

template <class T>
void Tomography<T>::tomography_wfs_adjoint_add(int g, const T* slopes_g, T* f) {
  T* pupil = pupil_[g].data();
  if (sys_.wfs[g].is_lgs()) {
    k_.shack_hartmann_adjoint(sys_.sh, slopes_g, pupil);
  } else {
    k_.ngs_bin_adjoint(sys_.ngs_binning, slopes_g, fine_slopes_[g].data());
    k_.shack_hartmann_adjoint(sys_.sh, fine_slopes_[g].data(), pupil);
  }
  for (std::size_t l = 0; l < sys_.layers.size(); ++l)
    k_.bilinear_adjoint_add(sys_.layer_to_pupil[g][l], pupil, f + sys_.layers[l].offset);
}

template <class T>
std::size_t Tomography<T>::workspace_bytes() const {
  std::size_t n = prior_.size() + nodal_.size() + gathered_.size() + slopes_.size() +
                  scratch_slopes_.size() + scratch_fine_.size();
  for (const auto& v : pupil_) n += v.size();
  for (const auto& v : fine_slopes_) n += v.size();
  for (const auto& v : dwt_work_) n += v.size();
  for (const auto& v : lines_) n += v.size();
  return sizeof(T) * n;
}

template class Tomography<float>;
template class Tomography<double>;

}  // namespace fewha
