// One table of function pointers per implementation variant (scalar, openmp, avx2, hybrid).
// Every entry has the meaning of the reference declared in the kernel headers beside this file;
// tests/ run every available variant against the reference. The operator M and the solver
// (core/) call kernels only through a table, so a variant changes speed, never the mathematics.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "kernels/bilinear.hpp"
#include "kernels/dwt.hpp"
#include "kernels/noise_weight.hpp"
#include "kernels/shack_hartmann.hpp"
#include "kernels/vector_ops.hpp"

namespace fewha {

template <class T>
struct KernelTable {
  const char* name = "";
  // Global parallelism (the `hybrid` variant): Tomography runs OpenMP over WFSs and layers and
  // calls these kernels single-threaded inside each task. Otherwise the kernels run one after the
  // other and parallelise inside themselves, if at all.
  bool parallel_over_wfs_and_layers = false;
  void (*dwt2_forward)(int n, int levels, const T* in, T* out, T* work) = nullptr;
  void (*dwt2_inverse)(int n, int levels, const T* in, T* out, T* work) = nullptr;
  void (*bilinear_apply_add)(const kernels::BilinearPlan&, const T* in, T* out) = nullptr;
  void (*bilinear_adjoint_add)(const kernels::BilinearPlan&, const T* out, T* in) = nullptr;
  void (*shack_hartmann)(const kernels::ShackHartmannPlan&, const T* phase, T* slopes) = nullptr;
  void (*shack_hartmann_adjoint)(const kernels::ShackHartmannPlan&, const T* slopes,
                                 T* phase) = nullptr;
  void (*ngs_bin)(const kernels::NgsBinningPlan&, const T* fine, T* coarse) = nullptr;
  void (*ngs_bin_adjoint)(const kernels::NgsBinningPlan&, const T* coarse, T* fine) = nullptr;
  void (*noise_weight)(const kernels::NoiseWeightPlan&, const T* in, T* out) = nullptr;
  double (*dot)(std::size_t n, const T* x, const T* y) = nullptr;
  void (*axpy)(std::size_t n, T a, const T* x, T* y) = nullptr;
  void (*xpay)(std::size_t n, const T* x, T a, T* y) = nullptr;
  void (*pointwise_mult)(std::size_t n, const T* d, const T* x, T* y) = nullptr;
  void (*copy)(std::size_t n, const T* x, T* y) = nullptr;
};

// The scalar reference (one thread, plain C++), in float and double.
template <class T>
const KernelTable<T>& reference_kernels();

}  // namespace fewha
