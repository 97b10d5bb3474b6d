// Exact diagonal of the data term of M (paper eq. 12), per WFS at unit noise.
//
// For WFS g write B_g = A_g W^-1. Three pieces:
// - LGS, local part diag(B^T Wb B), Wb the block-diagonal (2 x 2 per subaperture) weight at
//   sigma = 1: batched probing. Two coefficients of one layer whose basis functions' node
//   supports are further apart than what one subaperture reads never meet in a slope, so the
//   slopes b = B sum_p e_p of many such unit vectors split into disjoint per-probe parts, and
//   summing b_i^T Wb_i b_i over the subapertures i of probe p gives diag_p exactly (forward
//   only: no adjoint, no forward DWT). One layer at a time (layers meet in the same
//   subapertures). The probes of one pattern are a colour class of a periodic colouring of each
//   Mallat band; the coarsest bands (support near the whole grid) end up one coefficient each.
// - LGS tip-tilt removal, C^-1 = (I - T) Wb (I - T), T = U U^T, U = [t^x t^y] / sqrt(n_active):
//   diag(B^T C^-1 B)_k = b_k^T Wb b_k - 2 (U^T b_k).(U^T Wb b_k) + (U^T b_k)^T (U^T Wb U) (U^T b_k)
//   with b_k = B e_k; U^T b_k and U^T Wb b_k over all k are B^T U and B^T Wb U (4 adjoints).
// - NGS (a few slopes, each coupling the whole pupil): diag(B^T C B)_k = sum_rs V_rk C_rs V_sk
//   with V_r = B^T e_r, one adjoint per slope.
#include "core/preconditioner.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>

namespace fewha {
namespace {

// Safety margin (nodes) added to the exact separation that the probing needs.
constexpr int kExtraMargin = 2;

// The noise weight of a WFS at sigma = 1, optionally without its tip-tilt projection.
kernels::NoiseWeightPlan unit_noise_plan(const kernels::NoiseWeightPlan& plan, bool keep_tip_tilt) {
  kernels::NoiseWeightPlan unit = plan;
  unit.inv_sigma2 = 1.0;
  unit.remove_tip_tilt = keep_tip_tilt && plan.remove_tip_tilt;
  return unit;
}

// The shortest cyclic interval [start, start + length) holding every nonzero entry.
struct CyclicInterval {
  int start = 0, length = 0;
};

CyclicInterval cyclic_support(const std::vector<char>& nonzero) {
  const int n = static_cast<int>(nonzero.size());
  int longest_gap = 0, gap_end = 0, run = 0;  // the longest run of zeros ends before gap_end
  for (int i = 0; i < 2 * n; ++i) {
    run = nonzero[i % n] ? 0 : run + 1;
    if (std::min(run, n) > longest_gap) {
      longest_gap = std::min(run, n);
      gap_end = (i + 1) % n;
    }
  }
  return {gap_end, n - longest_gap};
}

// Colours the positions 0..n-1 of a periodic axis so that two positions of one colour are at
// least `min_distance` apart cyclically: q = floor(n / min_distance) contiguous blocks (each at
// least min_distance long), colour = offset inside the block. Returns the number of colours.
int cyclic_colouring(int n, int min_distance, std::vector<int>& colour) {
  colour.assign(n, 0);
  const int q = std::max(1, n / std::max(1, min_distance));
  int colours = 0;
  for (int b = 0; b < q; ++b) {
    const int begin = static_cast<int>(static_cast<long long>(b) * n / q);
    const int end = static_cast<int>(static_cast<long long>(b + 1) * n / q);
    for (int m = begin; m < end; ++m) colour[m] = m - begin;
    colours = std::max(colours, end - begin);
  }
  return colours;
}

// One band of the Mallat layout: positions (my, mx) < size at coefficient (row0 + my, col0 + mx);
// moving one position shifts the basis function by `stride` nodes (periodically).
struct Band {
  int row0, col0, size, stride;
};

std::vector<Band> mallat_bands(int n, int levels) {
  std::vector<Band> bands = {{0, 0, 1, n}};  // the approximation
  for (int k = 0; k < levels; ++k) {
    const int s = 1 << k;
    bands.push_back({0, s, s, n >> k});
    bands.push_back({s, 0, s, n >> k});
    bands.push_back({s, s, s, n >> k});
  }
  return bands;
}

template <class T>
class DataDiagonal {
 public:
  explicit DataDiagonal(Tomography<T>& op)
      : op_(op), sys_(op.system()), k_(op.kernels()),
        per_wfs_(sys_.wfs.size(), std::vector<double>(sys_.n_coeffs, 0.0)) {}

