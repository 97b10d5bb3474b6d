// Running helper programs (the matplotlib plot scripts) from the C++ tools, without a shell.
#pragma once

#include <string>
#include <vector>

namespace fewha {

// Runs argv[0] with the arguments (no shell, PATH not searched), optionally with stdout and
// stderr sent to /dev/null; returns the exit status, or -1 if it could not be started or was
// killed by a signal.
int run_program(const std::vector<std::string>& argv, bool quiet);

// `s` quoted for a POSIX shell when it needs quoting, for commands printed to the user.
std::string shell_quote(const std::string& s);

// The command line of argv for printing (each argument shell-quoted as needed).
std::string printable_command(const std::vector<std::string>& argv);

// Why `python` cannot draw plots with `script` ("" when it can): the interpreter or the script
// is missing, or the interpreter has no matplotlib.
std::string plotting_unavailable(const std::string& python, const std::string& script);

}  // namespace fewha
