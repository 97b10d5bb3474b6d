#include "roofline/machine_info.hpp"

#include <unistd.h>

#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <mutex>
#include <stdexcept>
#include <vector>

#include "core/atomic_file.hpp"
#include "core/external_program.hpp"
#include "core/threads.hpp"
#include "fewha_build_info.hpp"  // generated at every build (cmake/build_info.cmake)
#include "variants/registry.hpp"

namespace fewha {

namespace {
std::string isa_text() {
  std::string s;
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx2")) s += "avx2 ";
  if (__builtin_cpu_supports("fma")) s += "fma ";
  if (__builtin_cpu_supports("avx512f")) s += "avx512f ";
  if (!s.empty()) s.pop_back();
  return s.empty() ? "sse2" : s;
}

// The ISA the library itself was compiled for (FEWHA_NATIVE adds -march=native outside
// FEWHA_CXX_FLAGS); the intrinsic variant files always get -mavx2 -mfma on top.
std::string compiled_isa() {
#if defined(__AVX512F__)
  return "avx512f (-march)";
#elif defined(__AVX2__)
  return "avx2 (-march)";
#else
  return "x86-64 baseline (sse2)";
#endif
}

std::string bytes_text(long long b) {
  if (b >= (1ll << 20) && b % (1ll << 20) == 0) return std::to_string(b >> 20) + " MiB";
  if (b >= 1024 && b % 1024 == 0) return std::to_string(b >> 10) + " KiB";
  return std::to_string(b) + " B";
}

std::string trimmed(const std::string& s) {
  const auto b = s.find_first_not_of(" \t"), e = s.find_last_not_of(" \t");
  return b == std::string::npos ? "" : s.substr(b, e - b + 1);
}

// The 1, 5 and 15 minute load averages (empty if the system does not tell).
std::vector<double> load_average() {
  double l[3] = {0, 0, 0};
  if (getloadavg(l, 3) != 3) return {};
  return {l[0], l[1], l[2]};
}

struct RunStart {
  std::string program, command_line, date_utc;
  std::vector<double> load;
};

std::mutex g_run_mutex;
RunStart* g_run = nullptr;  // set once, never freed (lives until exit)

const RunStart& run_start() {
  std::lock_guard<std::mutex> lock(g_run_mutex);
  if (!g_run) g_run = new RunStart{"", "", utc_timestamp(), load_average()};
  return *g_run;
}

std::string load_text(const std::vector<double>& l) {
  if (l.empty()) return "?";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f", l[0]);
  return buf;
}
}  // namespace

std::string short_hostname() {
  char buf[256] = {};
  if (gethostname(buf, sizeof buf - 1) != 0 || buf[0] == '\0') return "unknown-host";
  std::string host(buf);
  const std::size_t dot = host.find('.');
  return dot == std::string::npos ? host : host.substr(0, dot);
}

std::string utc_timestamp() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string default_results_dir() {
  return (std::filesystem::current_path() / "fewha-results" / short_hostname()).string();
}

void prepare_results_dir(const std::string& dir, const std::string& option) {
  check_output_directory(dir, option, true);  // the one output check (core/atomic_file.hpp)
}

std::string compiler_id() {
#if defined(__clang__)
  return "Clang " + std::to_string(__clang_major__) + "." + std::to_string(__clang_minor__) + "." +
         std::to_string(__clang_patchlevel__);
#elif defined(__GNUC__)
  return "GCC " + std::to_string(__GNUC__) + "." + std::to_string(__GNUC_MINOR__) + "." +
         std::to_string(__GNUC_PATCHLEVEL__);
#else
  return std::string("unknown ") + __VERSION__;
#endif
}

std::string build_commit() { return FEWHA_BUILD_COMMIT; }
bool build_commit_dirty() { return FEWHA_BUILD_COMMIT_DIRTY != 0; }

void begin_run_record(const std::string& program, int argc, const char* const* argv) {
  std::vector<std::string> args(argv, argv + argc);
  RunStart* r = new RunStart{program, printable_command(args), utc_timestamp(), load_average()};
  std::lock_guard<std::mutex> lock(g_run_mutex);
  delete g_run;
  g_run = r;
}

nlohmann::json machine_json() {
  const RunStart& run = run_start();
  const MachineTopology& m = machine_topology();
  nlohmann::json caches = nlohmann::json::object();
  for (const auto& [name, bytes] : m.caches) caches[name] = bytes;
  nlohmann::json vars = nlohmann::json::array();
  for (const VariantInfo& v : variants())
    vars.push_back({{"name", v.name}, {"description", v.description}, {"available", v.available},
                    {"missing_cpu_feature", v.missing_feature}});
  return {{"schema", "fewha-run-record"},
          {"schema_version", kRunRecordSchemaVersion},
          {"program", run.program},
          {"command_line", run.command_line},
          {"host", short_hostname()},
          {"cpu_model", trimmed(m.cpu_model)},
          {"physical_cores", m.physical_cores},
          {"hardware_threads", m.hardware_threads},
          {"allowed_cores", m.allowed_cores},  // of the CPU set this process inherited
          {"caches_bytes_per_instance", caches},
          {"isa", isa_text()},
          {"library_compiled_for", compiled_isa()},
          {"variants", vars},
          {"compiler", compiler_id()},
          {"flags", trimmed(FEWHA_CXX_FLAGS)},
          {"commit", build_commit()},
          {"commit_dirty", build_commit_dirty()},
          {"date_utc", run.date_utc},
          {"load_average_start", run.load},
          {"load_average_end", load_average()}};
}

std::string machine_markdown() {
  const RunStart& run = run_start();
  const MachineTopology& m = machine_topology();
  std::string caches;
  for (const auto& [name, bytes] : m.caches)
    caches += (caches.empty() ? "" : ", ") + name + " " + bytes_text(bytes);
  std::string s = "host `" + short_hostname() + "`, " + trimmed(m.cpu_model) + " (" +
                  std::to_string(m.physical_cores) + " cores, " + caches + "; " + isa_text() +
                  "), " + compiler_id() + ", flags `" + trimmed(FEWHA_CXX_FLAGS) +
                  "` (library ISA: " + compiled_isa() + "), commit `" + build_commit() + "`" +
                  (build_commit_dirty() ? " (dirty)" : "") + ", " + run.date_utc +
                  ", load average " + load_text(run.load) + " at the start, " +
                  load_text(load_average()) + " at the end";
  if (!run.command_line.empty()) s += ", command `" + run.command_line + "`";
  return s;
}

}  // namespace fewha
