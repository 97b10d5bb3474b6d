// Thread count and pinning for the OpenMP variants. Threads are bound to cores with hwloc
// (thread t to the t-th core, wrapping around when there are more threads than cores: such runs
// are oversubscribed and reported as such).
#pragma once

#include <string>
#include <vector>

namespace fewha {

struct MachineTopology {
  int physical_cores = 1;
  int hardware_threads = 1;
  std::string cpu_model;
  std::vector<std::pair<std::string, long long>> caches;  // e.g. {"L1d", 49152}, per instance
};

// The machine, read once with hwloc.
const MachineTopology& machine_topology();

// Sets the OpenMP thread count for following parallel regions and pins thread t to core
// t mod physical_cores. Returns the binding actually used, one line per thread
// ("thread 0 -> core 0 (PU 0)").
std::vector<std::string> set_threads(int n);

// The current OpenMP thread count (what set_threads last set).
int thread_count();

}  // namespace fewha
