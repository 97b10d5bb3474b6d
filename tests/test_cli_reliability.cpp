// The programs as a hostile user runs them (docs/reliability.md, "Outputs" and "Command-line
// numbers"): every floating-point option refuses NaN and Inf by name, an output that is an input
// is refused, an unwritable output is refused before any computation, outputs onto links and
// FIFOs keep what is there, and SIGTERM while writing exits with 128 + 15 leaving no temporary.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/config.hpp"
#include "core/npy.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "sim/model_stream.hpp"
#include "tests/file_test_support.hpp"

namespace fewha {
namespace {

namespace fs = std::filesystem;

struct Result {
  int code = -1;
  std::string out, err;
  double seconds = 0;
};

using testing::slurp;

class CliReliability : public testing::TempDirTest {
 protected:

  // Runs `PROGRAM ARGS` (a binary path) with stdout and stderr captured.
  Result run(const std::string& program, const std::string& args) const {
    const std::string out = path("stdout.txt"), err = path("stderr.txt");
    const std::string cmd = "'" + program + "' " + args + " >'" + out + "' 2>'" + err + "'";
    const auto start = std::chrono::steady_clock::now();
    const int status = std::system(cmd.c_str());
    Result r;
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = slurp(out);
    r.err = slurp(err);
    return r;
  }
  Result fewha(const std::string& args) const { return run(FEWHA_CLI, args); }

  // Frame 0 of the model stream of config tiny as a (1, n_slopes) float32 file.
  std::string write_slopes(const std::string& name) const {
    const System sys = build_system(load_config("tiny"));
    ModelSlopeStream stream(sys, ModelStreamOptions{});
    std::vector<float> s(sys.n_slopes);
    stream.open_loop_slopes(0, s.data());
    write_npy(path(name), {1, sys.n_slopes}, s.data());
    return path(name);
  }

