// The statistics of one setting (config, r0, photons) over N seeds (docs/simulation.md,
// "Seeds and confidence intervals"): per controller the mean LE Strehl per field position with a
// Student t interval, and the paired differences FEWHA-K - LS and FEWHA-K - MAP (paired over the
// seeds, every controller having run in lockstep on each). A difference is called a win
// ("beats") only where its interval excludes zero.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "sim/closed_loop.hpp"
#include "sim/seed_statistics.hpp"
#include "sim/sim_report.hpp"

namespace fewha::sim {

constexpr double kSeedConfidence = 0.95;

struct SeedControllerStats {
  std::string label, kind;           // kind: fewha, map, ls or uncorrected
  std::vector<MeanInterval> le;      // per offset, then the field mean last
  std::vector<std::vector<double>> samples;  // [position][seed], positions as in `le`
  bool stable = true;                // stable on every seed
};

struct SeedComparison {
  std::string a, b;                  // labels: a - b
  std::vector<MeanInterval> diff;    // per offset, then the field mean last
};

struct SeedSummary {
  std::string config_name;
  double r0 = 0, lgs_photons = 0, ngs_photons = 0, wavelength = 0;
  int frames = 0, warmup_frames = 0;
  std::vector<int> seeds;            // realisation indices
  std::vector<double> offsets_arcsec;
  std::vector<SeedControllerStats> controllers;  // in the run's order, uncorrected last
  std::vector<SeedComparison> comparisons;       // each FEWHA - LS, then each FEWHA - MAP
};

// The statistics of `runs`, one SimResult per seed of the same setting and controllers (else
// std::invalid_argument naming what differs). A non-finite Strehl (a diverged loop) gives a NaN
// mean rather than an error.
SeedSummary summarise_seeds(const std::vector<SimResult>& runs);

// What a paired interval says: "beats" (above zero), "below" (under zero) or "n.s." (contains
// zero, or a single seed).
std::string paired_verdict(const MeanInterval& d);

// seeds.json / seeds.csv / seeds.md of one setting. The CSV has one row per controller or
// difference and position:
//   config,r0_m,lgs_photons,ngs_photons,what,name,position,n,mean,lower,upper,stddev,verdict
// (what = controller or difference; position = the offset in arcsec or field_mean; verdict
// only for differences). The Markdown states "beats" only where the interval excludes zero.
nlohmann::json seeds_json(const SeedSummary& s);
// A sweep over seeds: the controllers ranked by their mean field-mean LE Strehl, each with its
// interval and the paired difference to the best (Markdown; "tie" where that interval
// contains zero).
std::string seed_ranking_markdown(const SeedSummary& s);
std::string seeds_csv(const std::vector<SeedSummary>& settings);
std::string seeds_markdown(const SeedSummary& s);

}  // namespace fewha::sim
