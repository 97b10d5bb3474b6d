// fewha: command-line front end of the FEWHA reconstructor (configuration, operators, batch
// reconstruction). Run `fewha --help` or `fewha COMMAND --help`.
#include <cstdio>
#include <exception>
#include <map>
#include <string>

#include "apps/fewha/commands.hpp"
#include "core/atomic_file.hpp"
#include "core/config.hpp"
#include "core/finite_options.hpp"
#include "core/markers.hpp"
#include "roofline/machine_info.hpp"

int main(int argc, char** argv) {
  fewha::begin_run_record("fewha", argc, argv);
  CLI::App app{"FEWHA: the finite element wavelet hybrid algorithm for MCAO tomography"};
  app.require_subcommand(1);
  std::map<CLI::App*, fewha::cli::Runner> runners;
  auto add = [&](const char* name, const char* help, auto reg) {
    CLI::App* sub = app.add_subcommand(name, help);
    runners[sub] = reg(*sub);
  };
  add("config", "Print or check a configuration", fewha::cli::register_config_command);
  add("op", "Apply one operator to a .npy or FITS file", fewha::cli::register_op_command);
  add("reconstruct", "Reconstruct a time series of slopes into DM commands",
      fewha::cli::register_reconstruct_command);
  add("geometry", "Write the masks, coordinates and slope order of a configuration",
      fewha::cli::register_geometry_command);
  add("sim", "Closed-loop MCAO simulation: Strehl of FEWHA, exact MAP and LS (and sweeps)",
      fewha::cli::register_sim_command);
  fewha::refuse_non_finite_options(app);
  fewha::install_interrupt_cleanup("fewha");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    for (auto& [sub, run] : runners)
      if (sub->parsed()) {
        FEWHA_MARKER_INIT();  // likwid marker regions of the frame's phases (core/markers.hpp)
        const int rc = run();
        FEWHA_MARKER_CLOSE();
        return rc;
      }
  } catch (const fewha::ConfigError& e) {
    std::fprintf(stderr, "fewha: configuration error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fewha: error: %s\n", e.what());
    return 1;
  }
  return 1;
}
