// likwid marker calls for bench_kernels (see markers.hpp); empty without FEWHA_LIKWID.
#include "bench/kernels/markers.hpp"

#ifdef FEWHA_LIKWID
#include <likwid-marker.h>

namespace fewha::bench {

void marker_init() { LIKWID_MARKER_INIT; }

void marker_close() { LIKWID_MARKER_CLOSE; }

// Every thread of the team registers (idempotent) and starts the region on its own core.
void marker_start(const char* region) {
#pragma omp parallel
  {
    LIKWID_MARKER_REGISTER(region);
    LIKWID_MARKER_START(region);
  }
}

void marker_stop(const char* region) {
#pragma omp parallel
  { LIKWID_MARKER_STOP(region); }
}

}  // namespace fewha::bench
#endif
