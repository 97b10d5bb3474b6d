#include "bench/latency/noise_probe.hpp"

#include <cstring>
#include <stdexcept>
#include <string>

namespace fewha::latency {

NoiseProbe::NoiseProbe(Tomography<float>& op, std::vector<float> input)
    : op_(op), input_(std::move(input)), out_(input_.size()) {
  if (input_.size() != op_.n_coeffs())
    throw std::invalid_argument("noise probe: input has " + std::to_string(input_.size()) +
                                " coefficients, the operator " + std::to_string(op_.n_coeffs()));
  op_.apply_M(input_.data(), out_.data());
  reference_ = out_;
}

void NoiseProbe::set_repeats(int repeats) {
  if (repeats < 1)
    throw std::invalid_argument("--noise-probe-repeats " + std::to_string(repeats) +
                                ": must be >= 1 (0: automatic)");
  repeats_ = repeats;
}

void NoiseProbe::run() {
  for (int k = 0; k < repeats_; ++k) op_.apply_M(input_.data(), out_.data());
}

void NoiseProbe::check_output() {
  if (std::memcmp(out_.data(), reference_.data(), out_.size() * sizeof(float)) != 0)
    identical_ = false;
}

}  // namespace fewha::latency
