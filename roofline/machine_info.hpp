// The machine and build a measurement came from, for every result file of roofline/ (CPU model,
// cores, caches, ISA, compiler, flags, commit, date), as JSON and as one Markdown line.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

namespace fewha {

std::string short_hostname();   // gethostname up to the first dot ("unknown-host" on failure)
std::string utc_timestamp();    // "2024-05-01T12:00:00Z"
// FEWHA_SOURCE_DIR/results/<short host name>, created if missing.
std::string default_results_dir();

// {"host", "cpu_model", "physical_cores", "hardware_threads", "allowed_cores", "caches", "isa",
//  "compiler", "flags", "commit", "date_utc"}
nlohmann::json machine_json();
// "host vm, AMD EPYC (2 cores, L1d 48 KiB, L2 1 MiB, L3 508 MiB), GCC 12.2.0, flags ...,
//  commit ..., date ..."
std::string machine_markdown();

}  // namespace fewha
