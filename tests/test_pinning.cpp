// Thread pinning (core/threads.hpp): only the CPU set the process inherited is used, the OpenMP
// runtime's binding is kept when OMP_PLACES is set, and --no-pin leaves the threads unbound. The
// inherited set is the process's own, so the command-line checks run the real binaries
// (FEWHA_CLI, bench_fewha) under taskset, with OMP_PLACES / OMP_PROC_BIND cleared unless a test
// sets them.
#include <gtest/gtest.h>
#include <sched.h>
#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/npy.hpp"
#include "core/system.hpp"
#include "core/threads.hpp"
#include "tests/file_test_support.hpp"

namespace fewha {
namespace {

namespace fs = std::filesystem;

using testing::slurp;

std::vector<std::string> lines_starting_with(const std::string& text, const std::string& prefix) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  for (std::string line; std::getline(ss, line);)
    if (line.rfind(prefix, 0) == 0) out.push_back(line);
  return out;
}

// The PUs this test process may run on (sched_getaffinity of the calling thread).
std::vector<int> allowed_pus_of_this_thread() {
  cpu_set_t set;
  CPU_ZERO(&set);
  std::vector<int> pus;
  if (sched_getaffinity(0, sizeof set, &set) != 0) return pus;
  for (int i = 0; i < CPU_SETSIZE; ++i)
    if (CPU_ISSET(i, &set)) pus.push_back(i);
  return pus;
}

// ---- In the test process --------------------------------------------------------------------

TEST(MachineTopology, AllowedCoresAndPusAreWithinTheMachine) {
  const MachineTopology& m = machine_topology();
  EXPECT_GE(m.allowed_cores, 1);
  EXPECT_LE(m.allowed_cores, m.physical_cores);
  EXPECT_GE(m.allowed_pus, m.allowed_cores);
  EXPECT_LE(m.allowed_pus, m.hardware_threads);
}

class InProcessPinning : public ::testing::Test {
 protected:
  void SetUp() override {
    if (pinning() == Pinning::openmp_runtime)
      GTEST_SKIP() << "OMP_PLACES or OMP_PROC_BIND is set: the OpenMP runtime binds here";
    saved_threads_ = thread_count();
  }
  void TearDown() override {
    set_pinning(true);
    set_threads(saved_threads_);
  }
  int saved_threads_ = 1;
};

TEST_F(InProcessPinning, OneLinePerThreadOnAllowedCoresOversubscribedBeyondThem) {
  const int cores = machine_topology().allowed_cores;
  for (int n : {1, cores, cores + 1}) {
    const std::vector<std::string> lines = set_threads(n);
    ASSERT_EQ(lines.size(), static_cast<std::size_t>(n));
    for (int t = 0; t < n; ++t) {
      const std::string& line = lines[static_cast<std::size_t>(t)];
      EXPECT_EQ(line.rfind("thread " + std::to_string(t) + " -> core ", 0), 0u) << line;
      EXPECT_EQ(line.find("(oversubscribed)") != std::string::npos, n > cores) << line;
    }
  }
}

TEST_F(InProcessPinning, PinningOffGivesEveryThreadTheInheritedSetBack) {
  const std::size_t inherited = allowed_pus_of_this_thread().size();
  set_threads(2);  // pins this thread to one PU
  set_pinning(false);
  EXPECT_EQ(pinning(), Pinning::off);
  for (const std::string& line : set_threads(2)) {
    EXPECT_NE(line.find("(pinning off)"), std::string::npos) << line;
    if (inherited > 1) {
      EXPECT_NE(line.find(" -> unbound"), std::string::npos) << line;
    }
  }
  EXPECT_EQ(allowed_pus_of_this_thread().size(), inherited) << "the master thread stayed pinned";
}

TEST(SetThreads, RefusesZeroThreads) { EXPECT_THROW(set_threads(0), std::invalid_argument); }

// ---- The binaries ---------------------------------------------------------------------------

struct ProgramRun {
  int code = -1;
  std::string out, err;
};

class PinnedBinaries : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string templ = (fs::temp_directory_path() / "fewha_test_pinning_XXXXXX").string();
    ASSERT_NE(mkdtemp(templ.data()), nullptr) << "mkdtemp failed";
    dir_ = templ;
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  // Runs `ENV PREFIX BINARY ARGS` with OMP_PLACES / OMP_PROC_BIND cleared, then `env_assignments`.
  ProgramRun run(const std::string& env_assignments, const std::string& prefix, const fs::path& binary,
          const std::string& args) const {
    const fs::path out = dir_ / "stdout.txt", err = dir_ / "stderr.txt";
    const std::string cmd = "env -u OMP_PLACES -u OMP_PROC_BIND " + env_assignments + " " +
                            prefix + " '" + binary.string() + "' " + args + " >'" +
                            out.string() + "' 2>'" + err.string() + "'";
    const int status = std::system(cmd.c_str());
    ProgramRun r;
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = slurp(out);
    r.err = slurp(err);
    return r;
  }

