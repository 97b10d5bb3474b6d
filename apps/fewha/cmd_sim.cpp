// `fewha sim` and `fewha sim sweep`: the closed-loop simulator (sim/closed_loop.hpp)
// from the command line, with its result files (sim/sim_report.hpp) and plots (sim/plot_sim.py).
// docs/simulation.md describes the options and the files.
//
//   fewha sim       one simulation per (r0, photons) pair; every chosen reconstructor runs in
//                   each of them in lockstep (same atmosphere, same noise);
//   fewha sim sweep one simulation of the Cartesian product of parameter lists (one controller
//                   per combination, again in lockstep), ranked by the field-mean LE Strehl.

#include <unistd.h>  // access

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/fewha/cli_common.hpp"
#include "apps/fewha/commands.hpp"
#include "core/config.hpp"
#include "core/external_program.hpp"
#include "core/threads.hpp"
#include "roofline/machine_info.hpp"
#include "sim/closed_loop.hpp"
#include "core/source_dir.hpp"
#include "sim/controllers.hpp"
#include "sim/seed_report.hpp"
#include "sim/sim_report.hpp"
#include "variants/registry.hpp"


namespace fewha::cli {

namespace {

namespace fs = std::filesystem;
using sim::ControllerSpec;

constexpr double kNotGiven = std::numeric_limits<double>::quiet_NaN();
constexpr std::size_t kMaxSweepControllers = 256;  // each FEWHA controller owns a System

// ---------------------------------------------------------------------------------------------
// Comma lists of the command line.

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t"), e = s.find_last_not_of(" \t");
  return b == std::string::npos ? "" : s.substr(b, e - b + 1);
}

std::vector<std::string> split_list(const std::string& option, const std::string& text) {
  std::vector<std::string> items;
  std::string item;
  std::istringstream in(text);
  while (std::getline(in, item, ',')) items.push_back(trim(item));
  if (!text.empty() && text.back() == ',') items.push_back("");
  if (items.empty()) throw std::invalid_argument(option + ": empty list");
  for (const std::string& s : items)
    if (s.empty())
      throw std::invalid_argument(option + " " + text +
                                  ": empty item in the list (give values separated by commas, "
                                  "e.g. 0.1,0.2)");
  return items;
}

std::vector<double> parse_numbers(const std::string& option, const std::string& text) {
  std::vector<double> values;
  for (const std::string& s : split_list(option, text)) {
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(s.c_str(), &end);
    if (end == s.c_str() || *end != '\0' || errno == ERANGE || !std::isfinite(v))
      throw std::invalid_argument(option + " " + text + ": '" + s + "' is not a finite number");
    for (double seen : values)
      if (seen == v)
        throw std::invalid_argument(option + " " + text + ": " + s + " is listed twice");
    values.push_back(v);
  }
  return values;
}

// Every value in [lo, hi] (either bound may be open: lo_open / hi_open).
void require_range(const std::string& option, const std::vector<double>& values, double lo,
                   bool lo_open, double hi, bool hi_open, const std::string& meaning) {
  auto g = [](double x) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%g", x);
    return std::string(buf);
  };
  for (double v : values) {
    if ((lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi)) continue;
    const std::string range = std::isfinite(hi) ? std::string("in ") + (lo_open ? "(" : "[") +
                                                      g(lo) + ", " + g(hi) + (hi_open ? ")" : "]")
                                                : std::string(lo_open ? "> " : ">= ") + g(lo);
    throw std::invalid_argument(option + " " + g(v) + ": " + meaning + " must be " + range);
  }
}

std::vector<int> parse_iterations(const std::string& text) {
  std::vector<int> values;
  for (const std::string& s : split_list("--iters", text)) {
    const bool digits = s.size() < 4 && s.find_first_not_of("0123456789") == std::string::npos;
    const int k = digits ? std::stoi(s) : 0;
    if (k < 1 || k > 50)
      throw std::invalid_argument("--iters " + text + ": '" + s +
                                  "' is not a PCG iteration count in [1, 50]");
    for (int seen : values)
      if (seen == k) throw std::invalid_argument("--iters " + text + ": " + s + " is listed twice");
    values.push_back(k);
  }
  return values;
}

// ---------------------------------------------------------------------------------------------
// The options.

