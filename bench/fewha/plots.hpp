// The PNG plots of a sweep, drawn by bench/plot_scaling.py (matplotlib) from the JSON results.
// A missing Python or matplotlib never fails the run: the command to run later is printed.
#pragma once

#include <string>
#include <vector>

namespace fewha::bench {

// The script in the source tree (bench/plot_scaling.py).
std::string plot_script_path();

// The command that draws the plots of `json_path` (shell-quoted, for printing).
std::string plot_command(const std::string& python, const std::string& json_path);

// Runs the script with `python` if it imports matplotlib. Returns true when the plots were
// written; otherwise `why` says what was missing or failed.
bool draw_plots(const std::string& python, const std::string& json_path, std::string& why);

}  // namespace fewha::bench
