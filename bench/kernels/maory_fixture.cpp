#include "bench/kernels/maory_fixture.hpp"

#include <random>

#include "core/prior.hpp"

namespace fewha::bench {

namespace {
// Frames of recorded open-loop slopes (128 x 46,056 floats = 24 MB); the replay wraps around,
// which the loop sees as a sudden change of turbulence, once per 128 frames.
constexpr int kStreamFrames = 128;
}  // namespace

const MaoryFixture& maory() {
  static const MaoryFixture fix = [] {
    MaoryFixture f;
    f.sys = build_system(Config{});
    f.prior = make_prior(f.sys);
    f.stream_frames = kStreamFrames;
    f.open_loop.resize(static_cast<std::size_t>(kStreamFrames) * f.sys.n_slopes);
    ModelSlopeStream stream(f.sys, ModelStreamOptions{});
    for (int i = 0; i < kStreamFrames; ++i)
      stream.open_loop_slopes(i, f.open_loop.data() + static_cast<std::size_t>(i) * f.sys.n_slopes);
    return f;
  }();
  return fix;
}

std::vector<float> random_vector(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<float> v(n);
  for (float& x : v) x = u(rng);
  return v;
}

Tomography<float>& maory_operator(const KernelTable<float>& kernels) {
  static std::map<const KernelTable<float>*, std::unique_ptr<Tomography<float>>> ops;
  auto& op = ops[&kernels];
  if (!op) {
    const MaoryFixture& f = maory();
    op = std::make_unique<Tomography<float>>(f.sys, f.prior, f.sys.config.reconstructor.alpha,
                                             kernels);
  }
  return *op;
}

ClosedLoopReplay::ClosedLoopReplay(const KernelTable<float>& kernels, int iterations)
    : fix_(maory()), rec_(fix_.sys, kernels, [&] {
        ReconstructorOptions o = ReconstructorOptions::from_config(fix_.sys.config);
        o.iterations = iterations;
        o.loop = LoopMode::closed;
        return o;
      }()),
      delay_(fix_.sys.n_actuators, rec_.options().delay_frames) {
  slopes_.resize(fix_.sys.n_slopes);
  dm_slopes_.resize(fix_.sys.n_slopes);
  commands_.resize(fix_.sys.n_actuators);
}

const float* ClosedLoopReplay::next_slopes() {
  // The mirror this frame sees carries the commands computed delay_frames frames ago.
  rec_.tomography().dm_slopes(delay_.applied().data(), dm_slopes_.data());
  const float* open = fix_.open_loop_frame(frame_);
  for (std::size_t i = 0; i < slopes_.size(); ++i) slopes_[i] = open[i] - dm_slopes_[i];
  return slopes_.data();
}

FrameReport ClosedLoopReplay::reconstruct() {
  const FrameReport report = rec_.reconstruct_frame(slopes_.data(), commands_.data());
  delay_.push(commands_.data());
  ++frame_;
  return report;
}

ClosedLoopReplay& closed_loop_replay(const KernelTable<float>& kernels, int iterations) {
  static std::map<std::pair<const KernelTable<float>*, int>, std::unique_ptr<ClosedLoopReplay>> all;
  auto& r = all[{&kernels, iterations}];
  if (!r) r = std::make_unique<ClosedLoopReplay>(kernels, iterations);
  return *r;
}

}  // namespace fewha::bench