struct SimArgs {
  ThreadOptions threads;
  std::string config, reconstructor, iters, r0, photons, out, cache, variant = "hybrid";
  std::string python = "/usr/bin/python3";
  std::string alpha, alpha_eta, tau, gain, ls_gain, ls_condition;
  int frames = 500;
  int seeds = 1;  // independent realisations per setting (sim/seed_report.hpp)
  bool no_progress = false, no_plots = false;
  // Which options were given (CLI11 counts).
  CLI::Option *o_reconstructor = nullptr, *o_iters = nullptr, *o_r0 = nullptr, *o_photons = nullptr,
              *o_out = nullptr, *o_alpha = nullptr, *o_alpha_eta = nullptr, *o_tau = nullptr,
              *o_gain = nullptr, *o_ls_gain = nullptr, *o_ls_condition = nullptr;
};

bool given(const CLI::Option* o) { return o && o->count() > 0; }

// A parameter list: the option's values (checked against its range), or {NaN} when not given
// (NaN = the configuration's value, ControllerSpec's convention).
struct ParameterList {
  std::string name;    // sweep.json key
  std::string option;  // command-line option
  std::vector<double> values = {kNotGiven};
  bool given = false;
};

ParameterList parameter(const char* name, const char* option, const CLI::Option* o,
                        const std::string& text, double lo, bool lo_open, double hi,
                        const std::string& meaning) {
  ParameterList p{name, option};
  if (!given(o)) return p;
  p.values = parse_numbers(option, text);
  require_range(option, p.values, lo, lo_open, hi, false, meaning);
  p.given = true;
  return p;
}

struct Parameters {
  ParameterList alpha, alpha_eta, tau, gain, ls_gain, ls_condition;
};

Parameters parse_parameters(const SimArgs& a) {
  const double inf = std::numeric_limits<double>::infinity();
  return {
      parameter("alpha", "--alpha", a.o_alpha, a.alpha, 0, true, inf,
                "the regularisation weight alpha"),
      parameter("alpha_eta", "--alpha-eta", a.o_alpha_eta, a.alpha_eta, 0, false, 1,
                "the LGS noise weight alpha_eta"),
      parameter("tau", "--tau", a.o_tau, a.tau, 0, false, inf, "the preconditioner threshold tau"),
      parameter("gain", "--gain", a.o_gain, a.gain, 0, false, 1, "the FEWHA / MAP loop gain"),
      parameter("ls_gain", "--ls-gain", a.o_ls_gain, a.ls_gain, 0, false, 1,
                "the LS integrator gain"),
      parameter("ls_condition", "--ls-condition", a.o_ls_condition, a.ls_condition, 1, false, 1e12,
                "the LS condition number")};
}

// The configuration with the checks that need it: frames against the warm-up.
Config load_checked_config(const SimArgs& a) {
  Config cfg = load_config(a.config);
  if (a.frames <= cfg.sim.warmup_frames)
    throw std::invalid_argument(
        "--frames " + std::to_string(a.frames) + ": must exceed sim.warmup_frames = " +
        std::to_string(cfg.sim.warmup_frames) + " of config " + cfg.name +
        " (the long exposure leaves the warm-up frames out); give at least " +
        std::to_string(cfg.sim.warmup_frames + 1) + " frames or a TOML file with base = \"" +
        cfg.name + "\" and a lower [sim] warmup_frames");
  return cfg;
}

// r0 and photon lists (one simulation per pair in run mode).
std::vector<double> r0_values(const SimArgs& a) {
  if (!given(a.o_r0)) return {kNotGiven};
  std::vector<double> v = parse_numbers("--r0", a.r0);
  require_range("--r0", v, 0, true, std::numeric_limits<double>::infinity(), false,
                "the Fried parameter r0 (m at 500 nm)");
  return v;
}

std::vector<double> photon_values(const SimArgs& a) {
  if (!given(a.o_photons)) return {kNotGiven};
  std::vector<double> v = parse_numbers("--photons", a.photons);
  require_range("--photons", v, 0, true, std::numeric_limits<double>::infinity(), false,
                "the photon flux (per subaperture and frame)");
  return v;
}

// --out: created if missing; must be a writable directory.
std::string prepare_out_dir(const SimArgs& a) {
  const std::string dir = given(a.o_out) ? a.out : default_results_dir() + "/sim";
  if (dir.empty()) throw std::invalid_argument("--out: empty directory name");
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    throw std::invalid_argument("--out " + dir + ": exists and is not a directory");
  fs::create_directories(dir, ec);
  if (ec) throw std::invalid_argument("--out " + dir + ": cannot create it: " + ec.message());
  if (access(dir.c_str(), W_OK) != 0)
    throw std::invalid_argument("--out " + dir + ": directory is not writable");
  return dir;
}

// ---------------------------------------------------------------------------------------------
// The controllers.