  // `fewha op apply-M` on the tiny configuration (a zero input) with EXTRA options.
  ProgramRun fewha_op(const std::string& env_assignments, const std::string& prefix,
               const std::string& extra) const {
    static const System sys = build_system(load_config("tiny"));
    const std::string in = (dir_ / "c.npy").string();
    const std::vector<double> zeros(sys.n_coeffs, 0.0);
    write_npy(in, {sys.n_coeffs}, zeros.data());
    return run(env_assignments, prefix, FEWHA_CLI,
               "op apply-M --config tiny --in '" + in + "' --out '" + (dir_ / "out.npy").string() +
                   "' --show-binding " + extra);
  }

  // One PU of this process for taskset: the last, so that it is not PU 0 on most machines.
  // Skips without taskset or with a single PU (nothing to restrict).
  bool pick_single_pu(int& pu) const {
    const std::vector<int> pus = allowed_pus_of_this_thread();
    if (std::system("command -v taskset >/dev/null 2>&1") != 0) return false;
    if (pus.size() < 2) return false;
    pu = pus.back();
    return true;
  }

  fs::path dir_;
};

TEST_F(PinnedBinaries, UnderTasksetEveryThreadIsOnTheOneAllowedPuAndTwoAreOversubscribed) {
  int pu = 0;
  if (!pick_single_pu(pu)) GTEST_SKIP() << "needs taskset and at least 2 PUs";
  const ProgramRun r = fewha_op("", "taskset -c " + std::to_string(pu), "--threads 2");
  ASSERT_EQ(r.code, 0) << r.err;
  const std::vector<std::string> lines = lines_starting_with(r.err, "binding: thread ");
  ASSERT_EQ(lines.size(), 2u) << r.err;
  const std::regex pu_named(R"(PUs? ([0-9][0-9,-]*))");
  for (const std::string& line : lines) {
    std::smatch m;
    ASSERT_TRUE(std::regex_search(line, m, pu_named)) << line;
    EXPECT_EQ(m[1].str(), std::to_string(pu)) << line;
    EXPECT_EQ(line.find("PUs"), std::string::npos) << line;
    EXPECT_NE(line.find("(oversubscribed)"), std::string::npos) << line;
  }
}

