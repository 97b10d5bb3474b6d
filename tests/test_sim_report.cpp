// The result files of `fewha sim` (sim/sim_report.hpp, docs/simulation.md) on a SimResult made
// by hand: no simulation runs here, so every expected value is known exactly.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "sim/sim_report.hpp"

namespace fewha::sim {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::vector<std::string> split(const std::string& text, char sep) {
  std::vector<std::string> parts;
  std::string part;
  std::istringstream in(text);
  while (std::getline(in, part, sep)) parts.push_back(part);
  return parts;
}

// A controller whose field Strehl falls linearly off-axis from `centre` by `slope` per 10".
ControllerRun make_run(const std::string& label, ControllerSpec spec, double centre, double slope,
                       int frames) {
  ControllerRun run;
  run.label = label;
  run.spec = spec;
  for (int k = 0; k < 4; ++k)
    run.field.push_back({10.0 * k, centre - slope * k, centre - slope * k + 0.01, 100.0 + 10 * k});
  for (int i = 0; i < frames; ++i) {
    run.se_strehl_centre.push_back(centre + 0.001 * i);
    run.se_marechal_centre.push_back(centre + 0.002 * i);
    run.le_strehl_centre.push_back(i < 2 ? 0.0 : centre);
    run.rms_nm_centre.push_back(150.0 - i);
    run.slope_rms.push_back(1e-7 * (i + 1));
  }
  run.mean_iterations = spec.kind == ControllerSpec::Kind::ls ? 0 : 2.5;
  run.median_step_ms = 1.25;
  return run;
}

ControllerSpec spec_of(ControllerSpec::Kind kind, int iterations = 2) {
  ControllerSpec s;
  s.kind = kind;
  s.iterations = iterations;
  return s;
}

// Three controllers, 5 frames of which 2 are warm-up, offsets 0..30".
SimResult make_result() {
  SimResult r;
  r.config_name = "tiny";
  r.profile_name = "eso35";
  r.profile_layers = 35;
  r.r0 = 0.157;
  r.L0 = 25;
  r.lgs_photons = 10000;
  r.ngs_photons = 10000;
  r.wavelength = 2.2e-6;
  r.rate_hz = 500;
  r.frames = 5;
  r.warmup_frames = 2;
  r.samples_per_subap = 4;
  r.fft_n = 64;
  r.offsets_arcsec = {0, 10, 20, 30};
  ControllerSpec fewha4 = spec_of(ControllerSpec::Kind::fewha, 4);
  fewha4.alpha = 2.0;  // an override: effective alpha 2, the others the configuration's
  r.runs.push_back(make_run("FEWHA-2", spec_of(ControllerSpec::Kind::fewha, 2), 0.50, 0.05, 5));
  r.runs.push_back(make_run("FEWHA-4 alpha=2", fewha4, 0.55, 0.05, 5));
  r.runs.push_back(make_run("LS", spec_of(ControllerSpec::Kind::ls), 0.45, 0.10, 5));
  r.uncorrected = make_run("uncorrected", ControllerSpec{}, 0.01, 0.0, 5);
  r.wall_seconds = 12.5;
  r.setup_seconds = 1.5;
  r.atmosphere_seconds = 4.0;
  r.science_seconds = 3.0;
  return r;
}

TEST(SimReport, EffectiveParametersResolveOverridesAgainstTheConfiguration) {
  Config cfg;
  cfg.reconstructor.alpha = 1.5;
  cfg.reconstructor.alpha_eta = 0.3;
  cfg.reconstructor.tau = 0.7;
  cfg.loop.gain = 0.6;
  cfg.sim.ls_gain = 0.4;
  cfg.sim.ls_condition = 500;
  ControllerSpec f = spec_of(ControllerSpec::Kind::fewha, 4);
  f.tau = 2.0;
  const EffectiveParameters pf = effective_parameters(cfg, f);
  EXPECT_EQ(pf.iterations, 4);
  EXPECT_EQ(pf.alpha, 1.5);
  EXPECT_EQ(pf.alpha_eta, 0.3);
  EXPECT_EQ(pf.tau, 2.0) << "the override wins";
  EXPECT_EQ(pf.gain, 0.6) << "FEWHA's gain is loop.gain";
  EXPECT_TRUE(std::isnan(pf.ls_condition)) << "FEWHA has no LS condition";

  ControllerSpec ls = spec_of(ControllerSpec::Kind::ls);
  ls.ls_condition = 100;
  const EffectiveParameters pl = effective_parameters(cfg, ls);
  EXPECT_EQ(pl.iterations, 0);
  EXPECT_EQ(pl.gain, 0.4) << "LS's gain is sim.ls_gain";
  EXPECT_EQ(pl.ls_condition, 100);
  EXPECT_TRUE(std::isnan(pl.alpha));

  const EffectiveParameters pm = effective_parameters(cfg, spec_of(ControllerSpec::Kind::map));
  EXPECT_EQ(pm.iterations, 0) << "MAP runs to convergence, no fixed iteration count";
  EXPECT_EQ(pm.alpha, 1.5);
}

TEST(SimReport, FieldMeanIsTheUnweightedMeanOverOffsets) {
  const SimResult r = make_result();
  // 0.50, 0.45, 0.40, 0.35 -> 0.425
  EXPECT_NEAR(field_mean_le_strehl(r.runs[0]), 0.425, 1e-12);
  EXPECT_EQ(field_mean_le_strehl(ControllerRun{}), 0.0);
}

TEST(SimReport, JsonHoldsSettingsControllersAndMachine) {
  const SimResult r = make_result();
  Config cfg = load_config("tiny");
  ReportContext ctx;
  ctx.config = &cfg;
  ctx.variant = "hybrid";
  ctx.threads = 2;
  ctx.command_line = "fewha sim --config tiny";
  const nlohmann::json j = to_json(r, ctx);
  EXPECT_EQ(j["tool"], "fewha sim");
  EXPECT_EQ(j["settings"]["config"], "tiny");
  EXPECT_EQ(j["settings"]["r0_m"], 0.157);
  EXPECT_EQ(j["settings"]["photons"]["lgs"], 10000.0);
  EXPECT_EQ(j["settings"]["frames"], 5);
  EXPECT_EQ(j["settings"]["warmup_frames"], 2);
  EXPECT_EQ(j["settings"]["offsets_arcsec"].size(), 4u);
  EXPECT_EQ(j["settings"]["wall_seconds"], 12.5);
  EXPECT_EQ(j["settings"]["loop_seconds"]["atmosphere"], 4.0);
  EXPECT_EQ(j["settings"]["loop_seconds"]["science"], 3.0);
  for (const char* key : {"cpu_model", "physical_cores", "compiler", "flags", "commit", "date_utc"})
    EXPECT_TRUE(j["machine"].contains(key)) << "machine record lacks " << key;
  EXPECT_EQ(j["run"]["variant"], "hybrid");
  EXPECT_EQ(j["run"]["threads"], 2);
  ASSERT_TRUE(j.contains("configuration_toml"));
  EXPECT_NE(j["configuration_toml"].get<std::string>().find("tiny"), std::string::npos);

  ASSERT_EQ(j["controllers"].size(), 3u);
  const nlohmann::json& f4 = j["controllers"][1];
  EXPECT_EQ(f4["label"], "FEWHA-4 alpha=2");
  EXPECT_EQ(f4["kind"], "fewha");
  EXPECT_EQ(f4["iterations"], 4);
  EXPECT_EQ(f4["overrides"]["alpha"], 2.0);
  EXPECT_TRUE(f4["overrides"]["tau"].is_null()) << "no override: null, not NaN";
  EXPECT_EQ(f4["effective"]["alpha"], 2.0);
  EXPECT_EQ(f4["effective"]["tau"], cfg.reconstructor.tau);
  EXPECT_NEAR(f4["le_strehl_centre"].get<double>(), 0.55, 1e-12);
  EXPECT_NEAR(f4["le_strehl_field_mean"].get<double>(), 0.475, 1e-12);
  ASSERT_EQ(f4["field"].size(), 4u);
  EXPECT_EQ(f4["field"][3]["offset_arcsec"], 30.0);
  EXPECT_NEAR(f4["field"][3]["le_strehl"].get<double>(), 0.40, 1e-12);
  EXPECT_EQ(f4["per_frame_centre"]["se_strehl"].size(), 5u);
  EXPECT_EQ(f4["per_frame_centre"]["le_strehl"][0], 0.0) << "warm-up frames have LE 0";
  EXPECT_EQ(j["controllers"][2]["kind"], "ls");
  EXPECT_FALSE(j["controllers"][2].contains("iterations"));
  EXPECT_EQ(j["uncorrected"]["kind"], "uncorrected");
  EXPECT_NEAR(j["uncorrected"]["le_strehl_centre"].get<double>(), 0.01, 1e-12);
}

TEST(SimReport, JsonWritesNonFiniteValuesAsNull) {
  SimResult r = make_result();
  r.runs[0].se_strehl_centre[3] = kNaN;
  r.runs[0].field[1].le_strehl = std::numeric_limits<double>::infinity();
  r.runs[0].stable = false;
  const nlohmann::json j = to_json(r);
  EXPECT_TRUE(j["controllers"][0]["per_frame_centre"]["se_strehl"][3].is_null());
  EXPECT_TRUE(j["controllers"][0]["field"][1]["le_strehl"].is_null());
  EXPECT_EQ(j["controllers"][0]["stable"], false);
  EXPECT_FALSE(j.contains("configuration_toml")) << "no config in the context";
  // The text must parse back (NaN would not).
  const nlohmann::json back = nlohmann::json::parse(j.dump());
  EXPECT_TRUE(back["controllers"][0]["field"][1]["le_strehl"].is_null());
}

TEST(SimReport, StrehlCsvHasOneRowPerFrameAndController) {
  SimResult r = make_result();
  r.runs[1].label = "FEWHA-4 alpha=2, tau=1";  // a comma: the cell must be quoted
  const std::vector<std::string> lines = split(strehl_csv(r), '\n');
  ASSERT_EQ(lines.size(), 1u + 4u * 5u) << "header + (3 controllers + uncorrected) x 5 frames";
  EXPECT_EQ(lines[0],
            "frame,time_s,controller,kind,se_strehl,se_marechal,le_strehl,rms_nm,slope_rms");
  // Frame 3 of FEWHA-2: t = 3 / 500 s.
  EXPECT_EQ(lines[4], "3,0.006,FEWHA-2,fewha,0.503,0.506,0.5,147,4e-07");
  EXPECT_EQ(lines[6], "0,0,\"FEWHA-4 alpha=2, tau=1\",fewha,0.55,0.55,0,150,1e-07");
  EXPECT_EQ(split(lines[16], ',')[2], "uncorrected");
  EXPECT_EQ(split(lines[16], ',')[3], "uncorrected");
  for (std::size_t i = 1; i < lines.size(); ++i) {
    if (i >= 6 && i <= 10) continue;  // the quoted label holds a comma
    EXPECT_EQ(split(lines[i], ',').size(), 9u) << "line " << i << ": " << lines[i];
  }
}

TEST(SimReport, StrehlCsvLeavesMissingAndNonFiniteCellsEmpty) {
  SimResult r = make_result();
  r.uncorrected.slope_rms.clear();  // the reference may have no slopes
  r.runs[0].rms_nm_centre[0] = kNaN;
  const std::vector<std::string> lines = split(strehl_csv(r), '\n');
  EXPECT_EQ(lines[1], "0,0,FEWHA-2,fewha,0.5,0.5,0,,1e-07");
  EXPECT_EQ(lines[16].substr(lines[16].size() - 1), ",") << lines[16];
}

TEST(SimReport, FieldCsvHasOneRowPerControllerAndOffset) {
  const SimResult r = make_result();
  const std::vector<std::string> lines = split(field_csv(r), '\n');
  ASSERT_EQ(lines.size(), 1u + 4u * 4u);
  EXPECT_EQ(lines[0], "controller,kind,offset_arcsec,le_strehl,le_marechal,mean_rms_nm");
  EXPECT_EQ(lines[1], "FEWHA-2,fewha,0,0.5,0.51,100");
  EXPECT_EQ(lines[12], "LS,ls,30,0.15,0.16,130");
  EXPECT_EQ(lines[13], "uncorrected,uncorrected,0,0.01,0.02,100");
}

TEST(SimReport, RunSummaryLineAndDirectoryName) {
  SimResult r = make_result();
  r.runs[2].stable = false;
  const std::string line = run_summary_line(r);
  EXPECT_NE(line.find("tiny, r0 0.157 m, photons 10000"), std::string::npos) << line;
  EXPECT_NE(line.find("FEWHA-2 0.500 / 0.425"), std::string::npos) << line;
  EXPECT_NE(line.find("LS 0.450 / 0.300 (UNSTABLE)"), std::string::npos) << line;
  EXPECT_NE(line.find("uncorrected 0.010 / 0.010"), std::string::npos) << line;
  EXPECT_NE(line.find("5 frames (2 warm-up) in 12.5 s (set-up 1.5 s)"), std::string::npos) << line;
  EXPECT_EQ(run_directory_name(r), "tiny-r0_0.157-ph_10000");
  r.ngs_photons = 500;
  r.config_name = "my cfg";
  EXPECT_EQ(run_directory_name(r), "my_cfg-r0_0.157-ph_10000_500");
}

// Two runs (high and low flux); the low-flux run lacks the 30" direction.
std::vector<SimResult> two_runs() {
  std::vector<SimResult> runs = {make_result(), make_result()};
  SimResult& low = runs[1];
  low.lgs_photons = low.ngs_photons = 500;
  low.offsets_arcsec = {0, 10, 20};
  for (ControllerRun* c : {&low.runs[0], &low.runs[1], &low.runs[2], &low.uncorrected}) {
    c->field.pop_back();
    for (FieldPoint& p : c->field) p.le_strehl -= 0.1;
  }
  return runs;
}

TEST(SimReport, SummaryTablesCoverEveryRunAndController) {
  const std::vector<SimResult> runs = two_runs();
  const std::vector<std::string> md = split(summary_markdown(runs), '\n');
  // A caption, a blank line, the header, the rule, 2 x 4 rows.
  ASSERT_EQ(md.size(), 2u + 2u + 8u) << summary_markdown(runs);
  EXPECT_EQ(md[2],
            "| config | r0 [m] | photons | controller | 0\" | 10\" | 20\" | 30\" | field mean |");
  EXPECT_EQ(md[3], "|---|---|---|---|---|---|---|---|---|");
  EXPECT_EQ(md[4], "| tiny | 0.157 | 10000 | FEWHA-2 | 0.500 | 0.450 | 0.400 | 0.350 | 0.425 |");
  EXPECT_EQ(md[9], "| tiny | 0.157 | 500 | FEWHA-4 alpha=2 | 0.450 | 0.400 | 0.350 | - | 0.400 |")
      << "the missing 30\" direction is '-'";
  EXPECT_EQ(md[11].rfind("| tiny | 0.157 | 500 | uncorrected |", 0), 0u) << md[11];

  const std::vector<std::string> csv = split(summary_csv(runs), '\n');
  ASSERT_EQ(csv.size(), 1u + 8u);
  EXPECT_EQ(csv[0],
            "config,r0_m,lgs_photons,ngs_photons,controller,kind,le_strehl_0arcsec,"
            "le_strehl_10arcsec,le_strehl_20arcsec,le_strehl_30arcsec,le_strehl_field_mean,stable");
  EXPECT_EQ(csv[3], "tiny,0.157,10000,10000,LS,ls,0.45,0.35,0.25,0.15,0.3,1");
  EXPECT_EQ(csv[7], "tiny,0.157,500,500,LS,ls,0.35,0.25,0.15,,0.25,1");

  const nlohmann::json j = summary_json(runs, {"a", "b"}, {});
  EXPECT_EQ(j["offsets_arcsec"], nlohmann::json({0.0, 10.0, 20.0, 30.0}));
  ASSERT_EQ(j["runs"].size(), 2u);
  EXPECT_EQ(j["runs"][1]["dir"], "b");
  EXPECT_EQ(j["runs"][1]["photons"]["ngs"], 500.0);
  ASSERT_EQ(j["runs"][1]["controllers"].size(), 4u);
  EXPECT_EQ(j["runs"][1]["controllers"][3]["kind"], "uncorrected");
  EXPECT_NEAR(j["runs"][0]["controllers"][2]["le_strehl_field_mean"].get<double>(), 0.30, 1e-12);
  EXPECT_TRUE(j["machine"].contains("cpu_model"));
}

// A sweep of four FEWHA controllers over alpha x gain; the best one is not the first spec.
SimResult sweep_result() {
  SimResult r = make_result();
  r.runs.clear();
  const double alphas[] = {1, 2}, gains[] = {0.4, 0.8};
  const double centre[2][2] = {{0.40, 0.52}, {0.48, 0.47}};
  for (int a = 0; a < 2; ++a)
    for (int g = 0; g < 2; ++g) {
      ControllerSpec s = spec_of(ControllerSpec::Kind::fewha, 2);
      s.alpha = alphas[a];
      s.gain = gains[g];
      r.runs.push_back(make_run("FEWHA-2 a" + std::to_string(a) + "g" + std::to_string(g), s,
                                centre[a][g], 0.05, 5));
    }
  return r;
}

TEST(SimReport, SweepRowsAreSortedByFieldMeanWithTheBestMarked) {
  SimResult r = sweep_result();
  const Config cfg = load_config("tiny");
  std::vector<SweepRow> rows = sweep_rows(r, cfg);
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(rows[0].label, "FEWHA-2 a0g1");  // 0.52 centre -> field mean 0.445
  EXPECT_NEAR(rows[0].le_strehl_field_mean, 0.445, 1e-12);
  EXPECT_TRUE(rows[0].best);
  EXPECT_EQ(rows[1].label, "FEWHA-2 a1g0");
  EXPECT_EQ(rows[3].label, "FEWHA-2 a0g0");
  for (int i = 0; i < 4; ++i) EXPECT_EQ(rows[i].rank, i + 1);
  EXPECT_EQ(rows[0].parameters.alpha, 1.0);
  EXPECT_EQ(rows[0].parameters.gain, 0.8);
  EXPECT_EQ(rows[0].parameters.tau, cfg.reconstructor.tau);

  // An unstable top row is ranked by its Strehl but not marked best.
  r.runs[1].stable = false;
  rows = sweep_rows(r, cfg);
  EXPECT_EQ(rows[0].label, "FEWHA-2 a0g1");
  EXPECT_FALSE(rows[0].best);
  EXPECT_TRUE(rows[1].best) << rows[1].label;

  // A diverged controller (NaN Strehl) sorts last.
  r.runs[1].field[0].le_strehl = kNaN;
  rows = sweep_rows(r, cfg);
  EXPECT_EQ(rows[3].label, "FEWHA-2 a0g1");
}

TEST(SimReport, SweepFilesListEveryControllerInRankOrder) {
  const SimResult r = sweep_result();
  const Config cfg = load_config("tiny");
  const std::vector<std::string> csv = split(sweep_csv(r, cfg), '\n');
  ASSERT_EQ(csv.size(), 5u);
  EXPECT_EQ(csv[0],
            "rank,best,controller,kind,iterations,alpha,alpha_eta,tau,gain,ls_condition,"
            "le_strehl_centre,le_strehl_field_mean,le_strehl_0arcsec,le_strehl_10arcsec,"
            "le_strehl_20arcsec,le_strehl_30arcsec,stable");
  const std::vector<std::string> first = split(csv[1], ',');
  ASSERT_EQ(first.size(), 17u) << csv[1];
  EXPECT_EQ(first[0], "1");
  EXPECT_EQ(first[1], "1");
  EXPECT_EQ(first[2], "FEWHA-2 a0g1");
  EXPECT_EQ(first[5], "1");
  EXPECT_EQ(first[8], "0.8");
  EXPECT_EQ(first[9], "") << "FEWHA has no LS condition";
  EXPECT_EQ(first[11], "0.445");
  EXPECT_EQ(split(csv[2], ',')[1], "0");

  const std::string md = sweep_markdown(r, cfg);
  const std::vector<std::string> lines = split(md, '\n');
  ASSERT_EQ(lines.size(), 2u + 2u + 4u) << md;
  EXPECT_NE(lines[0].find("Sweep on tiny"), std::string::npos);
  EXPECT_EQ(lines[2],
            "| rank |  | controller | iterations | alpha | alpha_eta | tau | gain | LE centre | "
            "LE field mean | 0\" | 10\" | 20\" | 30\" | stable |")
      << "no ls_condition column in a FEWHA sweep";
  EXPECT_EQ(lines[4].rfind("| 1 | **best** | FEWHA-2 a0g1 | 2 | 1 |", 0), 0u) << lines[4];
  EXPECT_EQ(lines[5].rfind("| 2 |  | FEWHA-2 a1g0 | 2 | 2 |", 0), 0u) << lines[5];

  const nlohmann::json j = sweep_json(r, cfg, {{"alpha", {1, 2}}, {"gain", {0.4, 0.8}}}, {});
  EXPECT_EQ(j["swept"]["alpha"], nlohmann::json({1.0, 2.0}));
  ASSERT_EQ(j["rows"].size(), 4u);
  EXPECT_EQ(j["rows"][0]["rank"], 1);
  EXPECT_EQ(j["best"]["label"], "FEWHA-2 a0g1");
  EXPECT_EQ(j["best"]["parameters"]["gain"], 0.8);
  EXPECT_EQ(j["rows"][3]["label"], "FEWHA-2 a0g0");
  EXPECT_NEAR(j["uncorrected"]["le_strehl_centre"].get<double>(), 0.01, 1e-12);
}

}  // namespace
}  // namespace fewha::sim
