// The machine, build and run a result came from: one record, one schema, for every result file
// (bench_fewha, fewha sim, fewha_roofline, fewha_roofline_report, fewha_mvm, fewha_soak,
// perf_gate). The fields and their meaning: docs/benchmarks.md, "The run record".
// Also where results go by default: fewha-results/<short host name>/ in the current directory
// (git-ignored), never the source tree unless --out names it.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

namespace fewha {

// The version of the record's schema; raise it when a field changes meaning or disappears.
constexpr int kRunRecordSchemaVersion = 2;  // 2: allowed_cores

std::string short_hostname();   // gethostname up to the first dot ("unknown-host" on failure)
std::string utc_timestamp();    // "2024-05-01T12:00:00Z"

// <current directory>/fewha-results/<short host name>: the default --out of every program.
// Not created here (the programs create it before they measure).
std::string default_results_dir();

// Creates `dir` if missing and checks that a file can be written there (so that a program fails
// before measuring, not after). Throws std::runtime_error naming `option` and `dir`.
void prepare_results_dir(const std::string& dir, const std::string& option = "--out");

// "GCC 12.2.0" or "Clang 14.0.6": the compiler that built the library.
std::string compiler_id();
// The commit of the source tree when the library was last built (not configured), and whether
// tracked files differed from it then ("unknown" / false outside a git checkout).
std::string build_commit();
bool build_commit_dirty();

// Call first in main(): remembers the program, its command line, the UTC date and the load
// average at the start. Without it the record is started at the first machine_json() call.
void begin_run_record(const std::string& program, int argc, const char* const* argv);

// The record (schema_version kRunRecordSchemaVersion):
// {"schema", "schema_version", "program", "command_line", "host", "cpu_model", "physical_cores",
//  "hardware_threads", "allowed_cores", "caches_bytes_per_instance", "isa", "library_compiled_for", "variants",
//  "compiler", "flags", "commit", "commit_dirty", "date_utc", "load_average_start",
//  "load_average_end"}; the load average at the end is taken when this is called.
nlohmann::json machine_json();
// The same on one Markdown line: "host `vm`, AMD EPYC (2 cores, L1d 48 KiB, ...; avx2 fma),
// GCC 12.2.0, flags `...` (library ISA: ...), commit `...` (dirty), 2024-05-01T12:00:00Z,
// load average 0.10 at the start, 1.90 at the end, command `...`"
std::string machine_markdown();

}  // namespace fewha
