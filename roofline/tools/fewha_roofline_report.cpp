// fewha_roofline_report: every kernel x variant at MAORY size against this machine's roofline
// (<--out>/roofline.json from fewha_roofline). For each kernel: arithmetic intensity
// from roofline/kernel_costs.hpp, achieved GFLOP/s (timed here: median of 31 samples of >= 1 ms),
// the roof of the memory level that holds its compulsory working set, and the percentage of
// the attainable performance min(peak, AI x bandwidth) reached. For apply_M, the right-hand side
// and a whole frame: time against the sum of the floors of the kernel calls they make (recorded
// through roofline/call_recorder.hpp). Writes roofline_report_<config>.{md,json} and the plot
// roofline_<config>.png (roofline/plot_roofline.py). docs/roofline.md explains how to read it.
#include <CLI/CLI.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <tuple>

#include "core/atomic_file.hpp"
#include "core/config.hpp"
#include "core/source_dir.hpp"
#include "core/finite_options.hpp"
#include "core/prior.hpp"
#include "core/reconstructor.hpp"
#include "core/threads.hpp"
#include "core/tomography.hpp"
#include "kernels/dwt.hpp"
#include "roofline/call_recorder.hpp"
#include "roofline/ceilings.hpp"
#include "roofline/kernel_costs.hpp"
#include "roofline/machine_info.hpp"
#include "roofline/roof_selection.hpp"
#include "roofline/timing.hpp"
#include "sim/model_stream.hpp"
#include "variants/registry.hpp"

using nlohmann::json;

namespace fewha {
namespace {

struct Options {
  std::string config = "maory";
  std::string ceilings;  // default <out_dir>/roofline.json
  std::string host;      // entry of the ceilings file (default: this host)
  std::string out_dir;
  int threads = 0;       // for openmp and hybrid (default: the cores this process may use)
  bool no_pin = false;
  int iterations = 2;    // PCG iterations of the frame
  int frames = 30, warmup = 10;
  std::string python = "/usr/bin/python3";
  // Roofs from the best repetitions by default: ceilings are upper bounds, and on a shared
  // machine the medians of multi-thread ceilings are lowered by other processes.
  std::string roofs = "roofs_best";
};

// Median seconds of one call of f over 31 samples of at least 1 ms each: short samples, so that
// on a shared machine most of them run without being preempted.
double time_call(const std::function<void()>& f) {
  f();  // warm caches and pages
  const double once = std::max(wall_seconds(f), 1e-7);
  const long repeats = std::max(1L, static_cast<long>(1e-3 / once));
  return median_seconds(31, [&] {
           for (long r = 0; r < repeats; ++r) f();
         }) /
         repeats;
}

// The machine model of one variant at one thread count. The bandwidth roof of a kernel comes
// from its per-thread working set (roofline/roof_selection.hpp).
struct Roofline {
  const json* host = nullptr;
  std::string isa;
  int threads = 1;
  std::string set = "roofs";

