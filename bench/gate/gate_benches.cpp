#include "bench/gate/gate_benches.hpp"

#include <random>

#include "kernels/dwt.hpp"

namespace fewha::gate {

namespace {

std::vector<float> random_vector(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::vector<float> v(n);
  for (float& x : v) x = u(rng);
  return v;
}

// Buffers of one variant: inputs are shared, outputs are the variant's own.
struct FamilyBuffers {
  std::vector<float> layers_in, layers_out;      // sys.n_coeffs
  std::vector<std::vector<float>> dwt_work;      // per layer
  std::vector<std::vector<float>> pupil_in, pupil_out;  // per WFS, pupil_size
  std::vector<float> fine_slopes;                // 2 n_active, per WFS
  std::vector<std::vector<float>> fine_out;
  std::vector<float> slopes_in, slopes_out;      // sys.n_slopes
};

std::shared_ptr<FamilyBuffers> make_buffers(const System& sys) {
  auto b = std::make_shared<FamilyBuffers>();
  b->layers_in = random_vector(sys.n_coeffs, 11);
  b->layers_out.assign(sys.n_coeffs, 0.f);
  for (const LayerGrid& l : sys.layers) b->dwt_work.emplace_back(kernels::dwt2_work_size(l.n));
  for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
    b->pupil_in.push_back(random_vector(sys.pupil_size(), 100 + g));
    b->pupil_out.emplace_back(sys.pupil_size(), 0.f);
    b->fine_out.emplace_back(2 * static_cast<std::size_t>(sys.sh.n_active()), 0.f);
  }
  b->fine_slopes = random_vector(2 * static_cast<std::size_t>(sys.sh.n_active()), 12);
  b->slopes_in = random_vector(sys.n_slopes, 13);
  b->slopes_out.assign(sys.n_slopes, 0.f);
  return b;
}

struct Family {
  std::string kernel, family, description;
  // The function pointers the family's work calls: equal signatures mean equal work.
  std::vector<const void*> (*signature)(const KernelTable<float>&);
  std::function<void()> (*make_run)(const System&, const KernelTable<float>&,
                                    std::shared_ptr<FamilyBuffers>);
};

template <class F>
const void* ptr(F f) {
  return reinterpret_cast<const void*>(f);
}

std::vector<Family> families() {
  return {
      {"dwt_forward", "dwt", "W of every layer (128^2 and 2 x 64^2, db3, all levels)",
       [](const KernelTable<float>& k) { return std::vector<const void*>{ptr(k.dwt2_forward)}; },
       [](const System& sys, const KernelTable<float>& k, std::shared_ptr<FamilyBuffers> b) {
         return std::function<void()>([&sys, &k, b] {
           for (std::size_t l = 0; l < sys.layers.size(); ++l) {
             const LayerGrid& g = sys.layers[l];
             k.dwt2_forward(g.n, g.levels, b->layers_in.data() + g.offset,
                            b->layers_out.data() + g.offset, b->dwt_work[l].data());
           }
         });
       }},
      {"dwt_inverse", "dwt", "W^T (the inverse) of every layer",
       [](const KernelTable<float>& k) { return std::vector<const void*>{ptr(k.dwt2_inverse)}; },
       [](const System& sys, const KernelTable<float>& k, std::shared_ptr<FamilyBuffers> b) {
         return std::function<void()>([&sys, &k, b] {
           for (std::size_t l = 0; l < sys.layers.size(); ++l) {
             const LayerGrid& g = sys.layers[l];
             k.dwt2_inverse(g.n, g.levels, b->layers_in.data() + g.offset,
                            b->layers_out.data() + g.offset, b->dwt_work[l].data());
           }
         });
       }},
      {"bilinear_apply", "bilinear", "P_{g,l}: every layer into every WFS's pupil (27 plans)",
       [](const KernelTable<float>& k) { return std::vector<const void*>{ptr(k.bilinear_apply_add)}; },
       [](const System& sys, const KernelTable<float>& k, std::shared_ptr<FamilyBuffers> b) {
         return std::function<void()>([&sys, &k, b] {
           for (std::size_t g = 0; g < sys.wfs.size(); ++g)
             for (std::size_t l = 0; l < sys.layers.size(); ++l)
               k.bilinear_apply_add(sys.layer_to_pupil[g][l],
                                    b->layers_in.data() + sys.layers[l].offset,
                                    b->pupil_out[g].data());
         });
       }},
      {"bilinear_adjoint", "bilinear", "P_{g,l}^T: every WFS's pupil back onto every layer",
       [](const KernelTable<float>& k) { return std::vector<const void*>{ptr(k.bilinear_adjoint_add)}; },
       [](const System& sys, const KernelTable<float>& k, std::shared_ptr<FamilyBuffers> b) {
         return std::function<void()>([&sys, &k, b] {
           for (std::size_t g = 0; g < sys.wfs.size(); ++g)
             for (std::size_t l = 0; l < sys.layers.size(); ++l)
               k.bilinear_adjoint_add(sys.layer_to_pupil[g][l], b->pupil_in[g].data(),
                                      b->layers_out.data() + sys.layers[l].offset);
         });
       }},
      {"shack_hartmann", "shack_hartmann", "Gamma of every WFS (NGS: fine sensor and binning)",
       [](const KernelTable<float>& k) {
         return std::vector<const void*>{ptr(k.shack_hartmann), ptr(k.ngs_bin)};
       },
       [](const System& sys, const KernelTable<float>& k, std::shared_ptr<FamilyBuffers> b) {
         return std::function<void()>([&sys, &k, b] {
           for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
             float* s_g = b->slopes_out.data() + sys.wfs[g].slope_offset;
             if (sys.wfs[g].is_lgs()) {
               k.shack_hartmann(sys.sh, b->pupil_in[g].data(), s_g);
             } else {
               k.shack_hartmann(sys.sh, b->pupil_in[g].data(), b->fine_out[g].data());
               k.ngs_bin(sys.ngs_binning, b->fine_out[g].data(), s_g);
             }
           }
         });
       }},
      {"shack_hartmann_adjoint", "shack_hartmann", "Gamma^T of every WFS",
       [](const KernelTable<float>& k) {
         return std::vector<const void*>{ptr(k.shack_hartmann_adjoint), ptr(k.ngs_bin_adjoint)};
       },
       [](const System& sys, const KernelTable<float>& k, std::shared_ptr<FamilyBuffers> b) {
         return std::function<void()>([&sys, &k, b] {
           for (std::size_t g = 0; g < sys.wfs.size(); ++g) {
             const float* s_g = b->slopes_in.data() + sys.wfs[g].slope_offset;
             if (sys.wfs[g].is_lgs()) {
               k.shack_hartmann_adjoint(sys.sh, s_g, b->pupil_out[g].data());
             } else {
               k.ngs_bin_adjoint(sys.ngs_binning, s_g, b->fine_out[g].data());
               k.shack_hartmann_adjoint(sys.sh, b->fine_out[g].data(), b->pupil_out[g].data());
             }
           }
         });
       }},
      {"noise_weight", "noise_weight", "C^-1 of every WFS (LGS with tip-tilt removal)",
       [](const KernelTable<float>& k) { return std::vector<const void*>{ptr(k.noise_weight)}; },
       [](const System& sys, const KernelTable<float>& k, std::shared_ptr<FamilyBuffers> b) {
         return std::function<void()>([&sys, &k, b] {
           for (const WavefrontSensor& g : sys.wfs)
             k.noise_weight(g.noise, b->slopes_in.data() + g.slope_offset,
                            b->slopes_out.data() + g.slope_offset);
         });
       }},
  };
}

}  // namespace

