// The kernel families on the MAORY plans (docs/mathematics.md, The MAORY default configuration):
// the DWT of the 128 and 64 layers, P and P^T of an LGS and an NGS on every layer, Gamma and
// Gamma^T, the NGS binning, the noise weight of an LGS, and the vector operations on n_coeffs.
#include "bench/kernels/maory_fixture.hpp"
#include "core/markers.hpp"
#include "bench/kernels/registration.hpp"

namespace fewha::bench {

namespace {

// The timed loop of a kernel, inside its likwid region.
template <class Call>
void timed(benchmark::State& state, const char* region, Call&& call) {
  FEWHA_MARKER_START(region);
  for (auto _ : state) {
    call();
    benchmark::ClobberMemory();
  }
  FEWHA_MARKER_STOP(region);
}

template <class Fn>
const void* id(Fn fn) {
  return reinterpret_cast<const void*>(fn);
}

void register_dwt(const LayerGrid& layer) {
  const int n = layer.n, levels = layer.levels;
  const std::string size = std::to_string(n);
  for (bool inverse : {false, true}) {
    BenchmarkSpec s;
    s.family = inverse ? "dwt2_inverse" : "dwt2_forward";
    s.size = size;
    s.cost = dwt2_cost(n, levels);
    s.body = [n, levels, inverse](benchmark::State& state, const KernelTable<float>& k,
                                  const char* region) {
      const std::vector<float> in = random_vector(static_cast<std::size_t>(n) * n, 1);
      std::vector<float> out(in.size()), work(kernels::dwt2_work_size(n));
      auto fn = inverse ? k.dwt2_inverse : k.dwt2_forward;
      timed(state, region, [&] { fn(n, levels, in.data(), out.data(), work.data()); });
    };
    s.function_of = [inverse](const KernelTable<float>& k) {
      return id(inverse ? k.dwt2_inverse : k.dwt2_forward);
    };
    register_for_variants(s);
  }
}

// P_{g,l} (out += P in) or P^T (in += P^T out) with plan layer_to_pupil[g][l].
void register_bilinear(int g, int l) {
  const MaoryFixture& f = maory();
  const kernels::BilinearPlan* plan = &f.sys.layer_to_pupil[g][l];
  const std::string size = f.sys.wfs[g].label + "_layer" + std::to_string(l);
  for (bool adjoint : {false, true}) {
    BenchmarkSpec s;
    s.family = adjoint ? "bilinear_adjoint" : "bilinear_apply";
    s.size = size;
    s.cost = adjoint ? bilinear_adjoint_cost(*plan) : bilinear_cost(*plan);
    s.body = [plan, adjoint](benchmark::State& state, const KernelTable<float>& k,
                             const char* region) {
      const std::size_t n_in = static_cast<std::size_t>(plan->in_n) * plan->in_n;
      const std::size_t n_out = static_cast<std::size_t>(plan->out_n) * plan->out_n;
      if (adjoint) {
        const std::vector<float> out = random_vector(n_out, 2);
        std::vector<float> in(n_in, 0.f);
        timed(state, region, [&] { k.bilinear_adjoint_add(*plan, out.data(), in.data()); });
      } else {
        const std::vector<float> in = random_vector(n_in, 3);
        std::vector<float> out(n_out, 0.f);
        timed(state, region, [&] { k.bilinear_apply_add(*plan, in.data(), out.data()); });
      }
    };
    s.function_of = [adjoint](const KernelTable<float>& k) {
      return adjoint ? id(k.bilinear_adjoint_add) : id(k.bilinear_apply_add);
    };
    register_for_variants(s);
  }
}

void register_shack_hartmann() {
  const MaoryFixture& f = maory();
  const kernels::ShackHartmannPlan* plan = &f.sys.sh;
  const std::size_t n_phase = f.sys.pupil_size(), n_slopes = 2 * plan->active.size();
  for (bool adjoint : {false, true}) {
    BenchmarkSpec s;
    s.family = adjoint ? "shack_hartmann_adjoint" : "shack_hartmann";
    s.size = std::to_string(plan->n_sub);
    s.cost = adjoint ? shack_hartmann_adjoint_cost(*plan) : shack_hartmann_cost(*plan);
    s.body = [=](benchmark::State& state, const KernelTable<float>& k, const char* region) {
      std::vector<float> phase = random_vector(n_phase, 4), slopes = random_vector(n_slopes, 5);
      if (adjoint)
        timed(state, region, [&] { k.shack_hartmann_adjoint(*plan, slopes.data(), phase.data()); });
      else
        timed(state, region, [&] { k.shack_hartmann(*plan, phase.data(), slopes.data()); });
    };
    s.function_of = [adjoint](const KernelTable<float>& k) {
      return adjoint ? id(k.shack_hartmann_adjoint) : id(k.shack_hartmann);
    };
    register_for_variants(s);
  }
}

void register_ngs_binning() {
  const MaoryFixture& f = maory();
  const kernels::NgsBinningPlan* plan = &f.sys.ngs_binning;
  const std::size_t n_fine = 2 * static_cast<std::size_t>(plan->n_fine_active);
  const std::size_t n_coarse = 2 * static_cast<std::size_t>(plan->n_big_active());
  const int big = f.sys.config.ngs.n_sub;
  for (bool adjoint : {false, true}) {
    BenchmarkSpec s;
    s.family = adjoint ? "ngs_bin_adjoint" : "ngs_bin";
    s.size = std::to_string(big) + "x" + std::to_string(big);
    s.cost = adjoint ? ngs_bin_adjoint_cost(*plan) : ngs_bin_cost(*plan);
    s.body = [=](benchmark::State& state, const KernelTable<float>& k, const char* region) {
      std::vector<float> fine = random_vector(n_fine, 6), coarse = random_vector(n_coarse, 7);
      if (adjoint)
        timed(state, region, [&] { k.ngs_bin_adjoint(*plan, coarse.data(), fine.data()); });
      else
        timed(state, region, [&] { k.ngs_bin(*plan, fine.data(), coarse.data()); });
    };
    s.function_of = [adjoint](const KernelTable<float>& k) {
      return adjoint ? id(k.ngs_bin_adjoint) : id(k.ngs_bin);
    };
    register_for_variants(s);
  }
}

void register_noise_weight(int g) {
  const MaoryFixture& f = maory();
  const kernels::NoiseWeightPlan* plan = &f.sys.wfs[g].noise;
  BenchmarkSpec s;
  s.family = "noise_weight";
  s.size = f.sys.wfs[g].label;
  s.cost = noise_weight_cost(*plan);
  s.body = [plan](benchmark::State& state, const KernelTable<float>& k, const char* region) {
    const std::size_t n = 2 * static_cast<std::size_t>(plan->n_active);
    const std::vector<float> in = random_vector(n, 8);
    std::vector<float> out(n);  // out of place, as in rhs (in place it would grow every call)
    timed(state, region, [&] { k.noise_weight(*plan, in.data(), out.data()); });
  };
  s.function_of = [](const KernelTable<float>& k) { return id(k.noise_weight); };
  register_for_variants(s);
}

void register_vector_ops(std::size_t n) {
  const std::string size = std::to_string(n);
  auto spec = [&](const char* family, KernelCost cost, Body body,
                  std::function<const void*(const KernelTable<float>&)> fn) {
    BenchmarkSpec s;
    s.family = family;
    s.size = size;
    s.cost = cost;
    s.body = std::move(body);
    s.function_of = std::move(fn);
    register_for_variants(s);
  };
  spec("dot", dot_cost(n),
       [n](benchmark::State& state, const KernelTable<float>& k, const char* region) {
         const std::vector<float> x = random_vector(n, 9), y = random_vector(n, 10);
         timed(state, region, [&] { benchmark::DoNotOptimize(k.dot(n, x.data(), y.data())); });
       },
       [](const KernelTable<float>& k) { return id(k.dot); });
  // y += a x with a small a, so that y stays of order 1 over millions of calls.
  spec("axpy", axpy_cost(n),
       [n](benchmark::State& state, const KernelTable<float>& k, const char* region) {
         const std::vector<float> x = random_vector(n, 11);
         std::vector<float> y = random_vector(n, 12);
         timed(state, region, [&] { k.axpy(n, 1e-7f, x.data(), y.data()); });
       },
       [](const KernelTable<float>& k) { return id(k.axpy); });
  // y = x + beta y with beta = 0.5: y converges to 2 x, no growth.
  spec("xpay", xpay_cost(n),
       [n](benchmark::State& state, const KernelTable<float>& k, const char* region) {
         const std::vector<float> x = random_vector(n, 13);
         std::vector<float> y = random_vector(n, 14);
         timed(state, region, [&] { k.xpay(n, x.data(), 0.5f, y.data()); });
       },
       [](const KernelTable<float>& k) { return id(k.xpay); });
  spec("pointwise_mult", pointwise_mult_cost(n),
       [n](benchmark::State& state, const KernelTable<float>& k, const char* region) {
         const std::vector<float> d = random_vector(n, 15), x = random_vector(n, 16);
         std::vector<float> y(n);
         timed(state, region, [&] { k.pointwise_mult(n, d.data(), x.data(), y.data()); });
       },
       [](const KernelTable<float>& k) { return id(k.pointwise_mult); });
  spec("copy", copy_cost(n),
       [n](benchmark::State& state, const KernelTable<float>& k, const char* region) {
         const std::vector<float> x = random_vector(n, 17);
         std::vector<float> y(n);
         timed(state, region, [&] { k.copy(n, x.data(), y.data()); });
       },
       [](const KernelTable<float>& k) { return id(k.copy); });
}

}  // namespace

void register_kernel_benchmarks() {
  const MaoryFixture& f = maory();
  // One DWT per distinct layer size (the two 64 x 64 layers share their plan).
  register_dwt(f.sys.layers[0]);
  for (const LayerGrid& l : f.sys.layers)
    if (l.n != f.sys.layers[0].n) {
      register_dwt(l);
      break;
    }
  const int lgs = 0, ngs = f.sys.n_lgs();  // LGS1 and NGS1
  for (int l = 0; l < static_cast<int>(f.sys.layers.size()); ++l) {
    register_bilinear(lgs, l);
    register_bilinear(ngs, l);
  }
  register_shack_hartmann();
  register_ngs_binning();
  register_noise_weight(lgs);
  register_vector_ops(f.sys.n_coeffs);
}

}  // namespace fewha::bench