  std::vector<std::vector<double>> compute(int& probe_patterns) {
    std::vector<int> lgs;
    for (std::size_t g = 0; g < sys_.wfs.size(); ++g) {
      if (sys_.wfs[g].is_lgs())
        lgs.push_back(static_cast<int>(g));
      else
        dense_rows(static_cast<int>(g));
    }
    probe_patterns = 0;
    if (!lgs.empty())
      for (std::size_t l = 0; l < sys_.layers.size(); ++l) probe_patterns += probe_layer(l, lgs);
    for (int g : lgs)
      if (sys_.wfs[g].noise.remove_tip_tilt) tip_tilt_correction(g);
    // The entries are diagonals of positive semi-definite matrices; a negative one is rounding.
    for (auto& d : per_wfs_)
      for (double& v : d) v = std::max(v, 0.0);
    return std::move(per_wfs_);
  }

 private:
  // out = B_g^T slopes = W^-T A_g^T slopes (all layers), into double.
  void adjoint_to_coefficients(int g, const T* slopes, std::vector<double>& out) {
    nodal_.assign(sys_.n_coeffs, T(0));
    coeff_.resize(sys_.n_coeffs);
    op_.tomography_wfs_adjoint_add(g, slopes, nodal_.data());
    op_.nodal_to_wavelet(nodal_.data(), coeff_.data());
    out.assign(coeff_.begin(), coeff_.end());
  }

  // Few slopes: V_r = B^T e_r, C_rs from the kernel at sigma = 1, diag_k = sum_rs V_rk C_rs V_sk.
  void dense_rows(int g) {
    const WavefrontSensor& w = sys_.wfs[g];
    const int m = w.n_slopes;
    const kernels::NoiseWeightPlan unit = unit_noise_plan(w.noise, true);
    std::vector<std::vector<double>> V(m);
    std::vector<double> C(static_cast<std::size_t>(m) * m);
    std::vector<T> e(m, T(0)), ce(m);
    for (int r = 0; r < m; ++r) {
      e[r] = T(1);
      adjoint_to_coefficients(g, e.data(), V[r]);
      k_.noise_weight(unit, e.data(), ce.data());
      for (int s = 0; s < m; ++s) C[static_cast<std::size_t>(s) * m + r] = ce[s];
      e[r] = T(0);
    }
    std::vector<double>& d = per_wfs_[g];
    for (int r = 0; r < m; ++r)
      for (int s = 0; s < m; ++s) {
        const double c_rs = C[static_cast<std::size_t>(r) * m + s];
        if (c_rs == 0) continue;
        for (std::size_t k = 0; k < sys_.n_coeffs; ++k) d[k] += V[r][k] * c_rs * V[s][k];
      }
  }

  // The low-rank tip-tilt terms of the LGS g (see the file comment).
  void tip_tilt_correction(int g) {
    const WavefrontSensor& w = sys_.wfs[g];
    const kernels::NoiseWeightPlan local = unit_noise_plan(w.noise, false);
    const int na = local.n_active;
    if (w.n_slopes != 2 * na)
      throw std::logic_error("JacobiPreconditioner: WFS " + w.label + " has " +
                             std::to_string(w.n_slopes) + " slopes but a noise plan for " +
                             std::to_string(na) + " subapertures");
    const T u_value = static_cast<T>(1.0 / std::sqrt(static_cast<double>(na)));
    std::vector<T> u[2], wu[2];
    std::vector<double> bu[2], bwu[2];  // B^T u_a and B^T Wb u_a
    for (int a = 0; a < 2; ++a) {
      u[a].assign(2 * na, T(0));
      std::fill(u[a].begin() + a * na, u[a].begin() + (a + 1) * na, u_value);
      wu[a].resize(2 * na);
      k_.noise_weight(local, u[a].data(), wu[a].data());
      adjoint_to_coefficients(g, u[a].data(), bu[a]);
      adjoint_to_coefficients(g, wu[a].data(), bwu[a]);
    }
    double G[2][2];  // U^T Wb U
    for (int a = 0; a < 2; ++a)
      for (int b = 0; b < 2; ++b) {
        double s = 0;
        for (int i = 0; i < 2 * na; ++i) s += static_cast<double>(u[a][i]) * wu[b][i];
        G[a][b] = s;
      }
    const double g_xy = 0.5 * (G[0][1] + G[1][0]);
    std::vector<double>& d = per_wfs_[g];
    for (std::size_t k = 0; k < sys_.n_coeffs; ++k) {
      const double x = bu[0][k], y = bu[1][k];
      d[k] += -2.0 * (x * bwu[0][k] + y * bwu[1][k]) + G[0][0] * x * x + 2.0 * g_xy * x * y +
              G[1][1] * y * y;
    }
  }

