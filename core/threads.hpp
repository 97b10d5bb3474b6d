// Thread count and pinning for the OpenMP variants. Pinning respects the CPU set the process
// inherited (taskset, cgroup cpusets): only cores with at least one allowed PU are used, thread t
// goes to one allowed PU of the t-th allowed core, wrapping around when there are more threads
// than allowed cores: such runs are oversubscribed and reported as such. When OMP_PLACES or
// OMP_PROC_BIND is set, the OpenMP runtime's binding is kept instead, and set_pinning(false)
// turns pinning off (the --no-pin option of the programs).
#pragma once

#include <string>
#include <vector>

namespace fewha {

struct MachineTopology {
  int physical_cores = 1;
  int hardware_threads = 1;
  int allowed_cores = 1;  // cores with at least one PU in the process's inherited CPU set
  int allowed_pus = 1;    // PUs in that set
  std::string cpu_model;
  std::vector<std::pair<std::string, long long>> caches;  // e.g. {"L1d", 49152}, per instance
};

// The machine, read once with hwloc.
const MachineTopology& machine_topology();

// Who binds the threads in set_threads.
enum class Pinning {
  allowed_cores,   // set_threads pins thread t to the t-th allowed core (the default)
  openmp_runtime,  // OMP_PLACES or OMP_PROC_BIND is set: the runtime's binding is kept
  off,             // set_pinning(false): threads may run on any allowed PU
};

// Turns pinning by set_threads on or off for the whole process (default on). Has no effect when
// OMP_PLACES or OMP_PROC_BIND is set: the OpenMP runtime binds then.
void set_pinning(bool on);

// The rule set_threads follows now.
Pinning pinning();

// Sets the OpenMP thread count for following parallel regions and binds the threads as
// pinning() says. Returns the binding, one line per thread: "thread 0 -> core 0 (PU 0)" when
// pinned, "thread 0 -> PU 3 (OpenMP runtime's binding: OMP_PLACES=cores)" read back from the
// runtime, "thread 0 -> unbound (pinning off)"; " (oversubscribed)" is appended when n exceeds
// the allowed cores.
std::vector<std::string> set_threads(int n);

// The current OpenMP thread count (what set_threads last set).
int thread_count();

}  // namespace fewha
