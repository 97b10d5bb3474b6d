// Instruction counts of one closed-loop frame and one apply_M per variant, from callgrind
// (docs/perf-gate.md, "Instruction counts"): perf_gate runs perf_gate_count under
// `valgrind --tool=callgrind`, which dumps one profile per measured region, and reads the total
// instruction count (Ir) of each dump. Deterministic on one build: no timing involved.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

namespace fewha::gate {

struct InstructionCount {
  std::string region;  // "frame/avx2", "apply_M/scalar"
  double instructions = 0;
};

struct InstructionRun {
  std::string config;
  std::vector<InstructionCount> counts;
  std::vector<std::string> notes;  // variants valgrind's CPU lacks, ...
  double seconds = 0;
};

struct InstructionSettings {
  std::string valgrind = "valgrind";      // the program (PATH is searched)
  std::string driver;                     // perf_gate_count
  std::string config = "maory";
  std::string variants;                   // comma-separated, empty = every available one
  std::map<std::string, long> inject;     // region -> extra instructions (the self-check)
};

// One callgrind dump: the region from its "desc: Trigger: Client Request: <region>" line and
// the instruction count from "totals:" (or "summary:"). Nothing for a dump of no region (the
// one callgrind writes at exit).
std::optional<InstructionCount> parse_callgrind_dump(const std::string& text);

// Runs the driver under callgrind in a fresh temporary directory (removed afterwards) and
// returns the counts of every region, in the driver's order. Throws std::runtime_error when
// valgrind or the driver is missing or fails (with the tail of valgrind's log).
InstructionRun run_instruction_counts(const InstructionSettings& s);

// perf_gate_count next to the running perf_gate (its build directory).
std::string default_count_driver();

}  // namespace fewha::gate
