// A program outside FEWHA-bench that links the core library (fewha::fewha, docs/library.md):
// loads the shipped `maory` configuration, builds the system and reconstructs a few closed-loop
// frames of slopes into DM commands, as a real-time controller would frame by frame.
// Usage: reconstruct_maory [CONFIG [FRAMES]]   (default: maory 3)
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/units.hpp"
#include "variants/registry.hpp"

int main(int argc, char** argv) {
  const std::string config = argc > 1 ? argv[1] : "maory";
  const int frames = argc > 2 ? std::atoi(argv[2]) : 3;
  try {
    const fewha::Config cfg = fewha::load_config(config);
    const fewha::System sys = fewha::build_system(cfg);
    fewha::Reconstructor rec(sys, fewha::select_variant("scalar"),
                             fewha::ReconstructorOptions::from_config(cfg));
    // Slopes in rad (phase difference at 500 nm across a subaperture): here a tilt of
    // 0.01 arcsec in x on every WFS, converted with the configuration's factor.
    std::vector<float> slopes(sys.n_slopes, 0.0f), commands(sys.n_actuators);
    const float tilt = static_cast<float>(0.01 * fewha::slope_rad_per_arcsec(cfg));
    for (const fewha::WavefrontSensor& w : sys.wfs)
      for (int k = 0; k < w.n_slopes / 2; ++k) slopes[w.slope_offset + k] = tilt;
    for (int f = 0; f < frames; ++f) {
      const fewha::FrameReport r = rec.reconstruct_frame(slopes.data(), commands.data());
      double rms = 0;
      for (float a : commands) rms += double(a) * a;
      rms = std::sqrt(rms / commands.size());
      std::printf("frame %d: %d PCG iterations, command rms %.6g rad\n", f, r.pcg.iterations, rms);
      if (!std::isfinite(rms) || rms == 0) return 1;
    }
    std::printf("reconstruct_maory: config %s, %zu slopes -> %zu commands\n", cfg.name.c_str(),
                sys.n_slopes, sys.n_actuators);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "reconstruct_maory: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
