// likwid marker regions around the phases of the real frame, one region name per phase shared by
// every variant (docs/benchmarks.md, "Hardware counters"). Built with -DFEWHA_LIKWID=ON (which
// defines FEWHA_LIKWID and LIKWID_PERFMON and links liblikwid); without it every macro expands to
// nothing, so the frame path carries no cost.
//
// FEWHA_REGION(name) opens a region on the calling thread until the end of the enclosing scope.
// Every thread of an operator's team runs every phase (core/execution.hpp), so each thread
// counts its own share on its own core. Regions are exclusive: a region opened inside another
// suspends the outer one until it closes (likwid-perfctr then reports each phase's own work, and
// the outer region's call count includes its resumptions). Without likwid-perfctr the likwid
// calls return at once (the marker API is inactive), so the programs run as usual.
#pragma once

#include <vector>

namespace fewha::markers {

// The phase regions of Algorithm 1 (paper eq. 10 and Alg. 1; docs/parallel-execution.md).
inline constexpr const char kWaveletInverse[] = "W_inverse";          // W^-1: c -> nodal layers
inline constexpr const char kPropagation[] = "propagation";           // P: layers (DMs) -> pupils
inline constexpr const char kShackHartmann[] = "shack_hartmann";      // Gamma (and NGS binning)
inline constexpr const char kNoiseWeight[] = "noise_weight";          // C^-1 with B, B^T for NGS
inline constexpr const char kShackHartmannAdjoint[] = "shack_hartmann_adjoint";  // Gamma^T, B^T
inline constexpr const char kPropagationAdjoint[] = "propagation_adjoint";       // P^T
inline constexpr const char kWaveletTranspose[] = "W_transpose";      // W^-T and + alpha D c
inline constexpr const char kVectorOps[] = "vector_ops";              // PCG vector operations
inline constexpr const char kPseudoOpenLoop[] = "pol";                // POL slopes s + Gamma P a
inline constexpr const char kFitting[] = "fitting";                   // F: layers -> DM commands

// Every region name above, for the documentation test and for bench_kernels.
const std::vector<const char*>& phase_regions();

// The exclusive nesting of regions on one thread, independent of likwid (tested without it):
// open(name) stops the innermost open region and starts `name`; close() stops the innermost and
// restarts the one below it.
class RegionStack {
 public:
  using Call = void (*)(const char*);
  RegionStack(Call start, Call stop) : start_(start), stop_(stop) {}
  void open(const char* name);
  void close();
  std::size_t depth() const { return open_.size(); }

 private:
  Call start_, stop_;
  std::vector<const char*> open_;
};

#ifdef FEWHA_LIKWID
void init();   // LIKWID_MARKER_INIT (in the program, before any thread opens a region)
void close();  // LIKWID_MARKER_CLOSE (writes likwid-perfctr's results)
void open(const char* region);   // the calling thread (LIKWID_MARKER_THREADINIT on first use)
void close_region();
// The region on every thread of a new OpenMP team (bench_kernels' measured loops).
void team_start(const char* region);
void team_stop(const char* region);

class Scoped {
 public:
  explicit Scoped(const char* region) { open(region); }
  ~Scoped() { close_region(); }
  Scoped(const Scoped&) = delete;
  Scoped& operator=(const Scoped&) = delete;
};
#endif

}  // namespace fewha::markers

#ifdef FEWHA_LIKWID
#define FEWHA_REGION_CAT2(a, b) a##b
#define FEWHA_REGION_CAT(a, b) FEWHA_REGION_CAT2(a, b)
#define FEWHA_REGION(name) \
  const ::fewha::markers::Scoped FEWHA_REGION_CAT(fewha_marker_region_, __LINE__)(name)
#define FEWHA_MARKER_INIT() ::fewha::markers::init()
#define FEWHA_MARKER_CLOSE() ::fewha::markers::close()
#define FEWHA_MARKER_START(name) ::fewha::markers::team_start(name)
#define FEWHA_MARKER_STOP(name) ::fewha::markers::team_stop(name)
#else
#define FEWHA_REGION(name) ((void)0)
#define FEWHA_MARKER_INIT() ((void)0)
#define FEWHA_MARKER_CLOSE() ((void)0)
#define FEWHA_MARKER_START(name) ((void)(name))
#define FEWHA_MARKER_STOP(name) ((void)(name))
#endif