void refuse_unused(const ParameterList& p, const std::string& why) {
  if (p.given) throw std::invalid_argument(p.option + ": " + why);
}

void refuse_list(const ParameterList& p) {
  if (p.values.size() > 1)
    throw std::invalid_argument(p.option +
                                ": takes one value in `fewha sim`; sweep a list of "
                                "values with `fewha sim sweep`");
}

// Run mode: --reconstructor (fewha, map, ls, all) and --iters -> one spec per controller.
std::vector<ControllerSpec> run_specs(const SimArgs& a, const Config& cfg, const Parameters& p) {
  if (!given(a.o_reconstructor))
    throw std::invalid_argument(
        "--reconstructor is required: a comma list of fewha, map, ls, or all");
  bool fewha = false, map = false, ls = false, all = false;
  for (const std::string& name : split_list("--reconstructor", a.reconstructor)) {
    std::string lower = name;
    for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (lower == "all") {
      all = fewha = map = ls = true;
      continue;
    }
    try {
      switch (sim::parse_controller_kind(name)) {
        case ControllerSpec::Kind::fewha:
          fewha = true;
          break;
        case ControllerSpec::Kind::map:
          map = true;
          break;
        case ControllerSpec::Kind::ls:
          ls = true;
          break;
      }
    } catch (const std::invalid_argument&) {
      throw std::invalid_argument("--reconstructor " + a.reconstructor +
                                  ": unknown reconstructor '" + name +
                                  "' (known: fewha, map, ls, all)");
    }
  }
  if (given(a.o_iters) && !fewha)
    throw std::invalid_argument("--iters sets FEWHA's PCG iterations, but --reconstructor " +
                                a.reconstructor + " runs no FEWHA");
  const std::vector<int> iterations =
      given(a.o_iters) ? parse_iterations(a.iters)
                       : (all ? std::vector<int>{2, 4} : std::vector<int>{cfg.loop.iterations});
  for (const ParameterList* q :
       {&p.alpha, &p.alpha_eta, &p.tau, &p.gain, &p.ls_gain, &p.ls_condition})
    refuse_list(*q);
  if (!fewha && !map)
    for (const ParameterList* q : {&p.alpha, &p.alpha_eta, &p.tau, &p.gain})
      refuse_unused(*q, "applies to FEWHA and MAP, but --reconstructor " + a.reconstructor +
                            " runs neither (the LS gain is --ls-gain)");
  if (!ls)
    for (const ParameterList* q : {&p.ls_gain, &p.ls_condition})
      refuse_unused(*q, "applies to LS, but --reconstructor " + a.reconstructor + " runs no LS");

  auto iterative = [&](ControllerSpec::Kind kind, int k) {
    ControllerSpec s;
    s.kind = kind;
    s.iterations = k;
    s.alpha = p.alpha.values[0];
    s.alpha_eta = p.alpha_eta.values[0];
    s.tau = p.tau.values[0];
    s.gain = p.gain.values[0];
    return s;
  };
  std::vector<ControllerSpec> specs;
  if (fewha)
    for (int k : iterations) specs.push_back(iterative(ControllerSpec::Kind::fewha, k));
  if (map) specs.push_back(iterative(ControllerSpec::Kind::map, cfg.loop.iterations));
  if (ls) {
    ControllerSpec s;
    s.kind = ControllerSpec::Kind::ls;
    s.gain = p.ls_gain.values[0];
    s.ls_condition = p.ls_condition.values[0];
    specs.push_back(s);
  }
  return specs;
}