  // Names in the test directory other than the captured stdout / stderr.
  std::vector<std::string> outputs() const {
    std::vector<std::string> n;
    for (const auto& e : fs::directory_iterator(dir_)) {
      const std::string name = e.path().filename().string();
      if (name != "stdout.txt" && name != "stderr.txt") n.push_back(name);
    }
    std::sort(n.begin(), n.end());
    return n;
  }

};

TEST_F(CliReliability, EveryFloatingPointOptionRefusesNonFiniteValuesByName) {
  struct Case {
    std::string program, args, option;
    bool is_nan = true;
  };
  const std::string in = write_slopes("s.npy"), out = path("never.npy");
  std::vector<Case> cases;
  for (const std::string bad : {"nan", "NaN", "-nan", "inf", "-inf"}) {
    const bool is_nan = bad.find("nan") != std::string::npos || bad == "NaN";
    cases.push_back(
        {FEWHA_CLI,
         "reconstruct --config tiny --slopes '" + in + "' --out '" + out + "' --gain " + bad,
         "--gain", is_nan});
    cases.push_back({FEWHA_CLI,
                     "op solve --config tiny --in '" + in + "' --out '" + out + "' --tol " + bad,
                     "--tol", is_nan});
  }
#ifdef FEWHA_SOAK
  cases.push_back(
      {FEWHA_SOAK, "--frames 10 --out '" + path("soak") + "' --slow-factor nan", "--slow-factor"});
  cases.push_back(
      {FEWHA_SOAK, "--frames 10 --out '" + path("soak") + "' --max-drift NaN", "--max-drift"});
  cases.push_back({FEWHA_SOAK, "--frames 10 --out '" + path("soak") + "' --saturation-limit inf",
                   "--saturation-limit", false});
#endif
#ifdef FEWHA_ROOFLINE
  cases.push_back(
      {FEWHA_ROOFLINE, "--out '" + path("r.json") + "' --sample-seconds -nan", "--sample-seconds"});
  cases.push_back(
      {FEWHA_ROOFLINE, "--out '" + path("r.json") + "' --dram-cap-mb inf", "--dram-cap-mb", false});
#endif
#ifdef FEWHA_PERF_GATE
  cases.push_back(
      {FEWHA_PERF_GATE, "--json '" + path("g.json") + "' --fraction nan", "--fraction"});
#endif
  for (const Case& c : cases) {
    const Result r = run(c.program, c.args);
    EXPECT_NE(r.code, 0) << c.program << " " << c.args;
    // NaN passes CLI11's Range checks, so the finite validator names it; an infinity may meet
    // an option's own Range first, which refuses it by name as well.
    const bool named = r.err.find(c.option + ": must be a finite number") != std::string::npos ||
                       r.err.find(c.option + ": Value ") != std::string::npos;
    EXPECT_TRUE(named) << c.program << " " << c.args << "\nstderr: " << r.err;
    if (c.is_nan) {
      EXPECT_NE(r.err.find(c.option + ": must be a finite number"), std::string::npos) << r.err;
    }
    EXPECT_LT(r.seconds, 20.0) << "refused only after computing: " << c.args;
  }
  EXPECT_EQ(outputs(), std::vector<std::string>{"s.npy"});
}

TEST_F(CliReliability, FiniteValuesStillAccepted) {
  const std::string in = write_slopes("s.npy");
  const Result r = fewha("reconstruct --config tiny --slopes '" + in + "' --out '" + path("a.npy") +
                         "' --gain 5e-1");
  EXPECT_EQ(r.code, 0) << r.err;
}

TEST_F(CliReliability, AnOutputThatIsAnInputIsRefusedAndTheInputKept) {
  const std::string in = write_slopes("s.npy");
  fs::create_symlink(in, path("alias.npy"));
  const std::string before = slurp(in);
  struct Case {
    std::string args, expected;
  };
  const std::vector<Case> cases = {
      {"reconstruct --config tiny --slopes '" + in + "' --out '" + in + "'",
       "--out " + in + ": is the same file as --slopes"},
      {"reconstruct --config tiny --slopes '" + in + "' --out '" + path("alias.npy") + "'",
       "is the same file as --slopes"},
      {"reconstruct --config tiny --slopes '" + in + "' --out '" + path("a.npy") +
           "' --residuals '" + in + "'",
       "--residuals " + in + ": is the same file as --slopes"},
      {"op noise-weight --config tiny --in '" + in + "' --out '" + in + "'",
       "--out " + in + ": is the same file as --in"},
      {"op noise-weight --config tiny --in '" + in + "' --out '" + path("./s.npy") + "'",
       "is the same file as --in"},
  };
  for (const Case& c : cases) {
    const Result r = fewha(c.args);
    EXPECT_NE(r.code, 0) << c.args;
    EXPECT_NE(r.err.find(c.expected), std::string::npos) << c.args << "\nstderr: " << r.err;
  }
#ifdef FEWHA_PERF_GATE
  const std::string baseline = path("baseline.json");
  std::ofstream(baseline) << "{}\n";
  const Result gate =
      run(FEWHA_PERF_GATE, "--json '" + baseline + "' --baseline '" + baseline + "'");
  EXPECT_NE(gate.code, 0);
  EXPECT_NE(gate.err.find("--json " + baseline + ": is the same file as --baseline"),
            std::string::npos)
      << gate.err;
  EXPECT_LT(gate.seconds, 20.0) << "refused only after measuring";
  EXPECT_EQ(slurp(baseline), "{}\n");
#endif
  EXPECT_EQ(slurp(in), before) << "the input was overwritten";
  EXPECT_TRUE(fs::is_symlink(path("alias.npy")));
}

TEST_F(CliReliability, UnwritableOutputsAreRefusedBeforeAnyComputation) {
  const std::string in = write_slopes("s.npy");
  fs::create_directory(path("d"));
  struct Case {
    std::string program, args, expected;
  };
  std::vector<Case> cases = {
      {FEWHA_CLI, "reconstruct --config tiny --slopes '" + in + "' --out '" + path("d") + "'",
       "--out " + path("d") + ": cannot write: is a directory"},
      {FEWHA_CLI,
       "reconstruct --config tiny --slopes '" + in + "' --out '" + path("no/a.npy") + "'",
       "does not exist"},
      {FEWHA_CLI, "op noise-weight --config tiny --in '" + in + "' --out '" + path("d") + "'",
       "is a directory"},
  };
#ifdef FEWHA_ROOFLINE
  // Measuring takes about a minute: an --out that cannot be a directory must be refused at once.
  cases.push_back({FEWHA_ROOFLINE, "--out '" + in + "'", "exists and is not a directory"});
#endif
#ifdef FEWHA_SOAK
  cases.push_back(
      {FEWHA_SOAK, "--frames 100000 --out '" + in + "'", "exists and is not a directory"});
#endif
  for (const Case& c : cases) {
    const Result r = run(c.program, c.args);
    EXPECT_NE(r.code, 0) << c.args;
    EXPECT_NE(r.err.find(c.expected), std::string::npos) << c.args << "\nstderr: " << r.err;
    EXPECT_LT(r.seconds, 20.0) << "refused only after computing: " << c.args;
  }
  EXPECT_TRUE(fs::is_directory(path("d")));
  EXPECT_TRUE(fs::is_empty(path("d")));
}

TEST_F(CliReliability, OutputThroughASymbolicLinkKeepsTheLink) {
  const std::string in = write_slopes("s.npy");
  fs::create_directory(path("real"));
  fs::create_symlink(path("real/commands.npy"), path("link.npy"));
  const Result r =
      fewha("reconstruct --config tiny --slopes '" + in + "' --out '" + path("link.npy") + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(fs::is_symlink(path("link.npy")));
  EXPECT_EQ(read_npy(path("real/commands.npy")).shape.size(), 2u);
  EXPECT_EQ(outputs(), (std::vector<std::string>{"link.npy", "real", "s.npy"}));
}

// The commands go to a FIFO nobody reads yet, so the program blocks in the middle of writing
// its output; SIGTERM then ends it with status 143 and leaves only what was there.
TEST_F(CliReliability, SigtermWhileWritingExitsInterruptedAndLeavesNoTemporary) {
  const std::string in = write_slopes("s.npy");
  const std::string fifo = path("pipe");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::signal(SIGTERM, SIG_DFL);
    const std::string err = path("stderr.txt");
    std::freopen(err.c_str(), "w", stderr);
    ::execl(FEWHA_CLI, FEWHA_CLI, "reconstruct", "--config", "tiny", "--slopes", in.c_str(),
            "--out", fifo.c_str(), "--residuals", path("residuals.csv").c_str(),
            static_cast<char*>(nullptr));
    ::_exit(127);
  }
  // Wait until the run is blocked opening the FIFO (its regular output staged beside).
  bool staged = false;
  for (int i = 0; i < 600 && !staged; ++i) {
    for (const auto& e : fs::directory_iterator(dir_))
      staged |= e.path().filename().string().rfind(".residuals.csv.", 0) == 0;
    if (!staged) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(staged) << "the run never reached its output";
  ::kill(pid, SIGTERM);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status)) << "killed by the signal instead of exiting";
  EXPECT_EQ(WEXITSTATUS(status), 128 + SIGTERM);
  EXPECT_NE(slurp(path("stderr.txt")).find("interrupted by SIGTERM"), std::string::npos);
  EXPECT_EQ(outputs(), (std::vector<std::string>{"pipe", "s.npy"}))
      << "a temporary or a partial output was left";
}

// One frame of huge but finite slopes (frame 2, all slopes x 1e6): strict refuses it before any
// frame, naming the slope and the saturation limit; predict replaces the saturated WFSs and the
// health line counts them; --strict-health turns that into exit status 3.
TEST_F(CliReliability, HugeSlopesAreRefusedOrCountedNeverSilent) {
  const System sys = build_system(load_config("tiny"));
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  const int frames = 4;
  std::vector<float> s(frames * sys.n_slopes);
  for (int f = 0; f < frames; ++f) stream.open_loop_slopes(f, &s[f * sys.n_slopes]);
  for (std::size_t k = 0; k < sys.n_slopes; ++k) s[2 * sys.n_slopes + k] *= 1e6f;
  write_npy(path("huge.npy"), {std::size_t(frames), sys.n_slopes}, s.data());
  const std::string base = "reconstruct --config tiny --loop open --slopes '" + path("huge.npy") +
                           "' --out '" + path("a.npy") + "'";

  const Result strict = fewha(base);
  EXPECT_NE(strict.code, 0);
  EXPECT_NE(strict.err.find("frame 2, slope index"), std::string::npos) << strict.err;
  EXPECT_NE(strict.err.find("beyond the saturation limit"), std::string::npos) << strict.err;
  EXPECT_FALSE(fs::exists(path("a.npy")));

  const Result predict = fewha(base + " --bad-frames predict");
  EXPECT_EQ(predict.code, 0) << predict.err;
  EXPECT_NE(predict.err.find("health: 4 frames, "), std::string::npos) << predict.err;
  EXPECT_EQ(predict.err.find(" 0 with WFSs replaced"), std::string::npos)
      << "the saturated frame is counted: " << predict.err;
  EXPECT_EQ(first_non_finite(read_npy(path("a.npy"))), NpyArray::npos);

  const Result healthy = fewha("reconstruct --config tiny --loop open --strict-health --slopes '" +
                               write_slopes("ok.npy") + "' --out '" + path("b.npy") + "'");
  EXPECT_EQ(healthy.code, 0) << "a healthy run passes --strict-health: " << healthy.err;
  const Result strict_health = fewha(base + " --bad-frames predict --strict-health");
  EXPECT_EQ(strict_health.code, 3) << strict_health.err;
  EXPECT_NE(strict_health.err.find("--strict-health"), std::string::npos) << strict_health.err;
}

// Slopes so large that the noise weighting overflows float32: op noise-weight and op rhs refuse
// the input by name instead of writing Inf.
TEST_F(CliReliability, OpRefusesAnInputWhoseResultOverflows) {
  const System sys = build_system(load_config("tiny"));
  std::vector<float> s(sys.n_slopes, 3e38f);  // finite, near the float32 maximum
  s[7] = -3.4e38f;                            // the largest
  write_npy(path("big.npy"), {sys.n_slopes}, s.data());
  for (const char* op : {"noise-weight", "rhs", "solve"}) {
    const Result r = fewha(std::string("op ") + op + " --config tiny --in '" + path("big.npy") +
                           "' --out '" + path("o.npy") + "'");
    EXPECT_NE(r.code, 0) << op;
    EXPECT_NE(r.err.find("--in " + path("big.npy") + ": " + op + " of this input is not finite"),
              std::string::npos)
        << op << ": " << r.err;
    EXPECT_NE(r.err.find("at index 7"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(path("o.npy"))) << op;
  }
}

// op solve's health: a solve that does not reach --tol is reported on stderr and, with
// --strict-health, exits 3 after writing its output; the flag is refused by other operators.
TEST_F(CliReliability, OpSolveHealthAndStrictHealth) {
  const System sys = build_system(load_config("tiny"));
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  std::vector<float> s(sys.n_slopes);
  stream.open_loop_slopes(0, s.data());
  write_npy(path("s.npy"), {sys.n_slopes}, s.data());
  const std::string base =
      "op solve --config tiny --in '" + path("s.npy") + "' --out '" + path("c.npy") + "'";
  const Result ok = fewha(base + " --tol 1e-3 --strict-health");  // float32 reaches 1e-3
  EXPECT_EQ(ok.code, 0) << ok.err;
  EXPECT_NE(ok.err.find("fewha op: health: 1 solve, converged after "), std::string::npos)
      << ok.err;
  const Result short_solve = fewha(base + " --max-iters 1 --tol 1e-12 --strict-health");
  EXPECT_EQ(short_solve.code, 3) << short_solve.err;
  EXPECT_NE(short_solve.err.find("health: 1 solve, not converged after 1 iterations"),
            std::string::npos)
      << short_solve.err;
  EXPECT_NE(short_solve.err.find("--strict-health"), std::string::npos) << short_solve.err;
  EXPECT_TRUE(fs::exists(path("c.npy"))) << "the last iterate is still written";
  const Result lenient = fewha(base + " --max-iters 1 --tol 1e-12");
  EXPECT_EQ(lenient.code, 0) << lenient.err;
  const Result wrong_op = fewha("op rhs --config tiny --in '" + path("s.npy") + "' --out '" +
                                path("b.npy") + "' --strict-health");
  EXPECT_NE(wrong_op.code, 0);
  EXPECT_NE(wrong_op.err.find("--strict-health is only used by operator solve"),
            std::string::npos)
      << wrong_op.err;
}

TEST_F(CliReliability, ConfigCheckRunsTheSetUpChecks) {
  struct Case {
    std::string toml, expected;
  };
  const std::vector<Case> cases = {
      {"base = \"tiny\"\n[telescope]\ndiameter = 50000\nn_sub = 100000\n[ngs]\nn_sub = 1\n",
       "needs an estimated"},
      {"base = \"tiny\"\n[telescope]\nobstruction_ratio = 0.999\n", "no active subaperture"},
      {"base = \"tiny\"\n[lgs]\nasterism_diameter_arcsec = 3000\n", "leaves the layer grid"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const std::string file = path("c" + std::to_string(i) + ".toml");
    std::ofstream(file) << cases[i].toml;
    const Result r = fewha("config --check --config '" + file + "'");
    EXPECT_NE(r.code, 0) << cases[i].toml;
    EXPECT_EQ(r.out.find("ok:"), std::string::npos) << cases[i].toml;
    EXPECT_NE(r.err.find(cases[i].expected), std::string::npos) << cases[i].toml << r.err;
  }
  const Result ok = fewha("config --check --config tiny");
  EXPECT_EQ(ok.code, 0);
  EXPECT_EQ(ok.out, "ok: tiny\n");
}

#ifdef FEWHA_SOAK
// A soak too short for its samples has checks with nothing to judge: they fail, not pass.
TEST_F(CliReliability, SoakChecksWithoutSamplesFail) {
  const Result r = run(FEWHA_SOAK,
                       "--config tiny --variant scalar --frames 8 --recorded 8 "
                       "--sample-every 1000 --true-residual-every 1000 --out '" +
                           path("soak") + "'");
  EXPECT_EQ(r.code, 1) << r.out << r.err;
  EXPECT_NE(r.out.find("has no samples"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("soak FAILED"), std::string::npos) << r.out;
}

// The soak's health line on stderr; --strict-health exits 3 when the thresholds pass but frames
// needed recovery (here: the injected faults, each replacing a WFS by the prediction).
TEST_F(CliReliability, SoakHealthLineAndStrictHealth) {
  const std::string base = "--config tiny --variant scalar --frames 2000 "
                           "--max-rss-growth-kib 65536 --out '" + path("soak") + "'";
  const Result clean = run(FEWHA_SOAK, base + " --strict-health");
  EXPECT_EQ(clean.code, 0) << clean.out << clean.err;
  EXPECT_NE(clean.err.find("fewha_soak: health: 2000 frames, 0 skipped, 0 with WFSs replaced"),
            std::string::npos)
      << clean.err;
  const Result faults = run(FEWHA_SOAK, base + " --fault-every 500 --strict-health");
  EXPECT_EQ(faults.code, 3) << faults.out << faults.err;
  EXPECT_NE(faults.err.find("fewha_soak: health: 2000 frames, "), std::string::npos) << faults.err;
  EXPECT_EQ(faults.err.find(" 0 with WFSs replaced"), std::string::npos) << faults.err;
  EXPECT_NE(faults.err.find("fewha_soak: --strict-health: "), std::string::npos) << faults.err;
  const Result lenient = run(FEWHA_SOAK, base + " --fault-every 500");
  EXPECT_EQ(lenient.code, 0) << lenient.out << lenient.err;
}
#endif

}  // namespace
}  // namespace fewha
