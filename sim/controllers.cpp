#include "sim/controllers.hpp"

#include <Eigen/Dense>
#include <Eigen/Sparse>
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <stdexcept>
#include <utility>
#include <vector>

#include "core/reconstructor.hpp"
#include "sim/least_squares.hpp"
#include "variants/registry.hpp"

namespace fewha::sim {

namespace {

using clock_type = std::chrono::steady_clock;

std::string format_value(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

void append_override(std::string& s, const char* name, double v) {
  if (!std::isnan(v)) s += std::string(" ") + name + "=" + format_value(v);
}

// FEWHA-K and MAP: the per-frame driver of Algorithm 1 on a System of their own (the overrides
// change the noise weights, the operator and the preconditioner).
class IterativeController final : public LoopController {
 public:
  IterativeController(const Config& cfg, const ControllerSpec& spec, const std::string& variant)
      : label_(spec.label()), sys_(build_system(cfg)) {
    ReconstructorOptions o = ReconstructorOptions::from_config(cfg);
    o.loop = LoopMode::closed;
    if (spec.kind == ControllerSpec::Kind::map) {
      // The exact MAP solution of the same discrete system: PCG to |r| <= tol |b| every frame.
      // Augmentation stores one direction per iteration; with hundreds it loses conjugacy, so
      // the reference uses plain warm-restarted PCG.
      o.iterations = spec.map_max_iterations;
      o.tolerance = spec.map_tolerance;
      o.augment = false;
    }
    rec_ = std::make_unique<Reconstructor>(sys_, select_variant(variant), o);
  }
  std::string label() const override { return label_; }
  void step(const float* slopes, float* commands) override {
    const auto t0 = clock_type::now();
    const FrameReport r = rec_->reconstruct_frame(slopes, commands);
    last_seconds_ = std::chrono::duration<double>(clock_type::now() - t0).count();
    last_iterations_ = r.pcg.iterations;
  }
  void reset() override { rec_->reset(); }
  double last_iterations() const override { return last_iterations_; }

 private:
  std::string label_;
  System sys_;  // before rec_, which keeps a reference to it
  std::unique_ptr<Reconstructor> rec_;
  double last_iterations_ = 0;
};

// COMPASS-style least squares (noise-weighted) with an integrator: a += gain G (D^T W (I - T) s).
class LeastSquaresController final : public LoopController {
 public:
  LeastSquaresController(std::shared_ptr<const LeastSquaresModel> model, const ControllerSpec& spec,
                         double condition, double gain)
      : label_(spec.label()),
        model_(std::move(model)),
        gram_(model_->command_gram(condition)),
        // D0^T on tip-tilt-free slopes equals D^T (least_squares.hpp) at a 60th of the cost.
        interaction_t_(model_->raw_interaction().transpose().cast<float>()),
        gain_(static_cast<float>(gain)),
        commands_(model_->n_actuators(), 0.f),
        slopes_(model_->n_slopes()) {}
  std::string label() const override { return label_; }
  void step(const float* slopes, float* commands) override {
    const auto t0 = clock_type::now();
    std::copy(slopes, slopes + slopes_.size(), slopes_.data());
    model_->remove_lgs_tip_tilt(slopes_.data());
    model_->apply_noise_weights(slopes_.data());
    const Eigen::VectorXf projected = interaction_t_ * slopes_;
    const Eigen::VectorXf update = gram_ * projected;
    const std::vector<int>& valid = model_->valid_actuators();
    for (std::size_t i = 0; i < valid.size(); ++i) commands_[valid[i]] += gain_ * update[i];
    std::copy(commands_.begin(), commands_.end(), commands);
    last_seconds_ = std::chrono::duration<double>(clock_type::now() - t0).count();
  }
  void reset() override { std::fill(commands_.begin(), commands_.end(), 0.f); }

 private:
  std::string label_;
  std::shared_ptr<const LeastSquaresModel> model_;
  Eigen::MatrixXf gram_;
  Eigen::SparseMatrix<float> interaction_t_;
  float gain_;
  std::vector<float> commands_;
  Eigen::VectorXf slopes_;
};

}  // namespace

std::string ControllerSpec::kind_name() const {
  switch (kind) {
    case Kind::fewha: return "fewha";
    case Kind::map: return "map";
    case Kind::ls: return "ls";
  }
  return "?";
}

std::string ControllerSpec::label() const {
  std::string s;
  switch (kind) {
    case Kind::fewha: s = "FEWHA-" + std::to_string(iterations); break;
    case Kind::map: s = "MAP"; break;
    case Kind::ls: s = "LS"; break;
  }
  if (kind != Kind::ls) {
    append_override(s, "alpha", alpha);
    append_override(s, "alpha_eta", alpha_eta);
    append_override(s, "tau", tau);
  } else {
    append_override(s, "cond", ls_condition);
  }
  append_override(s, "gain", gain);
  return s;
}

ControllerSpec::Kind parse_controller_kind(const std::string& text) {
  std::string t = text;
  for (char& c : t) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (t == "fewha") return ControllerSpec::Kind::fewha;
  if (t == "map") return ControllerSpec::Kind::map;
  if (t == "ls") return ControllerSpec::Kind::ls;
  throw std::invalid_argument("unknown reconstructor \"" + text +
                              "\": expected fewha, map or ls");
}

Config controller_config(const Config& cfg, const ControllerSpec& spec) {
  Config c = cfg;
  if (!std::isnan(spec.alpha)) c.reconstructor.alpha = spec.alpha;
  if (!std::isnan(spec.alpha_eta)) c.reconstructor.alpha_eta = spec.alpha_eta;
  if (!std::isnan(spec.tau)) c.reconstructor.tau = spec.tau;
  if (spec.kind == ControllerSpec::Kind::ls) {
    if (!std::isnan(spec.gain)) c.sim.ls_gain = spec.gain;
    if (!std::isnan(spec.ls_condition)) c.sim.ls_condition = spec.ls_condition;
  } else {
    if (!std::isnan(spec.gain)) c.loop.gain = spec.gain;
  }
  if (spec.kind == ControllerSpec::Kind::fewha) {
    if (spec.iterations < 1)
      throw std::invalid_argument("FEWHA iterations = " + std::to_string(spec.iterations) +
                                  ", must be >= 1");
    c.loop.iterations = spec.iterations;
  }
  if (spec.kind == ControllerSpec::Kind::map &&
      (!(spec.map_tolerance > 0) || spec.map_max_iterations < 1))
    throw std::invalid_argument("MAP: tolerance must be > 0 and max iterations >= 1");
  validate(c);
  return c;
}

std::unique_ptr<LoopController> make_iterative_controller(const Config& cfg,
                                                          const ControllerSpec& spec,
                                                          double lgs_photons, double ngs_photons,
                                                          const std::string& variant) {
  if (spec.kind == ControllerSpec::Kind::ls)
    throw std::invalid_argument("make_iterative_controller: LS is not iterative");
  Config c = cfg;
  c.lgs.photons = lgs_photons;
  c.ngs.photons = ngs_photons;
  return std::make_unique<IterativeController>(controller_config(c, spec), spec, variant);
}

std::unique_ptr<LoopController> make_least_squares_controller(
    std::shared_ptr<const LeastSquaresModel> model, const ControllerSpec& spec, const Config& cfg) {
  if (spec.kind != ControllerSpec::Kind::ls)
    throw std::invalid_argument("make_least_squares_controller: spec is not LS");
  const Config c = controller_config(cfg, spec);
  return std::make_unique<LeastSquaresController>(std::move(model), spec, c.sim.ls_condition,
                                                  c.sim.ls_gain);
}

}  // namespace fewha::sim
