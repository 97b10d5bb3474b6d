// fewha_mvm: the MVM reconstructor against FEWHA on one input stream (docs/mvm.md).
//
//   fewha_mvm --config maory --estimate          what a build would cost here, then exit
//   fewha_mvm --config maory --build-only        build R (or check the cache) and exit
//   fewha_mvm --config maory                     build or load R, then the comparison:
//       per-frame time of R s (GEMV) and of FEWHA (k iterations, variant, threads), memory,
//       |a_FEWHA,k - a_MVM| / |a_MVM| per frame on open-loop slopes, set-up and update costs,
//       and R s against a converged float64 PCG on one frame.
// Outputs <--out>/mvm_<config>.json and .md (with the run record), --out defaulting to
// fewha-results/<host> in the current directory.
#include <CLI/CLI.hpp>
#include <omp.h>
#include <sys/resource.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "core/atomic_file.hpp"
#include "core/augmented_pcg.hpp"
#include "core/config.hpp"
#include "core/finite_options.hpp"
#include "core/preconditioner.hpp"
#include "core/prior.hpp"
#include "core/reconstructor.hpp"
#include "core/threads.hpp"
#include "core/tomography.hpp"
#include "roofline/machine_info.hpp"
#include "roofline/mvm.hpp"
#include "roofline/timing.hpp"
#include "sim/model_stream.hpp"
#include "variants/registry.hpp"

using nlohmann::json;

