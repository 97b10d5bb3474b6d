#include "bench/fewha/plots.hpp"

#include "core/external_program.hpp"

#include "core/source_dir.hpp"

namespace fewha::bench {

std::string plot_script_path() { return std::string(source_dir()) + "/bench/plot_scaling.py"; }

std::string plot_command(const std::string& python, const std::string& json_path) {
  return printable_command({python, plot_script_path(), json_path});
}

bool draw_plots(const std::string& python, const std::string& json_path, std::string& why) {
  why = plotting_unavailable(python, plot_script_path());
  if (!why.empty()) return false;
  const int status = run_program({python, plot_script_path(), json_path}, false);
  if (status != 0) {
    why = "bench/plot_scaling.py failed (exit status " + std::to_string(status) + ")";
    return false;
  }
  return true;
}

}  // namespace fewha::bench