TEST_F(PinnedBinaries, WithOmpPlacesTheRuntimesBindingIsKeptAndNamed) {
  int pu = 0;
  if (!pick_single_pu(pu)) GTEST_SKIP() << "needs taskset and at least 2 PUs";
  const ProgramRun r = fewha_op("OMP_PLACES=cores", "taskset -c " + std::to_string(pu), "--threads 2");
  ASSERT_EQ(r.code, 0) << r.err;
  const std::vector<std::string> lines = lines_starting_with(r.err, "binding: thread ");
  ASSERT_EQ(lines.size(), 2u) << r.err;
  for (const std::string& line : lines) {
    EXPECT_NE(line.find("-> PU " + std::to_string(pu) + " "), std::string::npos) << line;
    EXPECT_NE(line.find("(OpenMP runtime's binding: OMP_PLACES=cores)"), std::string::npos)
        << line;
    EXPECT_EQ(line.find(" core "), std::string::npos) << "pinned by us: " << line;
    EXPECT_NE(line.find("(oversubscribed)"), std::string::npos) << line;
  }
}

TEST_F(PinnedBinaries, NoPinLeavesTheThreadsUnbound) {
  if (allowed_pus_of_this_thread().size() < 2) GTEST_SKIP() << "one PU: every thread is on it";
  const ProgramRun r = fewha_op("", "", "--threads 2 --no-pin");
  ASSERT_EQ(r.code, 0) << r.err;
  const std::vector<std::string> lines = lines_starting_with(r.err, "binding: thread ");
  ASSERT_EQ(lines.size(), 2u) << r.err;
  for (const std::string& line : lines)
    EXPECT_NE(line.find(" -> unbound (pinning off)"), std::string::npos) << line;
}

TEST_F(PinnedBinaries, NoPinIsInTheHelpOfTheSubcommands) {
  for (const std::string sub : {"op", "reconstruct", "sim"}) {
    const ProgramRun r = run("", "", FEWHA_CLI, sub + " --help");
    EXPECT_EQ(r.code, 0) << sub << ": " << r.err;
    EXPECT_NE(r.out.find("--no-pin"), std::string::npos) << sub << ":\n" << r.out;
  }
}

fs::path bench_fewha() { return fs::path(FEWHA_CLI).parent_path() / "bench" / "bench_fewha"; }

TEST_F(PinnedBinaries, BenchFewhaUnderTasksetWarnsAndMarksTwoThreadsOversubscribed) {
  int pu = 0;
  if (!pick_single_pu(pu)) GTEST_SKIP() << "needs taskset and at least 2 PUs";
  if (!fs::exists(bench_fewha())) GTEST_SKIP() << bench_fewha() << " not built";
  const ProgramRun r = run("", "taskset -c " + std::to_string(pu), bench_fewha(),
                    "--config tiny --variant scalar --threads 1,2 --iters 1 --frames 2 "
                    "--warmup 0 --no-plots --show-binding --out '" +
                        (dir_ / "results").string() + "'");
  ASSERT_EQ(r.code, 0) << r.out << r.err;
  EXPECT_EQ(r.err.rfind("warning: 2 threads on 1 allowed cores: rows with more threads than "
                        "cores are oversubscribed\n", 0),
            0u)
      << "the warning comes first:\n" << r.err;
  const std::vector<std::string> runs = lines_starting_with(r.out, "run ");
  ASSERT_FALSE(runs.empty()) << r.out;
  for (const std::string& line : runs) {
    if (line.find("scalar, 2 threads") != std::string::npos) {
      EXPECT_NE(line.find("oversubscribed"), std::string::npos) << line;
    } else if (line.find("scalar, 1 thread,") != std::string::npos) {
      EXPECT_EQ(line.find("oversubscribed"), std::string::npos) << line;
    }
  }
  for (const std::string& line : lines_starting_with(r.out, "  thread "))
    EXPECT_NE(line.find("(PU " + std::to_string(pu) + ")"), std::string::npos) << line;
  EXPECT_NE(r.out.find("binding for 2 threads:"), std::string::npos) << r.out;
}

TEST_F(PinnedBinaries, BenchFewhaHelpDocumentsNoPin) {
  if (!fs::exists(bench_fewha())) GTEST_SKIP() << bench_fewha() << " not built";
  const ProgramRun r = run("", "", bench_fewha(), "--help");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("--no-pin"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("OMP_PLACES"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace fewha
