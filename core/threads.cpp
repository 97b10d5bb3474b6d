#include "core/threads.hpp"

#include <hwloc.h>
#include <omp.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <vector>

namespace fewha {

namespace {

struct Hwloc {
  hwloc_topology_t topo = nullptr;
  Hwloc() {
    hwloc_topology_init(&topo);
    hwloc_topology_load(topo);
  }
  ~Hwloc() { hwloc_topology_destroy(topo); }
};

Hwloc& hwloc() {
  static Hwloc h;
  return h;
}

struct Bitmap {
  hwloc_bitmap_t set = hwloc_bitmap_alloc();
  Bitmap() = default;
  Bitmap(const Bitmap&) = delete;
  Bitmap& operator=(const Bitmap&) = delete;
  ~Bitmap() { hwloc_bitmap_free(set); }
};

// "OMP_PLACES=cores, OMP_PROC_BIND=close" for the variables that are set and not empty, read once
// (the runtime reads them once too, at start-up).
const std::string& openmp_binding_variables() {
  static const std::string text = [] {
    std::string s;
    for (const char* name : {"OMP_PLACES", "OMP_PROC_BIND"})
      if (const char* value = std::getenv(name); value && *value)
        s += (s.empty() ? "" : ", ") + std::string(name) + "=" + value;
    return s;
  }();
  return text;
}

// The PUs of the OpenMP runtime's places (empty when it has none).
void add_openmp_places(hwloc_bitmap_t set) {
  for (int p = 0; p < omp_get_num_places(); ++p) {
    std::vector<int> ids(static_cast<std::size_t>(omp_get_place_num_procs(p)));
    omp_get_place_proc_ids(p, ids.data());
    for (int id : ids) hwloc_bitmap_set(set, static_cast<unsigned>(id));
  }
}

// The PUs this process may run on, as inherited (taskset, cgroup cpusets). Read on first use:
// set_threads pins the calling thread too, so a later read would see our own binding. The
// OpenMP runtime binds the initial thread at start-up when OMP_PLACES / OMP_PROC_BIND is set,
// and builds its places from the inherited set, so their PUs are added back.
hwloc_const_bitmap_t inherited_pus() {
  static const Bitmap pus;
  static const bool read = [] {
    hwloc_topology_t topo = hwloc().topo;
    if (hwloc_get_cpubind(topo, pus.set, HWLOC_CPUBIND_PROCESS) != 0)
      hwloc_bitmap_copy(pus.set, hwloc_topology_get_topology_cpuset(topo));
    if (!openmp_binding_variables().empty()) add_openmp_places(pus.set);
    hwloc_bitmap_and(pus.set, pus.set, hwloc_topology_get_allowed_cpuset(topo));
    if (hwloc_bitmap_iszero(pus.set))
      hwloc_bitmap_copy(pus.set, hwloc_topology_get_allowed_cpuset(topo));
    return true;
  }();
  (void)read;
  return pus.set;
}

// The cores with at least one inherited PU, in hwloc's logical order.
const std::vector<hwloc_obj_t>& allowed_cores() {
  static const std::vector<hwloc_obj_t> cores = [] {
    hwloc_topology_t topo = hwloc().topo;
    std::vector<hwloc_obj_t> v;
    const int n = hwloc_get_nbobjs_by_type(topo, HWLOC_OBJ_CORE);
    for (int i = 0; i < n; ++i) {
      hwloc_obj_t core = hwloc_get_obj_by_type(topo, HWLOC_OBJ_CORE, static_cast<unsigned>(i));
      if (core && core->cpuset && hwloc_bitmap_intersects(core->cpuset, inherited_pus()))
        v.push_back(core);
    }
    return v;
  }();
  return cores;
}

MachineTopology read_topology() {
  MachineTopology m;
  hwloc_topology_t topo = hwloc().topo;
  m.physical_cores = std::max(1, hwloc_get_nbobjs_by_type(topo, HWLOC_OBJ_CORE));
  m.hardware_threads = std::max(1, hwloc_get_nbobjs_by_type(topo, HWLOC_OBJ_PU));
  m.allowed_cores = std::max(1, static_cast<int>(allowed_cores().size()));
  m.allowed_pus = std::max(1, hwloc_bitmap_weight(inherited_pus()));
  if (hwloc_obj_t pkg = hwloc_get_obj_by_type(topo, HWLOC_OBJ_PACKAGE, 0))
    if (const char* model = hwloc_obj_get_info_by_name(pkg, "CPUModel")) m.cpu_model = model;
  const struct { hwloc_obj_type_t type; const char* name; } levels[] = {
      {HWLOC_OBJ_L1CACHE, "L1d"}, {HWLOC_OBJ_L2CACHE, "L2"}, {HWLOC_OBJ_L3CACHE, "L3"}};
  for (const auto& level : levels) {
    if (hwloc_obj_t c = hwloc_get_obj_by_type(topo, level.type, 0))
      m.caches.emplace_back(level.name, static_cast<long long>(c->attr->cache.size));
  }
  return m;
}

std::atomic<bool> pinning_on{true};
std::atomic<bool> pinned_before{false};  // set_threads has bound threads of this process

// Pins the calling thread, thread t of the team, to one allowed PU of the t-th allowed core.
// Threads that wrap around go to the core's next allowed PU (its SMT sibling), if it has one.
std::string pin_to_allowed_core(int t) {
  const std::vector<hwloc_obj_t>& cores = allowed_cores();
  if (cores.empty()) return "unbound (no core found)";
  const int count = static_cast<int>(cores.size());
  hwloc_obj_t core = cores[static_cast<std::size_t>(t % count)];
  Bitmap pus;
  hwloc_bitmap_and(pus.set, core->cpuset, inherited_pus());
  int pu = hwloc_bitmap_first(pus.set);
  for (int round = (t / count) % hwloc_bitmap_weight(pus.set); round > 0; --round)
    pu = hwloc_bitmap_next(pus.set, pu);
  hwloc_bitmap_only(pus.set, static_cast<unsigned>(pu));
  const int ok = hwloc_set_cpubind(hwloc().topo, pus.set, HWLOC_CPUBIND_THREAD);
  return "core " + std::to_string(core->logical_index) + " (PU " + std::to_string(pu) + ")" +
         (ok == 0 ? "" : " [binding refused]");
}

// The calling thread's binding as it is: "PU 3", "PUs 0-1", or "unbound" when it may run on
// every inherited PU (a single PU is named: with one allowed PU every binding is that PU).
std::string current_binding() {
  Bitmap set;
  if (hwloc_get_cpubind(hwloc().topo, set.set, HWLOC_CPUBIND_THREAD) != 0) return "binding unknown";
  if (hwloc_bitmap_weight(set.set) == 1) return "PU " + std::to_string(hwloc_bitmap_first(set.set));
  if (hwloc_bitmap_isincluded(inherited_pus(), set.set)) return "unbound";
  char list[256];
  hwloc_bitmap_list_snprintf(list, sizeof list, set.set);
  return std::string("PUs ") + list;
}

// Gives the calling thread back the inherited set, undoing an earlier pin of ours.
void unpin() { hwloc_set_cpubind(hwloc().topo, inherited_pus(), HWLOC_CPUBIND_THREAD); }

}  // namespace

const MachineTopology& machine_topology() {
  static const MachineTopology m = read_topology();
  return m;
}

void set_pinning(bool on) { pinning_on = on; }

Pinning pinning() {
  if (!openmp_binding_variables().empty()) return Pinning::openmp_runtime;
  return pinning_on ? Pinning::allowed_cores : Pinning::off;
}

std::vector<std::string> set_threads(int n) {
  if (n < 1) throw std::invalid_argument("thread count must be >= 1, got " + std::to_string(n));
  const Pinning rule = pinning();
  const int cores = machine_topology().allowed_cores;  // reads the inherited set before pinning
  omp_set_dynamic(0);
  omp_set_num_threads(n);
  std::vector<std::string> binding(static_cast<std::size_t>(n));
  const bool was_pinned = pinned_before;
  if (rule == Pinning::allowed_cores) pinned_before = true;
#pragma omp parallel num_threads(n)
  {
    const int t = omp_get_thread_num();
    std::string where;
    switch (rule) {
      case Pinning::allowed_cores:
        where = pin_to_allowed_core(t);
        break;
      case Pinning::openmp_runtime:
        where = current_binding() + " (OpenMP runtime's binding: " + openmp_binding_variables() + ")";
        break;
      case Pinning::off:
        if (was_pinned) unpin();
        where = current_binding() + " (pinning off)";
        break;
    }
    if (n > cores) where += " (oversubscribed)";
    binding[static_cast<std::size_t>(t)] = "thread " + std::to_string(t) + " -> " + where;
  }
  return binding;
}

int thread_count() { return omp_get_max_threads(); }

}  // namespace fewha
