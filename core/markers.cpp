#include "core/markers.hpp"

#ifdef FEWHA_LIKWID
#include <likwid-marker.h>
#endif

namespace fewha::markers {

const std::vector<const char*>& phase_regions() {
  static const std::vector<const char*> names = {
      kWaveletInverse, kPropagation,        kShackHartmann, kNoiseWeight, kShackHartmannAdjoint,
      kPropagationAdjoint, kWaveletTranspose, kVectorOps,   kPseudoOpenLoop, kFitting};
  return names;
}

void RegionStack::open(const char* name) {
  if (!open_.empty()) stop_(open_.back());
  open_.push_back(name);
  start_(name);
}

void RegionStack::close() {
  if (open_.empty()) return;
  stop_(open_.back());
  open_.pop_back();
  if (!open_.empty()) start_(open_.back());
}

#ifdef FEWHA_LIKWID
namespace {
void likwid_start(const char* r) { LIKWID_MARKER_START(r); }
void likwid_stop(const char* r) { LIKWID_MARKER_STOP(r); }

RegionStack& thread_stack() {
  thread_local RegionStack stack = [] {
    LIKWID_MARKER_THREADINIT;  // once per thread, on its first region
    return RegionStack(likwid_start, likwid_stop);
  }();
  return stack;
}
}  // namespace

void init() {
  LIKWID_MARKER_INIT;
  for (const char* r : phase_regions()) LIKWID_MARKER_REGISTER(r);
}

void close() { LIKWID_MARKER_CLOSE; }

void open(const char* region) { thread_stack().open(region); }

void close_region() { thread_stack().close(); }

void team_start(const char* region) {
#pragma omp parallel
  {
    LIKWID_MARKER_REGISTER(region);
    thread_stack().open(region);
  }
}

void team_stop(const char* region) {
  (void)region;
#pragma omp parallel
  { thread_stack().close(); }
}
#endif

}  // namespace fewha::markers