// Sweep mode: the Cartesian product of the parameter lists (iterations outermost).
std::vector<ControllerSpec> sweep_specs(const SimArgs& a, const Config& cfg, const Parameters& p,
                                        sim::SweptParameters& swept) {
  const std::string kind = given(a.o_reconstructor) ? trim(a.reconstructor) : "fewha";
  std::string lower = kind;
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (lower != "fewha" && lower != "ls")
    throw std::invalid_argument("--reconstructor " + a.reconstructor +
                                ": fewha sim sweep tunes one reconstructor, fewha or ls");
  std::vector<ControllerSpec> specs;
  auto record = [&](const ParameterList& q) {
    if (q.given) swept.push_back({q.name, q.values});
  };
  if (lower == "fewha") {
    for (const ParameterList* q : {&p.ls_gain, &p.ls_condition})
      refuse_unused(*q, "applies to LS; this sweep is of FEWHA (--reconstructor ls sweeps LS)");
    const std::vector<int> iterations =
        given(a.o_iters) ? parse_iterations(a.iters) : std::vector<int>{cfg.loop.iterations};
    if (given(a.o_iters))
      swept.push_back({"iterations", std::vector<double>(iterations.begin(), iterations.end())});
    for (const ParameterList* q : {&p.alpha, &p.alpha_eta, &p.tau, &p.gain}) record(*q);
    for (int k : iterations)
      for (double alpha : p.alpha.values)
        for (double alpha_eta : p.alpha_eta.values)
          for (double tau : p.tau.values)
            for (double gain : p.gain.values) {
              ControllerSpec s;
              s.kind = ControllerSpec::Kind::fewha;
              s.iterations = k;
              s.alpha = alpha;
              s.alpha_eta = alpha_eta;
              s.tau = tau;
              s.gain = gain;
              specs.push_back(s);
            }
  } else {
    refuse_unused(p.gain, "is FEWHA's loop gain; the LS integrator gain is --ls-gain");
    for (const ParameterList* q : {&p.alpha, &p.alpha_eta, &p.tau})
      refuse_unused(*q, "applies to FEWHA; this sweep is of LS");
    if (given(a.o_iters)) throw std::invalid_argument("--iters: LS has no iterations");
    record(p.ls_gain);
    record(p.ls_condition);
    for (double gain : p.ls_gain.values)
      for (double condition : p.ls_condition.values) {
        ControllerSpec s;
        s.kind = ControllerSpec::Kind::ls;
        s.gain = gain;
        s.ls_condition = condition;
        specs.push_back(s);
      }
  }
  if (specs.size() > kMaxSweepControllers)
    throw std::invalid_argument("the sweep has " + std::to_string(specs.size()) +
                                " combinations; at most " + std::to_string(kMaxSweepControllers) +
                                " run in one simulation (each controller keeps its own system)");
  return specs;
}

// ---------------------------------------------------------------------------------------------
// Plots: sim/plot_sim.py with the given Python. Never fails the command.

std::string plot_script() { return std::string(source_dir()) + "/sim/plot_sim.py"; }

// `mode` is run, summary or sweep (plot_sim.py --only).
void draw_plots(const SimArgs& a, const std::string& mode, const std::string& dir) {
  const std::vector<std::string> argv = {a.python, plot_script(), "--only", mode, dir};
  const std::string command = printable_command(argv);
  if (a.no_plots) {
    std::printf("  plots skipped (--no-plots); draw them with: %s\n", command.c_str());
    return;
  }
  std::string why = plotting_unavailable(a.python, plot_script());
  if (why.empty()) {
    const int status = run_program(argv, false);
    if (status == 0) return;
    why = "sim/plot_sim.py failed (exit status " + std::to_string(status) + ")";
  }
  std::fprintf(stderr, "fewha sim: warning: plots not drawn (%s); draw them later with:\n  %s\n",
               why.c_str(), command.c_str());
}

// ---------------------------------------------------------------------------------------------
// Running and writing.

// The command line as typed (for the result files), from /proc/self/cmdline.
std::string command_line() {
  std::ifstream in("/proc/self/cmdline", std::ios::binary);
  std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::string out, arg;
  for (char c : all) {
    if (c != '\0') {
      arg += c;
      continue;
    }
    out += (out.empty() ? "" : " ") + shell_quote(arg);
    arg.clear();
  }
  return out;
}

sim::ReportContext report_context(const SimArgs& a, const Config& cfg) {
  sim::ReportContext ctx;
  ctx.config = &cfg;
  ctx.variant = a.variant;
  ctx.threads = thread_count();
  ctx.command_line = command_line();
  return ctx;
}

// A run's directory with result.json, strehl.csv and field.csv, all or none of them.
std::string write_run(const std::string& dir, const sim::SimResult& r,
                      const sim::ReportContext& ctx) {
  std::error_code ec;
  const bool existed = fs::is_directory(dir, ec);
  fs::create_directories(dir, ec);
  if (ec) throw std::runtime_error("cannot create " + dir + ": " + ec.message());
  try {
    StagedOutputs out;
    out.add_text(dir + "/result.json", sim::to_json(r, ctx).dump(2) + "\n");
    out.add_text(dir + "/strehl.csv", sim::strehl_csv(r));
    out.add_text(dir + "/field.csv", sim::field_csv(r));
    out.commit();
  } catch (...) {
    if (!existed) fs::remove(dir, ec);  // only if still empty
    throw;
  }
  return dir;
}