  double peak() const { return roofline::roof_peak_GFLOPs(*host, isa, threads, set) * 1e9; }
  std::vector<roofline::LevelRoof> levels() const {
    return roofline::level_roofs(*host, threads, set, roofline::bandwidth_isa_for_peak(isa));
  }
  // The roof of a working set (bytes of the whole call, split over the threads); with the
  // achieved bandwidth (B/s), raised when the kernel beats it.
  roofline::RoofChoice choice(double working_set, double achieved = 0) const {
    return roofline::choose_roof(levels(), working_set / threads, achieved / 1e9);
  }
  double floor_seconds(const KernelCost& c, const roofline::RoofChoice& r) const {
    return std::max(c.flops / peak(), c.bytes / (r.GBps * 1e9));
  }
  double floor_seconds(const std::string& kernel, const KernelCost& c) const {
    return floor_seconds(c, choice(roofline::working_set_bytes(kernel, c)));
  }
};

// The variants' ISA as compiled: the default build auto-vectorises plain C++ to SSE2; the
// Highway variants run their AVX2 or AVX-512 target.
std::string variant_isa(const std::string& name) {
  if (name == "avx512" || name == "hybrid-avx512") return "avx512-fma";
  return name == "avx2" || name == "hybrid" || name == "highway-avx2" ? "avx2-fma" : "sse2";
}

struct KernelCase {
  std::string kernel, size;
  KernelCost cost;
  std::function<void(const KernelTable<float>&)> run;
  double working_set = 0;  // distinct bytes per call (0: working_set_bytes of the cost)
};

std::vector<float> random_vector(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::vector<float> v(n);
  for (float& x : v) x = u(rng);
  return v;
}

std::vector<KernelCase> kernel_cases(const System& sys) {
  std::vector<KernelCase> cases;
  auto shared = [](std::vector<float> v) { return std::make_shared<std::vector<float>>(std::move(v)); };
  for (std::size_t l : {std::size_t(0), sys.layers.size() - 1}) {
    const LayerGrid& g = sys.layers[l];
    auto in = shared(random_vector(g.size(), 1)), out = shared(random_vector(g.size(), 2)),
         work = shared(std::vector<float>(kernels::dwt2_work_size(g.n)));
    const std::string size = std::to_string(g.n) + "^2, J=" + std::to_string(g.levels);
    cases.push_back({"dwt2_forward", size, dwt2_cost(g.n, g.levels),
                     [=, &g](const KernelTable<float>& k) {
                       k.dwt2_forward(g.n, g.levels, in->data(), out->data(), work->data());
                     }});
    cases.push_back({"dwt2_inverse", size, dwt2_cost(g.n, g.levels),
                     [=, &g](const KernelTable<float>& k) {
                       k.dwt2_inverse(g.n, g.levels, in->data(), out->data(), work->data());
                     }});
  }
  for (std::size_t l : {std::size_t(0), sys.layers.size() - 1}) {
    const kernels::BilinearPlan& p = sys.layer_to_pupil[0][l];
    auto layer = shared(random_vector(std::size_t(p.in_n) * p.in_n, 3)),
         pupil = shared(random_vector(std::size_t(p.out_n) * p.out_n, 4));
    const std::string size = sys.wfs[0].label + " x layer " + std::to_string(l) + " (" +
                             std::to_string(p.in_n) + "^2 -> " + std::to_string(p.out_n) + "^2)";
    // The accumulated output is read and written, counted once in the working set: P reads a
    // footprint F of the layer into the pupil (bytes = F + 2 pupil), P^T the reverse
    // (bytes = pupil + 2 F, so F = (bytes - pupil) / 2).
    const double pupil_bytes = 4.0 * p.out_n * p.out_n;
    const double adjoint_bytes = bilinear_adjoint_cost(p).bytes;
    cases.push_back({"bilinear_apply_add", size, bilinear_cost(p),
                     [=, &p](const KernelTable<float>& k) {
                       k.bilinear_apply_add(p, layer->data(), pupil->data());
                     },
                     std::max(0.0, bilinear_cost(p).bytes - pupil_bytes)});
    cases.push_back({"bilinear_adjoint_add", size, bilinear_adjoint_cost(p),
                     [=, &p](const KernelTable<float>& k) {
                       k.bilinear_adjoint_add(p, pupil->data(), layer->data());
                     },
                     std::min(adjoint_bytes, 0.5 * (adjoint_bytes + pupil_bytes))});
  }
  {
    const kernels::ShackHartmannPlan& p = sys.sh;
    auto phase = shared(random_vector(sys.pupil_size(), 5)),
         slopes = shared(random_vector(2 * std::size_t(p.n_active()), 6));
    const std::string size = std::to_string(p.n_active()) + " subapertures";
    cases.push_back({"shack_hartmann", size, shack_hartmann_cost(p),
                     [=, &p](const KernelTable<float>& k) {
                       k.shack_hartmann(p, phase->data(), slopes->data());
                     }});
    cases.push_back({"shack_hartmann_adjoint", size, shack_hartmann_adjoint_cost(p),
                     [=, &p](const KernelTable<float>& k) {
                       k.shack_hartmann_adjoint(p, slopes->data(), phase->data());
                     }});
  }
  if (sys.n_ngs() > 0) {
    const kernels::NgsBinningPlan& p = sys.ngs_binning;
    auto fine = shared(random_vector(2 * std::size_t(p.n_fine_active), 7)),
         coarse = shared(random_vector(2 * std::size_t(p.n_big_active()), 8));
    const std::string size = std::to_string(p.n_fine_active) + " -> " +
                             std::to_string(p.n_big_active()) + " subapertures";
    cases.push_back({"ngs_bin", size, ngs_bin_cost(p), [=, &p](const KernelTable<float>& k) {
                       k.ngs_bin(p, fine->data(), coarse->data());
                     }});
    cases.push_back({"ngs_bin_adjoint", size, ngs_bin_adjoint_cost(p),
                     [=, &p](const KernelTable<float>& k) {
                       k.ngs_bin_adjoint(p, coarse->data(), fine->data());
                     }});
  }
  {
    const kernels::NoiseWeightPlan& p = sys.wfs[0].noise;
    auto in = shared(random_vector(2 * std::size_t(p.n_active), 9)),
         out = shared(random_vector(2 * std::size_t(p.n_active), 10));
    cases.push_back({"noise_weight", sys.wfs[0].label + ", " + std::to_string(2 * p.n_active) +
                                         " slopes",
                     noise_weight_cost(p), [=, &p](const KernelTable<float>& k) {
                       k.noise_weight(p, in->data(), out->data());
                     }});
  }
  const std::size_t n = sys.n_coeffs;
  auto x = shared(random_vector(n, 11)), y = shared(random_vector(n, 12)),
       d = shared(random_vector(n, 13));
  const std::string size = "n = " + std::to_string(n);
  auto sink = std::make_shared<double>(0.0);
  cases.push_back({"dot", size, dot_cost(n), [=](const KernelTable<float>& k) {
                     *sink += k.dot(n, x->data(), y->data());
                   }});
  cases.push_back({"axpy", size, axpy_cost(n), [=](const KernelTable<float>& k) {
                     k.axpy(n, 1e-7f, x->data(), y->data());
                   }});
  cases.push_back({"xpay", size, xpay_cost(n), [=](const KernelTable<float>& k) {
                     k.xpay(n, x->data(), 0.5f, y->data());
                   }});
  cases.push_back({"pointwise_mult", size, pointwise_mult_cost(n), [=](const KernelTable<float>& k) {
                     k.pointwise_mult(n, d->data(), x->data(), y->data());
                   }});
  cases.push_back({"copy", size, copy_cost(n), [=](const KernelTable<float>& k) {
                     k.copy(n, x->data(), y->data());
                   }});
  return cases;
}

// A kernel table's function pointers equal another's (the hybrid variant calls the avx2
// kernels inside its tasks): its kernel rows would repeat the other's.
bool same_kernels(const KernelTable<float>& a, const KernelTable<float>& b) {
  return a.dwt2_forward == b.dwt2_forward && a.dwt2_inverse == b.dwt2_inverse &&
         a.bilinear_apply_add == b.bilinear_apply_add &&
         a.bilinear_adjoint_add == b.bilinear_adjoint_add && a.shack_hartmann == b.shack_hartmann &&
         a.shack_hartmann_adjoint == b.shack_hartmann_adjoint && a.ngs_bin == b.ngs_bin &&
         a.ngs_bin_adjoint == b.ngs_bin_adjoint && a.noise_weight == b.noise_weight &&
         a.dot == b.dot && a.axpy == b.axpy && a.xpay == b.xpay &&
         a.pointwise_mult == b.pointwise_mult && a.copy == b.copy;
}

json point(const std::string& kernel, const std::string& size, const std::string& variant,
           const Roofline& roof, const KernelCost& cost, double seconds, double working_set) {
  const double achieved = cost.flops / seconds, achieved_Bps = cost.bytes / seconds;
  const roofline::RoofChoice r = roof.choice(working_set, achieved_Bps);
  const double bandwidth = r.GBps * 1e9;
  const double attainable = std::min(roof.peak(), cost.intensity() * bandwidth);
  const bool memory_bound = cost.intensity() * bandwidth < roof.peak();
  const double floor = roof.floor_seconds(cost, r);
  return {{"kernel", kernel},           {"size", size},
          {"variant", variant},         {"threads", roof.threads},
          {"isa_roof", roof.isa},
          {"bandwidth_isa", roofline::bandwidth_isa_for_peak(roof.isa)},
          {"flops", cost.flops},
          {"bytes", cost.bytes},        {"intensity", cost.intensity()},
          {"working_set_bytes", working_set},
          {"seconds", seconds},         {"GFLOPs", achieved / 1e9},
          {"GBps", achieved_Bps / 1e9},
          {"home_level", r.home},       {"level", r.level},
          {"roof_GBps", r.GBps},        {"roof_raised", r.raised},
          {"exceeds_roof", r.exceeds || floor > seconds * 1.0000001},
          {"bound", memory_bound ? "memory" : "compute"},
          {"attainable_GFLOPs", attainable / 1e9},
          {"floor_seconds", floor},
          // floor / time: achieved / attainable for FLOP-carrying kernels, bandwidth for copies
          {"percent_of_roof", 100.0 * floor / seconds}};
}

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

// Which roof each kernel is held against and why (roofline/roof_selection.hpp), with the
// points that beat their home level's roof (raised) or every roof (flagged).
std::string roof_choice_markdown(const json& j) {
  std::ostringstream md;
  md << "## Which roof each kernel is held against\n\n"
     << "A kernel is held against the bandwidth roof of the level that holds its **working set** "
     << "(the distinct bytes one call touches, per thread; axpy and xpay touch x and y, 8 B per "
     << "element, for 12 B of traffic). A level's roof is the highest bandwidth that any of the "
     << "bandwidth kernels (read, triad, update `y += q x` in place) reached inside the level's "
     << "band of working sets; a working set between two bands (`L1/L2`: partly in each) is held "
     << "against the faster level, the upper bound. A kernel that beats its level's roof is held "
     << "against the next faster roof it does not beat (`raised`); one above every roof is marked "
     << "**above roof** (the ceilings then do not bound it: remeasure them). The bandwidth "
     << "kernels run once per ISA: the avx512 variants are held against the roofs measured with "
     << "512-bit loads and stores, every other variant against the 256-bit (avx2) ones, just as "
     << "each is held against its own ISA's FLOP peak.\n\n";
  if (j.contains("level_roofs_1")) {
    std::vector<std::string> isas;  // the other ISAs' columns
    for (const json& l : j["level_roofs_1"])
      if (l.contains("by_isa"))
        for (const auto& [isa, v] : l["by_isa"].items())
          if ((void)v, std::find(isas.begin(), isas.end(), isa) == isas.end()) isas.push_back(isa);
    md << "| level | band of working sets per thread (1 thread) | roof GB/s | reached by |";
    for (const auto& isa : isas) md << " roof GB/s, " << isa << " | reached by |";
    md << "\n|---|---|---:|---|";
    for (std::size_t i = 0; i < isas.size(); ++i) md << "---:|---|";
    md << "\n";
    for (const json& l : j["level_roofs_1"]) {
      const double hi = l["max_bytes_per_thread"];
      md << "| " << l["level"].get<std::string>() << " | (" << fmt("%.3g", l["min_bytes_per_thread"]) << ", "
         << (hi < 0 ? std::string("inf") : fmt("%.3g", hi)) << "] B | " << fmt("%.1f", l["GBps"])
         << " | " << l["kernel"].get<std::string>() << " |";
      for (const auto& isa : isas) {
        if (l.contains("by_isa") && l["by_isa"].contains(isa))
          md << " " << fmt("%.1f", l["by_isa"][isa]["GBps"]) << " | "
             << l["by_isa"][isa]["kernel"].get<std::string>() << " |";
        else
          md << " - | - |";
      }
      md << "\n";
    }
    md << "\n";
  }
  int raised = 0, above = 0;
  for (const json& p : j["points"]) {
    raised += p["roof_raised"].get<bool>();
    above += p["exceeds_roof"].get<bool>();
  }
  md << raised << " point(s) raised to a faster level's roof, " << above
     << " above every roof" << (above ? ":" : ".") << "\n";
  for (const json& p : j["points"])
    if (p["exceeds_roof"].get<bool>())
      md << "- **" << p["kernel"].get<std::string>() << " / " << p["variant"].get<std::string>()
         << "**: " << fmt("%.0f", p["percent_of_roof"]) << " % of the " << p["level"].get<std::string>()
         << " roof\n";
  md << "\n";
  return md.str();
}

std::string markdown(const json& j) {
  std::ostringstream md;
  md << "# Roofline of the FEWHA kernels: " << j["config"].get<std::string>() << "\n\n"
     << "Machine: " << j["machine_markdown"].get<std::string>() << "\n\n"
     << "Ceilings: `" << j["ceilings_file"].get<std::string>() << "` (host `"
     << j["ceilings_host"].get<std::string>() << "`, measured "
     << j["ceilings_date"].get<std::string>() << "). Roofs used: the bandwidth roof of the level "
     << "that holds the kernel's working set per thread (below), and the float32 peak of the "
     << "variant's ISA (scalar/openmp: sse2 multiply+add, as the default build compiles plain "
     << "C++; avx2/hybrid/highway-avx2: avx2-fma; avx512/hybrid-avx512: avx512-fma). Times: median of 31 samples of >= 1 ms, warm caches; `% of roof` is the roofline floor max(FLOP / peak, bytes / bandwidth) over the measured time (for kernels with FLOPs: achieved / attainable GFLOP/s).\n\n";
  const bool medians = j["roofs_used"] == "roofs";
  const std::string used = medians ? "median" : "best", other = medians ? "best" : "median";
  md << "| roof | 1 thread (" << used << ") | " << j["threads"] << " threads (" << used
     << ") | 1 thread (" << other << ") | " << j["threads"] << " threads (" << other
     << ") |\n|---|---:|---:|---:|---:|\n";
  for (const auto& [name, v] : j["roofs_summary"].items())
    md << "| " << name << " | " << fmt("%.1f", v["1"]) << " | " << fmt("%.1f", v["all"]) << " | "
       << fmt("%.1f", v["other_1"]) << " | " << fmt("%.1f", v["other_all"]) << " |\n";
  md << "\n(GFLOP/s for peaks, GB/s for bandwidths. The report uses the " << used
     << " columns; the " << other << " columns show the spread of the measurement";
  if (j.contains("ceilings_load_average"))
    md << " -- the load average was " << fmt("%.1f", j["ceilings_load_average"][0])
       << " on " << j["machine"]["physical_cores"] << " cores while the ceilings were measured";
  md << ".)\n\n";
  md << roof_choice_markdown(j);
  md << "## Kernels\n\n"
     << "| kernel | size | variant | thr | FLOP | bytes | working set | FLOP/B | us | GFLOP/s | "
        "GB/s | holds | roof | roof GB/s | bound | roof GFLOP/s | % of roof |\n"
     << "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---|---:|---|---:|---:|\n";
  for (const json& p : j["points"])
    md << "| " << p["kernel"].get<std::string>() << " | " << p["size"].get<std::string>() << " | "
       << p["variant"].get<std::string>() << " | " << p["threads"] << " | "
       << fmt("%.3g", p["flops"]) << " | " << fmt("%.3g", p["bytes"]) << " | "
       << fmt("%.3g", p["working_set_bytes"]) << " | "
       << fmt("%.3f", p["intensity"]) << " | " << fmt("%.1f", 1e6 * p["seconds"].get<double>())
       << " | " << fmt("%.2f", p["GFLOPs"]) << " | " << fmt("%.1f", p["GBps"]) << " | "
       << p["home_level"].get<std::string>() << " | " << p["level"].get<std::string>()
       << (p.value("bandwidth_isa", "") == "avx512" ? " avx512" : "")
       << (p["roof_raised"].get<bool>() ? " (raised)" : "") << " | "
       << fmt("%.1f", p["roof_GBps"]) << " | " << p["bound"].get<std::string>() << " | "
       << fmt("%.2f", p["attainable_GFLOPs"]) << " | " << fmt("%.0f", p["percent_of_roof"])
       << (p["exceeds_roof"].get<bool>() ? " **above roof**" : "") << " |\n";
  md << "\n" << j["hybrid_note"].get<std::string>() << "\n\n## Operators and the whole frame\n\n"
     << "Time against the sum of the floors of the kernel calls the operator makes (each call's "
     << "floor: max(FLOP / peak, bytes / bandwidth of its level), calls recorded on the serial "
     << "path; work that is not a kernel-table call -- buffer fills, the DWT's 1/delta scaling, "
     << "the control law, the hybrid variant's accumulator reduction -- is not in the floors).\n\n"
     << "| operator | variant | thr | time ms | sum of floors ms | floors / time | recorded GFLOP | "
        "model GFLOP (kernel_costs) | GFLOP/s |\n|---|---|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const json& c : j["composites"])
    md << "| " << c["operator"].get<std::string>() << " | " << c["variant"].get<std::string>()
       << " | " << c["threads"] << " | " << fmt("%.3f", 1e3 * c["seconds"].get<double>()) << " | "
       << fmt("%.3f", 1e3 * c["floor_seconds"].get<double>()) << " | "
       << fmt("%.0f %%", 100.0 * c["floor_seconds"].get<double>() / c["seconds"].get<double>())
       << " | " << fmt("%.4f", c["recorded_flops"].get<double>() / 1e9) << " | "
       << fmt("%.4f", c["model_flops"].get<double>() / 1e9) << " | "
       << fmt("%.2f", c["GFLOPs"]) << " |\n";
  md << "\nFrame: closed loop, " << j["iterations"] << " PCG iterations with as many stored "
     << "directions, median over " << j["frames"] << " frames after " << j["warmup"]
     << " warm-up frames of the model slope stream.\n";
  return md.str();
}

int run(const Options& o) {
  const std::string dir = o.out_dir.empty() ? default_results_dir() : o.out_dir;
  check_output_directory(dir, "--out", true);  // before the measurements, not after
  const std::string ceilings_path = o.ceilings.empty() ? dir + "/roofline.json" : o.ceilings;
  std::ifstream cf(ceilings_path);
  if (!cf) throw std::runtime_error("cannot read " + ceilings_path + " (run fewha_roofline first)");
  const json ceilings = json::parse(cf);
  const std::string host = o.host.empty() ? short_hostname() : o.host;
  if (!ceilings.contains(host))
    throw std::runtime_error(ceilings_path + " has no entry for host \"" + host +
                             "\" (use --host)");
  const json& entry = ceilings.at(host);

  const Config cfg = load_config(o.config);
  const System sys = build_system(cfg);
  const int threads = o.threads > 0 ? o.threads : machine_topology().allowed_cores;

  json j;
  j["config"] = cfg.name;
  j["machine"] = machine_json();
  j["machine_markdown"] = machine_markdown();
  j["ceilings_file"] = std::filesystem::path(ceilings_path).filename().string();
  j["ceilings_host"] = host;
  j["ceilings_date"] = entry.at("machine").value("date_utc", "?");
  j["threads"] = threads;
  j["iterations"] = o.iterations;
  j["frames"] = o.frames;
  j["warmup"] = o.warmup;
  // Roofs for the plot and the summary table: float32 peaks and triad bandwidths.
  const std::string all = std::to_string(threads);
  j["roofs_used"] = o.roofs;
  const std::string other = o.roofs == "roofs" ? "roofs_best" : "roofs";
  for (const auto& [isa, g] : entry.at(o.roofs).at("1").at("peak_GFLOPs").items()) {
    auto& r = j["roofs_summary"]["peak " + isa];
    r["1"] = g;
    r["all"] = entry[o.roofs][all]["peak_GFLOPs"].value(isa, 0.0);
    r["other_1"] = entry[other]["1"]["peak_GFLOPs"].value(isa, 0.0);
    r["other_all"] = entry[other][all]["peak_GFLOPs"].value(isa, 0.0);
  }
  // Per bandwidth kernel ("read L1", "triad L1", "update L1", ...) and the level roofs that the
  // kernels are held against ("roof L1": the highest of them, roofline/roof_selection.hpp).
  for (const auto& [lvl, bw] : entry.at(o.roofs).at("1").at("bandwidth_GBps").items())
    for (const auto& [kernel, value] : bw.items()) {
      (void)value;
      auto& r = j["roofs_summary"][kernel + " " + lvl];
      r["1"] = bw.value(kernel, 0.0);
      r["all"] = entry[o.roofs][all]["bandwidth_GBps"][lvl].value(kernel, 0.0);
      r["other_1"] = entry[other]["1"]["bandwidth_GBps"][lvl].value(kernel, 0.0);
      r["other_all"] = entry[other][all]["bandwidth_GBps"][lvl].value(kernel, 0.0);
    }
  for (const auto& [column, set, t] :
       {std::tuple<const char*, std::string, int>{"1", o.roofs, 1}, {"all", o.roofs, threads},
        {"other_1", other, 1}, {"other_all", other, threads}}) {
    if (!entry.contains(set) || !entry[set].contains(std::to_string(t))) continue;
    for (const roofline::LevelRoof& l : roofline::level_roofs(entry, t, set)) {
      j["roofs_summary"]["roof " + l.level][column] = l.GBps;
      if (std::string(column) == "1")  // fastest level first
        j["level_roofs_1"].push_back(
            {{"level", l.level}, {"GBps", l.GBps}, {"kernel", l.kernel},
             {"min_bytes_per_thread", l.min_bytes},
             {"max_bytes_per_thread", std::isinf(l.max_bytes) ? -1.0 : l.max_bytes}});
    }
    // The roofs of the other ISAs the ceilings measured ("roof L1 avx512"), for the variants
    // compiled for them.
    const json& at_t = entry[set][std::to_string(t)];
    if (!at_t.contains("bandwidth_GBps_by_isa")) continue;
    const std::string default_isa =
        roofline::bandwidth_isa_name(roofline::default_bandwidth_isa());
    for (const auto& [bw_isa, unused] : at_t["bandwidth_GBps_by_isa"].items()) {
      (void)unused;
      if (bw_isa == default_isa) continue;
      for (const roofline::LevelRoof& l : roofline::level_roofs(entry, t, set, bw_isa)) {
        j["roofs_summary"]["roof " + l.level + " " + bw_isa][column] = l.GBps;
        if (std::string(column) == "1")
          for (json& row : j["level_roofs_1"])
            if (row["level"] == l.level) row["by_isa"][bw_isa] = {{"GBps", l.GBps}, {"kernel", l.kernel}};
      }
    }
  }
  const json& cm = entry.at("machine");
  if (cm.contains("load_average_start") && !cm["load_average_start"].empty())
    j["ceilings_load_average"] = cm["load_average_start"];
  else if (entry.contains("load_average_at_start"))  // ceilings files before the run record
    j["ceilings_load_average"] = entry["load_average_at_start"];

  const auto cases = kernel_cases(sys);
  const auto variants = fewha::variants();
  // Variants measured so far: one whose kernels equal an earlier one's (hybrid: avx2's,
  // hybrid-avx512: avx512's) gets a note instead of repeated kernel rows.
  std::vector<const VariantInfo*> measured;
  j["hybrid_note"] = "";
  for (const auto& v : variants) {
    if (!v.available) {
      std::fprintf(stderr, "[report] %s: unavailable (%s)\n", v.name.c_str(),
                   v.missing_feature.c_str());
      continue;
    }
    const KernelTable<float>& k = *v.kernels;
    const bool threaded_kernels = v.name == "openmp";
    const bool threaded_operators = threaded_kernels || k.strategy != ParallelStrategy::serial;
    Roofline roof{&entry, variant_isa(v.name), threaded_kernels ? threads : 1, o.roofs};
    set_threads(roof.threads);
    const VariantInfo* same = nullptr;
    for (const VariantInfo* e : measured)
      if (!same && same_kernels(k, *e->kernels)) same = e;
    measured.push_back(&v);
    if (same) {
      std::string note = j["hybrid_note"].get<std::string>();
      note += std::string(note.empty() ? "" : " ") + "Variant `" + v.name + "` calls the `" +
              same->name + "` kernels (single-threaded, inside its OpenMP tasks over WFSs and "
              "layers): its kernel rows are the `" + same->name + "` rows; it differs in the "
              "operators below.";
      j["hybrid_note"] = note;
    } else {
      for (const KernelCase& c : cases) {
        const double s = time_call([&] { c.run(k); });
        const double ws = c.working_set > 0 ? c.working_set
                                            : roofline::working_set_bytes(c.kernel, c.cost);
        j["points"].push_back(point(c.kernel, c.size, v.name, roof, c.cost, s, ws));
      }
    }
    // Operators and the frame at the variant's operator thread count.
    Roofline op_roof = roof;
    op_roof.threads = threaded_operators ? threads : 1;
    set_threads(op_roof.threads);
    const std::vector<double> prior = make_prior(sys);
    Tomography<float> op(sys, prior, cfg.reconstructor.alpha, k);
    std::vector<float> c = random_vector(sys.n_coeffs, 21), out(sys.n_coeffs),
                       s = random_vector(sys.n_slopes, 22), b(sys.n_coeffs);
    auto composite = [&](const std::string& name, double seconds,
                         const std::vector<roofline::RecordedCall>& calls, const KernelCost& model) {
      double floor = 0;
      KernelCost recorded;
      for (const auto& call : calls) {
        floor += op_roof.floor_seconds(call.kernel, call.cost);
        recorded += call.cost;
      }
      j["composites"].push_back({{"operator", name},
                                 {"variant", v.name},
                                 {"threads", op_roof.threads},
                                 {"seconds", seconds},
                                 {"floor_seconds", floor},
                                 {"recorded_flops", recorded.flops},
                                 {"recorded_bytes", recorded.bytes},
                                 {"model_flops", model.flops},
                                 {"model_bytes", model.bytes},
                                 {"GFLOPs", model.flops / seconds / 1e9}});
      j["points"].push_back(point(name, "frame path", v.name, op_roof, model, seconds, model.bytes));
      j["points"].back()["composite"] = true;
    };
    roofline::CallRecorder recorder(reference_kernels<float>());
    {
      Tomography<float> rec_op(sys, prior, cfg.reconstructor.alpha, recorder.kernels());
      rec_op.apply_M(c.data(), out.data());
      const auto apply_calls = recorder.calls();
      recorder.clear();
      rec_op.rhs(s.data(), b.data());
      const auto rhs_calls = recorder.calls();
      recorder.clear();
      composite("apply_M", time_call([&] { op.apply_M(c.data(), out.data()); }), apply_calls,
                apply_M_cost(sys));
      composite("rhs", time_call([&] { op.rhs(s.data(), b.data()); }), rhs_calls, rhs_cost(sys));
    }
    {
      // The frame: closed loop on the recorded model stream (as bench_fewha runs it).
      ReconstructorOptions ro = ReconstructorOptions::from_config(cfg);
      ro.iterations = o.iterations;
      ro.loop = LoopMode::closed;
      static const JacobiPreconditioner jacobi = make_reconstructor_preconditioner(sys);
      const int total = o.warmup + o.frames;
      constexpr int kRecordedFrames = 4;  // the call-recording pass below
      RecordedSlopeStream stream(sys, ModelStreamOptions{}, std::max(total, kRecordedFrames), k);
      std::vector<float> slopes(sys.n_slopes), commands(sys.n_actuators);
      Reconstructor rec(sys, k, ro, jacobi);
      Reconstructor recorded(sys, recorder.kernels(), ro, jacobi);
      CommandDelayLine mirror(sys.n_actuators, ro.delay_frames), mirror2(sys.n_actuators, ro.delay_frames);
      std::vector<double> times;
      for (int i = 0; i < total; ++i) {
        stream.closed_loop_slopes(i, mirror.applied().data(), slopes.data());
        const double t = wall_seconds([&] { rec.reconstruct_frame(slopes.data(), commands.data()); });
        mirror.push(commands.data());
        if (i >= o.warmup) times.push_back(t);
      }
      // The recorded frame: a steady-state frame (stored directions present) of the same stream.
      for (int i = 0; i < kRecordedFrames; ++i) {
        stream.closed_loop_slopes(i, mirror2.applied().data(), slopes.data());
        recorder.clear();
        recorded.reconstruct_frame(slopes.data(), commands.data());
        mirror2.push(commands.data());
      }
      composite("frame", median(times), recorder.calls(),
                frame_cost(sys, o.iterations, o.iterations, true));
    }
    std::fprintf(stderr, "[report] %s done\n", v.name.c_str());
  }

  j["machine"] = machine_json();  // again, for the load average at the end
  j["machine_markdown"] = machine_markdown();
  const std::string base = dir + "/roofline_report_" + cfg.name;
  const std::string md = markdown(j);
  OutputGroup outputs;  // .json and .md from this run or neither
  outputs.add(base + ".json", j.dump(1) + "\n");
  outputs.add(base + ".md", md);
  outputs.commit();
  std::cout << md;
  const std::string png = dir + "/roofline_" + cfg.name + ".png";
  const std::string script = std::string(fewha::source_dir()) + "/roofline/plot_roofline.py";
  const std::string cmd = o.python + " " + script + " " + base + ".json " + png;
  if (std::filesystem::exists(o.python) && std::system(cmd.c_str()) == 0)
    std::fprintf(stderr, "[report] wrote %s\n", png.c_str());
  else
    std::fprintf(stderr, "[report] plot not made; run: %s\n", cmd.c_str());
  std::fprintf(stderr, "[report] wrote %s.md and %s.json\n", base.c_str(), base.c_str());
  return 0;
}

}  // namespace
}  // namespace fewha

