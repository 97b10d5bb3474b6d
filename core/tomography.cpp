#include "core/tomography.hpp"

#include <algorithm>

namespace fewha {

template <class T>
Tomography<T>::Tomography(const System& sys, std::vector<double> prior, double alpha,
                          const KernelTable<T>& kernels)
    : sys_(sys), k_(kernels), prior_(prior.begin(), prior.end()), alpha_(alpha) {
  nodal_.resize(sys.n_coeffs);
  slopes_.resize(sys.n_slopes);
  pupil_.resize(sys.pupil_size());
  fine_slopes_.resize(2 * static_cast<std::size_t>(sys.sh.n_active()));
  int n_max = 1;
  for (const LayerGrid& l : sys.layers) n_max = std::max(n_max, l.n);
  dwt_work_.resize(kernels::dwt2_work_size(n_max));
}

template <class T>
void Tomography<T>::wavelet_to_nodal(const T* c, T* f) {
  // W^-1 = W^T / delta_l (DESIGN.md 2.5: c_l = delta_l W f_l)
  for (const LayerGrid& l : sys_.layers) {
    k_.dwt2_inverse(l.n, l.levels, c + l.offset, f + l.offset, dwt_work_.data());
    const T inv_delta = static_cast<T>(1.0 / l.spacing);
    for (std::size_t i = 0; i < l.size(); ++i) f[l.offset + i] *= inv_delta;
  }
}

template <class T>
void Tomography<T>::nodal_to_wavelet(const T* f, T* c) {
  // W^-T = W / delta_l
  for (const LayerGrid& l : sys_.layers) {
    k_.dwt2_forward(l.n, l.levels, f + l.offset, c + l.offset, dwt_work_.data());
    const T inv_delta = static_cast<T>(1.0 / l.spacing);
    for (std::size_t i = 0; i < l.size(); ++i) c[l.offset + i] *= inv_delta;
  }
}

template <class T>
void Tomography<T>::tomography_wfs(int g, const T* f, T* slopes_g) {
  // Wavefront in the guide star's direction: sum over layers of P_{g,l} f_l (paper eq. 3-4).
  std::fill(pupil_.begin(), pupil_.end(), T(0));
  for (std::size_t l = 0; l < sys_.layers.size(); ++l)
    k_.bilinear_apply_add(sys_.layer_to_pupil[g][l], f + sys_.layers[l].offset, pupil_.data());
  if (sys_.wfs[g].is_lgs()) {
    k_.shack_hartmann(sys_.sh, pupil_.data(), slopes_g);
  } else {
    k_.shack_hartmann(sys_.sh, pupil_.data(), fine_slopes_.data());
    k_.ngs_bin(sys_.ngs_binning, fine_slopes_.data(), slopes_g);
  }
}

template <class T>
void Tomography<T>::tomography_wfs_adjoint_add(int g, const T* slopes_g, T* f) {
  if (sys_.wfs[g].is_lgs()) {
    k_.shack_hartmann_adjoint(sys_.sh, slopes_g, pupil_.data());
  } else {
    k_.ngs_bin_adjoint(sys_.ngs_binning, slopes_g, fine_slopes_.data());
    k_.shack_hartmann_adjoint(sys_.sh, fine_slopes_.data(), pupil_.data());
  }
  for (std::size_t l = 0; l < sys_.layers.size(); ++l)
    k_.bilinear_adjoint_add(sys_.layer_to_pupil[g][l], pupil_.data(), f + sys_.layers[l].offset);
}

template <class T>
void Tomography<T>::tomography(const T* f, T* s) {
  for (std::size_t g = 0; g < sys_.wfs.size(); ++g)
    tomography_wfs(static_cast<int>(g), f, s + sys_.wfs[g].slope_offset);
}

template <class T>
void Tomography<T>::tomography_adjoint(const T* s, T* f) {
  std::fill(f, f + sys_.n_coeffs, T(0));
  for (std::size_t g = 0; g < sys_.wfs.size(); ++g)
    tomography_wfs_adjoint_add(static_cast<int>(g), s + sys_.wfs[g].slope_offset, f);
}

template <class T>
void Tomography<T>::noise_weight(const T* s, T* w) {
  for (const WavefrontSensor& g : sys_.wfs)
    k_.noise_weight(g.noise, s + g.slope_offset, w + g.slope_offset);
}

template <class T>
void Tomography<T>::dm_slopes(const T* a, T* s) {
  for (std::size_t g = 0; g < sys_.wfs.size(); ++g) {
    std::fill(pupil_.begin(), pupil_.end(), T(0));
    for (std::size_t m = 0; m < sys_.dms.size(); ++m)
      k_.bilinear_apply_add(sys_.dm_to_pupil[g][m], a + sys_.dms[m].offset, pupil_.data());
    T* out = s + sys_.wfs[g].slope_offset;
    if (sys_.wfs[g].is_lgs()) {
      k_.shack_hartmann(sys_.sh, pupil_.data(), out);
    } else {
      k_.shack_hartmann(sys_.sh, pupil_.data(), fine_slopes_.data());
      k_.ngs_bin(sys_.ngs_binning, fine_slopes_.data(), out);
    }
  }
}

template <class T>
void Tomography<T>::fit_dms(const T* f, T* a) {
  for (std::size_t l = 0; l < sys_.dms.size(); ++l) {
    T* a_l = a + sys_.dms[l].offset;
    std::fill(a_l, a_l + sys_.dms[l].size(), T(0));
    k_.bilinear_apply_add(sys_.layer_to_dm[l], f + sys_.layers[l].offset, a_l);
  }
}

template <class T>
void Tomography<T>::apply_data_term(const T* c, T* out) {
  wavelet_to_nodal(c, nodal_.data());                  // W^-1 c
  tomography(nodal_.data(), slopes_.data());           // A W^-1 c
  noise_weight(slopes_.data(), slopes_.data());        // C^-1 A W^-1 c
  tomography_adjoint(slopes_.data(), nodal_.data());   // A^T C^-1 A W^-1 c
  nodal_to_wavelet(nodal_.data(), out);                // W^-T A^T C^-1 A W^-1 c
}

template <class T>
void Tomography<T>::apply_M(const T* c, T* out) {
  apply_data_term(c, out);
  // + alpha D c (paper eq. 10)
  const T a = static_cast<T>(alpha_);
  for (std::size_t i = 0; i < sys_.n_coeffs; ++i) out[i] += a * prior_[i] * c[i];
}

template <class T>
void Tomography<T>::rhs(const T* s, T* b) {
  noise_weight(s, slopes_.data());                     // C^-1 s
  tomography_adjoint(slopes_.data(), nodal_.data());   // A^T C^-1 s
  nodal_to_wavelet(nodal_.data(), b);                  // W^-T A^T C^-1 s
}

template <class T>
std::size_t Tomography<T>::workspace_bytes() const {
  return sizeof(T) * (prior_.size() + nodal_.size() + slopes_.size() + pupil_.size() +
                      fine_slopes_.size() + dwt_work_.size());
}

template class Tomography<float>;
template class Tomography<double>;

}  // namespace fewha