sim::SimOptions sim_options(const SimArgs& a, double r0, double photons, int seed) {
  sim::SimOptions o;
  o.seed = seed;
  o.frames = a.frames;
  o.variant = a.variant;
  o.ls_cache_dir = a.cache;
  o.progress = !a.no_progress;
  o.r0 = r0;
  o.photons = photons;
  return o;
}

// A seed's sub-directory of a setting (only with --seeds > 1).
std::string seed_directory(int seed) { return "seed_" + std::to_string(seed); }

// seeds.json with the header every result file carries (machine, how it was made).
nlohmann::json seeds_file_json(const sim::SeedSummary& s, const sim::ReportContext& ctx,
                               const char* what) {
  nlohmann::json j = {{"tool", "fewha sim"}, {"file", what}};
  j["machine"] = machine_json();
  j["run"] = {{"variant", ctx.variant}, {"command_line", ctx.command_line}};
  if (ctx.threads > 0) j["run"]["threads"] = ctx.threads;
  j["statistics"] = sim::seeds_json(s);
  return j;
}

// The N seeds of one setting: each seed's files in DIR/<setting>/seed_<k>/, the statistics in
// DIR/<setting>/seeds.{json,csv,md}. Returns the summary.
sim::SeedSummary write_seed_statistics(const SimArgs& a, const std::string& setting_dir,
                                       const std::vector<sim::SimResult>& runs,
                                       const sim::ReportContext& ctx) {
  const sim::SeedSummary s = sim::summarise_seeds(runs);
  StagedOutputs out;
  out.add_text(setting_dir + "/seeds.json", seeds_file_json(s, ctx, "seeds").dump(2) + "\n");
  out.add_text(setting_dir + "/seeds.csv", sim::seeds_csv({s}));
  const std::string md = sim::seeds_markdown(s);
  out.add_text(setting_dir + "/seeds.md", md + "\nMachine: " + machine_markdown() + ".\n");
  out.commit();
  std::printf("\n%s\nwrote %s/{seeds.json,seeds.csv,seeds.md}\n", md.c_str(), setting_dir.c_str());
  std::fflush(stdout);
  draw_plots(a, "seeds", setting_dir);
  return s;
}

