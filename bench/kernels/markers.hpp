// likwid marker regions around the measured loop of each micro-benchmark (built with
// -DFEWHA_LIKWID=ON, which defines FEWHA_LIKWID and LIKWID_PERFMON and links liblikwid).
// Without that option every macro expands to nothing. With it, and without likwid-perfctr, the
// likwid calls return at once (the marker API is inactive), so the benchmark still runs.
//
// A region is started and stopped on every thread of the current OpenMP team (the threads are
// pinned by fewha::set_threads), so that likwid-perfctr -C 0-N reads each core's counters for
// the threaded variants too. docs/benchmarks.md has the commands.
#pragma once

#ifdef FEWHA_LIKWID
namespace fewha::bench {
void marker_init();
void marker_close();
void marker_start(const char* region);
void marker_stop(const char* region);
}  // namespace fewha::bench
#define FEWHA_MARKER_INIT() ::fewha::bench::marker_init()
#define FEWHA_MARKER_CLOSE() ::fewha::bench::marker_close()
#define FEWHA_MARKER_START(name) ::fewha::bench::marker_start(name)
#define FEWHA_MARKER_STOP(name) ::fewha::bench::marker_stop(name)
#else
#define FEWHA_MARKER_INIT() ((void)0)
#define FEWHA_MARKER_CLOSE() ((void)0)
#define FEWHA_MARKER_START(name) ((void)(name))
#define FEWHA_MARKER_STOP(name) ((void)(name))
#endif
