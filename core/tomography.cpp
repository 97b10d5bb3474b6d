#include "core/tomography.hpp"

#include <omp.h>

#include <algorithm>

namespace fewha {

template <class T>
Tomography<T>::Tomography(const System& sys, std::vector<double> prior, double alpha,
                          const KernelTable<T>& kernels)
    : sys_(sys), k_(kernels), prior_(prior.begin(), prior.end()), alpha_(alpha) {
  nodal_.resize(sys.n_coeffs);
  slopes_.resize(sys.n_slopes);
  pupil_.assign(sys.wfs.size(), std::vector<T>(sys.pupil_size()));
  fine_slopes_.resize(sys.wfs.size());
  for (std::size_t g = 0; g < sys.wfs.size(); ++g)
    if (!sys.wfs[g].is_lgs()) fine_slopes_[g].resize(2 * static_cast<std::size_t>(sys.sh.n_active()));
  for (const LayerGrid& l : sys.layers) dwt_work_.emplace_back(kernels::dwt2_work_size(l.n));
  if (parallel()) accumulators_.assign(std::max(1, omp_get_max_threads()), std::vector<T>(sys.n_coeffs));
}

template <class T>
void Tomography<T>::layer_to_nodal(int l, const T* c, T* f) {
  // W^-1 = W^T / delta_l (DESIGN.md 2.5: c_l = delta_l W f_l)
  const LayerGrid& g = sys_.layers[l];
  k_.dwt2_inverse(g.n, g.levels, c + g.offset, f + g.offset, dwt_work_[l].data());
  const T inv_delta = static_cast<T>(1.0 / g.spacing);
  for (std::size_t i = 0; i < g.size(); ++i) f[g.offset + i] *= inv_delta;
}

template <class T>
void Tomography<T>::layer_to_wavelet(int l, const T* f, T* c) {
  // W^-T = W / delta_l
  const LayerGrid& g = sys_.layers[l];
  k_.dwt2_forward(g.n, g.levels, f + g.offset, c + g.offset, dwt_work_[l].data());
  const T inv_delta = static_cast<T>(1.0 / g.spacing);
  for (std::size_t i = 0; i < g.size(); ++i) c[g.offset + i] *= inv_delta;
}

template <class T>
void Tomography<T>::wavelet_to_nodal(const T* c, T* f) {
  const int n_layers = static_cast<int>(sys_.layers.size());
#pragma omp parallel for schedule(dynamic, 1) if (parallel())
  for (int l = 0; l < n_layers; ++l) layer_to_nodal(l, c, f);
}

template <class T>
void Tomography<T>::nodal_to_wavelet(const T* f, T* c) {
  const int n_layers = static_cast<int>(sys_.layers.size());
#pragma omp parallel for schedule(dynamic, 1) if (parallel())
  for (int l = 0; l < n_layers; ++l) layer_to_wavelet(l, f, c);
}

template <class T>
void Tomography<T>::wfs_forward(int g, const T* f, T* slopes_g, const T* dm) {
  // Wavefront in the guide star's direction: the sum over layers of P_{g,l} f_l (paper eq. 3-4),
  // or over the DMs of their shapes when `dm` is given.
  std::vector<T>& pupil = pupil_[g];
  std::fill(pupil.begin(), pupil.end(), T(0));
  if (dm) {
    for (std::size_t m = 0; m < sys_.dms.size(); ++m)
      k_.bilinear_apply_add(sys_.dm_to_pupil[g][m], dm + sys_.dms[m].offset, pupil.data());
  } else {
    for (std::size_t l = 0; l < sys_.layers.size(); ++l)
      k_.bilinear_apply_add(sys_.layer_to_pupil[g][l], f + sys_.layers[l].offset, pupil.data());
  }
  if (sys_.wfs[g].is_lgs()) {
    k_.shack_hartmann(sys_.sh, pupil.data(), slopes_g);
  } else {
    k_.shack_hartmann(sys_.sh, pupil.data(), fine_slopes_[g].data());
    k_.ngs_bin(sys_.ngs_binning, fine_slopes_[g].data(), slopes_g);
  }
}

template <class T>
void Tomography<T>::wfs_adjoint_add(int g, const T* slopes_g, T* f) {
  std::vector<T>& pupil = pupil_[g];
  if (sys_.wfs[g].is_lgs()) {
    k_.shack_hartmann_adjoint(sys_.sh, slopes_g, pupil.data());
  } else {
    k_.ngs_bin_adjoint(sys_.ngs_binning, slopes_g, fine_slopes_[g].data());
    k_.shack_hartmann_adjoint(sys_.sh, fine_slopes_[g].data(), pupil.data());
  }
  for (std::size_t l = 0; l < sys_.layers.size(); ++l)
    k_.bilinear_adjoint_add(sys_.layer_to_pupil[g][l], pupil.data(), f + sys_.layers[l].offset);
}

template <class T>
void Tomography<T>::tomography_wfs(int g, const T* f, T* slopes_g) {
  wfs_forward(g, f, slopes_g);
}

template <class T>
void Tomography<T>::tomography_wfs_adjoint_add(int g, const T* slopes_g, T* f) {
  wfs_adjoint_add(g, slopes_g, f);
}

template <class T>
void Tomography<T>::tomography(const T* f, T* s) {
  const int n_wfs = static_cast<int>(sys_.wfs.size());
#pragma omp parallel for schedule(static) if (parallel())
  for (int g = 0; g < n_wfs; ++g) wfs_forward(g, f, s + sys_.wfs[g].slope_offset);
}

template <class T>
void Tomography<T>::adjoint_all(const T* w, T* f) {
  const int n_wfs = static_cast<int>(sys_.wfs.size());
  if (!parallel()) {
    std::fill(f, f + sys_.n_coeffs, T(0));
    for (int g = 0; g < n_wfs; ++g) wfs_adjoint_add(g, w + sys_.wfs[g].slope_offset, f);
    return;
  }
  ensure_accumulators();
#pragma omp parallel
  {
    // Each thread sums the adjoints of its WFSs (a static partition: deterministic).
    T* acc = partial_sum_buffer(f);
#pragma omp for schedule(static)
    for (int g = 0; g < n_wfs; ++g) wfs_adjoint_add(g, w + sys_.wfs[g].slope_offset, acc);
    combine_partial_sums(f, true);
  }
}

template <class T>
void Tomography<T>::ensure_accumulators() {
  // One accumulator per thread; grows only when the thread count grows (not per frame).
  const std::size_t threads = static_cast<std::size_t>(std::max(1, omp_get_max_threads()));
  if (accumulators_.size() < threads) accumulators_.resize(threads, std::vector<T>(sys_.n_coeffs));
}

template <class T>
T* Tomography<T>::partial_sum_buffer(T* target) {
  const int tid = omp_get_thread_num();
  T* acc = (tid == 0 && target) ? target : accumulators_[tid].data();
  std::fill(acc, acc + sys_.n_coeffs, T(0));
  return acc;
}

template <class T>
void Tomography<T>::combine_partial_sums(T* target, bool thread0_in_target) {
  const int team = omp_get_num_threads();
  if (thread0_in_target && team == 1) return;
  const std::size_t n = sys_.n_coeffs;
#pragma omp for schedule(static)
  for (std::size_t i = 0; i < n; ++i) {
    T sum = thread0_in_target ? target[i] : accumulators_[0][i];
    for (int t = 1; t < team; ++t) sum += accumulators_[t][i];  // in thread order
    target[i] = sum;
  }
}

template <class T>
void Tomography<T>::tomography_adjoint(const T* s, T* f) {
  adjoint_all(s, f);
}

template <class T>
void Tomography<T>::noise_weight(const T* s, T* w) {
  for (const WavefrontSensor& g : sys_.wfs)
    k_.noise_weight(g.noise, s + g.slope_offset, w + g.slope_offset);
}

template <class T>
void Tomography<T>::dm_slopes(const T* a, T* s) {
  const int n_wfs = static_cast<int>(sys_.wfs.size());
#pragma omp parallel for schedule(static) if (parallel())
  for (int g = 0; g < n_wfs; ++g) wfs_forward(g, nullptr, s + sys_.wfs[g].slope_offset, a);
}

template <class T>
void Tomography<T>::fit_dms(const T* f, T* a) {
  const int n_dms = static_cast<int>(sys_.dms.size());
#pragma omp parallel for schedule(dynamic, 1) if (parallel())
  for (int l = 0; l < n_dms; ++l) {
    T* a_l = a + sys_.dms[l].offset;
    std::fill(a_l, a_l + sys_.dms[l].size(), T(0));
    k_.bilinear_apply_add(sys_.layer_to_dm[l], f + sys_.layers[l].offset, a_l);
  }
}

template <class T>
void Tomography<T>::apply_operator(const T* c, T* out, bool with_prior) {
  const int n_layers = static_cast<int>(sys_.layers.size());
  const int n_wfs = static_cast<int>(sys_.wfs.size());
  const T a = static_cast<T>(alpha_);
  // + alpha D c (paper eq. 10), folded into each layer's W^-T task: no extra pass over memory.
  auto finish_layer = [&](int l) {
    layer_to_wavelet(l, nodal_.data(), out);
    if (!with_prior) return;
    const LayerGrid& g = sys_.layers[l];
    for (std::size_t i = g.offset; i < g.offset + g.size(); ++i) out[i] += a * prior_[i] * c[i];
  };
  if (!parallel()) {
    for (int l = 0; l < n_layers; ++l) layer_to_nodal(l, c, nodal_.data());  // W^-1 c
    for (int g = 0; g < n_wfs; ++g) {                                         // C^-1 A W^-1 c
      T* s_g = slopes_.data() + sys_.wfs[g].slope_offset;
      wfs_forward(g, nodal_.data(), s_g);
      k_.noise_weight(sys_.wfs[g].noise, s_g, s_g);
    }
    adjoint_all(slopes_.data(), nodal_.data());                               // A^T C^-1 A W^-1 c
    for (int l = 0; l < n_layers; ++l) finish_layer(l);                       // W^-T ... + alpha D c
    return;
  }
  // The global decomposition in one parallel region (a fork/join costs microseconds here):
  // layers, then guide stars (forward, noise weight and adjoint of one WFS per task, summed in
  // per-thread accumulators over a static partition), then layers again.
  ensure_accumulators();
#pragma omp parallel
  {
#pragma omp for schedule(dynamic, 1)
    for (int l = 0; l < n_layers; ++l) layer_to_nodal(l, c, nodal_.data());
    // nodal_ is the forward input until every task is done, so all threads accumulate aside.
    T* acc = partial_sum_buffer(nullptr);
#pragma omp for schedule(static)
    for (int g = 0; g < n_wfs; ++g) {
      T* s_g = slopes_.data() + sys_.wfs[g].slope_offset;
      wfs_forward(g, nodal_.data(), s_g);
      k_.noise_weight(sys_.wfs[g].noise, s_g, s_g);
      wfs_adjoint_add(g, s_g, acc);
    }
    combine_partial_sums(nodal_.data(), false);
#pragma omp for schedule(dynamic, 1)
    for (int l = 0; l < n_layers; ++l) finish_layer(l);
  }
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
  const int n_layers = static_cast<int>(sys_.layers.size());
  const int n_wfs = static_cast<int>(sys_.wfs.size());
  if (!parallel()) {
    noise_weight(s, slopes_.data());             // C^-1 s
    adjoint_all(slopes_.data(), nodal_.data());  // A^T C^-1 s
    nodal_to_wavelet(nodal_.data(), b);          // W^-T A^T C^-1 s
    return;
  }
  ensure_accumulators();
#pragma omp parallel
  {
    T* acc = partial_sum_buffer(nodal_.data());
#pragma omp for schedule(static)
    for (int g = 0; g < n_wfs; ++g) {
      T* w_g = slopes_.data() + sys_.wfs[g].slope_offset;
      k_.noise_weight(sys_.wfs[g].noise, s + sys_.wfs[g].slope_offset, w_g);
      wfs_adjoint_add(g, w_g, acc);
    }
    combine_partial_sums(nodal_.data(), true);
#pragma omp for schedule(dynamic, 1)
    for (int l = 0; l < n_layers; ++l) layer_to_wavelet(l, nodal_.data(), b);
  }
}

template <class T>
std::size_t Tomography<T>::workspace_bytes() const {
  std::size_t n = prior_.size() + nodal_.size() + slopes_.size();
  for (const auto& v : pupil_) n += v.size();
  for (const auto& v : fine_slopes_) n += v.size();
  for (const auto& v : dwt_work_) n += v.size();
  for (const auto& v : accumulators_) n += v.size();
  return sizeof(T) * n;
}

template class Tomography<float>;
template class Tomography<double>;

}  // namespace fewha