std::vector<std::string> timing_family_names() {
  return {"dwt", "bilinear", "shack_hartmann", "noise_weight", "apply_M", "frame"};
}

std::vector<KernelBench> kernel_benches(const System& sys, const std::vector<GateVariant>& variants) {
  std::vector<KernelBench> out;
  for (const Family& f : families()) {
    KernelBench bench{f.kernel, f.family, f.description, {}, {}};
    std::vector<std::pair<std::string, std::vector<const void*>>> seen;
    for (const GateVariant& v : variants) {
      const std::vector<const void*> sig = f.signature(*v.kernels);
      std::string same_as;
      for (const auto& [name, other] : seen)
        if (other == sig) same_as = name;
      if (!same_as.empty()) {
        bench.notes.push_back(v.name + ": same kernel functions as " + same_as);
        continue;
      }
      seen.emplace_back(v.name, sig);
      bench.variants.push_back({v.name, v.threads, f.make_run(sys, *v.kernels, make_buffers(sys))});
    }
    out.push_back(std::move(bench));
  }
  return out;
}

KernelBench apply_M_bench(const std::vector<Reconstructor*>& reconstructors,
                          const std::vector<GateVariant>& variants) {
  KernelBench bench{"apply_M", "apply_M", "out = M c (eq. 10) through the variant's Tomography", {}, {}};
  for (std::size_t i = 0; i < reconstructors.size(); ++i) {
    Tomography<float>* op = &reconstructors[i]->tomography();
    auto c = std::make_shared<std::vector<float>>(random_vector(op->n_coeffs(), 21));
    auto out = std::make_shared<std::vector<float>>(op->n_coeffs());
    bench.variants.push_back(
        {variants[i].name, variants[i].threads, [op, c, out] { op->apply_M(c->data(), out->data()); }});
  }
  return bench;
}

KernelBench frame_bench(const std::vector<Reconstructor*>& reconstructors,
                        const std::vector<GateVariant>& variants,
                        std::shared_ptr<const std::vector<std::vector<float>>> recorded_slopes) {
  KernelBench bench{"frame", "frame",
                    "one closed-loop frame of Algorithm 1 on recorded closed-loop slopes", {}, {}};
  for (std::size_t i = 0; i < reconstructors.size(); ++i) {
    Reconstructor* rec = reconstructors[i];
    rec->reset();
    auto commands = std::make_shared<std::vector<float>>(rec->system().n_actuators);
    auto next = std::make_shared<std::size_t>(0);
    bench.variants.push_back({variants[i].name, variants[i].threads,
                              [rec, commands, next, recorded_slopes] {
                                const auto& s = (*recorded_slopes)[(*next)++ % recorded_slopes->size()];
                                rec->reconstruct_frame(s.data(), commands->data());
                              }});
  }
  return bench;
}

}  // namespace fewha::gate
