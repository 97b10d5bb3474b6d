// The gate's checks: measurements of one run against results/baseline.json, the table that
// shows every check, and writing a new baseline from a run.
#pragma once

#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bench/gate/gate_deterministic.hpp"
#include "bench/gate/gate_instructions.hpp"
#include "bench/gate/gate_timing.hpp"

namespace fewha::gate {

// FLOP and byte counts of the MAORY operator and frame (roofline/kernel_costs.hpp).
struct CostFigures {
  std::string config;
  double apply_M_flops = 0, apply_M_bytes = 0;
  double frame_flops = 0, frame_bytes = 0;  // closed loop, loop.iterations, as many stored
};

struct Measurements {
  std::vector<SpeedupMeasurement> speedups;
  std::vector<SpeedupMeasurement> remeasured;  // second measurements of speed-ups that failed
  std::vector<StreamFigures> streams;
  std::vector<CostFigures> costs;
  std::vector<InstructionRun> instructions;  // callgrind counts (one run per configuration)
};

// Tolerances, stored in the baseline so that a reader sees what the gate allows.
struct Rules {
  double speedup_fraction = 0.5;    // min speed-up = fraction x measured speed-up at baseline time
  double confidence = 0.99;         // of the median's interval; fail when its upper end < min
  int iterations_abs_tol = 0;       // PCG iterations of the fixed stream: exact
  int tolerance_solve_abs_tol = 1;  // cold solve to 1e-3: float32 last bits may move one step
  double residual_rel_tol = 1e-3;   // final residual of every frame
  double memory_rel_tol = 0.01;     // memory_report total
  double cost_rel_tol = 1e-9;       // FLOP and byte counts: exact (double round-off only)
  double instructions_rel_tol = 0.03;  // callgrind counts: FAIL above baseline x (1 + tol)
};

// The rules stored in a baseline (defaults for the ones it lacks).
Rules rules_of_baseline(const nlohmann::json& baseline);

enum class Status { pass, warn, fail, no_baseline };
const char* status_text(Status s);

struct Check {
  std::string name;       // "speedup dwt_forward/avx2"
  std::string measured;
  std::string threshold;
  std::string margin;     // distance to the threshold, positive = room left
  Status status = Status::pass;
  std::string failure;    // which check failed and by how much (status fail or warn)
};

// Speed-up checks that fail their threshold (candidates for a second measurement).
bool speedup_fails(const SpeedupMeasurement& m, const nlohmann::json& baseline);

std::vector<Check> evaluate(const Measurements& m, const nlohmann::json& baseline);

void print_table(const std::vector<Check>& checks);

// The machine and build the numbers come from: the run record of roofline/machine_info.hpp.
nlohmann::json machine_description();

nlohmann::json measurements_json(const Measurements& m);

// A baseline from this run: thresholds = rules applied to the measured values.
nlohmann::json make_baseline(const Measurements& m, const Rules& rules, const nlohmann::json& run);

// `baseline` with its instruction counts (and their rule and provenance) replaced by this run's,
// everything else as it was: refreshes the counts without touching the timing entries.
nlohmann::json merge_instruction_counts(nlohmann::json baseline, const Measurements& m,
                                        const Rules& rules);

// The region an extra fraction of its baseline count is injected into, for the self-check:
// region -> round(fraction x baseline count), for every region of `config` in the baseline.
std::map<std::string, long> injections_from_baseline(const nlohmann::json& baseline,
                                                     const std::string& config, double fraction);

}  // namespace fewha::gate