namespace fewha {
namespace {

struct Options {
  std::string config = "maory";
  std::string cache;   // default: mvm_<config>_<fingerprint>.bin in the working directory
  std::string out_dir;  // default: fewha-results/<host> in the current directory
  std::string variant = "hybrid";
  std::string suffix;   // appended to the output file names (mvm_<config><suffix>.json)
  std::vector<int> threads = {1, 2};
  std::vector<int> iterations = {2, 4};
  int frames = 50, warmup = 10;
  bool estimate_only = false, build_only = false, exact_check = true, estimate = true;
  bool augment = true;  // FEWHA reuses the previous frame's directions (Algorithm 1)
  bool no_pin = false;
  int exact_max_iterations = 20000;
};

double relative_difference(const float* a, const float* b, std::size_t n) {
  double d = 0, nb = 0;
  for (std::size_t i = 0; i < n; ++i) {
    d += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
    nb += double(b[i]) * b[i];
  }
  return nb > 0 ? std::sqrt(d / nb) : std::sqrt(d);
}

double norm2(const float* x, std::size_t n) {
  double s = 0;
  for (std::size_t i = 0; i < n; ++i) s += double(x[i]) * x[i];
  return std::sqrt(s);
}

std::string fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}
std::string sci(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.2e", v);
  return buf;
}

// ---------------------------------------------------------------------------------------------
// Up-front estimate of the dense build from small measurements on this machine.
json estimate_build(const System& sys, int threads) {
  const double n = static_cast<double>(sys.n_coeffs), m = static_cast<double>(sys.n_actuators);
  set_threads(1);
  Tomography<double> op(sys, make_prior(sys), sys.config.reconstructor.alpha,
                        reference_kernels<double>());
  std::vector<double> e(sys.n_coeffs, 0.0), out(sys.n_coeffs), nodal(sys.n_coeffs),
      slopes(sys.n_slopes);
  std::mt19937 rng(3);
  const double t_apply = median_seconds(9, [&] {
    const std::size_t j = rng() % sys.n_coeffs;
    e[j] = 1.0;
    op.apply_M(e.data(), out.data());
    e[j] = 0.0;
  });
  const double t_row = median_seconds(5, [&] {
    op.wavelet_to_nodal(out.data(), nodal.data());
    op.tomography(nodal.data(), slopes.data());
    op.noise_weight(slopes.data(), slopes.data());
  });
  set_threads(threads);
  // Dense rates from a 2048 problem with the build's own code paths.
  const int n0 = std::min<int>(2048, static_cast<int>(n));
  Eigen::MatrixXd x = Eigen::MatrixXd::Random(n0, n0);
  Eigen::MatrixXd a = x * x.transpose() + n0 * Eigen::MatrixXd::Identity(n0, n0);
  const double t_chol = wall_seconds([&] { blocked_cholesky_lower(a, 384); });
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Random(n0, 256);
  const double t_trsm = wall_seconds([&] { solve_cholesky_multiple_rhs(a, rhs, 64); });
  const double chol_rate = cholesky_flops(n0) / t_chol;
  const double trsm_rate = triangular_solves_flops(n0, 256) / t_trsm;

  // The alternative: one PCG solve per actuator (float64, Jacobi, to 1e-6 relative residual).
  JacobiPreconditioner jacobi(op, sys.config.reconstructor.tau);
  std::vector<double> f(sys.n_coeffs, 0.0), b(sys.n_coeffs), c(sys.n_coeffs, 0.0);
  const std::size_t k = sys.dms[0].size() / 2;  // the centre actuator of the ground DM
  std::vector<double> unit(sys.dms[0].size(), 0.0);
  unit[k] = 1.0;
  kernels::bilinear_adjoint_add(sys.layer_to_dm[0], unit.data(), f.data() + sys.layers[0].offset);
  op.nodal_to_wavelet(f.data(), b.data());
  std::vector<double> r = b;
  AugmentedPcg<double> pcg(sys.n_coeffs, 1, reference_kernels<double>());
  set_threads(1);
  PcgStats stats;
  const double t_pcg = wall_seconds([&] {
    stats = pcg.solve_plain([&](const double* in, double* o) { op.apply_M(in, o); },
                            jacobi.inverse_diagonal().data(), c.data(), r.data(),
                            StopRule::relative_to_entry(20000, 1e-6));
  });
  set_threads(threads);

  json est;
  est["threads"] = threads;
  est["apply_M_float64_seconds"] = t_apply;
  est["row_float64_seconds"] = t_row;
  est["cholesky_probe"] = {{"n", n0}, {"seconds", t_chol}, {"gflops", chol_rate / 1e9}};
  est["solve_probe"] = {{"n", n0}, {"rhs", 256}, {"seconds", t_trsm}, {"gflops", trsm_rate / 1e9}};
  est["assemble_M_seconds"] = n * t_apply / threads;
  est["cholesky_seconds"] = cholesky_flops(n) / chol_rate;
  est["rhs_seconds"] = m * 2 * t_row / threads;  // an upper bound (W^-T of all layers)
  est["solve_seconds"] = triangular_solves_flops(n, m) / trsm_rate;
  est["rows_seconds"] = m * t_row / threads;
  est["dense_total_seconds"] = est["assemble_M_seconds"].get<double>() +
                               est["cholesky_seconds"].get<double>() +
                               est["solve_seconds"].get<double>() + est["rows_seconds"].get<double>();
  est["dense_peak_bytes"] = 8.0 * n * (n + m);
  est["pcg_per_actuator"] = {{"iterations_to_1e-6", stats.iterations},
                             {"seconds_one_rhs", t_pcg},
                             {"total_seconds", m * t_pcg / threads}};
  return est;
}

void print_estimate(const json& e) {
  std::fprintf(stderr,
               "[mvm] estimate (%d threads): assemble M %.0f s, Cholesky %.0f s (%.1f GFLOP/s), "
               "solves %.0f s (%.1f GFLOP/s), rows %.0f s: dense build ~%.0f s, peak %.1f GB; "
               "PCG per actuator (%d iterations to 1e-6) ~%.0f s\n",
               e["threads"].get<int>(), e["assemble_M_seconds"].get<double>(),
               e["cholesky_seconds"].get<double>(), e["cholesky_probe"]["gflops"].get<double>(),
               e["solve_seconds"].get<double>(), e["solve_probe"]["gflops"].get<double>(),
               e["rows_seconds"].get<double>(), e["dense_total_seconds"].get<double>(),
               e["dense_peak_bytes"].get<double>() / 1e9,
               e["pcg_per_actuator"]["iterations_to_1e-6"].get<int>(),
               e["pcg_per_actuator"]["total_seconds"].get<double>());
}

// ---------------------------------------------------------------------------------------------
struct Run {
  std::string method;  // "MVM" or "FEWHA"
  int threads = 1, iterations = 0;
  std::vector<double> frame_seconds;       // timed frames
  std::vector<double> relative_difference;  // vs MVM, every frame (FEWHA only)
  std::vector<std::vector<double>> per_dm_difference;  // [dm][frame], the same per DM
  std::vector<double> dm_slope_difference;  // |Gamma P_dm (a - a_MVM)| / |Gamma P_dm a_MVM|
  std::size_t memory_bytes = 0;
};

json run_json(const Run& r, int warmup) {
  json j = {{"method", r.method},
            {"threads", r.threads},
            {"oversubscribed", r.threads > machine_topology().allowed_cores},
            {"median_ms", 1e3 * median(r.frame_seconds)},
            {"p90_ms", 1e3 * quantile(r.frame_seconds, 0.9)},
            {"min_ms", 1e3 * quantile(r.frame_seconds, 0.0)},
            {"memory_bytes", r.memory_bytes},
            {"frame_seconds", r.frame_seconds}};
  if (r.method == "FEWHA") {
    j["iterations"] = r.iterations;
    j["relative_difference_per_frame"] = r.relative_difference;
    std::vector<double> timed(r.relative_difference.begin() + warmup, r.relative_difference.end());
    j["relative_difference_median"] = median(timed);
    j["relative_difference_max"] = quantile(timed, 1.0);
    json per_dm = json::array();
    for (const auto& d : r.per_dm_difference)
      per_dm.push_back(median(std::vector<double>(d.begin() + warmup, d.end())));
    j["relative_difference_median_per_dm"] = per_dm;
    j["dm_slope_difference_per_frame"] = r.dm_slope_difference;
    j["dm_slope_difference_median"] =
        median(std::vector<double>(r.dm_slope_difference.begin() + warmup,
                                   r.dm_slope_difference.end()));
  }
  return j;
}

// FEWHA's on-the-fly updates: what changes and what it costs (medians of 5).
json fewha_update_costs(const System& sys, const JacobiPreconditioner& jacobi,
                        const KernelTable<float>& kernels) {
  const double alpha = sys.config.reconstructor.alpha;
  json u;
  {  // photon flux: sigma per WFS, then J^-1 from the per-WFS unit-noise diagonals.
    System changed = sys;
    JacobiPreconditioner j = jacobi;
    const double lgs = sys.wfs.front().photons * 0.5, ngs = sys.wfs.back().photons * 0.5;
    const std::vector<double> prior = make_prior(sys);
    u["photon_flux"] = {
        {"seconds", median_seconds(5, [&] {
           set_photons(changed, lgs, ngs);
           j.update_flux(changed, alpha, prior);
         })},
        {"what", "set_photons (sigma, C^-1 scale per WFS) + JacobiPreconditioner::update_flux"}};
  }
  auto prior_update = [&](Config cfg, const char* what) {
    System changed = sys;
    changed.config = cfg;
    JacobiPreconditioner j = jacobi;
    const double seconds = median_seconds(5, [&] {
      const std::vector<double> prior = make_prior(changed);
      j.update_flux(changed, alpha, prior);  // J^-1 = 1 / (data diagonal + alpha max(D, tau))
      Tomography<float> op(changed, prior, alpha, kernels);  // the operator with the new D
    });
    return json{{"seconds", seconds}, {"what", what}};
  };
  Config r0 = sys.config;
  r0.atmosphere.r0 *= 0.8;
  u["r0"] = prior_update(r0, "make_prior + update_flux (J^-1) + Tomography<float> with new D");
  Config cn2 = sys.config;
  for (std::size_t l = 0; l < cn2.layers.size(); ++l)
    cn2.layers[l].cn2_fraction = l == 0 ? 0.6 : 0.4 / (cn2.layers.size() - 1);
  u["cn2_profile"] =
      prior_update(cn2, "make_prior + update_flux (J^-1) + Tomography<float> with new D");
  return u;
}

// R s against the MAP commands F W^-1 M^-1 b of a float64 PCG run to 1e-10 (one frame).
json exact_check(const System& sys, const MvmReconstructor& mvm, const float* slopes,
                 const JacobiPreconditioner& jacobi, int max_iterations) {
  set_threads(1);
  Tomography<double> op(sys, make_prior(sys), sys.config.reconstructor.alpha,
                        reference_kernels<double>());
  std::vector<double> s(slopes, slopes + sys.n_slopes), b(sys.n_coeffs), c(sys.n_coeffs, 0.0);
  op.rhs(s.data(), b.data());
  std::vector<double> r = b;
  AugmentedPcg<double> pcg(sys.n_coeffs, 1, reference_kernels<double>());
  PcgStats stats;
  const double seconds = wall_seconds([&] {
    stats = pcg.solve_plain([&](const double* in, double* o) { op.apply_M(in, o); },
                            jacobi.inverse_diagonal().data(), c.data(), r.data(),
                            StopRule::relative_to_entry(max_iterations, 1e-10));
  });
  std::vector<double> nodal(sys.n_coeffs), a(sys.n_actuators);
  op.wavelet_to_nodal(c.data(), nodal.data());
  op.fit_dms(nodal.data(), a.data());
  std::vector<float> a_map(a.begin(), a.end()), a_mvm(sys.n_actuators);
  mvm.apply(slopes, a_mvm.data());
  return {{"pcg_iterations", stats.iterations},
          {"pcg_relative_residual", stats.final_residual / stats.initial_residual},
          {"pcg_seconds", seconds},
          {"relative_difference_mvm_vs_pcg", relative_difference(a_mvm.data(), a_map.data(),
                                                                 sys.n_actuators)}};
}

std::string markdown(const json& j) {
  std::ostringstream md;
  const json& sys = j["system"];
  md << "# MVM versus FEWHA: " << j["config"].get<std::string>() << "\n\n";
  md << "Machine: " << j["machine_markdown"].get<std::string>() << "\n\n";
  md << "System: " << sys["unknowns"] << " wavelet coefficients, " << sys["slopes"]
     << " slopes, " << sys["actuators"] << " actuators. Input: " << j["frames"]
     << " timed frames after " << j["warmup"] << " warm-up frames of one open-loop model slope "
     << "stream (sim/model_stream.hpp, seed 1); FEWHA in open loop with gain 1, so its command "
     << "is a~ = F W^-1 c of its k-iteration solve; MVM applies R to the same slopes. "
     << "Variant `" << j["variant"].get<std::string>() << "`, "
     << (j.value("fewha_augmented", true) ? "augmented PCG (Algorithm 1)"
                                          : "PCG without augmentation (warm start only)")
     << ". All numbers below are measured "
     << "in this run unless marked otherwise.\n\n";
  md << "## Time per frame and memory\n\n";
  md << "| method | threads | PCG iterations | median ms | p90 ms | min ms | memory MB |\n";
  md << "|---|---:|---:|---:|---:|---:|---:|\n";
  for (const json& r : j["runs"]) {
    md << "| " << r["method"].get<std::string>()
       << (r["oversubscribed"].get<bool>() ? " (oversubscribed)" : "") << " | " << r["threads"]
       << " | " << (r.contains("iterations") ? std::to_string(r["iterations"].get<int>()) : "-")
       << " | " << fixed(r["median_ms"], 3) << " | " << fixed(r["p90_ms"], 3) << " | "
       << fixed(r["min_ms"], 3) << " | " << fixed(r["memory_bytes"].get<double>() / 1e6, 1)
       << " |\n";
  }
  md << "\nPeak resident memory of this process: "
     << fixed(j["process_peak_rss_bytes"].get<double>() / 1e9, 2) << " GB.";
  md << "\nMVM memory is R (float32); its effective GEMV bandwidth (R bytes / median time): ";
  for (const json& r : j["runs"])
    if (r["method"] == "MVM")
      md << r["threads"] << " thread(s) " << fixed(r["gemv_GBps"], 1) << " GB/s; ";
  md << "\n\n## FEWHA's commands against the exact MAP estimate (MVM)\n\n";
  md << "|a_FEWHA,k - a_MVM| / |a_MVM| (2-norm over all actuators), over the timed frames:\n\n";
  md << "| PCG iterations | threads | median | max | frame 0 (cold start) | median per DM | "
        "median, as WFS slopes Gamma P_dm |\n|---:|---:|---:|---:|---:|---|---:|\n";
  for (const json& r : j["runs"])
    if (r["method"] == "FEWHA") {
      std::string per_dm;
      for (const json& d : r["relative_difference_median_per_dm"])
        per_dm += (per_dm.empty() ? "" : " / ") + sci(d);
      md << "| " << r["iterations"] << " | " << r["threads"] << " | "
         << sci(r["relative_difference_median"]) << " | " << sci(r["relative_difference_max"])
         << " | " << sci(r["relative_difference_per_frame"][0]) << " | " << per_dm << " | "
         << sci(r["dm_slope_difference_median"]) << " |\n";
    }
  md << "\nThe last column measures the difference where the sensors see it: "
        "|Gamma P_dm (a_FEWHA - a_MVM)| / |Gamma P_dm a_MVM| over all guide-star directions.\n";
  if (j.contains("exact_check")) {
    const json& e = j["exact_check"];
    md << "\nCheck of R itself (frame 0): R s against F W^-1 M^-1 b from a float64 PCG ("
       << e["pcg_iterations"] << " iterations, relative residual "
       << sci(e["pcg_relative_residual"]) << ", " << fixed(e["pcg_seconds"], 1)
       << " s): relative difference " << sci(e["relative_difference_mvm_vs_pcg"]) << ".\n";
  }
  const json& b = j["mvm_build"];
  md << "\n## Set-up\n\n";
  md << "| step | MVM build (s) |\n|---|---:|\n";
  for (const char* k : {"assemble_M", "cholesky", "rhs", "solve", "rows"})
    md << "| " << k << " | " << fixed(b["seconds"][k], 1) << " |\n";
  md << "| **total** | **" << fixed(b["seconds"]["total"], 1) << "** |\n\n";
  md << "MVM build: " << b["threads"] << " threads, commit `" << b["commit"].get<std::string>()
     << "`, flags `" << b["flags"].get<std::string>() << "`"
     << (b["loaded_from_cache"].get<bool>() ? " (loaded from the cache in "
                                              + fixed(b["load_seconds"], 1) + " s)"
                                            : " (built in this run)")
     << ".\n\nFEWHA set-up (Jacobi preconditioner, float64, median of 3): "
     << fixed(j["fewha_setup_seconds"], 3) << " s.\n\n";
  md << "## Cost of a parameter update\n\n| change | FEWHA (measured) | MVM |\n|---|---:|---:|\n";
  for (const char* k : {"photon_flux", "r0", "cn2_profile"})
    md << "| " << k << " | " << fixed(1e3 * j["updates"][k]["seconds"].get<double>(), 3)
       << " ms | rebuild, " << fixed(b["seconds"]["total"], 0) << " s |\n";
  md << "\nFEWHA: " << j["updates"]["photon_flux"]["what"].get<std::string>() << " (flux); "
     << j["updates"]["r0"]["what"].get<std::string>() << " (r0, Cn2). MVM: R depends on C^-1 "
     << "and D through M^-1, so every change is a full rebuild (the measured build time).\n";
  if (j.contains("estimate")) {
    const json& e = j["estimate"];
    md << "\n## Up-front build estimate (modelled from small probes)\n\n"
       << "Dense: " << fixed(e["dense_total_seconds"], 0) << " s (Cholesky probe "
       << fixed(e["cholesky_probe"]["gflops"], 1) << " GFLOP/s, solve probe "
       << fixed(e["solve_probe"]["gflops"], 1) << " GFLOP/s, apply_M float64 "
       << fixed(1e3 * e["apply_M_float64_seconds"].get<double>(), 2) << " ms); one PCG "
       << "solve per actuator instead: " << e["pcg_per_actuator"]["iterations_to_1e-6"]
       << " iterations to 1e-6 for one right-hand side, "
       << fixed(e["pcg_per_actuator"]["total_seconds"], 0) << " s for all.\n";
  }
  return md.str();
}

int run(const Options& o) {
  const std::string dir = o.out_dir.empty() ? default_results_dir() : o.out_dir;
  prepare_results_dir(dir);  // before the build and the timing, not after
  const Config cfg = load_config(o.config);
  const System sys = build_system(cfg);
  const int cores = machine_topology().allowed_cores;  // the build's thread count
  const KernelTable<float>& kernels = select_variant(o.variant);
  char fp[32];
  std::snprintf(fp, sizeof fp, "%016llx", static_cast<unsigned long long>(config_fingerprint(cfg)));
  const std::string cache = o.cache.empty() ? "mvm_" + cfg.name + "_" + fp + ".bin" : o.cache;
  std::fprintf(stderr, "[mvm] %s: %zu unknowns, %zu slopes, %zu actuators; R is %.2f GB; cache %s\n",
               cfg.name.c_str(), sys.n_coeffs, sys.n_slopes, sys.n_actuators,
               4.0 * sys.n_slopes * sys.n_actuators / 1e9, cache.c_str());

  json j;
  j["config"] = cfg.name;
  j["machine"] = machine_json();
  j["machine_markdown"] = machine_markdown();
  j["system"] = {{"unknowns", sys.n_coeffs}, {"slopes", sys.n_slopes},
                 {"actuators", sys.n_actuators}};
  j["variant"] = o.variant;
  j["frames"] = o.frames;
  j["warmup"] = o.warmup;

  const bool cached = std::filesystem::exists(cache);
  if (o.estimate || o.estimate_only) {
    j["estimate"] = estimate_build(sys, cores);
    print_estimate(j["estimate"]);
    if (o.estimate_only) {
      std::cout << j["estimate"].dump(2) << "\n";
      return 0;
    }
  }
  MvmReconstructor mvm;
  set_threads(cores);
  double load_seconds = 0;
  if (cached) {
    load_seconds = wall_seconds([&] { mvm = MvmReconstructor::load(cache, sys); });
    std::fprintf(stderr, "[mvm] loaded %s in %.1f s (built at commit %s)\n", cache.c_str(),
                 load_seconds, mvm.built_commit().c_str());
  } else {
    mvm = MvmReconstructor::build(sys, mvm_progress_printer());
    mvm.save(cache);
    std::fprintf(stderr, "[mvm] built R in %.1f s, saved %s\n", mvm.build_timings().total(),
                 cache.c_str());
  }
  const MvmBuildTimings& bt = mvm.build_timings();
  j["mvm_build"] = {{"seconds",
                     {{"assemble_M", bt.assemble_M}, {"cholesky", bt.cholesky}, {"rhs", bt.rhs},
                      {"solve", bt.solve}, {"rows", bt.rows}, {"total", bt.total()}}},
                    {"threads", mvm.built_threads()},
                    {"commit", mvm.built_commit()},
                    {"flags", mvm.built_flags()},
                    {"loaded_from_cache", cached},
                    {"load_seconds", load_seconds},
                    {"cache_file", cache}};
  if (o.build_only) return 0;

  // The input stream and FEWHA's set-up.
  const int total = o.warmup + o.frames;
  RecordedSlopeStream stream(sys, ModelStreamOptions{}, total, kernels);
  std::vector<double> setup;
  JacobiPreconditioner jacobi = make_reconstructor_preconditioner(sys);
  for (int i = 0; i < 3; ++i)
    setup.push_back(wall_seconds([&] { jacobi = make_reconstructor_preconditioner(sys); }));
  j["fewha_setup_seconds"] = median(setup);
  j["updates"] = fewha_update_costs(sys, jacobi, kernels);

  std::vector<Run> runs;
  std::vector<float> mvm_commands(static_cast<std::size_t>(total) * sys.n_actuators);
  for (int t : o.threads) {
    set_threads(t);
    Run r{"MVM", t, 0, {}, {}, {}, {}, mvm.bytes() + 4 * (sys.n_slopes + sys.n_actuators)};
    for (int i = 0; i < total; ++i) {
      float* a = mvm_commands.data() + static_cast<std::size_t>(i) * sys.n_actuators;
      const double s = wall_seconds([&] { mvm.apply(stream.open_loop_slopes(i), a); });
      if (i >= o.warmup) r.frame_seconds.push_back(s);
    }
    std::fprintf(stderr, "[mvm] MVM, %d thread(s): median %.3f ms\n", t,
                 1e3 * median(r.frame_seconds));
    runs.push_back(r);
  }
  ReconstructorOptions opt = ReconstructorOptions::from_config(cfg);
  opt.loop = LoopMode::open;
  opt.gain = 1.0;  // commands = a~ = F W^-1 c
  opt.augment = o.augment;
  j["fewha_augmented"] = o.augment;
  std::vector<float> a(sys.n_actuators), diff(sys.n_actuators), s_diff(sys.n_slopes),
      s_mvm(sys.n_slopes);
  // What the WFSs see of a command difference: Gamma P_dm, every guide-star direction.
  Tomography<float> dm_model(sys, make_prior(sys), cfg.reconstructor.alpha,
                             reference_kernels<float>());
  for (int k : o.iterations) {
    for (int t : o.threads) {
      set_threads(t);
      opt.iterations = k;
      Reconstructor rec(sys, kernels, opt, jacobi);
      Run r{"FEWHA", t, k, {}, {}, {}, {}, 0};
      r.per_dm_difference.resize(sys.dms.size());
      for (const auto& [name, bytes] : rec.memory_report()) r.memory_bytes += bytes;
      for (int i = 0; i < total; ++i) {
        const double s =
            wall_seconds([&] { rec.reconstruct_frame(stream.open_loop_slopes(i), a.data()); });
        if (i >= o.warmup) r.frame_seconds.push_back(s);
        const float* a_mvm = mvm_commands.data() + static_cast<std::size_t>(i) * sys.n_actuators;
        r.relative_difference.push_back(relative_difference(a.data(), a_mvm, sys.n_actuators));
        for (std::size_t m = 0; m < sys.dms.size(); ++m)
          r.per_dm_difference[m].push_back(relative_difference(
              a.data() + sys.dms[m].offset, a_mvm + sys.dms[m].offset, sys.dms[m].size()));
        for (std::size_t q = 0; q < sys.n_actuators; ++q) diff[q] = a[q] - a_mvm[q];
        dm_model.dm_slopes(diff.data(), s_diff.data());
        dm_model.dm_slopes(a_mvm, s_mvm.data());
        r.dm_slope_difference.push_back(norm2(s_diff.data(), sys.n_slopes) /
                                        norm2(s_mvm.data(), sys.n_slopes));
      }
      std::fprintf(stderr, "[mvm] FEWHA %d iterations, %d thread(s): median %.3f ms\n", k, t,
                   1e3 * median(r.frame_seconds));
      runs.push_back(r);
    }
  }
  for (const Run& r : runs) {
    json rj = run_json(r, o.warmup);
    if (r.method == "MVM") rj["gemv_GBps"] = mvm.bytes() / median(r.frame_seconds) / 1e9;
    j["runs"].push_back(rj);
  }
  if (o.exact_check) {
    j["exact_check"] = exact_check(sys, mvm, stream.open_loop_slopes(0), jacobi,
                                   o.exact_max_iterations);
    std::fprintf(stderr, "[mvm] R s vs converged PCG (frame 0): %.3g\n",
                 j["exact_check"]["relative_difference_mvm_vs_pcg"].get<double>());
  }

  j["machine"] = machine_json();  // again, for the load average at the end
  j["machine_markdown"] = machine_markdown();
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  j["process_peak_rss_bytes"] = static_cast<double>(usage.ru_maxrss) * 1024.0;
  const std::string base = dir + "/mvm_" + cfg.name + o.suffix;
  const std::string md = markdown(j);
  OutputGroup outputs;  // .json and .md from this run or neither
  outputs.add(base + ".json", j.dump(1) + "\n");
  outputs.add(base + ".md", md);
  outputs.commit();
  std::cout << md;
  std::fprintf(stderr, "[mvm] wrote %s.json and %s.md\n", base.c_str(), base.c_str());
  return 0;
}

}  // namespace
}  // namespace fewha

