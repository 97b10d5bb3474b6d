// The tomography operators of the paper, matrix-free (eqs. 9 to 11):
//   A = Gamma P (all WFSs),  W = diag(delta_l W_l),  W^-1 c = W^T c / delta_l,
//   M = W^-T A^T C^-1 A W^-1 + alpha D,   b = W^-T A^T C^-1 s.
// Vectors: coefficients and nodal layer values concatenate the layers (LayerGrid::offset);
// slopes concatenate the WFSs (WavefrontSensor::slope_offset); actuators concatenate the DMs.
// Every kernel is called through a KernelTable, so one Tomography serves every variant.
// With KernelTable::parallel_over_wfs_and_layers (the hybrid variant) the operators run the
// paper's global decomposition: OpenMP tasks over the WFSs (forward model, noise weight and
// adjoint of one guide star per task, adjoints summed in per-thread accumulators with a static
// schedule, so a fixed thread count gives bitwise the same result) and over the layers (DWTs).
#pragma once

#include <cstddef>
#include <vector>

#include "core/system.hpp"
#include "kernels/kernel_table.hpp"

namespace fewha {

template <class T>
class Tomography {
 public:
  // `sys` must outlive the operator. `prior` holds D (one value per coefficient).
  Tomography(const System& sys, std::vector<double> prior, double alpha,
             const KernelTable<T>& kernels);

  const System& system() const { return sys_; }
  const KernelTable<T>& kernels() const { return k_; }
  std::size_t n_coeffs() const { return sys_.n_coeffs; }
  std::size_t n_slopes() const { return sys_.n_slopes; }
  double alpha() const { return alpha_; }
  const std::vector<T>& prior() const { return prior_; }

  // f = W^-1 c and c = W^-T f, layer by layer.
  void wavelet_to_nodal(const T* c, T* f);
  void nodal_to_wavelet(const T* f, T* c);

  // Slopes of WFS g (its n_slopes entries) from nodal layer values: s_g = Gamma_g P_g f.
  void tomography_wfs(int g, const T* f, T* slopes_g);
  // f += P_g^T Gamma_g^T s_g.
  void tomography_wfs_adjoint_add(int g, const T* slopes_g, T* f);
  // All WFSs: s = A f, and f = A^T s (overwritten).
  void tomography(const T* f, T* s);
  void tomography_adjoint(const T* s, T* f);
  // w = C^-1 s over all WFSs (in and out may alias).
  void noise_weight(const T* s, T* w);

  // Slopes that the DM shapes a produce in every WFS: s = Gamma sum_m P_{g,m} a_m (overwritten).
  void dm_slopes(const T* a, T* s);
  // Fitting F: actuator commands from nodal layer values, a_l = F_l f_l (overwritten).
  void fit_dms(const T* f, T* a);

  // out = M c.
  void apply_M(const T* c, T* out);
  // out = (M - alpha D) c: the data term alone (used by the preconditioner set-up).
  void apply_data_term(const T* c, T* out);
  // b = W^-T A^T C^-1 s.
  void rhs(const T* s, T* b);

  // Bytes of the operator's own buffers (for the memory report).
  std::size_t workspace_bytes() const;

 private:
  // Per-task pieces of the operators above: one WFS (with its own pupil buffers) or one layer.
  void wfs_forward(int g, const T* f, T* slopes_g, const T* dm = nullptr);
  void wfs_adjoint_add(int g, const T* slopes_g, T* f);
  void layer_to_nodal(int l, const T* c, T* f);
  void layer_to_wavelet(int l, const T* f, T* c);
  // f = sum_g P_g^T Gamma_g^T w_g over all WFSs, w = weighted slopes (the adjoint half of A).
  void adjoint_all(const T* w, T* f);
  // out = (M - alpha D) c, plus alpha D c when with_prior.
  void apply_operator(const T* c, T* out, bool with_prior);
  void ensure_accumulators();
  // Inside a parallel region: this thread's zeroed buffer for partial adjoint sums; thread 0 sums
  // straight into `target` when given (only when nothing reads target before the sums are done).
  T* partial_sum_buffer(T* target);
  // Inside a parallel region, after the partial sums: target = their sum, in thread order.
  void combine_partial_sums(T* target, bool thread0_in_target);
  bool parallel() const { return k_.parallel_over_wfs_and_layers; }

  const System& sys_;
  const KernelTable<T>& k_;
  std::vector<T> prior_;
  double alpha_;
  std::vector<T> nodal_, slopes_;
  std::vector<std::vector<T>> pupil_, fine_slopes_;  // per WFS
  std::vector<std::vector<T>> dwt_work_;             // per layer
  std::vector<std::vector<T>> accumulators_;         // per thread: partial A^T sums
};

extern template class Tomography<float>;
extern template class Tomography<double>;

}  // namespace fewha
