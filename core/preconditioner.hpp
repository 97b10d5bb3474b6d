// The Jacobi preconditioner of the paper, eq. (12):
//   J = diag(W^-T A^T C^-1 A W^-1) + alpha max(D, tau I)     (component-wise max)
// The data-term diagonal is kept per WFS at unit noise (sigma = 1), so that a change of photon
// flux is a weighted sum (Jacobi::update_flux), not a recomputation. It is computed exactly at
// set-up by batched probing (basis vectors whose footprints do not interact share one operator
// application) plus the low-rank tip-tilt correction.
#pragma once

#include <vector>

#include "core/tomography.hpp"

namespace fewha {

class JacobiPreconditioner {
 public:
  // Computes the per-WFS diagonals with `op` (double recommended) and forms J^-1.
  template <class T>
  JacobiPreconditioner(Tomography<T>& op, double tau);

  // Re-forms J^-1 after the photon flux (sys.wfs[g].noise.inv_sigma2) changed. Exact for the
  // photon-only model; with an isotropic LGS model error the blocks change with the flux too
  // (set_photons), and J keeps the set-up's blocks: still a valid preconditioner, not exact.
  void update_flux(const System& sys, double alpha, const std::vector<double>& prior);

  const std::vector<double>& inverse_diagonal() const { return inv_diag_; }
  const std::vector<std::vector<double>>& data_diagonal_per_wfs() const { return per_wfs_; }
  double setup_seconds() const { return setup_seconds_; }
  double tau() const { return tau_; }
  // Probe patterns of the batched probing (each: one W^-1 of one layer and one forward
  // application A_g of that layer for every LGS g).
  int probe_patterns() const { return probe_patterns_; }

 private:
  double tau_;
  double setup_seconds_ = 0;
  int probe_patterns_ = 0;
  std::vector<std::vector<double>> per_wfs_;  // diag(W^-T A_g^T C_g^-1 A_g W^-1) at sigma = 1
  std::vector<double> inv_diag_;
};

}  // namespace fewha
