// propagation kernels of the `openmp` variant (being written; until then the table keeps the reference).
#include "variants/openmp/openmp_kernels.hpp"

namespace fewha::variant_openmp {

void register_propagation(KernelTable<float>& table) {}

}  // namespace fewha::variant_openmp