  // diag(B_g^T Wb_g B_g) on the coefficients of layer l for every LGS g; returns the patterns.
  // Forward only: b = B_g sum_p e_p is a sum of parts with disjoint subapertures, so each
  // subaperture's term b_i^T Wb_i b_i belongs to the one probe whose node support its bilinear
  // stencils touch, and summing those terms per probe gives b_p^T Wb b_p = diag_p exactly.
  int probe_layer(std::size_t l, const std::vector<int>& lgs) {
    const LayerGrid& layer = sys_.layers[l];
    const int n = layer.n;
    const std::size_t nn = layer.size();
    const T inv_delta = static_cast<T>(1.0 / layer.spacing);
    const int n_sub = sys_.sh.n_sub;
    const int na = sys_.sh.n_active();

    // Node boxes [lo, hi] per axis that each subaperture column / row reads, per LGS.
    int spread = 0;
    std::vector<std::vector<int>> x_lo(lgs.size()), x_hi(lgs.size()), y_lo(lgs.size()),
        y_hi(lgs.size());
    auto stencil_span = [&](const kernels::Interp1D& axis, std::vector<int>& lo,
                            std::vector<int>& hi) {
      lo.resize(n_sub);
      hi.resize(n_sub);
      for (int p = 0; p < n_sub; ++p) {
        lo[p] = std::min(axis.k[p], axis.k[p + 1]);
        hi[p] = std::min(n - 1, std::max(axis.k[p], axis.k[p + 1]) + 1);
        spread = std::max(spread, hi[p] - lo[p]);
      }
    };
    for (std::size_t q = 0; q < lgs.size(); ++q) {
      const WavefrontSensor& w = sys_.wfs[lgs[q]];
      if (w.noise.n_active != na || (!w.noise.wxx.empty() && w.noise.wxx.size() != std::size_t(na)))
        throw std::logic_error("JacobiPreconditioner: the noise plan of " + w.label +
                               " does not match the " + std::to_string(na) + " subapertures");
      const kernels::BilinearPlan& p = sys_.layer_to_pupil[lgs[q]][l];
      stencil_span(p.x, x_lo[q], x_hi[q]);
      stencil_span(p.y, y_lo[q], y_hi[q]);
    }

    std::vector<T> probe(nn), nodal(nn), work(kernels::dwt2_work_size(n));
    std::vector<T> pupil(sys_.pupil_size()), slopes(2 * static_cast<std::size_t>(na));
    std::vector<char> nz_x(n), nz_y(n);
    std::vector<int> colour_x, colour_y, owner_x(n), owner_y(n);
    int patterns = 0;

    for (const Band& band : mallat_bands(n, layer.levels)) {
      // Support of the band's basis function at position (0, 0), synthesised (W^T e); the one
      // at position (my, mx) is this one moved by (my, mx) * stride nodes, periodically.
      std::fill(probe.begin(), probe.end(), T(0));
      probe[static_cast<std::size_t>(band.row0) * n + band.col0] = T(1);
      k_.dwt2_inverse(n, layer.levels, probe.data(), nodal.data(), work.data());
      std::fill(nz_x.begin(), nz_x.end(), 0);
      std::fill(nz_y.begin(), nz_y.end(), 0);
      for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x)
          if (nodal[static_cast<std::size_t>(y) * n + x] != T(0)) nz_x[x] = nz_y[y] = 1;
      const CyclicInterval sx = cyclic_support(nz_x), sy = cyclic_support(nz_y);
      // Same-coloured probes: supports moved by at least extent + spread + margin nodes, so that
      // no subaperture reads nodes of two of them.
      auto min_positions = [&](int extent) {
        const int nodes = extent + spread + kExtraMargin;
        return (nodes + band.stride - 1) / band.stride;
      };
      const int colours_x = cyclic_colouring(band.size, min_positions(sx.length), colour_x);
      const int colours_y = cyclic_colouring(band.size, min_positions(sy.length), colour_y);
      // owner[node] = the band position of this colour whose support holds the node, or -1.
      auto mark_owners = [&](const CyclicInterval& s, const std::vector<int>& colour, int c,
                             std::vector<int>& owner) {
        std::fill(owner.begin(), owner.end(), -1);
        for (int m = 0; m < band.size; ++m) {
          if (colour[m] != c) continue;
          for (int t = 0; t < s.length; ++t) owner[(s.start + m * band.stride + t) % n] = m;
        }
      };
      auto owner_in = [](const std::vector<int>& owner, int lo, int hi) {
        for (int k = lo; k <= hi; ++k)
          if (owner[k] >= 0) return owner[k];
        return -1;
      };

      for (int cy = 0; cy < colours_y; ++cy) {
        mark_owners(sy, colour_y, cy, owner_y);
        for (int cx = 0; cx < colours_x; ++cx) {
          mark_owners(sx, colour_x, cx, owner_x);
          std::fill(probe.begin(), probe.end(), T(0));
          bool any = false;
          for (int my = 0; my < band.size; ++my) {
            if (colour_y[my] != cy) continue;
            for (int mx = 0; mx < band.size; ++mx)
              if (colour_x[mx] == cx) {
                probe[static_cast<std::size_t>(band.row0 + my) * n + band.col0 + mx] = T(1);
                any = true;
              }
          }
          if (!any) continue;
          ++patterns;
          k_.dwt2_inverse(n, layer.levels, probe.data(), nodal.data(), work.data());  // W^-1
          for (std::size_t i = 0; i < nn; ++i) nodal[i] *= inv_delta;
          for (std::size_t q = 0; q < lgs.size(); ++q) {
            const int g = lgs[q];
            std::fill(pupil.begin(), pupil.end(), T(0));
            k_.bilinear_apply_add(sys_.layer_to_pupil[g][l], nodal.data(), pupil.data());  // P
            k_.shack_hartmann(sys_.sh, pupil.data(), slopes.data());                   // Gamma
            const kernels::NoiseWeightPlan& w = sys_.wfs[g].noise;
            const bool identity = w.wxx.empty();
            std::vector<double>& d = per_wfs_[g];
            for (int a = 0; a < na; ++a) {
              const double gx = slopes[a], gy = slopes[na + a];
              if (gx == 0 && gy == 0) continue;
              const int row = sys_.sh.active[a] / n_sub, col = sys_.sh.active[a] % n_sub;
              const int mx = owner_in(owner_x, x_lo[q][col], x_hi[q][col]);
              const int my = owner_in(owner_y, y_lo[q][row], y_hi[q][row]);
              if (mx < 0 || my < 0)
                throw std::logic_error("JacobiPreconditioner: a slope of " + sys_.wfs[g].label +
                                       " outside every probe's footprint (layer " +
                                       std::to_string(l) + ")");
              // b_i^T Wb_i b_i, Wb_i the unit-noise 2 x 2 block (identity when none is given).
              const double term = identity ? gx * gx + gy * gy
                                           : w.wxx[a] * gx * gx + 2.0 * w.wxy[a] * gx * gy +
                                                 w.wyy[a] * gy * gy;
              d[layer.offset + static_cast<std::size_t>(band.row0 + my) * n + band.col0 + mx] +=
                  term;
            }
          }
        }
      }
    }
    return patterns;
  }

