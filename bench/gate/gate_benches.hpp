// The work the gate times, on the MAORY system: one repetition of a kernel family is what one
// application of M asks of it (all layers for the DWTs, all WFS x layer plans for P and P^T, all
// WFSs for Gamma, Gamma^T and the noise weight), then the operator M itself and a whole frame.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "bench/gate/gate_timing.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "kernels/kernel_table.hpp"

namespace fewha::gate {

struct GateVariant {
  std::string name;
  const KernelTable<float>* kernels = nullptr;
  int threads = 1;  // threads its kernels use (openmp, hybrid: the OpenMP thread count)
};

// Kernel families (dwt_forward, dwt_inverse, bilinear_apply, bilinear_adjoint, shack_hartmann,
// shack_hartmann_adjoint, noise_weight). A variant whose functions for a family are the same as
// the scalar reference's or an earlier variant's is left out with a note (hybrid uses the avx2
// kernels; its own decomposition shows in apply_M and the frame). variants[0] must be scalar.
std::vector<KernelBench> kernel_benches(const System& sys, const std::vector<GateVariant>& variants);

// out = M c through each variant's operator (reconstructors[i] runs variants[i]).
KernelBench apply_M_bench(const std::vector<Reconstructor*>& reconstructors,
                          const std::vector<GateVariant>& variants);

// One closed-loop frame (Algorithm 1) per repetition: each reconstructor takes the recorded
// closed-loop slopes in turn (cycling), so every variant sees the same input sequence.
KernelBench frame_bench(const std::vector<Reconstructor*>& reconstructors,
                        const std::vector<GateVariant>& variants,
                        std::shared_ptr<const std::vector<std::vector<float>>> recorded_slopes);

// Names of the families, for --only.
std::vector<std::string> timing_family_names();

}  // namespace fewha::gate
