#include "bench/gate/gate_instructions.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace fewha::gate {

namespace fs = std::filesystem;

std::optional<InstructionCount> parse_callgrind_dump(const std::string& text) {
  static const std::string trigger = "desc: Trigger: Client Request: ";
  std::istringstream in(text);
  std::string line, region;
  std::optional<double> totals, summary;
  while (std::getline(in, line)) {
    if (line.rfind(trigger, 0) == 0) region = line.substr(trigger.size());
    for (const char* key : {"totals:", "summary:"})
      if (line.rfind(key, 0) == 0) {
        std::istringstream v(line.substr(std::string(key).size()));
        double n = 0;
        if (v >> n) (std::string(key) == "totals:" ? totals : summary) = n;
      }
  }
  if (region.empty()) return std::nullopt;
  if (!totals && !summary)
    throw std::runtime_error("callgrind dump of region '" + region + "' has no totals: line");
  return InstructionCount{region, totals ? *totals : *summary};
}

std::string default_count_driver() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (ec) return "perf_gate_count";
  return (self.parent_path() / "perf_gate_count").string();
}

namespace {

std::string quoted(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string tail_of(const fs::path& file, std::size_t lines) {
  std::ifstream in(file);
  std::vector<std::string> all;
  for (std::string l; std::getline(in, l);) all.push_back(l);
  std::string out;
  for (std::size_t i = all.size() > lines ? all.size() - lines : 0; i < all.size(); ++i)
    out += "  " + all[i] + "\n";
  return out;
}

}  // namespace

InstructionRun run_instruction_counts(const InstructionSettings& s) {
  const auto t0 = std::chrono::steady_clock::now();
  if (!fs::exists(s.driver))
    throw std::runtime_error("instruction counts: " + s.driver +
                             " not found (build the perf_gate_count target; it needs valgrind's "
                             "valgrind/callgrind.h)");
  if (std::system((quoted(s.valgrind) + " --version >/dev/null 2>&1").c_str()) != 0)
    throw std::runtime_error("instruction counts: '" + s.valgrind +
                             "' does not run (install valgrind, or leave the part out: --only "
                             "without 'instructions')");
  std::string dir_template = (fs::temp_directory_path() / "perf_gate_callgrind.XXXXXX").string();
  if (!mkdtemp(dir_template.data()))
    throw std::runtime_error("instruction counts: cannot create a temporary directory");
  const fs::path dir = dir_template;
  struct Cleanup {
    fs::path d;
    ~Cleanup() {
      std::error_code ec;
      fs::remove_all(d, ec);
    }
  } cleanup{dir};

  std::string cmd = quoted(s.valgrind) +
                    " --tool=callgrind --instr-atstart=no --collect-atstart=no"
                    " --callgrind-out-file=" + quoted((dir / "cg.out").string()) + " " +
                    quoted(s.driver) + " --config " + quoted(s.config);
  if (!s.variants.empty()) cmd += " --variants " + quoted(s.variants);
  for (const auto& [region, n] : s.inject) cmd += " --inject " + quoted(region + "=" + std::to_string(n));
  const fs::path log = dir / "valgrind.log";
  cmd += " >" + quoted((dir / "driver.out").string()) + " 2>" + quoted(log.string());
  const int rc = std::system(cmd.c_str());
  if (rc != 0)
    throw std::runtime_error("instruction counts: valgrind + perf_gate_count failed (status " +
                             std::to_string(WIFEXITED(rc) ? WEXITSTATUS(rc) : rc) + "):\n" +
                             tail_of(log, 15) + tail_of(dir / "driver.out", 5));
  InstructionRun run;
  run.config = s.config;
  {
    std::ifstream out(dir / "driver.out");
    for (std::string l; std::getline(out, l);)
      if (l.rfind("unavailable ", 0) == 0) run.notes.push_back("variant " + l.substr(12) + " not counted: valgrind's CPU lacks it");
  }
  // Dumps cg.out.1, cg.out.2, ... in the order of the regions.
  std::vector<std::pair<int, fs::path>> dumps;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("cg.out.", 0) == 0) dumps.push_back({std::atoi(name.c_str() + 7), e.path()});
  }
  std::sort(dumps.begin(), dumps.end());
  for (const auto& [n, path] : dumps) {
    std::ifstream in(path);
    std::stringstream text;
    text << in.rdbuf();
    if (auto c = parse_callgrind_dump(text.str())) run.counts.push_back(*c);
  }
  if (run.counts.empty())
    throw std::runtime_error("instruction counts: callgrind wrote no region dumps:\n" + tail_of(log, 15));
  run.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return run;
}

}  // namespace fewha::gate
