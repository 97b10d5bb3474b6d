// Sub-commands of the `fewha` program; each lives in its own cmd_*.cpp.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>

namespace fewha::cli {

// A sub-command registers its options on `app` and returns the function that runs it
// (returning the process exit code).
using Runner = std::function<int()>;

Runner register_config_command(CLI::App& app);
Runner register_op_command(CLI::App& app);
Runner register_reconstruct_command(CLI::App& app);
Runner register_geometry_command(CLI::App& app);  // cmd_geometry.cpp: geometry export
Runner register_sim_command(CLI::App& app);  // cmd_sim.cpp: the closed-loop simulator

}  // namespace fewha::cli