int main(int argc, char** argv) {
  fewha::begin_run_record("fewha_roofline_report", argc, argv);
  fewha::Options o;
  CLI::App app{"Every kernel x variant against this machine's roofline (docs/roofline.md)"};
  app.add_option("--config", o.config, "configuration")->capture_default_str();
  app.add_option("--ceilings", o.ceilings,
                 "ceilings JSON (default roofline.json in the --out directory, where "
                 "fewha_roofline --out writes it)");
  app.add_option("--host", o.host, "host entry of the ceilings file (default this host)");
  app.add_option("--out", o.out_dir,
                 "output directory (default fewha-results/<host> in the current directory)");
  app.add_option("--threads", o.threads,
                 "threads of openmp and hybrid, pinned to the cores this process may use "
                 "(default those cores)");
  app.add_flag("--no-pin", o.no_pin, "do not pin the threads (left to the OpenMP runtime anyway when OMP_PLACES or "
               "OMP_PROC_BIND is set)");
  app.add_option("--iters", o.iterations, "PCG iterations of the frame")->capture_default_str();
  app.add_option("--frames", o.frames, "timed frames")->capture_default_str();
  app.add_option("--warmup", o.warmup, "untimed first frames")->capture_default_str();
  app.add_option("--roofs", o.roofs, "roofs from the medians (roofs) or best repetitions (roofs_best)")
      ->check(CLI::IsMember({"roofs", "roofs_best"}))->capture_default_str();
  app.add_option("--python", o.python, "python with matplotlib for the plot")->capture_default_str();
  fewha::refuse_non_finite_options(app);
  CLI11_PARSE(app, argc, argv);
  fewha::install_interrupt_cleanup("fewha_roofline_report");
  try {
    fewha::set_pinning(!o.no_pin);
    return fewha::run(o);
  } catch (const fewha::ConfigError& e) {
    std::fprintf(stderr, "fewha_roofline_report: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fewha_roofline_report: %s\n", e.what());
    return 1;
  }
}
