#include "bench/soak/replay_stream.hpp"

#include <chrono>
#include <stdexcept>
#include <string>

#include "core/prior.hpp"

namespace fewha::soak {

ReplayStream::ReplayStream(const System& sys, ModelStreamOptions opt, int recorded_frames,
                           const KernelTable<float>& dm_kernels)
    : sys_(sys),
      dm_model_(sys, make_prior(sys), sys.config.reconstructor.alpha, dm_kernels),
      dm_slopes_(sys.n_slopes) {
  if (recorded_frames < 2)
    throw std::invalid_argument("recorded frames = " + std::to_string(recorded_frames) +
                                ": must be >= 2");
  const auto t0 = std::chrono::steady_clock::now();
  ModelSlopeStream stream(sys, opt);
  open_loop_.assign(recorded_frames, std::vector<float>(sys.n_slopes));
  for (int i = 0; i < recorded_frames; ++i) stream.open_loop_slopes(i, open_loop_[i].data());
  generation_seconds_ =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

int ReplayStream::recorded_index(long long frame) const {
  const long long n = recorded_frames(), period = 2 * n - 2;
  const long long k = frame % period;
  return static_cast<int>(k < n ? k : period - k);
}

void ReplayStream::closed_loop_slopes(long long frame, const float* applied_commands,
                                      float* slopes) {
  const std::vector<float>& ol = open_loop_[recorded_index(frame)];
  dm_model_.dm_slopes(applied_commands, dm_slopes_.data());
  for (std::size_t k = 0; k < ol.size(); ++k) slopes[k] = ol[k] - dm_slopes_[k];
}

}  // namespace fewha::soak
