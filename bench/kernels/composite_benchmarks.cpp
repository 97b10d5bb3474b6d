// The composite operators on MAORY: M (one PCG iteration's operator), the right-hand side, and
// the whole frame of Algorithm 1 (closed loop, 2 and 4 PCG iterations) on a model slope stream.
#include "bench/kernels/maory_fixture.hpp"
#include "core/markers.hpp"
#include "bench/kernels/registration.hpp"

namespace fewha::bench {

namespace {

void register_apply_M() {
  BenchmarkSpec s;
  s.family = "apply_M";
  s.size = "maory";
  s.cost = apply_M_cost(maory().sys);
  s.body = [](benchmark::State& state, const KernelTable<float>& k, const char* region) {
    Tomography<float>& op = maory_operator(k);
    const std::vector<float> c = random_vector(op.n_coeffs(), 20);
    std::vector<float> out(op.n_coeffs());
    FEWHA_MARKER_START(region);
    for (auto _ : state) {
      op.apply_M(c.data(), out.data());
      benchmark::ClobberMemory();
    }
    FEWHA_MARKER_STOP(region);
  };
  register_for_variants(s);
}

// apply_M with the data term's pass forced: the fused per-WFS pass against the four phases with
// barriers between them (core/tomography.hpp, DataTermPass). Bitwise the same result; run them
// with --benchmark_enable_random_interleaving for an interleaved A/B comparison.
void register_apply_M_pass(const char* family, DataTermPass pass) {
  BenchmarkSpec s;
  s.family = family;
  s.size = "maory";
  s.cost = apply_M_cost(maory().sys);
  s.body = [pass](benchmark::State& state, const KernelTable<float>& k, const char* region) {
    Tomography<float>& op = maory_operator(k);
    const std::vector<float> c = random_vector(op.n_coeffs(), 20);
    std::vector<float> out(op.n_coeffs());
    op.set_data_term_pass(pass);
    FEWHA_MARKER_START(region);
    for (auto _ : state) {
      op.apply_M(c.data(), out.data());
      benchmark::ClobberMemory();
    }
    FEWHA_MARKER_STOP(region);
    op.set_data_term_pass(DataTermPass::automatic);
  };
  register_for_variants(s);
}

void register_rhs() {
  BenchmarkSpec s;
  s.family = "rhs";
  s.size = "maory";
  s.cost = rhs_cost(maory().sys);
  s.body = [](benchmark::State& state, const KernelTable<float>& k, const char* region) {
    Tomography<float>& op = maory_operator(k);
    const float* slopes = maory().open_loop_frame(0);
    std::vector<float> b(op.n_coeffs());
    FEWHA_MARKER_START(region);
    for (auto _ : state) {
      op.rhs(slopes, b.data());
      benchmark::ClobberMemory();
    }
    FEWHA_MARKER_STOP(region);
  };
  register_for_variants(s);
}

// Steady state: `iterations` stored directions at entry (the first frame has none, its cost is
// a little lower; frames with dropped directions are counted in the "dropped" counter).
void register_frame(int iterations) {
  BenchmarkSpec s;
  s.family = "frame";
  s.size = "iterations:" + std::to_string(iterations);
  s.cost = frame_cost(maory().sys, iterations, iterations, true);
  s.body = [iterations](benchmark::State& state, const KernelTable<float>& k, const char* region) {
    ClosedLoopReplay& loop = closed_loop_replay(k, iterations);
    double pcg_iterations = 0, dropped = 0;
    for (auto _ : state) {
      state.PauseTiming();  // the slopes of this frame: open-loop stream - Gamma P_dm a_applied
      loop.next_slopes();
      state.ResumeTiming();
      FEWHA_MARKER_START(region);
      const FrameReport r = loop.reconstruct();
      FEWHA_MARKER_STOP(region);
      pcg_iterations += r.pcg.iterations;
      dropped += r.pcg.directions_dropped() || r.pcg.broke_down();
    }
    state.counters["pcg_iterations"] = benchmark::Counter(pcg_iterations, benchmark::Counter::kAvgIterations);
    state.counters["dropped"] = benchmark::Counter(dropped, benchmark::Counter::kAvgIterations);
  };
  register_for_variants(s);
}

}  // namespace

void register_composite_benchmarks() {
  register_apply_M();
  register_apply_M_pass("apply_M_fused", DataTermPass::fused);
  register_apply_M_pass("apply_M_phased", DataTermPass::phased);
  register_rhs();
  register_frame(2);
  register_frame(4);
}

}  // namespace fewha::bench