int main(int argc, char** argv) {
  fewha::begin_run_record("fewha_mvm", argc, argv);
  fewha::Options o;
  CLI::App app{"The MVM reconstructor against FEWHA on one input stream (docs/mvm.md)"};
  app.add_option("--config", o.config, "shipped configuration or TOML file")->capture_default_str();
  app.add_option("--cache", o.cache, "R cache file (default mvm_<config>_<fingerprint>.bin here)");
  app.add_option("--out", o.out_dir,
                 "output directory (default fewha-results/<host> in the current directory)");
  app.add_option("--suffix", o.suffix, "appended to the output names (mvm_<config><suffix>.*)");
  app.add_option("--variant", o.variant, "FEWHA kernel variant")->capture_default_str();
  app.add_option("--threads", o.threads,
                 "thread counts, pinned to the cores this process may use")
      ->delimiter(',')
      ->capture_default_str();
  app.add_flag("--no-pin", o.no_pin, "do not pin the threads (left to the OpenMP runtime anyway when OMP_PLACES or "
               "OMP_PROC_BIND is set)");
  app.add_option("--iters", o.iterations, "FEWHA PCG iterations")->delimiter(',')->capture_default_str();
  app.add_option("--frames", o.frames, "timed frames")->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--warmup", o.warmup, "untimed first frames")->check(CLI::NonNegativeNumber)->capture_default_str();
  app.add_flag("--estimate", o.estimate_only, "estimate the build cost and exit");
  app.add_flag("!--no-estimate", o.estimate, "skip the up-front build estimate (~1 min on MAORY)");
  app.add_flag("!--no-augment", o.augment, "FEWHA without augmentation (warm start only)");
  app.add_flag("--build-only", o.build_only, "build (or load) the cache and exit");
  app.add_flag("!--no-exact-check", o.exact_check, "skip the converged-PCG check of R");
  app.add_option("--exact-max-iters", o.exact_max_iterations, "iteration cap of that check")
      ->capture_default_str();
  fewha::refuse_non_finite_options(app);
  CLI11_PARSE(app, argc, argv);
  fewha::install_interrupt_cleanup("fewha_mvm");
  try {
    fewha::set_pinning(!o.no_pin);
    return fewha::run(o);
  } catch (const fewha::ConfigError& e) {
    std::fprintf(stderr, "fewha_mvm: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fewha_mvm: %s\n", e.what());
    return 1;
  }
}
