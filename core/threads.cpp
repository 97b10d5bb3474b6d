#include "core/threads.hpp"

#include <hwloc.h>
#include <omp.h>

#include <cstdio>
#include <stdexcept>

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

MachineTopology read_topology() {
  MachineTopology m;
  hwloc_topology_t topo = hwloc().topo;
  m.physical_cores = std::max(1, hwloc_get_nbobjs_by_type(topo, HWLOC_OBJ_CORE));
  m.hardware_threads = std::max(1, hwloc_get_nbobjs_by_type(topo, HWLOC_OBJ_PU));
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

}  // namespace

const MachineTopology& machine_topology() {
  static const MachineTopology m = read_topology();
  return m;
}

std::vector<std::string> set_threads(int n) {
  if (n < 1) throw std::invalid_argument("thread count must be >= 1, got " + std::to_string(n));
  omp_set_dynamic(0);
  omp_set_num_threads(n);
  hwloc_topology_t topo = hwloc().topo;
  const int cores = machine_topology().physical_cores;
  std::vector<std::string> binding(n);
#pragma omp parallel num_threads(n)
  {
    const int t = omp_get_thread_num();
    hwloc_obj_t core = hwloc_get_obj_by_type(topo, HWLOC_OBJ_CORE, t % cores);
    std::string line = "thread " + std::to_string(t);
    if (core && core->cpuset) {
      hwloc_bitmap_t set = hwloc_bitmap_dup(core->cpuset);
      hwloc_bitmap_singlify(set);
      const int ok = hwloc_set_cpubind(topo, set, HWLOC_CPUBIND_THREAD);
      const int pu = hwloc_bitmap_first(set);
      line += " -> core " + std::to_string(core->logical_index) + " (PU " + std::to_string(pu) +
              ")" + (ok == 0 ? "" : " [binding refused]");
      hwloc_bitmap_free(set);
    } else {
      line += " -> unbound";
    }
    if (n > cores) line += " (oversubscribed)";
    binding[t] = line;
  }
  return binding;
}

int thread_count() { return omp_get_max_threads(); }

}  // namespace fewha