  Tomography<T>& op_;
  const System& sys_;
  const KernelTable<T>& k_;
  std::vector<std::vector<double>> per_wfs_;
  std::vector<T> nodal_, coeff_;
};

}  // namespace

template <class T>
JacobiPreconditioner::JacobiPreconditioner(Tomography<T>& op, double tau) : tau_(tau) {
  if (!(tau >= 0) || !std::isfinite(tau))
    throw std::invalid_argument("JacobiPreconditioner: tau = " + std::to_string(tau) +
                                " (must be finite and >= 0)");
  const auto start = std::chrono::steady_clock::now();
  per_wfs_ = DataDiagonal<T>(op).compute(probe_patterns_);
  update_flux(op.system(), op.alpha(), std::vector<double>(op.prior().begin(), op.prior().end()));
  setup_seconds_ =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

void JacobiPreconditioner::update_flux(const System& sys, double alpha,
                                       const std::vector<double>& prior) {
  if (sys.wfs.size() != per_wfs_.size() || prior.size() != sys.n_coeffs ||
      (!per_wfs_.empty() && per_wfs_[0].size() != sys.n_coeffs))
    throw std::invalid_argument(
        "JacobiPreconditioner::update_flux: system or prior does not match the set-up (" +
        std::to_string(sys.wfs.size()) + " WFSs, " + std::to_string(prior.size()) +
        " prior values, " + std::to_string(sys.n_coeffs) + " coefficients)");
  // J = sum_g sigma_g^-2 diag_g + alpha max(D, tau), eq. (12).
  std::vector<double> diag(sys.n_coeffs);
  for (std::size_t k = 0; k < diag.size(); ++k) diag[k] = alpha * std::max(prior[k], tau_);
  for (std::size_t g = 0; g < per_wfs_.size(); ++g) {
    const double w = sys.wfs[g].noise.inv_sigma2;
    const std::vector<double>& d = per_wfs_[g];
    for (std::size_t k = 0; k < diag.size(); ++k) diag[k] += w * d[k];
  }
  // A zero entry (a coefficient that neither the data nor the prior sees) gets a zero inverse:
  // PCG then leaves that component alone instead of dividing by zero.
  inv_diag_.resize(diag.size());
  for (std::size_t k = 0; k < diag.size(); ++k)
    inv_diag_[k] = (diag[k] > 0 && std::isfinite(diag[k])) ? 1.0 / diag[k] : 0.0;
}

template JacobiPreconditioner::JacobiPreconditioner(Tomography<float>&, double);
template JacobiPreconditioner::JacobiPreconditioner(Tomography<double>&, double);

}  // namespace fewha
