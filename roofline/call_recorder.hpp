// A kernel table that records every kernel call (with its FLOP/byte cost from
// roofline/kernel_costs.hpp) and forwards it to another table: the exact list of kernels that an
// operator or a whole frame runs, as core/ calls them, for the roofline report's sum of floors.
#pragma once

#include <string>
#include <vector>

#include "kernels/kernel_table.hpp"
#include "roofline/kernel_costs.hpp"

namespace fewha::roofline {

struct RecordedCall {
  const char* kernel;  // "dwt2_forward", "bilinear_apply_add", ...
  KernelCost cost;
};

// While a CallRecorder is alive, recording_kernels() appends every call it forwards to the
// recorder's list. One recorder at a time, calls from one thread (the table's strategy is
// serial). Row tiles are recorded under their kernel's name with the cost of their rows; a DWT
// is recorded once, whole, at its first (forward) or last (inverse) full-size pass.
class CallRecorder {
 public:
  explicit CallRecorder(const KernelTable<float>& forward_to);
  ~CallRecorder();
  CallRecorder(const CallRecorder&) = delete;
  CallRecorder& operator=(const CallRecorder&) = delete;

  const KernelTable<float>& kernels() const;  // the recording table
  const std::vector<RecordedCall>& calls() const { return calls_; }
  void clear() { calls_.clear(); }
  KernelCost total() const;

 private:
  std::vector<RecordedCall> calls_;
};

}  // namespace fewha::roofline
