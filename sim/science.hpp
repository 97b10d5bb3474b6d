// Science evaluation of the closed-loop simulator: point-spread functions at the science
// wavelength (2.2 um) from the residual phase on the simulator's pupil grid, by FFT (FFTW3,
// single precision), in a set of directions across the field.
//
//   PSF = |FFT(P exp(i phi lambda_ref / lambda))|^2 on an FFT grid psf_padding x the pupil samples
//   SE Strehl = max(PSF of the frame) / max(diffraction-limited PSF)   (as COMPASS reports it)
//   LE Strehl = max(mean of the frame PSFs) / max(diffraction-limited PSF)
//   Marechal  = exp(-sigma^2), sigma^2 the piston-removed phase variance inside the pupil at
//               lambda; for the long exposure exp(-<sigma^2>) over the frames.
// P is the annular pupil (diameter D, central obstruction) sampled at the grid nodes.
#pragma once

#include <cstddef>
#include <memory>
#include <vector>

#include "core/system.hpp"
#include "sim/wfs_model.hpp"

namespace fewha::sim {

struct FrameStrehl {
  double strehl = 0;    // SE Strehl from the PSF
  double marechal = 0;  // exp(-sigma^2)
  double rms_nm = 0;    // residual wavefront rms inside the pupil (piston removed), nm
};

class ScienceCamera {
 public:
  // `directions` long-exposure accumulators; wavelength in m; lambda_ref the wavelength of the
  // phase (atmosphere.wavelength). FFT plans are made here (not thread-safe); add_frame may then
  // be called concurrently for different directions.
  ScienceCamera(const System& sys, const PhaseGrid& grid, double wavelength, double lambda_ref,
                int directions, double psf_padding);
  ~ScienceCamera();
  ScienceCamera(const ScienceCamera&) = delete;
  ScienceCamera& operator=(const ScienceCamera&) = delete;

  // One frame of direction k: residual phase (rad at lambda_ref, grid.size()). With
  // `accumulate` the PSF is added to the long exposure of k (false during the warm-up).
  FrameStrehl add_frame(int k, const double* residual_phase, bool accumulate = true);

  double long_exposure_strehl(int k) const;    // 0 before any accumulated frame
  double long_exposure_marechal(int k) const;  // exp(-mean sigma^2)
  int accumulated_frames(int k) const;
  // The long-exposure PSF of k normalised to the diffraction-limited peak (fft_n^2, centred).
  std::vector<float> long_exposure_psf(int k) const;
  int fft_n() const { return fft_n_; }
  // Residual phase variance (rad^2 at lambda_ref) inside the pupil, piston removed.
  double phase_variance(const double* phase) const;
  void reset();  // clears every long exposure

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int fft_n_ = 0;
};

}  // namespace fewha::sim
