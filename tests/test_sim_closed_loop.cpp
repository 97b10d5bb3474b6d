// The closed-loop simulator end to end (sim/closed_loop.hpp) on short elt-half runs: the loop is
// stable, the residual far below the uncorrected phase, FEWHA's Strehl close to the exact MAP
// solution of the same system, and the runs reproducible. The thresholds are stated with the
// values measured when they were set (docs/simulation.md).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "sim/closed_loop.hpp"

namespace fewha::sim {
namespace {

namespace fs = std::filesystem;

// elt-half with the parameters tuned for MAORY at high flux (configs/maory-high-flux.toml: the
// same subaperture size, asterisms and layers), a 10-layer compressed profile and 40 warm-up
// frames: quick, but still a 35-layer-derived atmosphere against the reconstructor's 3 layers.
Config quick_config() {
  Config cfg = load_config("elt-half");
  const Config tuned = load_config("maory-high-flux");
  cfg.lgs.photons = tuned.lgs.photons;
  cfg.ngs.photons = tuned.ngs.photons;
  cfg.loop.gain = tuned.loop.gain;
  cfg.reconstructor = tuned.reconstructor;
  cfg.sim.ls_condition = tuned.sim.ls_condition;
  cfg.sim.ls_gain = tuned.sim.ls_gain;
  cfg.sim.profile_layers = 10;
  cfg.sim.warmup_frames = 40;
  return cfg;
}

ControllerSpec fewha_spec(int iterations) {
  ControllerSpec s;
  s.kind = ControllerSpec::Kind::fewha;
  s.iterations = iterations;
  return s;
}

ControllerSpec map_spec() {
  ControllerSpec s;
  s.kind = ControllerSpec::Kind::map;
  return s;
}

SimOptions quick_options(int frames) {
  SimOptions o;
  o.frames = frames;
  o.progress = false;
  o.variant = "scalar";
  o.ls_cache_dir = (fs::temp_directory_path() / "fewha_test_sim_closed_loop_cache").string();
  return o;
}

const ControllerRun& run_named(const SimResult& r, const std::string& label) {
  for (const ControllerRun& c : r.runs)
    if (c.label == label) return c;
  ADD_FAILURE() << "no run " << label;
  return r.runs.front();
}

// One shared simulation of FEWHA-2, FEWHA-4, MAP and LS for the tests below.
const SimResult& quick_result() {
  static const SimResult result = [] {
    ControllerSpec ls;
    ls.kind = ControllerSpec::Kind::ls;
    SimResult r = run_simulation(quick_config(), {fewha_spec(2), fewha_spec(4), map_spec(), ls},
                                 quick_options(120));
    // The figures the thresholds below were set against, in the test log.
    for (const ControllerRun& c : r.runs) {
      std::printf("%-10s LE Strehl", c.label.c_str());
      for (const FieldPoint& p : c.field) std::printf(" %.3f", p.le_strehl);
      std::printf("  rms %.1f nm  iterations %.1f  stable %d\n", c.field[0].mean_rms_nm,
                  c.mean_iterations, c.stable ? 1 : 0);
    }
    std::printf("uncorrected rms %.1f nm\n", r.uncorrected.field[0].mean_rms_nm);
    return r;
  }();
  return result;
}

TEST(SimClosedLoop, EveryReconstructorIsStableAndCorrects) {
  const SimResult& r = quick_result();
  ASSERT_EQ(r.runs.size(), 4u);
  const double open_rms = r.uncorrected.field[0].mean_rms_nm;
  EXPECT_GT(open_rms, 1000.0) << "uncorrected rms at the centre, nm";
  for (const ControllerRun& c : r.runs) {
    SCOPED_TRACE(c.label);
    EXPECT_TRUE(c.stable);
    ASSERT_EQ(c.field.size(), r.offsets_arcsec.size());
    // Far below the uncorrected phase: measured 15-16 % of its rms on this run (1201 nm).
    EXPECT_LT(c.field[0].mean_rms_nm, 0.2 * open_rms)
        << "residual " << c.field[0].mean_rms_nm << " nm vs uncorrected " << open_rms << " nm";
    EXPECT_GT(c.field[0].le_strehl, 0.05) << "LE Strehl at the centre";
    EXPECT_LE(c.field[0].le_strehl, 1.0);
    // The residual does not grow over the run: the last quarter is no worse than the second.
    const auto& rms = c.rms_nm_centre;
    const std::size_t q = rms.size() / 4;
    double second = 0, last = 0;
    for (std::size_t i = q; i < 2 * q; ++i) second += rms[i];
    for (std::size_t i = 3 * q; i < 4 * q; ++i) last += rms[i];
    EXPECT_LT(last, 1.3 * second) << "mean rms, frames " << q << ".." << 2 * q << " vs the last "
                                  << q << " frames";
  }
  // Seeing-limited at 2.2 um (r0 = 0.93 m there, D = 18.5 m, L0 = 25 m): measured at most 0.051
  // (the brightest speckle), against 0.6-0.7 corrected.
  for (double s : r.uncorrected.se_strehl_centre) EXPECT_LT(s, 0.1) << "uncorrected SE Strehl";
}

TEST(SimClosedLoop, FewhaIsCloseToTheExactMapSolution) {
  const SimResult& r = quick_result();
  const ControllerRun& map = run_named(r, "MAP");
  EXPECT_GT(map.mean_iterations, 20.0) << "MAP must iterate well beyond FEWHA's 2-4 (measured 108)";
  for (const char* label : {"FEWHA-2", "FEWHA-4"}) {
    const ControllerRun& f = run_named(r, label);
    for (std::size_t k = 0; k < f.field.size(); ++k) {
      SCOPED_TRACE(std::string(label) + " at " + std::to_string(r.offsets_arcsec[k]) + " arcsec");
      // Margin: within 0.03 of MAP's LE Strehl (absolute) at every field position; measured at
      // most 0.006 (MAP 0.761 0.747 0.722 0.679, FEWHA-2 0.756 0.752 0.727 0.674).
      EXPECT_NEAR(f.field[k].le_strehl, map.field[k].le_strehl, 0.03)
          << label << " " << f.field[k].le_strehl << " vs MAP " << map.field[k].le_strehl;
    }
  }
}

TEST(SimClosedLoop, SameInputsGiveTheSameResult) {
  Config cfg = quick_config();
  cfg.sim.warmup_frames = 5;
  const SimResult a = run_simulation(cfg, {fewha_spec(2)}, quick_options(12));
  const SimResult b = run_simulation(cfg, {fewha_spec(2)}, quick_options(12));
  ASSERT_EQ(a.runs.size(), 1u);
  EXPECT_EQ(a.runs[0].se_strehl_centre, b.runs[0].se_strehl_centre);
  EXPECT_EQ(a.runs[0].slope_rms, b.runs[0].slope_rms);
  // Another atmosphere seed changes the turbulence.
  cfg.atmosphere.seed += 1;
  const SimResult c = run_simulation(cfg, {fewha_spec(2)}, quick_options(12));
  EXPECT_NE(a.runs[0].slope_rms, c.runs[0].slope_rms);
}

TEST(SimClosedLoop, RejectsBadOptions) {
  const Config cfg = quick_config();
  EXPECT_THROW(run_simulation(cfg, {fewha_spec(2)}, quick_options(0)), std::invalid_argument);
  // Frames must exceed the warm-up (40 here).
  EXPECT_THROW(run_simulation(cfg, {fewha_spec(2)}, quick_options(40)), std::invalid_argument);
  SimOptions o = quick_options(50);
  o.r0 = -0.1;  // the override is validated with the configuration
  EXPECT_THROW(run_simulation(cfg, {fewha_spec(2)}, o), ConfigError);
  EXPECT_THROW(run_simulation(cfg, {}, quick_options(50)), std::invalid_argument);
  ControllerSpec bad = fewha_spec(2);
  bad.alpha = -1;
  EXPECT_THROW(run_simulation(cfg, {bad}, quick_options(50)), ConfigError);
}

}  // namespace
}  // namespace fewha::sim
