// The `scalar` variant: the reference kernels of kernels/, bound into a table.
#include "kernels/kernel_table.hpp"

namespace fewha {

template <class T>
const KernelTable<T>& reference_kernels() {
  static const KernelTable<T> table = [] {
    KernelTable<T> t;
    t.name = "scalar";
    t.dwt2_forward = &kernels::dwt2_forward<T>;
    t.dwt2_inverse = &kernels::dwt2_inverse<T>;
    t.bilinear_apply_add = &kernels::bilinear_apply_add<T>;
    t.bilinear_adjoint_add = &kernels::bilinear_adjoint_add<T>;
    t.shack_hartmann = &kernels::shack_hartmann<T>;
    t.shack_hartmann_adjoint = &kernels::shack_hartmann_adjoint<T>;
    t.ngs_bin = &kernels::ngs_bin<T>;
    t.ngs_bin_adjoint = &kernels::ngs_bin_adjoint<T>;
    t.noise_weight = &kernels::noise_weight<T>;
    t.dot = &kernels::dot<T>;
    t.axpy = &kernels::axpy<T>;
    t.xpay = &kernels::xpay<T>;
    t.pointwise_mult = &kernels::pointwise_mult<T>;
    t.copy = &kernels::copy<T>;
    return t;
  }();
  return table;
}

template const KernelTable<float>& reference_kernels<float>();
template const KernelTable<double>& reference_kernels<double>();

}  // namespace fewha
