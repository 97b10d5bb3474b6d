// propagation kernels of the `avx2` variant (being written; until then the table keeps the reference).
#include "variants/avx2/avx2_kernels.hpp"

namespace fewha::variant_avx2 {

void register_propagation(KernelTable<float>& table) {}

}  // namespace fewha::variant_avx2
