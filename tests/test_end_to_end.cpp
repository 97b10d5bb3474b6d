// End to end on elt-half: von Karman layers from the phase-screen generator, slopes through the
// model with noise, one solve. The reconstructed wavefront in each LGS direction must explain most
// of the true wavefront's variance (piston removed) over the pupil.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "core/augmented_pcg.hpp"
#include "core/config.hpp"
#include "core/preconditioner.hpp"
#include "core/prior.hpp"
#include "core/system.hpp"
#include "core/tomography.hpp"
#include "sim/model_stream.hpp"

namespace fewha {
namespace {

// Pupil nodes that are corners of an active subaperture.
std::vector<int> pupil_nodes(const System& sys) {
  std::vector<unsigned char> used(sys.pupil_size(), 0);
  for (int a : sys.sh.active) {
    const int i = a / sys.n_sub, j = a % sys.n_sub;
    for (int di = 0; di < 2; ++di)
      for (int dj = 0; dj < 2; ++dj) used[(i + di) * sys.pupil_n + j + dj] = 1;
  }
  std::vector<int> nodes;
  for (std::size_t k = 0; k < used.size(); ++k)
    if (used[k]) nodes.push_back(static_cast<int>(k));
  return nodes;
}

std::vector<double> wavefront(const System& sys, int g, const std::vector<double>& nodal) {
  std::vector<double> w(sys.pupil_size(), 0.0);
  for (std::size_t l = 0; l < sys.layers.size(); ++l)
    kernels::bilinear_apply_add(sys.layer_to_pupil[g][l], nodal.data() + sys.layers[l].offset,
                                w.data());
  return w;
}

TEST(EndToEnd, EltHalfReconstructionExplainsLgsWavefronts) {
  const System sys = build_system(load_config("elt-half"));
  const std::vector<double> prior = make_prior(sys);
  Tomography<double> op(sys, prior, sys.config.reconstructor.alpha, reference_kernels<double>());
  JacobiPreconditioner jacobi(op, sys.config.reconstructor.tau);
  ModelStreamOptions so;
  so.seed = 11;
  ModelSlopeStream stream(sys, so);  // noise on, at the configured (high) flux

  std::vector<double> truth(sys.n_coeffs);
  stream.true_layers(0, truth.data());
  std::vector<float> sf(sys.n_slopes);
  stream.open_loop_slopes(0, sf.data());
  const std::vector<double> s(sf.begin(), sf.end());
  std::vector<double> b(sys.n_coeffs), c(sys.n_coeffs, 0.0), nodal(sys.n_coeffs);
  op.rhs(s.data(), b.data());
  std::vector<double> r = b;
  AugmentedPcg<double> pcg(sys.n_coeffs, 1, reference_kernels<double>());
  auto apply = [&](const double* in, double* out) { op.apply_M(in, out); };
  const PcgStats st =
      pcg.solve_plain(apply, jacobi.inverse_diagonal().data(), c.data(), r.data(),
                      StopRule::relative_to_entry(200, 1e-6));
  op.wavelet_to_nodal(c.data(), nodal.data());

  const std::vector<int> nodes = pupil_nodes(sys);
  const double threshold = 0.90;
  for (int g = 0; g < sys.n_lgs(); ++g) {
    const std::vector<double> wt = wavefront(sys, g, truth), wr = wavefront(sys, g, nodal);
    double mt = 0, md = 0;
    for (int k : nodes) {
      mt += wt[k];
      md += wt[k] - wr[k];
    }
    mt /= nodes.size();
    md /= nodes.size();
    double var_true = 0, var_err = 0;
    for (int k : nodes) {
      var_true += (wt[k] - mt) * (wt[k] - mt);
      var_err += (wt[k] - wr[k] - md) * (wt[k] - wr[k] - md);
    }
    const double explained = 1.0 - var_err / var_true;
    EXPECT_GT(explained, threshold)
        << sys.wfs[g].label << ": explained variance " << explained << " (threshold "
        << threshold << "), PCG " << st.iterations << " iterations";
    std::printf("%s: explained wavefront variance %.4f (threshold %.2f)\n",
                sys.wfs[g].label.c_str(), explained, threshold);
  }
}

}  // namespace
}  // namespace fewha