std::string number_text(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

bool has_summary(const std::string& dir) {
  std::error_code ec;
  for (const char* name : {"summary.json", "summary.csv", "summary.md"})
    if (fs::exists(dir + "/" + name, ec)) return true;
  return false;
}

int run_simulations(const SimArgs& a) {
  const Parameters p = parse_parameters(a);
  const Config cfg = load_checked_config(a);
  const std::vector<ControllerSpec> specs = run_specs(a, cfg, p);
  for (const ControllerSpec& s : specs) (void)sim::controller_config(cfg, s);  // fail early
  const std::vector<double> r0s = r0_values(a), fluxes = photon_values(a);
  (void)select_variant(a.variant);
  const std::string out = prepare_out_dir(a);
  a.threads.apply();
  const sim::ReportContext ctx = report_context(a, cfg);

  std::vector<sim::SimResult> results;
  std::vector<std::string> dirs;
  std::vector<sim::SeedSummary> seed_summaries;
  const std::size_t total = r0s.size() * fluxes.size();
  for (double r0 : r0s)
    for (double photons : fluxes) {
      if (total > 1 && !a.no_progress)
        std::fprintf(stderr, "sim: run %zu of %zu (r0 %s, photons %s)\n", results.size() + 1, total,
                     std::isnan(r0) ? "of the config" : number_text(r0).c_str(),
                     std::isnan(photons) ? "of the config" : number_text(photons).c_str());
      std::vector<sim::SimResult> per_seed;
      std::string setting;
      for (int seed = 0; seed < a.seeds; ++seed) {
        if (a.seeds > 1 && !a.no_progress)
          std::fprintf(stderr, "sim: seed %d of %d\n", seed + 1, a.seeds);
        sim::SimResult r = sim::run_simulation(cfg, specs, sim_options(a, r0, photons, seed));
        setting = sim::run_directory_name(r);
        const std::string run_dir =
            out + "/" + setting + (a.seeds > 1 ? "/" + seed_directory(seed) : std::string());
        const std::string dir = write_run(run_dir, r, ctx);
        std::printf("%s%s\n  wrote %s/{result.json,strehl.csv,field.csv}\n",
                    a.seeds > 1 ? ("seed " + std::to_string(seed) + ": ").c_str() : "",
                    sim::run_summary_line(r).c_str(), dir.c_str());
        std::fflush(stdout);
        draw_plots(a, "run", dir);
        per_seed.push_back(std::move(r));
      }
      if (a.seeds > 1)
        seed_summaries.push_back(write_seed_statistics(a, out + "/" + setting, per_seed, ctx));
      dirs.push_back(setting);
      results.push_back(std::move(per_seed.front()));
    }
  if (a.seeds > 1) {
    // Over several seeds the summary carries the intervals: seeds-summary.*, all settings.
    StagedOutputs outputs;
    nlohmann::json j = {{"tool", "fewha sim"}, {"file", "seeds-summary"}};
    j["machine"] = machine_json();
    j["run"] = {{"variant", ctx.variant}, {"command_line", ctx.command_line}};
    j["settings"] = nlohmann::json::array();
    std::string md;
    for (std::size_t i = 0; i < seed_summaries.size(); ++i) {
      nlohmann::json e = sim::seeds_json(seed_summaries[i]);
      e["directory"] = dirs[i];
      j["settings"].push_back(e);
      md += (md.empty() ? "" : "\n") + sim::seeds_markdown(seed_summaries[i]);
    }
    outputs.add_text(out + "/seeds-summary.json", j.dump(2) + "\n");
    outputs.add_text(out + "/seeds-summary.csv", sim::seeds_csv(seed_summaries));
    outputs.add_text(out + "/seeds-summary.md", md + "\nMachine: " + machine_markdown() + ".\n");
    outputs.commit();
    std::printf("wrote %s/{seeds-summary.json,seeds-summary.csv,seeds-summary.md}\n", out.c_str());
    return 0;
  }
  // One run needs no summary, but a summary left in `out` by an earlier invocation is rewritten
  // for this one: the summary files never describe runs other than those just made.
  if (results.size() > 1 || has_summary(out)) {
    StagedOutputs outputs;
    outputs.add_text(out + "/summary.json", sim::summary_json(results, dirs, ctx).dump(2) + "\n");
    outputs.add_text(out + "/summary.csv", sim::summary_csv(results));
    const std::string md = sim::summary_markdown(results);
    outputs.add_text(out + "/summary.md", md + "\nMachine: " + machine_markdown() + ".\n");
    outputs.commit();
    std::printf("\n%s\nwrote %s/{summary.json,summary.csv,summary.md}\n", md.c_str(), out.c_str());
    std::fflush(stdout);
    draw_plots(a, "summary", out);
  }
  return 0;
}

// The sweep's one-line summary: the best combination (the table above has the rest).
std::string sweep_summary_line(const sim::SimResult& r, const Config& cfg) {
  const std::vector<sim::SweepRow> rows = sim::sweep_rows(r, cfg);
  char buf[512];
  std::string best = "no stable combination";
  for (const sim::SweepRow& row : rows)
    if (row.best) {
      std::snprintf(buf, sizeof buf, "best: %s, LE Strehl centre %.3f, field mean %.3f",
                    row.label.c_str(), row.le_strehl_centre, row.le_strehl_field_mean);
      best = buf;
    }
  std::snprintf(buf, sizeof buf,
                "; %zu combinations, %d frames (%d warm-up) in %.1f s (set-up %.1f s)", rows.size(),
                r.frames, r.warmup_frames, r.wall_seconds, r.setup_seconds);
  return "sweep " + r.config_name + ", r0 " + number_text(r.r0) + " m: " + best + buf;
}

int run_sweep(const SimArgs& a) {
  const Parameters p = parse_parameters(a);
  const Config cfg = load_checked_config(a);
  sim::SweptParameters swept;
  const std::vector<ControllerSpec> specs = sweep_specs(a, cfg, p, swept);
  for (const ControllerSpec& s : specs) (void)sim::controller_config(cfg, s);
  const std::vector<double> r0s = r0_values(a), fluxes = photon_values(a);
  if (r0s.size() > 1 || fluxes.size() > 1)
    throw std::invalid_argument(std::string(r0s.size() > 1 ? "--r0" : "--photons") +
                                ": a sweep is one simulation and takes one value (run one sweep "
                                "per r0 and flux)");
  if (!given(a.o_out)) throw std::invalid_argument("--out is required for fewha sim sweep");
  (void)select_variant(a.variant);
  const std::string out = prepare_out_dir(a);
  a.threads.apply();
  const sim::ReportContext ctx = report_context(a, cfg);
  if (!a.no_progress)
    std::fprintf(stderr, "sim sweep: %zu controllers in one simulation\n", specs.size());

  std::vector<sim::SimResult> per_seed;
  for (int seed = 0; seed < a.seeds; ++seed) {
    if (a.seeds > 1 && !a.no_progress) std::fprintf(stderr, "sim sweep: seed %d of %d\n", seed + 1, a.seeds);
    const sim::SimResult r = sim::run_simulation(cfg, specs, sim_options(a, r0s[0], fluxes[0], seed));
    // One seed: the sweep's files in DIR; several: each seed's in DIR/seed_<k>/.
    const std::string dir = a.seeds > 1 ? out + "/" + seed_directory(seed) : out;
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) throw std::runtime_error("cannot create " + dir + ": " + ec.message());
    StagedOutputs outputs;
    const std::string md = sim::sweep_markdown(r, cfg);
    outputs.add_text(dir + "/sweep.json", sim::sweep_json(r, cfg, swept, ctx).dump(2) + "\n");
    outputs.add_text(dir + "/sweep.csv", sim::sweep_csv(r, cfg));
    outputs.add_text(dir + "/sweep.md", md + "\nMachine: " + machine_markdown() + ".\n");
    outputs.add_text(dir + "/result.json", sim::to_json(r, ctx).dump(2) + "\n");
    outputs.add_text(dir + "/strehl.csv", sim::strehl_csv(r));
    outputs.add_text(dir + "/field.csv", sim::field_csv(r));
    outputs.commit();
    std::printf("%s\n%s\nwrote %s/{sweep.json,sweep.csv,sweep.md,result.json,strehl.csv,field.csv}\n",
                md.c_str(), sweep_summary_line(r, cfg).c_str(), dir.c_str());
    std::fflush(stdout);
    draw_plots(a, "sweep", dir);
    per_seed.push_back(r);
  }
  if (a.seeds > 1) {
    // The ranking over the seeds, with each combination's interval and its paired difference
    // to the best.
    const sim::SeedSummary s = write_seed_statistics(a, out, per_seed, ctx);
    const std::string ranking = sim::seed_ranking_markdown(s);
    StagedOutputs outputs;
    outputs.add_text(out + "/sweep-seeds.md", ranking + "\nMachine: " + machine_markdown() + ".\n");
    outputs.commit();
    std::printf("\n%s\nwrote %s/sweep-seeds.md\n", ranking.c_str(), out.c_str());
  }
  return 0;
}

}  // namespace

