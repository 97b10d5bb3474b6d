#include "roofline/machine_info.hpp"

#include <unistd.h>

#include <ctime>
#include <filesystem>

#include "core/threads.hpp"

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
  const std::string dir = std::string(FEWHA_SOURCE_DIR) + "/results/" + short_hostname();
  std::filesystem::create_directories(dir);
  return dir;
}

std::string trimmed(const std::string& s) {
  const auto b = s.find_first_not_of(" \t"), e = s.find_last_not_of(" \t");
  return b == std::string::npos ? "" : s.substr(b, e - b + 1);
}

nlohmann::json machine_json() {
  const MachineTopology& m = machine_topology();
  nlohmann::json caches = nlohmann::json::object();
  for (const auto& [name, bytes] : m.caches) caches[name] = bytes;
  return {{"host", short_hostname()},
          {"cpu_model", trimmed(m.cpu_model)},
          {"physical_cores", m.physical_cores},
          {"hardware_threads", m.hardware_threads},
          {"allowed_cores", m.allowed_cores},  // of the CPU set this process inherited
          {"caches_bytes_per_instance", caches},
          {"isa", isa_text()},
          {"compiler", __VERSION__},
          {"flags", FEWHA_CXX_FLAGS},
          {"library_compiled_for", compiled_isa()},
          {"commit", FEWHA_GIT_COMMIT},
          {"date_utc", utc_timestamp()}};
}

std::string machine_markdown() {
  const MachineTopology& m = machine_topology();
  std::string caches;
  for (const auto& [name, bytes] : m.caches)
    caches += (caches.empty() ? "" : ", ") + name + " " + bytes_text(bytes);
  return "host `" + short_hostname() + "`, " + trimmed(m.cpu_model) + " (" +
         std::to_string(m.physical_cores) + " cores, " + caches + "; " + isa_text() +
         "), compiler " + __VERSION__ + ", flags `" + FEWHA_CXX_FLAGS + "` (library ISA: " + compiled_isa() + "), commit `" +
         FEWHA_GIT_COMMIT + "`, " + utc_timestamp();
}

}  // namespace fewha
