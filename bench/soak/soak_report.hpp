// fewha_soak's outputs: samples as CSV, the slow frames as CSV, a JSON summary and a Markdown
// page, each with the machine, commit, compiler flags and date.
#pragma once

#include <string>
#include <vector>

#include "bench/soak/soak_run.hpp"

namespace fewha::soak {

// Writes <dir>/<stem>.csv, <stem>-slow-frames.csv, <stem>.json and <stem>.md; returns the paths.
std::vector<std::string> write_soak_report(const SoakResult& r, const std::string& dir,
                                           const std::string& stem);

// The few lines printed at the end of a run.
std::string soak_summary(const SoakResult& r);

}  // namespace fewha::soak
