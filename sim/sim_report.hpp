// The result files of `fewha sim` (docs/simulation.md, "Output files"): one run's JSON record and
// its per-frame and per-field CSV tables, the summary over several runs (r0 x photons) and the
// table of a parameter sweep. Pure formatting of a SimResult: no simulation here, so that
// tests/test_sim_report.cpp checks the files on a hand-made result.
#pragma once

#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "core/config.hpp"
#include "sim/closed_loop.hpp"

namespace fewha::sim {

// What a result file records beside the SimResult (how it was made).
struct ReportContext {
  const Config* config = nullptr;  // when set: effective parameters and the configuration as TOML
  std::string variant;             // kernel variant of the FEWHA / MAP controllers
  int threads = 0;                 // OpenMP threads (0: not recorded)
  std::string command_line;        // the command that made the file
};

// The parameters a controller ran with: its overrides, or the configuration's values
// (FEWHA / MAP: reconstructor.alpha, alpha_eta, tau and loop.gain; LS: sim.ls_gain and
// sim.ls_condition). Parameters a kind does not use are NaN.
struct EffectiveParameters {
  int iterations = 0;  // FEWHA only (0 otherwise)
  double alpha = std::numeric_limits<double>::quiet_NaN();
  double alpha_eta = std::numeric_limits<double>::quiet_NaN();
  double tau = std::numeric_limits<double>::quiet_NaN();
  double gain = std::numeric_limits<double>::quiet_NaN();  // loop gain (LS: its integrator's)
  double ls_condition = std::numeric_limits<double>::quiet_NaN();
};
EffectiveParameters effective_parameters(const Config& cfg, const ControllerSpec& spec);

// Unweighted mean of the long-exposure Strehl over the science directions (0 when none).
double field_mean_le_strehl(const ControllerRun& run);

// result.json: the run's settings, every controller (spec, field, per-frame series, timings),
// the uncorrected reference, the machine (roofline/machine_info.hpp) and ctx.
nlohmann::json to_json(const SimResult& result, const ReportContext& ctx = {});

// strehl.csv, one row per frame and controller ("uncorrected" included):
//   frame,time_s,controller,kind,se_strehl,se_marechal,le_strehl,rms_nm,slope_rms
// le_strehl is the running long exposure (0 during the warm-up frames).
std::string strehl_csv(const SimResult& result);

// field.csv, one row per controller and science direction:
//   controller,kind,offset_arcsec,le_strehl,le_marechal,mean_rms_nm
std::string field_csv(const SimResult& result);

// The one-line summary printed after a run: LE Strehl per controller at the centre and over the
// field, the uncorrected centre, frames and wall time.
std::string run_summary_line(const SimResult& result);

// The directory name of a run: "<config>-r0_<r0>-ph_<photons>" (photons "<lgs>_<ngs>" when they
// differ), numbers as %g.
std::string run_directory_name(const SimResult& result);

// Summary over several runs, in the order given; `run_dirs[i]` names run i's directory.
// The offsets are the union of the runs' offsets (an empty cell where a run lacks one).
nlohmann::json summary_json(const std::vector<SimResult>& results,
                            const std::vector<std::string>& run_dirs, const ReportContext& ctx);
// config,r0_m,lgs_photons,ngs_photons,controller,kind,le_strehl_<offset>arcsec...,
// le_strehl_field_mean,stable
std::string summary_csv(const std::vector<SimResult>& results);
// | config | r0 [m] | photons | controller | 0" | 10" | ... | field mean | (LE Strehl)
std::string summary_markdown(const std::vector<SimResult>& results);

// One row of a sweep: a controller of the one sweep simulation with its effective parameters.
struct SweepRow {
  int rank = 0;         // 1 = highest field-mean LE Strehl
  bool best = false;    // the highest-ranked stable row
  std::size_t run = 0;  // index into SimResult::runs
  std::string label, kind;
  EffectiveParameters parameters;
  double le_strehl_centre = 0, le_strehl_field_mean = 0;
  std::vector<double> le_strehl;  // per offset
  bool stable = true;
};

// The sweep's rows sorted by the field-mean LE Strehl, highest first (ties keep the spec order).
std::vector<SweepRow> sweep_rows(const SimResult& result, const Config& cfg);

// sweep.json: the swept parameters and their values, the rows (sorted), the best row, the
// uncorrected reference, the run's settings and the machine.
// `swept` maps a parameter name (iterations, alpha, alpha_eta, tau, gain, ls_gain, ls_condition)
// to the values given on the command line.
using SweptParameters = std::vector<std::pair<std::string, std::vector<double>>>;
nlohmann::json sweep_json(const SimResult& result, const Config& cfg, const SweptParameters& swept,
                          const ReportContext& ctx);
// rank,best,controller,kind,iterations,alpha,alpha_eta,tau,gain,ls_condition,
// le_strehl_centre,le_strehl_field_mean,le_strehl_<offset>arcsec...,stable
std::string sweep_csv(const SimResult& result, const Config& cfg);
// The same as a Markdown table, the best row marked "**best**", with a heading line naming the
// configuration, r0, photons and frames.
std::string sweep_markdown(const SimResult& result, const Config& cfg);

}  // namespace fewha::sim
