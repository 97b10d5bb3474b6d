#include "bench/fewha/plots.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>

extern char** environ;

#ifndef FEWHA_SOURCE_DIR
#define FEWHA_SOURCE_DIR "."
#endif

namespace fewha::bench {

namespace {
std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}
}  // namespace

std::string plot_script_path() { return std::string(FEWHA_SOURCE_DIR) + "/bench/plot_scaling.py"; }

std::string plot_command(const std::string& python, const std::string& json_path) {
  return shell_quote(python) + " " + shell_quote(plot_script_path()) + " " +
         shell_quote(json_path);
}

int run_program(const std::vector<std::string>& argv, bool quiet) {
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  if (quiet) {
    posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
  }
  pid_t pid = 0;
  const int started = posix_spawn(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (started != 0) return -1;
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return -1;
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

bool draw_plots(const std::string& python, const std::string& json_path, std::string& why) {
  std::error_code ec;
  if (!std::filesystem::exists(python, ec)) {
    why = python + " not found";
    return false;
  }
  if (!std::filesystem::exists(plot_script_path(), ec)) {
    why = plot_script_path() + " not found";
    return false;
  }
  if (run_program({python, "-c", "import matplotlib"}, true) != 0) {
    why = python + " has no matplotlib";
    return false;
  }
  const int status = run_program({python, plot_script_path(), json_path}, false);
  if (status != 0) {
    why = "bench/plot_scaling.py failed (exit status " + std::to_string(status) + ")";
    return false;
  }
  return true;
}

}  // namespace fewha::bench
