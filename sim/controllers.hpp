// The reconstructors the closed-loop simulator compares, behind one interface: each turns the
// measured (closed-loop, residual) slopes of a frame into the DM commands, which the simulator
// applies after the loop's delay (loop.delay_frames).
//   FEWHA-K  the real-time reconstructor (core/reconstructor.hpp, Algorithm 1) with K PCG
//            iterations, warm restart and augmentation, in float32 through a kernel variant;
//   MAP      the same discretised MAP system solved to convergence every frame (PCG to
//            |r| <= tolerance |b|, warm start, no augmentation) with the same control law;
//   LS       the least-squares reconstructor as COMPASS builds it (sim/least_squares.hpp) with
//            an integrator.
// FEWHA and MAP own a System built from the configuration with their parameter overrides
// (alpha, alpha_eta, tau enter the operator, the noise weights and the preconditioner).
#pragma once

#include <cmath>
#include <limits>
#include <memory>
#include <string>

#include "core/config.hpp"
#include "core/system.hpp"

namespace fewha::sim {

class LeastSquaresModel;

struct ControllerSpec {
  enum class Kind { fewha, map, ls };
  Kind kind = Kind::fewha;
  int iterations = 2;                    // FEWHA: PCG iterations per frame
  double map_tolerance = 1e-4;           // MAP: |r| <= tol |b|
  int map_max_iterations = 400;
  // Overrides of the configuration; NaN = the configuration's value. gain is the loop gain
  // (FEWHA/MAP: loop.gain; LS: sim.ls_gain); ls_condition is sim.ls_condition.
  double alpha = std::numeric_limits<double>::quiet_NaN();
  double alpha_eta = std::numeric_limits<double>::quiet_NaN();
  double tau = std::numeric_limits<double>::quiet_NaN();
  double gain = std::numeric_limits<double>::quiet_NaN();
  double ls_condition = std::numeric_limits<double>::quiet_NaN();
  std::string label() const;  // "FEWHA-2", "MAP", "LS" (plus overrides, e.g. "FEWHA-2 alpha=2")
  std::string kind_name() const;  // "fewha", "map", "ls"
};

// "fewha", "map", "ls" (any case); std::invalid_argument listing them otherwise.
ControllerSpec::Kind parse_controller_kind(const std::string& text);

class LoopController {
 public:
  virtual ~LoopController() = default;
  virtual std::string label() const = 0;
  // The measured slopes of this frame (sys.n_slopes) -> commands to send (sys.n_actuators).
  virtual void step(const float* slopes, float* commands) = 0;
  virtual void reset() = 0;
  virtual double last_iterations() const { return 0; }  // PCG iterations of the last frame
  virtual double last_seconds() const { return last_seconds_; }  // wall time of the last step

 protected:
  double last_seconds_ = 0;
};

// The configuration a FEWHA / MAP controller of `spec` runs with (overrides applied, validated).
Config controller_config(const Config& cfg, const ControllerSpec& spec);

// A FEWHA or MAP controller for `cfg` at the given photon flux (per subaperture and frame,
// LGS and NGS); kernels from the variant registry (`variant`, e.g. "hybrid").
std::unique_ptr<LoopController> make_iterative_controller(const Config& cfg,
                                                          const ControllerSpec& spec,
                                                          double lgs_photons, double ngs_photons,
                                                          const std::string& variant);
// An LS controller on a model built (or loaded) for the same system.
std::unique_ptr<LoopController> make_least_squares_controller(
    std::shared_ptr<const LeastSquaresModel> model, const ControllerSpec& spec, const Config& cfg);

}  // namespace fewha::sim
