#include "bench/gate/gate_checks.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>

#include "core/threads.hpp"
#include "roofline/machine_info.hpp"

namespace fewha::gate {

using nlohmann::json;

namespace {

std::string format(const char* fmt, double a, double b = 0, double c = 0, double d = 0) {
  char buf[256];
  std::snprintf(buf, sizeof buf, fmt, a, b, c, d);
  return buf;
}

std::string key_of(const SpeedupMeasurement& m) { return m.kernel + "/" + m.variant; }

Rules rules_of(const json& baseline) {
  Rules r;
  const json rules = baseline.value("rules", json::object());
  r.speedup_fraction = rules.value("speedup_fraction", r.speedup_fraction);
  r.confidence = rules.value("confidence", r.confidence);
  r.iterations_abs_tol = rules.value("iterations_abs_tol", r.iterations_abs_tol);
  r.tolerance_solve_abs_tol = rules.value("tolerance_solve_abs_tol", r.tolerance_solve_abs_tol);
  r.residual_rel_tol = rules.value("residual_rel_tol", r.residual_rel_tol);
  r.memory_rel_tol = rules.value("memory_rel_tol", r.memory_rel_tol);
  r.cost_rel_tol = rules.value("cost_rel_tol", r.cost_rel_tol);
  r.instructions_rel_tol = rules.value("instructions_rel_tol", r.instructions_rel_tol);
  return r;
}

const json* find(const json& j, const std::string& a, const std::string& b) {
  if (!j.contains(a) || !j[a].contains(b)) return nullptr;
  return &j[a][b];
}

std::string speedup_text(const SpeedupMeasurement& m) {
  return format("%.2fx [%.2f, %.2f]", m.speedup.median, m.speedup.lower, m.speedup.upper);
}

// A value that must stay within an absolute or relative tolerance of the baseline.
Check closeness_check(const std::string& name, double value, const json* base, double tol,
                      bool relative, const char* unit_fmt) {
  Check c;
  c.name = name;
  c.measured = format(unit_fmt, value);
  if (!base) {
    c.status = Status::no_baseline;
    c.threshold = "(not in baseline)";
    return c;
  }
  const double ref = base->get<double>();
  const double dev = relative ? std::abs(value - ref) / std::max(std::abs(ref), 1e-300)
                              : std::abs(value - ref);
  c.threshold = format(unit_fmt, ref) + (relative ? format(" +- %.0e rel", tol) : format(" +- %g", tol));
  c.margin = relative ? format("dev %.1e", dev) : format("dev %g", dev);
  if (dev > tol) {
    c.status = Status::fail;
    c.failure = name + ": " + c.measured + " vs baseline " + format(unit_fmt, ref) +
                (relative ? format(", relative deviation %.2e > %.0e", dev, tol)
                          : format(", off by %g > %g", dev, tol));
  }
  return c;
}

Check speedup_check(const SpeedupMeasurement& m, const SpeedupMeasurement* again, const json& baseline) {
  Check c;
  c.name = "speedup " + key_of(m) + (m.slowdown > 1 ? format(" [slowed x%g]", m.slowdown) : "");
  c.measured = speedup_text(m) + (m.judgeable ? "" : " busy");
  const json* base = find(baseline, "speedup", key_of(m));
  if (!base || !base->contains("min") || !base->at("min").is_number()) {
    c.status = Status::no_baseline;
    c.threshold = base ? "(no threshold in baseline)" : "(not in baseline)";
    return c;
  }
  const double min = base->at("min").get<double>();
  c.threshold = format(">= %.2fx", min);
  c.margin = format("%+.0f%%", 100 * (m.speedup.median / min - 1));
  const auto explain = [&](const SpeedupMeasurement& x) {
    return format("%.2fx (CI %.2f-%.2f)", x.speedup.median, x.speedup.lower, x.speedup.upper) +
           format(" is %.0f%% below the minimum %.2fx", 100 * (1 - x.speedup.median / min), min);
  };
  const std::string base_text =
      format(" (baseline measured %.2fx; scalar %.3g ms, variant %.3g ms per repetition)",
             base->value("measured", 0.0), 1e3 * m.scalar_seconds, 1e3 * m.variant_seconds);
  const auto fails = [&](const SpeedupMeasurement& x) { return x.judgeable && x.speedup.upper < min; };
  if (fails(m)) {
    if (again && again->judgeable && !fails(*again)) {
      c.status = Status::warn;
      c.failure = c.name + ": first measurement " + explain(m) + ", but the second measurement " +
                  speedup_text(*again) + " is not significantly below it: noise, not counted";
    } else {
      c.status = Status::fail;
      c.failure = c.name + ": speed-up " + explain(m) + base_text +
                  (again ? "; confirmed by a second measurement: " + speedup_text(*again) : "");
    }
  } else if (!m.judgeable && m.speedup.median < min) {
    c.status = Status::warn;
    c.failure = c.name + ": " + explain(m) +
                format(", but only %g scalar and %g variant samples of %g ran without preemption: "
                       "the machine was too busy to judge",
                       m.scalar_clean, m.variant_clean, m.rounds);
  } else if (m.speedup.median < min) {
    c.status = Status::warn;
    c.failure = c.name + ": median " + explain(m) +
                ", but not significantly (the interval reaches the minimum)";
  }
  return c;
}

// Instructions of one region: FAIL above baseline x (1 + tol); WARN below baseline x (1 - tol)
// (cheaper code or another compiler: refresh the baseline so that the gate keeps its grip).
Check instructions_check(const std::string& config, const InstructionCount& n, const json& baseline,
                         double tol) {
  Check c;
  c.name = "instructions " + n.region + " " + config;
  c.measured = format("%.0f", n.instructions);
  const json* base = baseline.contains("instruction_counts") ? find(baseline["instruction_counts"], config, n.region)
                                                             : nullptr;
  if (!base || !base->is_number()) {
    c.status = Status::no_baseline;
    c.threshold = "(not in baseline)";
    return c;
  }
  const double ref = base->get<double>();
  const double rel = n.instructions / std::max(ref, 1.0) - 1;
  c.threshold = format("<= %.0f (+%.0f%%)", ref * (1 + tol), 100 * tol);
  c.margin = format("%+.2f%%", 100 * rel);
  if (rel > tol) {
    c.status = Status::fail;
    c.failure = c.name + format(": %.0f instructions, %.2f%% above the baseline %.0f (limit +%.0f%%)",
                                n.instructions, 100 * rel, ref, 100 * tol);
  } else if (rel < -tol) {
    c.status = Status::warn;
    c.failure = c.name + format(": %.0f instructions, %.2f%% below the baseline %.0f: refresh the "
                                "baseline's counts (--only instructions --write-baseline)",
                                n.instructions, -100 * rel, ref);
  }
  return c;
}

}  // namespace

Rules rules_of_baseline(const json& baseline) { return rules_of(baseline); }

const char* status_text(Status s) {
  switch (s) {
    case Status::pass: return "PASS";
    case Status::warn: return "WARN";
    case Status::fail: return "FAIL";
    case Status::no_baseline: return "NEW";
  }
  return "?";
}

bool speedup_fails(const SpeedupMeasurement& m, const json& baseline) {
  const json* base = find(baseline, "speedup", key_of(m));
  return base && base->contains("min") && base->at("min").is_number() && m.judgeable &&
         m.speedup.upper < base->at("min").get<double>();
}

std::vector<Check> evaluate(const Measurements& m, const json& baseline) {
  const Rules rules = rules_of(baseline);
  std::vector<Check> checks;
  for (const SpeedupMeasurement& s : m.speedups) {
    const SpeedupMeasurement* again = nullptr;
    for (const SpeedupMeasurement& r : m.remeasured)
      if (key_of(r) == key_of(s)) again = &r;
    checks.push_back(speedup_check(s, again, baseline));
  }
  for (const StreamFigures& f : m.streams) {
    const json* base = find(baseline, "streams", f.config);
    const auto field = [&](const char* name) -> const json* {
      return base && base->contains(name) ? &base->at(name) : nullptr;
    };
    int total = 0;
    for (int it : f.iterations) total += it;
    checks.push_back(closeness_check("pcg_iterations " + f.config + format(" (%g frames)", f.frames),
                                     total, field("iterations_total"), rules.iterations_abs_tol,
                                     false, "%.0f"));
    checks.push_back(closeness_check("iterations_to_1e-3 " + f.config, f.iterations_to_tolerance,
                                     field("iterations_to_tolerance"),
                                     rules.tolerance_solve_abs_tol, false, "%.0f"));
    // Final residuals: the worst frame against its baseline value.
    Check r;
    r.name = "final_residuals " + f.config;
    const json* ref = field("final_residuals");
    if (!ref || ref->size() != f.final_residuals.size()) {
      r.status = Status::no_baseline;
      r.measured = std::to_string(f.final_residuals.size()) + " frames";
      r.threshold = "(not in baseline for this frame count)";
    } else {
      double worst = -1;
      std::size_t worst_frame = 0;
      for (std::size_t i = 0; i < f.final_residuals.size(); ++i) {
        const double b = (*ref)[i].get<double>();
        const double dev = std::abs(f.final_residuals[i] - b) / std::max(std::abs(b), 1e-300);
        if (dev > worst) {
          worst = dev;
          worst_frame = i;
        }
      }
      r.measured = format("max rel dev %.1e", worst) + " (frame " + std::to_string(worst_frame) + ")";
      r.threshold = format("<= %.0e rel", rules.residual_rel_tol);
      r.margin = format("%.1e", rules.residual_rel_tol - worst);
      if (worst > rules.residual_rel_tol) {
        r.status = Status::fail;
        r.failure = r.name + ": frame " + std::to_string(worst_frame) +
                    format(" |r| = %.6e vs baseline %.6e, relative deviation %.2e > %.0e",
                           f.final_residuals[worst_frame], (*ref)[worst_frame].get<double>(), worst,
                           rules.residual_rel_tol);
      }
    }
    checks.push_back(r);
    checks.push_back(closeness_check("memory_bytes " + f.config, static_cast<double>(f.memory_bytes),
                                     field("memory_bytes"), rules.memory_rel_tol, true, "%.0f"));
  }
  for (const CostFigures& c : m.costs) {
    const json* base = find(baseline, "costs", c.config);
    const auto field = [&](const char* name) -> const json* {
      return base && base->contains(name) ? &base->at(name) : nullptr;
    };
    checks.push_back(closeness_check("flops apply_M " + c.config, c.apply_M_flops,
                                     field("apply_M_flops"), rules.cost_rel_tol, true, "%.6g"));
    checks.push_back(closeness_check("bytes apply_M " + c.config, c.apply_M_bytes,
                                     field("apply_M_bytes"), rules.cost_rel_tol, true, "%.6g"));
    checks.push_back(closeness_check("flops frame " + c.config, c.frame_flops, field("frame_flops"),
                                     rules.cost_rel_tol, true, "%.6g"));
    checks.push_back(closeness_check("bytes frame " + c.config, c.frame_bytes, field("frame_bytes"),
                                     rules.cost_rel_tol, true, "%.6g"));
  }
  for (const InstructionRun& run : m.instructions)
    for (const InstructionCount& n : run.counts)
      checks.push_back(instructions_check(run.config, n, baseline, rules.instructions_rel_tol));
  return checks;
}

void print_table(const std::vector<Check>& checks) {
  std::size_t w_name = 5, w_meas = 8, w_thr = 9, w_marg = 6;
  for (const Check& c : checks) {
    w_name = std::max(w_name, c.name.size());
    w_meas = std::max(w_meas, c.measured.size());
    w_thr = std::max(w_thr, c.threshold.size());
    w_marg = std::max(w_marg, c.margin.size());
  }
  const auto row = [&](const std::string& a, const std::string& b, const std::string& c,
                       const std::string& d, const std::string& e) {
    std::printf("%-*s  %-*s  %-*s  %-*s  %s\n", int(w_name), a.c_str(), int(w_meas), b.c_str(),
                int(w_thr), c.c_str(), int(w_marg), d.c_str(), e.c_str());
  };
  row("check", "measured", "threshold", "margin", "result");
  row(std::string(w_name, '-'), std::string(w_meas, '-'), std::string(w_thr, '-'),
      std::string(w_marg, '-'), "------");
  for (const Check& c : checks) row(c.name, c.measured, c.threshold, c.margin, status_text(c.status));
}

json machine_description() { return machine_json(); }

json measurements_json(const Measurements& m) {
  json j;
  const auto speedups = [](const std::vector<SpeedupMeasurement>& v) {
    json a = json::array();
    for (const SpeedupMeasurement& s : v)
      a.push_back({{"check", key_of(s)},
                   {"family", s.family},
                   {"rounds", s.rounds},
                   {"reps_per_sample", s.reps},
                   {"slowdown_factor", s.slowdown},
                   {"scalar_seconds", s.scalar_seconds},
                   {"variant_seconds", s.variant_seconds},
                   {"speedup_median", s.speedup.median},
                   {"speedup_ci", {s.speedup.lower, s.speedup.upper}},
                   {"ci_coverage", s.speedup.coverage},
                   {"scalar_clean", s.scalar_clean},
                   {"variant_clean", s.variant_clean},
                   {"judgeable", s.judgeable},
                   {"scalar_samples", s.scalar_samples},
                   {"scalar_is_clean", s.scalar_is_clean},
                   {"variant_samples", s.variant_samples},
                   {"variant_is_clean", s.variant_is_clean}});
    return a;
  };
  j["speedups"] = speedups(m.speedups);
  j["remeasured"] = speedups(m.remeasured);
  j["streams"] = json::object();
  for (const StreamFigures& f : m.streams) {
    int total = 0;
    for (int it : f.iterations) total += it;
    j["streams"][f.config] = {{"frames", f.frames},
                              {"iterations", f.iterations},
                              {"iterations_total", total},
                              {"final_residuals", f.final_residuals},
                              {"breakdowns", f.breakdowns},
                              {"directions_dropped", f.directions_dropped},
                              {"tolerance", f.tolerance},
                              {"iterations_to_tolerance", f.iterations_to_tolerance},
                              {"memory_bytes", f.memory_bytes},
                              {"seconds", f.seconds}};
  }
  j["costs"] = json::object();
  for (const CostFigures& c : m.costs)
    j["costs"][c.config] = {{"apply_M_flops", c.apply_M_flops},
                            {"apply_M_bytes", c.apply_M_bytes},
                            {"frame_flops", c.frame_flops},
                            {"frame_bytes", c.frame_bytes}};
  j["instruction_counts"] = json::object();
  for (const InstructionRun& run : m.instructions) {
    for (const InstructionCount& n : run.counts)
      j["instruction_counts"][run.config][n.region] = n.instructions;
    j["instruction_runs"][run.config] = {{"seconds", run.seconds}, {"notes", run.notes}};
  }
  return j;
}

json merge_instruction_counts(json baseline, const Measurements& m, const Rules& rules) {
  const json meas = measurements_json(m);
  baseline["instruction_counts"] = meas["instruction_counts"];
  baseline["rules"]["instructions_rel_tol"] = rules.instructions_rel_tol;
  baseline["rules"]["instructions_meaning"] =
      "instruction counts (callgrind Ir per region): FAIL above the baseline count x (1 + "
      "instructions_rel_tol), WARN below baseline x (1 - instructions_rel_tol)";
  const json machine = machine_description();
  baseline["instruction_counts_provenance"] = {
      {"compiler", machine.value("compiler", "?")},
      {"flags", machine.value("flags", "?")},
      {"commit", machine.value("commit", "?")},
      {"date_utc", machine.value("date_utc", "?")},
      {"cpu_model", machine.value("cpu_model", "?")},
      {"note", "callgrind Ir of one closed-loop frame (after 3 warm-up frames) and one apply_M, "
               "every variant on one thread; they depend on the compiler and its flags, hardly on "
               "the machine (valgrind's CPU decides which variants run)"}};
  return baseline;
}

std::map<std::string, long> injections_from_baseline(const json& baseline, const std::string& config,
                                                     double fraction) {
  std::map<std::string, long> out;
  if (baseline.contains("instruction_counts") && baseline["instruction_counts"].contains(config))
    for (const auto& [region, n] : baseline["instruction_counts"][config].items())
      if (n.is_number()) out[region] = std::lround(fraction * n.get<double>());
  return out;
}

json make_baseline(const Measurements& m, const Rules& rules, const json& run) {
  json b;
  b["format"] = "fewha perf_gate baseline 1";
  b["machine"] = machine_description();
  b["run"] = run;
  b["rules"] = {{"speedup_fraction", rules.speedup_fraction},
                {"confidence", rules.confidence},
                {"iterations_abs_tol", rules.iterations_abs_tol},
                {"tolerance_solve_abs_tol", rules.tolerance_solve_abs_tol},
                {"residual_rel_tol", rules.residual_rel_tol},
                {"memory_rel_tol", rules.memory_rel_tol},
                {"cost_rel_tol", rules.cost_rel_tol},
                {"meaning",
                 "speedup: FAIL when the upper end of the confidence interval of the median "
                 "per-round speed-up (scalar time / variant time) is below min = speedup_fraction "
                 "x the speed-up measured when the baseline was written; deterministic figures: "
                 "FAIL when further from the baseline value than the tolerance"}};
  b["speedup"] = json::object();
  for (const SpeedupMeasurement& s : m.speedups) {
    json e = {{"measured", s.speedup.median},
              {"measured_ci", {s.speedup.lower, s.speedup.upper}},
              {"clean_samples", {s.scalar_clean, s.variant_clean}},
              {"rounds", s.rounds}};
    if (s.judgeable) {
      e["min"] = rules.speedup_fraction * s.speedup.median;
    } else {
      // A speed-up from preempted samples says how busy the machine was, not how fast the code
      // is: no threshold until a baseline is written on a quieter machine.
      e["min"] = nullptr;
      e["note"] = "too few clean samples when this baseline was written: not gated";
    }
    b["speedup"][key_of(s)] = e;
  }
  const json meas = measurements_json(m);
  b["streams"] = json::object();
  for (const auto& [config, f] : meas["streams"].items())
    b["streams"][config] = {{"frames", f["frames"]},
                            {"iterations_total", f["iterations_total"]},
                            {"final_residuals", f["final_residuals"]},
                            {"iterations_to_tolerance", f["iterations_to_tolerance"]},
                            {"memory_bytes", f["memory_bytes"]}};
  b["costs"] = meas["costs"];
  return merge_instruction_counts(std::move(b), m, rules);
}

}  // namespace fewha::gate
