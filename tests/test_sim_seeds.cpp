// Seeds and confidence intervals (sim/seed_statistics.hpp, sim/seed_report.hpp): the Student t
// quantiles and intervals against known values, the paired difference, the lockstep of the
// controllers on each seed, and the Markdown's "beats" only where the paired interval excludes
// zero.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "sim/closed_loop.hpp"
#include "sim/seed_report.hpp"
#include "sim/seed_statistics.hpp"

namespace fewha::sim {
namespace {

TEST(SeedStatistics, StudentTQuantilesMatchTables) {
  // Two-sided 95 % (and one 99 %) quantiles from the standard tables.
  EXPECT_NEAR(student_t_quantile(0.95, 1), 12.7062, 1e-4);
  EXPECT_NEAR(student_t_quantile(0.95, 4), 2.7764, 1e-4);
  EXPECT_NEAR(student_t_quantile(0.95, 7), 2.3646, 1e-4);
  EXPECT_NEAR(student_t_quantile(0.95, 30), 2.0423, 1e-4);
  EXPECT_NEAR(student_t_quantile(0.99, 10), 3.1693, 1e-4);
  EXPECT_THROW(student_t_quantile(0.95, 0), std::invalid_argument);
  EXPECT_THROW(student_t_quantile(1.0, 5), std::invalid_argument);
}

TEST(SeedStatistics, MeanIntervalOfKnownSamples) {
  // 1..5: mean 3, s = sqrt(2.5), half-width t(0.975, 4) s / sqrt(5) = 1.96324.
  const MeanInterval m = mean_interval({1, 2, 3, 4, 5});
  EXPECT_EQ(m.n, 5);
  EXPECT_DOUBLE_EQ(m.mean, 3.0);
  EXPECT_NEAR(m.stddev, std::sqrt(2.5), 1e-12);
  EXPECT_NEAR(m.half_width, 1.96324, 1e-5);
  EXPECT_NEAR(m.lower(), 3 - 1.96324, 1e-5);
  EXPECT_TRUE(m.excludes_zero());
  EXPECT_FALSE(mean_interval({-1, 1, 2}).excludes_zero());
  const MeanInterval one = mean_interval({0.7});
  EXPECT_DOUBLE_EQ(one.mean, 0.7);
  EXPECT_TRUE(std::isnan(one.half_width)) << "one seed gives no interval";
  EXPECT_FALSE(one.excludes_zero());
  EXPECT_THROW(mean_interval({}), std::invalid_argument);
  EXPECT_THROW(mean_interval({1, std::numeric_limits<double>::quiet_NaN()}), std::invalid_argument);
}

TEST(SeedStatistics, PairingRemovesTheCommonPart) {
  // The seeds move both controllers by +-0.05, the difference is 0.03 +- 0.001: unpaired the two
  // intervals overlap, paired the difference is clearly above zero.
  const std::vector<double> ls = {0.70, 0.75, 0.65, 0.72, 0.68};
  std::vector<double> fewha = ls;
  const double wiggle[] = {0.001, -0.001, 0.0, 0.0005, -0.0005};
  for (std::size_t i = 0; i < fewha.size(); ++i) fewha[i] += 0.03 + wiggle[i];
  const MeanInterval a = mean_interval(fewha), b = mean_interval(ls);
  EXPECT_LT(a.lower(), b.upper()) << "unpaired intervals overlap";
  const MeanInterval d = paired_difference(fewha, ls);
  EXPECT_NEAR(d.mean, 0.03, 1e-12);
  EXPECT_TRUE(d.excludes_zero());
  EXPECT_LT(d.half_width, 0.002);
  EXPECT_THROW(paired_difference({1, 2}, {1}), std::invalid_argument);
}

// A hand-made result of one seed: FEWHA-2, MAP and LS with the given LE Strehl at 0" and 30".
SimResult seed_result(int seed, double fewha, double map, double ls) {
  SimResult r;
  r.config_name = "tiny";
  r.r0 = 0.157;
  r.lgs_photons = r.ngs_photons = 10000;
  r.wavelength = 2.2e-6;
  r.frames = 60;
  r.warmup_frames = 50;
  r.seed = seed;
  r.offsets_arcsec = {0, 30};
  auto run = [](const std::string& label, ControllerSpec::Kind kind, double centre, double edge) {
    ControllerRun c;
    c.label = label;
    c.spec.kind = kind;
    c.field = {{0, centre, 0, 0}, {30, edge, 0, 0}};
    return c;
  };
  r.runs.push_back(run("FEWHA-2", ControllerSpec::Kind::fewha, fewha, fewha - 0.05));
  r.runs.push_back(run("MAP", ControllerSpec::Kind::map, map, map - 0.05));
  // LS: the same as FEWHA at 30" on average, but not on every seed.
  r.runs.push_back(run("LS", ControllerSpec::Kind::ls, ls, fewha - 0.05 + (seed % 2 ? 0.01 : -0.01)));
  r.uncorrected = run("uncorrected", ControllerSpec::Kind::fewha, 0.005, 0.005);
  return r;
}

TEST(SeedReport, BeatsOnlyWhereThePairedIntervalExcludesZero) {
  std::vector<SimResult> seeds;
  const double atm[] = {0.0, 0.04, -0.03, 0.02};  // the seeds' common part
  for (int k = 0; k < 4; ++k)
    seeds.push_back(seed_result(k, 0.75 + atm[k], 0.75 + atm[k] + (k % 2 ? 0.002 : -0.002),
                                0.71 + atm[k] + 0.001 * k));
  const SeedSummary s = summarise_seeds(seeds);
  ASSERT_EQ(s.controllers.size(), 4u);
  EXPECT_EQ(s.controllers.back().label, "uncorrected");
  ASSERT_EQ(s.comparisons.size(), 2u);
  EXPECT_EQ(s.comparisons[0].b, "LS");
  EXPECT_EQ(s.comparisons[1].b, "MAP");
  // FEWHA - LS: beats at 0" (0.04 - 0.001 k), not at 30" (+-0.01 around zero).
  EXPECT_EQ(paired_verdict(s.comparisons[0].diff[0]), "beats");
  EXPECT_EQ(paired_verdict(s.comparisons[0].diff[1]), "n.s.");
  // FEWHA - MAP: +-0.002 around zero everywhere.
  for (const MeanInterval& d : s.comparisons[1].diff) EXPECT_EQ(paired_verdict(d), "n.s.");

  const std::string md = seeds_markdown(s);
  EXPECT_NE(md.find("FEWHA-2 beats LS at 0\"; not shown at 30\"."), std::string::npos) << md;
  EXPECT_NE(md.find("FEWHA-2 does not beat MAP at any position"), std::string::npos) << md;
  EXPECT_EQ(md.find("FEWHA-2 beats MAP"), std::string::npos) << md;
  // Every cell that says "beats" has an interval whose lower end is above zero.
  for (std::size_t at = md.find(" beats |"); at != std::string::npos; at = md.find(" beats |", at + 1)) {
    const std::size_t open = md.rfind('[', at);
    ASSERT_NE(open, std::string::npos);
    EXPECT_GT(std::stod(md.substr(open + 1)), 0.0) << md.substr(open, at - open);
  }
  // A difference below zero is "below", never "beats".
  std::vector<SimResult> worse;
  for (int k = 0; k < 3; ++k) worse.push_back(seed_result(k, 0.70 + 0.01 * k, 0.75, 0.75 + 0.01 * k));
  const SeedSummary w = summarise_seeds(worse);
  EXPECT_EQ(paired_verdict(w.comparisons[0].diff[0]), "below");
  EXPECT_NE(seeds_markdown(w).find("does not beat LS"), std::string::npos);

  const std::string csv = seeds_csv({s});
  EXPECT_EQ(csv.rfind("config,r0_m,lgs_photons,ngs_photons,what,name,position,n,mean,", 0), 0u);
  EXPECT_NE(csv.find("difference,FEWHA-2 - LS,0,4,"), std::string::npos) << csv;
  EXPECT_NE(csv.find(",beats\n"), std::string::npos);
  const nlohmann::json j = seeds_json(s);
  EXPECT_EQ(j["seeds"].size(), 4u);
  EXPECT_EQ(j["paired_differences"][0]["le_strehl_difference"][0]["verdict"], "beats");
}

TEST(SeedReport, OneSeedClaimsNothingAndMismatchedRunsAreRefused) {
  const SeedSummary one = summarise_seeds({seed_result(0, 0.8, 0.8, 0.7)});
  EXPECT_EQ(paired_verdict(one.comparisons[0].diff[0]), "n.s.") << "no interval from one seed";
  EXPECT_EQ(seeds_markdown(one).find("FEWHA-2 beats"), std::string::npos);
  SimResult other = seed_result(1, 0.8, 0.8, 0.7);
  other.runs[1].label = "FEWHA-4";
  EXPECT_THROW(summarise_seeds({seed_result(0, 0.8, 0.8, 0.7), other}), std::invalid_argument);
  EXPECT_THROW(summarise_seeds({}), std::invalid_argument);
}

// Lockstep on the real simulator (tiny, a few frames): identical controllers see the same
// atmosphere and noise on a seed, the same seed repeats, another seed differs.
TEST(SeedLockstep, SameSeedSameAtmosphereForEveryController) {
  Config cfg = load_config("tiny");
  cfg.sim.warmup_frames = 5;
  cfg.sim.profile_layers = 5;
  EXPECT_EQ(seeded_config(cfg, 0).atmosphere.seed, cfg.atmosphere.seed);
  EXPECT_EQ(seeded_config(cfg, 0).sim.noise_seed, cfg.sim.noise_seed);
  EXPECT_NE(seeded_config(cfg, 2).atmosphere.seed, seeded_config(cfg, 1).atmosphere.seed);
  EXPECT_THROW(seeded_config(cfg, -1), std::invalid_argument);

  ControllerSpec f2;
  f2.iterations = 2;
  SimOptions o;
  o.frames = 12;
  o.progress = false;
  o.variant = "scalar";
  auto run = [&](int seed) {
    o.seed = seed;
    return run_simulation(cfg, {f2, f2}, o);
  };
  const SimResult a = run(1), again = run(1), b = run(2);
  EXPECT_EQ(a.seed, 1);
  EXPECT_EQ(a.atmosphere_seed, seeded_config(cfg, 1).atmosphere.seed);
  ASSERT_EQ(a.runs.size(), 2u);
  // Two identical controllers on one seed: bitwise the same slopes and Strehl every frame.
  EXPECT_EQ(a.runs[0].slope_rms, a.runs[1].slope_rms);
  EXPECT_EQ(a.runs[0].se_strehl_centre, a.runs[1].se_strehl_centre);
  // The same seed repeats the atmosphere; another seed gives another one.
  EXPECT_EQ(a.uncorrected.rms_nm_centre, again.uncorrected.rms_nm_centre);
  EXPECT_EQ(a.runs[0].se_strehl_centre, again.runs[0].se_strehl_centre);
  EXPECT_NE(a.uncorrected.rms_nm_centre, b.uncorrected.rms_nm_centre);
}

}  // namespace
}  // namespace fewha::sim