Runner register_sim_command(CLI::App& app) {
  auto a = std::make_shared<SimArgs>();
  std::string shipped;
  for (const std::string& n : shipped_config_names()) shipped += (shipped.empty() ? "" : ", ") + n;
  app.add_option("--config", a->config,
                 "Shipped configuration name (" + shipped + ") or TOML file; maory-high-flux and "
                 "maory-low-flux carry the parameters tuned in this simulator")
      ->required();
  a->o_reconstructor = app.add_option(
      "--reconstructor", a->reconstructor,
      "Reconstructors to compare, comma list of fewha, map, ls, or all (= FEWHA with each --iters "
      "value, MAP, LS). All run in the same simulation: same atmosphere, same noise. Required "
      "(sweep: fewha or ls, default fewha)");
  a->o_iters = app.add_option("--iters", a->iters,
                              "FEWHA PCG iterations per frame, comma list of values in [1, 50] "
                              "(default: 2,4 with all, else loop.iterations of the config)");
  app.add_option("--frames", a->frames,
                 "Loop frames to simulate, at loop.rate_hz; must exceed sim.warmup_frames, the "
                 "frames the long exposure leaves out")
      ->check(CLI::Range(1, 100000000))
      ->capture_default_str();
  app.add_option("--seeds", a->seeds,
                 "Independent atmosphere and noise realisations per setting, every controller in "
                 "lockstep on each (seed k offsets atmosphere.seed and sim.noise_seed by k x "
                 "1000003; seed 0 is the configuration's). With N > 1: each seed's files in "
                 "<run>/seed_<k>/, the mean LE Strehl with 95 % Student t intervals and the paired "
                 "differences FEWHA - LS, FEWHA - MAP in <run>/seeds.{json,csv,md}, all settings "
                 "in DIR/seeds-summary.*; sweeps rank by the mean over the seeds (sweep-seeds.md)")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  a->o_r0 = app.add_option("--r0", a->r0,
                           "Fried parameter in m at 500 nm, comma list (> 0): one simulation per "
                           "value and photon flux (default: atmosphere.r0 of the config)");
  a->o_photons = app.add_option(
      "--photons", a->photons,
      "Photons per subaperture per frame, the same for LGS and NGS, comma list (> 0): one "
      "simulation per value and r0 (default: lgs.photons and ngs.photons of the config)");
  a->o_out = app.add_option("--out", a->out,
                            "Output directory, created if missing (default: "
                            "fewha-results/<host>/sim in the current directory; required for "
                            "sweep)");
  a->o_alpha = app.add_option("--alpha", a->alpha,
                              "FEWHA/MAP regularisation weight alpha > 0 (default: "
                              "reconstructor.alpha; sweep: comma list)");
  a->o_alpha_eta = app.add_option("--alpha-eta", a->alpha_eta,
                                  "FEWHA/MAP LGS spot-elongation weight alpha_eta in [0, 1] "
                                  "(default: reconstructor.alpha_eta; sweep: comma list)");
  a->o_tau = app.add_option("--tau", a->tau,
                            "FEWHA/MAP preconditioner threshold tau >= 0, eq. (12) (default: "
                            "reconstructor.tau; sweep: comma list)");
  a->o_gain = app.add_option("--gain", a->gain,
                             "FEWHA/MAP loop gain in [0, 1] (default: loop.gain; sweep: comma "
                             "list)");
  a->o_ls_gain = app.add_option("--ls-gain", a->ls_gain,
                                "LS integrator gain in [0, 1] (default: sim.ls_gain; sweep: "
                                "comma list)");
  a->o_ls_condition = app.add_option(
      "--ls-condition", a->ls_condition,
      "LS conditioning: eigenvalues of D^T D below max / C are cut, C in [1, 1e12] (default: "
      "sim.ls_condition; sweep: comma list)");
  app.add_option("--variant", a->variant,
                 "Kernel variant of FEWHA and MAP (" + variant_names() + ")")
      ->capture_default_str();
  a->threads.add_to(app);
  app.add_option("--cache", a->cache,
                 "Directory of the cached LS interaction model (default: $XDG_CACHE_HOME/"
                 "fewha-bench, else ~/.cache/fewha-bench)");
  app.add_flag("--no-progress", a->no_progress, "No progress lines on stderr");
  app.add_flag("--no-plots", a->no_plots, "Do not run sim/plot_sim.py (the command is printed)");
  app.add_option("--python", a->python, "Python with matplotlib for the plots")
      ->capture_default_str();
  app.footer(
      "Each (r0, photons) pair is one simulation, written to DIR/<config>-r0_<r0>-ph_<photons>/: "
      "result.json (settings, every controller's field and per-frame figures, machine), "
      "strehl.csv (per frame: centre SE and LE Strehl, Marechal, rms), field.csv (LE Strehl per "
      "off-axis position) and the plots strehl_time.png, strehl_field.png. With more than one "
      "run also DIR/summary.{json,csv,md} and strehl_field_r0.png / strehl_flux.png. Strehl "
      "ratios are at science.wavelength (2.2 um for the shipped configs). Each run's files are "
      "written when it ends, all or none; everything that can be checked is checked before the "
      "first simulation. `fewha sim sweep --help` describes the sweep. docs/simulation.md has "
      "the details.");

  CLI::App* sweep = app.add_subcommand(
      "sweep",
      "Tune FEWHA or LS parameters: the Cartesian product of comma lists in one simulation, "
      "ranked by the field-mean LE Strehl (fewha sim sweep --help)");
  sweep->footer(
      "Takes the options of `fewha sim` (listed by `fewha sim --help`), with comma lists for "
      "--iters, --alpha, --alpha-eta, --tau, --gain (FEWHA, the default --reconstructor) or "
      "--ls-gain, --ls-condition (--reconstructor ls). Every combination of the lists is one "
      "controller; all run in ONE simulation in lockstep (same atmosphere, same noise), so the "
      "ranking is not decided by noise between runs. Parameters not given keep the "
      "configuration's value. Needs --config and --out; one --r0 and one --photons value; at "
      "most " +
      std::to_string(kMaxSweepControllers) +
      " combinations. Writes DIR/sweep.{csv,json,md} sorted by the field-mean LE Strehl "
      "(the mean over the off-axis positions) with the best stable combination marked, "
      "result.json, strehl.csv and field.csv of the simulation, and sweep.png (LE Strehl at the "
      "centre and the field mean against each swept parameter). Example:\n"
      "  fewha sim sweep --config elt-half --alpha 0.5,1,2 --gain 0.4,0.6,0.8 --photons 500 "
      "--frames 300 --out fewha-results/sweep-low");
  sweep->fallthrough();  // the options belong to `sim`: `fewha sim sweep --config C ...` works
  app.require_subcommand(0, 1);

  return [a, sweep]() -> int { return sweep->parsed() ? run_sweep(*a) : run_simulations(*a); };
}

}  // namespace fewha::cli
