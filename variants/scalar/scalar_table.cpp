// The `scalar` variant: the reference kernels of kernels/, bound into a table.
#include "kernels/kernel_table.hpp"

namespace fewha {

const char* to_string(ParallelStrategy s) {
  switch (s) {
    case ParallelStrategy::serial: return "serial";
    case ParallelStrategy::local: return "local";
    case ParallelStrategy::global: return "global";
  }
  return "unknown";
}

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
    t.block_dots = &kernels::block_dots<T>;
    t.axpy = &kernels::axpy<T>;
    t.axpys = &kernels::axpys<T>;
    t.xpay = &kernels::xpay<T>;
    t.pointwise_mult = &kernels::pointwise_mult<T>;
    t.copy = &kernels::copy<T>;
    t.dwt_analyse_rows = &kernels::dwt_analyse_rows<T>;
    t.dwt_analyse_columns = &kernels::dwt_analyse_columns<T>;
    t.dwt_synthesise_columns = &kernels::dwt_synthesise_columns<T>;
    t.dwt_synthesise_rows = &kernels::dwt_synthesise_rows<T>;
    t.bilinear_apply_add_rows = &kernels::bilinear_apply_add_rows<T>;
    t.bilinear_adjoint_add_rows = &kernels::bilinear_adjoint_add_rows<T>;
    t.bilinear_apply_rows = &kernels::bilinear_apply_rows<T>;
    t.bilinear_adjoint_rows = &kernels::bilinear_adjoint_rows<T>;
    t.shack_hartmann_rows = &kernels::shack_hartmann_rows<T>;
    t.shack_hartmann_adjoint_rows = &kernels::shack_hartmann_adjoint_rows<T>;
    return t;
  }();
  return table;
}

template const KernelTable<float>& reference_kernels<float>();
template const KernelTable<double>& reference_kernels<double>();

}  // namespace fewha
