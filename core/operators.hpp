// The operators of the reconstructor one by one, by name, on flat arrays: what `fewha op` and the
// Python module apply (docs/cli.md lists them with their shapes and equations).
//
// apply_operator<float> runs the given kernels (a variant's), apply_operator<double> the double
// reference kernels. Shapes of input and output come from operator_shapes.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/system.hpp"
#include "kernels/kernel_table.hpp"

namespace fewha {

enum class OpKind {
  dwt,
  idwt,
  propagate,
  propagate_adjoint,
  sh,
  sh_adjoint,
  noise_weight,
  apply_M,
  rhs,
  solve
};

struct OperatorSpec {
  const char* name;
  OpKind kind;
  bool uses_wfs;    // --wfs is accepted
  bool uses_layer;  // --layer is accepted
};

// Which guide star and layer an application uses; -1 means all of them.
struct Selection {
  int wfs = -1;
  int layer = -1;
};

struct Shapes {
  std::vector<std::size_t> in, out;
};

using Shape = std::vector<std::size_t>;


struct SolveSettings {
  double tol = 1e-6;
  int max_iterations = 500;
  bool monitor = false;  // one stderr line per PCG iteration
};

// A finite input whose result is not finite in the working precision (message: what overflowed).
struct NonFiniteResult : std::runtime_error {
  using std::runtime_error::runtime_error;
};

template <class T>
struct OpResult {
  std::vector<T> out;
  std::vector<T> nodal;  // solve only: W^-1 c
  std::string report;    // printed on stdout
  std::string warning;   // printed on stderr
  std::string health;    // solve only: the health line on stderr (see --strict-health)
  bool unhealthy = false;  // solve only: PCG breakdown or not converged
};


const std::vector<OperatorSpec>& operator_specs();
std::string operator_names();  // "dwt, idwt, ..."
// Throws std::invalid_argument naming the operators for an unknown name.
const OperatorSpec& find_operator(const std::string& name);

Shapes operator_shapes(OpKind kind, const System& sys, Selection sel);

// Applies the operator to `in` (operator_shapes(kind, sys, sel).in values). Throws
// NonFiniteResult when solve's right-hand side overflows.
template <class T>
OpResult<T> apply_operator(OpKind kind, const System& sys, Selection sel, const KernelTable<T>& k,
                           const std::vector<T>& in, const Shapes& shapes,
                           const SolveSettings& settings);

}  // namespace fewha
