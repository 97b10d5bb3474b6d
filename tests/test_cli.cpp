// The `fewha op` and `fewha reconstruct` sub-commands, run as the real binary (FEWHA_CLI) on the
// tiny configuration: output shapes, values against the library called directly, the adjoint
// relations through the command line, and the error messages (docs/cli.md).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/config_keys.hpp"
#include "core/npy.hpp"
#include "core/prior.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/tomography.hpp"
#include "sim/model_stream.hpp"

namespace fewha {
namespace {

namespace fs = std::filesystem;

const System& tiny() {
  static const System sys = build_system(load_config("tiny"));
  return sys;
}

struct CliResult {
  int code = -1;
  std::string out, err;
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A fresh temporary directory per test, removed afterwards.
class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string templ = (fs::temp_directory_path() / "fewha_test_cli_XXXXXX").string();
    ASSERT_NE(mkdtemp(templ.data()), nullptr) << "mkdtemp failed";
    dir_ = templ;
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  std::string path(const std::string& name) const { return (dir_ / name).string(); }

  // Runs `fewha ARGS` with stdout and stderr captured.
  CliResult run(const std::string& args) const {
    const std::string out = path("stdout.txt"), err = path("stderr.txt");
    const std::string cmd = std::string("'") + FEWHA_CLI + "' " + args + " >'" + out + "' 2>'" +
                            err + "'";
    const int status = std::system(cmd.c_str());
    CliResult r;
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = slurp(out);
    r.err = slurp(err);
    return r;
  }

  // Runs `fewha op NAME --config tiny --in IN --out OUT EXTRA` and expects success.
  NpyArray op(const std::string& name, const std::string& in, const std::string& extra = "") {
    const std::string out = path("out_" + name + ".npy");
    const CliResult r =
        run("op " + name + " --config tiny --in '" + in + "' --out '" + out + "' " + extra);
    EXPECT_EQ(r.code, 0) << "fewha op " << name << " " << extra << " failed:\n" << r.err;
    if (r.code != 0) return {};
    return read_npy(out);
  }

  fs::path dir_;
};

std::vector<double> random_vector(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> v(n);
  for (double& x : v) x = normal(rng);
  return v;
}

double dot(const std::vector<double>& x, const std::vector<double>& y) {
  double s = 0;
  for (std::size_t i = 0; i < x.size(); ++i) s += x[i] * y[i];
  return s;
}

double max_abs(const std::vector<double>& x) {
  double m = 0;
  for (double v : x) m = std::max(m, std::abs(v));
  return m;
}

double max_abs_diff(const std::vector<double>& x, const std::vector<double>& y) {
  double m = 0;
  for (std::size_t i = 0; i < x.size() && i < y.size(); ++i) m = std::max(m, std::abs(x[i] - y[i]));
  return m;
}

std::vector<std::size_t> shape(std::initializer_list<std::size_t> s) { return s; }

// Slopes of frame 0 of the model stream (noise included), as double.
std::vector<double> model_slopes(const System& sys) {
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  std::vector<float> s(sys.n_slopes);
  stream.open_loop_slopes(0, s.data());
  return std::vector<double>(s.begin(), s.end());
}

// ------------------------------------------------------------------------------------------
// Operators

TEST_F(Cli, DwtAndIdwtEqualTheKernelPerLayer) {
  const System& sys = tiny();
  const std::vector<double> f = random_vector(sys.n_coeffs, 1);
  write_npy(path("f.npy"), {sys.n_coeffs}, f.data());
  const NpyArray c = op("dwt", path("f.npy"));
  ASSERT_EQ(c.shape, shape({sys.n_coeffs}));
  EXPECT_EQ(c.dtype, "float64");
  std::vector<double> expected(sys.n_coeffs);
  for (const LayerGrid& l : sys.layers) {
    std::vector<double> work(kernels::dwt2_work_size(l.n));
    kernels::dwt2_forward<double>(l.n, l.levels, f.data() + l.offset, expected.data() + l.offset,
                                  work.data());
  }
  const double err = max_abs_diff(c.data, expected);
  EXPECT_LE(err, 1e-12 * max_abs(expected)) << "dwt vs kernels::dwt2_forward: max diff " << err;

  write_npy(path("c.npy"), {sys.n_coeffs}, c.data.data());
  const NpyArray back = op("idwt", path("c.npy"));
  ASSERT_EQ(back.shape, shape({sys.n_coeffs}));
  const double round_trip = max_abs_diff(back.data, f);
  EXPECT_LE(round_trip, 1e-12 * max_abs(f)) << "idwt(dwt(f)) - f: max " << round_trip;

  // One layer, float32: the output stays float32 and equals the float kernel.
  const LayerGrid& l1 = sys.layers[1];
  std::vector<float> f1(l1.size());
  for (std::size_t i = 0; i < f1.size(); ++i) f1[i] = static_cast<float>(f[l1.offset + i]);
  write_npy(path("f1.npy"), {std::size_t(l1.n), std::size_t(l1.n)}, f1.data());
  const NpyArray c1 = op("dwt", path("f1.npy"), "--layer 1");
  ASSERT_EQ(c1.shape, shape({std::size_t(l1.n), std::size_t(l1.n)}));
  EXPECT_EQ(c1.dtype, "float32");
  std::vector<float> e1(l1.size()), work(kernels::dwt2_work_size(l1.n));
  kernels::dwt2_forward<float>(l1.n, l1.levels, f1.data(), e1.data(), work.data());
  EXPECT_EQ(max_abs_diff(c1.data, std::vector<double>(e1.begin(), e1.end())), 0.0)
      << "float32 dwt --layer 1 must equal the scalar float kernel exactly";
}

TEST_F(Cli, PropagateEqualsInterpolationAndPassesTheAdjointTest) {
  const System& sys = tiny();
  const std::size_t np = sys.pupil_n;
  const std::vector<double> f = random_vector(sys.n_coeffs, 2);
  const std::vector<double> phi = random_vector(sys.pupil_size(), 3);
  write_npy(path("f.npy"), {sys.n_coeffs}, f.data());
  write_npy(path("phi.npy"), {np, np}, phi.data());
  // An LGS by label, an NGS by index.
  const int ngs = sys.n_lgs();
  for (const std::string& wfs : {std::string("lgs2"), std::to_string(ngs)}) {
    const int g = wfs == "lgs2" ? 1 : ngs;
    const NpyArray pf = op("propagate", path("f.npy"), "--wfs " + wfs);
    ASSERT_EQ(pf.shape, shape({np, np})) << "--wfs " << wfs;
    std::vector<double> expected(sys.pupil_size(), 0.0);
    for (std::size_t l = 0; l < sys.layers.size(); ++l)
      kernels::bilinear_apply_add<double>(sys.layer_to_pupil[g][l], f.data() + sys.layers[l].offset,
                                          expected.data());
    const double err = max_abs_diff(pf.data, expected);
    EXPECT_LE(err, 1e-12 * max_abs(expected)) << "propagate --wfs " << wfs << ": max diff " << err;

    const NpyArray pt = op("propagate-adjoint", path("phi.npy"), "--wfs " + wfs);
    ASSERT_EQ(pt.shape, shape({sys.n_coeffs}));
    const double lhs = dot(pf.data, phi), rhs = dot(f, pt.data);
    EXPECT_NEAR(lhs, rhs, 1e-12 * std::abs(lhs))
        << "<P f, phi> = " << lhs << " vs <f, P^T phi> = " << rhs << " for --wfs " << wfs;
  }
  // One layer: (n_1, n_1) <-> (pupil_n, pupil_n), adjoint pair again.
  const LayerGrid& l1 = sys.layers[1];
  const std::vector<double> f1(f.begin() + l1.offset, f.begin() + l1.offset + l1.size());
  write_npy(path("f1.npy"), {std::size_t(l1.n), std::size_t(l1.n)}, f1.data());
  const NpyArray p1 = op("propagate", path("f1.npy"), "--wfs NGS1 --layer 1");
  ASSERT_EQ(p1.shape, shape({np, np}));
  const NpyArray t1 = op("propagate-adjoint", path("phi.npy"), "--wfs NGS1 --layer 1");
  ASSERT_EQ(t1.shape, shape({std::size_t(l1.n), std::size_t(l1.n)}));
  const double lhs = dot(p1.data, phi), rhs = dot(f1, t1.data);
  EXPECT_NEAR(lhs, rhs, 1e-12 * std::abs(lhs)) << "layer 1: " << lhs << " vs " << rhs;
}

TEST_F(Cli, ShackHartmannLgsAndNgsWithAdjoints) {
  const System& sys = tiny();
  const std::size_t np = sys.pupil_n;
  const std::vector<double> phi = random_vector(sys.pupil_size(), 4);
  write_npy(path("phi.npy"), {np, np}, phi.data());
  // Default --wfs is 0 (an LGS); then the last NGS.
  for (int g : {0, static_cast<int>(sys.wfs.size()) - 1}) {
    const std::string extra = g == 0 ? "" : "--wfs " + sys.wfs[g].label;
    const std::size_t n = sys.wfs[g].n_slopes;
    const NpyArray s = op("sh", path("phi.npy"), extra);
    ASSERT_EQ(s.shape, shape({n})) << sys.wfs[g].label;
    std::vector<double> expected(n);
    if (sys.wfs[g].is_lgs()) {
      kernels::shack_hartmann<double>(sys.sh, phi.data(), expected.data());
    } else {
      std::vector<double> fine(2 * sys.sh.n_active());
      kernels::shack_hartmann<double>(sys.sh, phi.data(), fine.data());
      kernels::ngs_bin<double>(sys.ngs_binning, fine.data(), expected.data());
    }
    const double err = max_abs_diff(s.data, expected);
    EXPECT_LE(err, 1e-12 * max_abs(expected)) << "sh " << sys.wfs[g].label << ": " << err;

    const std::vector<double> w = random_vector(n, 5 + g);
    write_npy(path("w.npy"), {n}, w.data());
    const NpyArray t = op("sh-adjoint", path("w.npy"), extra);
    ASSERT_EQ(t.shape, shape({np, np}));
    const double lhs = dot(s.data, w), rhs = dot(phi, t.data);
    EXPECT_NEAR(lhs, rhs, 1e-12 * std::abs(lhs))
        << "<Gamma phi, w> vs <phi, Gamma^T w> for " << sys.wfs[g].label;
  }
}

TEST_F(Cli, NoiseWeightAllAndOneSensor) {
  const System& sys = tiny();
  const std::vector<double> s = random_vector(sys.n_slopes, 6);
  write_npy(path("s.npy"), {sys.n_slopes}, s.data());
  const NpyArray w = op("noise-weight", path("s.npy"));
  ASSERT_EQ(w.shape, shape({sys.n_slopes}));
  Tomography<double> tomo(sys, make_prior(sys), sys.config.reconstructor.alpha,
                          reference_kernels<double>());
  std::vector<double> expected(sys.n_slopes);
  tomo.noise_weight(s.data(), expected.data());
  const double err = max_abs_diff(w.data, expected);
  EXPECT_LE(err, 1e-12 * max_abs(expected)) << "noise-weight vs Tomography: " << err;

  const WavefrontSensor& lgs = sys.wfs[1];
  const std::vector<double> s1(s.begin() + lgs.slope_offset,
                               s.begin() + lgs.slope_offset + lgs.n_slopes);
  write_npy(path("s1.npy"), {s1.size()}, s1.data());
  const NpyArray w1 = op("noise-weight", path("s1.npy"), "--wfs 1");
  ASSERT_EQ(w1.shape, shape({s1.size()}));
  const std::vector<double> e1(expected.begin() + lgs.slope_offset,
                               expected.begin() + lgs.slope_offset + lgs.n_slopes);
  EXPECT_LE(max_abs_diff(w1.data, e1), 1e-12 * max_abs(e1));
}

TEST_F(Cli, ApplyMAndRhsEqualTheTomography) {
  const System& sys = tiny();
  const std::vector<double> prior = make_prior(sys);
  const double alpha = sys.config.reconstructor.alpha;
  const std::vector<double> c = random_vector(sys.n_coeffs, 7);
  write_npy(path("c.npy"), {sys.n_coeffs}, c.data());
  const NpyArray mc = op("apply-M", path("c.npy"));
  ASSERT_EQ(mc.shape, shape({sys.n_coeffs}));
  Tomography<double> tomo(sys, prior, alpha, reference_kernels<double>());
  std::vector<double> expected(sys.n_coeffs);
  tomo.apply_M(c.data(), expected.data());
  double err = max_abs_diff(mc.data, expected);
  EXPECT_LE(err, 1e-12 * max_abs(expected)) << "apply-M vs Tomography<double>: " << err;

  // float32 through the scalar variant equals Tomography<float> on the same kernels.
  const std::vector<float> cf(c.begin(), c.end());
  write_npy(path("cf.npy"), {sys.n_coeffs}, cf.data());
  const NpyArray mcf = op("apply-M", path("cf.npy"), "--variant scalar");
  EXPECT_EQ(mcf.dtype, "float32");
  Tomography<float> tomo_f(sys, prior, alpha, reference_kernels<float>());
  std::vector<float> ef(sys.n_coeffs);
  tomo_f.apply_M(cf.data(), ef.data());
  EXPECT_EQ(max_abs_diff(mcf.data, std::vector<double>(ef.begin(), ef.end())), 0.0);

  const std::vector<double> s = model_slopes(sys);
  write_npy(path("s.npy"), {sys.n_slopes}, s.data());
  const NpyArray b = op("rhs", path("s.npy"));
  ASSERT_EQ(b.shape, shape({sys.n_coeffs}));
  std::vector<double> eb(sys.n_coeffs);
  tomo.rhs(s.data(), eb.data());
  err = max_abs_diff(b.data, eb);
  EXPECT_LE(err, 1e-12 * max_abs(eb)) << "rhs vs Tomography<double>: " << err;
}

TEST_F(Cli, SolveReachesTheToleranceAndWritesNodalLayers) {
  const System& sys = tiny();
  const std::vector<double> s = model_slopes(sys);
  write_npy(path("s.npy"), {sys.n_slopes}, s.data());
  const double tol = 1e-8;
  char extra[256];
  // The Jacobi-preconditioned M of tiny needs 1415 iterations for 1e-8 here (condition ~8e5).
  std::snprintf(extra, sizeof extra, "--tol %g --max-iters 5000 --nodal-out '%s'", tol,
                path("nodal.npy").c_str());
  const NpyArray c = op("solve", path("s.npy"), extra);
  ASSERT_EQ(c.shape, shape({sys.n_coeffs}));
  Tomography<double> tomo(sys, make_prior(sys), sys.config.reconstructor.alpha,
                          reference_kernels<double>());
  std::vector<double> b(sys.n_coeffs), mc(sys.n_coeffs), r(sys.n_coeffs);
  tomo.rhs(s.data(), b.data());
  tomo.apply_M(c.data.data(), mc.data());
  for (std::size_t i = 0; i < r.size(); ++i) r[i] = mc[i] - b[i];
  const double rel = std::sqrt(dot(r, r) / dot(b, b));
  EXPECT_LE(rel, tol) << "|M c - b| / |b| = " << rel;
  EXPECT_GT(max_abs(c.data), 0.0);

  const NpyArray nodal = read_npy(path("nodal.npy"));
  ASSERT_EQ(nodal.shape, shape({sys.n_coeffs}));
  std::vector<double> expected(sys.n_coeffs);
  tomo.wavelet_to_nodal(c.data.data(), expected.data());
  EXPECT_LE(max_abs_diff(nodal.data, expected), 1e-12 * max_abs(expected));

  // float32: the residual, measured in double, still meets a float-sized tolerance.
  const std::vector<float> sf(s.begin(), s.end());
  write_npy(path("sf.npy"), {sys.n_slopes}, sf.data());
  const NpyArray cf = op("solve", path("sf.npy"), "--tol 1e-4");
  ASSERT_EQ(cf.dtype, "float32");
  tomo.apply_M(cf.data.data(), mc.data());
  for (std::size_t i = 0; i < r.size(); ++i) r[i] = mc[i] - b[i];
  const double rel_f = std::sqrt(dot(r, r) / dot(b, b));
  EXPECT_LE(rel_f, 2e-4) << "float32 solve: |M c - b| / |b| = " << rel_f;

  // Too few iterations: the result is still written, with the residual and a warning.
  const CliResult few = run("op solve --config tiny --in '" + path("s.npy") + "' --out '" +
                            path("few.npy") + "' --max-iters 3");
  EXPECT_EQ(few.code, 0) << few.err;
  EXPECT_NE(few.out.find("solve: 3 PCG iterations (Jacobi), relative residual"), std::string::npos)
      << few.out;
  EXPECT_NE(few.err.find("warning: not converged"), std::string::npos) << few.err;
  EXPECT_TRUE(fs::exists(path("few.npy")));
}

TEST_F(Cli, SolveMonitorPrintsOneLinePerIteration) {
  const System& sys = tiny();
  const std::vector<double> s = model_slopes(sys);
  write_npy(path("s.npy"), {sys.n_slopes}, s.data());
  const CliResult res = run("op solve --config tiny --in '" + path("s.npy") + "' --out '" +
                            path("c.npy") + "' --max-iters 5 --monitor");
  ASSERT_EQ(res.code, 0) << res.err;
  std::istringstream lines(res.err);
  std::string line;
  int expected = 0;
  double first_rel = -1, last_abs = -1, last_rel = -1;
  while (std::getline(lines, line)) {
    if (line.rfind("fewha op solve: iteration ", 0) != 0) continue;
    int it = -1;
    double abs_r = 0, rel_r = 0;
    ASSERT_EQ(std::sscanf(line.c_str(), "fewha op solve: iteration %d |r| %lf |r|/|b| %lf", &it,
                          &abs_r, &rel_r),
              3)
        << line;
    EXPECT_EQ(it, expected++) << line;
    if (it == 0) first_rel = rel_r;
    last_abs = abs_r;
    last_rel = rel_r;
  }
  EXPECT_EQ(expected, 6) << "iteration 0 (the start) and one line per step:\n" << res.err;
  EXPECT_DOUBLE_EQ(first_rel, 1.0) << "c = 0 at the start: |r| = |b|";
  EXPECT_LT(last_rel, 1.0);
  EXPECT_GT(last_abs, 0.0);
  // The last line is the residual the report states.
  char want[64];
  std::snprintf(want, sizeof want, "relative residual %.3e", last_rel);
  EXPECT_NE(res.out.find(want), std::string::npos) << res.out << " vs " << want;
  // Without --monitor nothing per iteration is printed; another operator refuses it.
  const CliResult quiet = run("op solve --config tiny --in '" + path("s.npy") + "' --out '" +
                              path("c.npy") + "' --max-iters 5");
  EXPECT_EQ(quiet.err.find("fewha op solve: iteration"), std::string::npos) << quiet.err;
  const CliResult other = run("op rhs --config tiny --in '" + path("s.npy") + "' --out '" +
                              path("b.npy") + "' --monitor");
  EXPECT_NE(other.code, 0);
  EXPECT_NE(other.err.find("--monitor is only used by operator solve"), std::string::npos)
      << other.err;
}

// The registration's docs tables, as docs/configuration.md carries them, one per TOML table.
TEST_F(Cli, ConfigKeysMarkdownPrintsEveryTable) {
  const CliResult res = run("config --keys-markdown");
  ASSERT_EQ(res.code, 0) << res.err;
  for (const ConfigTable& t : config_tables())
    EXPECT_NE(res.out.find(config_keys_markdown(t.name)), std::string::npos) << t.name;
  EXPECT_NE(res.out.find("[[layers]]\n\n| key | type | unit | MAORY |"), std::string::npos)
      << res.out;
  EXPECT_NE(run("config --keys-markdown --dump").code, 0) << "one action at a time";
}

TEST_F(Cli, OpHelpListsEveryOperatorWithTheConfigurationsShapes) {
  const System& sys = tiny();
  const CliResult r = run("op --config tiny --help");
  ASSERT_EQ(r.code, 0) << r.err;
  for (const char* name : {"dwt", "idwt", "propagate", "propagate-adjoint", "sh", "sh-adjoint",
                           "noise-weight", "apply-M", "rhs", "solve"})
    EXPECT_NE(r.out.find(std::string("\n  ") + name + " "), std::string::npos)
        << name << " is missing from the help footer:\n" << r.out;
  const std::string coeffs = "(" + std::to_string(sys.n_coeffs) + ",)";
  const std::string slopes = "(" + std::to_string(sys.n_slopes) + ",)";
  const std::string pupil = "(" + std::to_string(sys.pupil_n) + ", " +
                            std::to_string(sys.pupil_n) + ")";
  EXPECT_NE(r.out.find("e.g. " + slopes + " -> " + coeffs), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("e.g. " + coeffs + " -> " + pupil), std::string::npos) << r.out;
}

// ------------------------------------------------------------------------------------------
// Errors: clear message, non-zero exit code, no output file.

TEST_F(Cli, OpErrorsAreClearAndLeaveNoOutput) {
  const System& sys = tiny();
  const std::vector<double> bad(300, 1.0);
  write_npy(path("bad.npy"), {100, 3}, bad.data());
  const std::vector<double> c = random_vector(sys.n_coeffs, 8);
  write_npy(path("c.npy"), {sys.n_coeffs}, c.data());
  std::vector<double> s = model_slopes(sys);
  const std::size_t nan_at = sys.wfs[sys.n_lgs()].slope_offset + 1;  // NGS1, x, subaperture 1
  s[nan_at] = std::numeric_limits<double>::quiet_NaN();
  write_npy(path("nan.npy"), {sys.n_slopes}, s.data());
  const std::string out = path("never.npy");
  const std::string n = std::to_string(sys.n_coeffs);

  struct Case {
    std::string args, expected;
  };
  const std::vector<Case> cases = {
      {"op apply-M --config tiny --in '" + path("bad.npy") + "'",
       "--in " + path("bad.npy") + ": expected shape (" + n +
           ",) for apply-M input of config tiny, got (100, 3)"},
      {"op rhs --config tiny --in '" + path("nan.npy") + "'",
       "value at index " + std::to_string(nan_at) + " (NGS1, x, subaperture 1"},
      {"op frobnicate --config tiny --in '" + path("c.npy") + "'",
       "unknown operator 'frobnicate' (operators: dwt, idwt, propagate"},
      {"op apply-M --variant nosuch --config tiny --in '" + path("c.npy") + "'",
       "unknown variant 'nosuch' (known: scalar"},
      {"op apply-M --config tiny --in '" + path("missing.npy") + "'",
       "--in " + path("missing.npy") + ": cannot open"},
      {"op sh --wfs 6 --config tiny --in '" + path("c.npy") + "'",
       "--wfs 6: index out of range (config tiny has 6 wavefront sensors: 0 = LGS1"},
      {"op sh --wfs LGS9 --config tiny --in '" + path("c.npy") + "'",
       "--wfs LGS9: not a wavefront sensor index or label"},
      {"op dwt --layer 2 --config tiny --in '" + path("c.npy") + "'",
       "--layer 2: out of range (config tiny has 2 layers"},
      {"op apply-M --wfs 0 --config tiny --in '" + path("c.npy") + "'",
       "--wfs is not used by operator apply-M"},
  };
  for (const Case& c : cases) {
    const CliResult r = run(c.args + " --out '" + out + "'");
    EXPECT_NE(r.code, 0) << c.args;
    EXPECT_NE(r.err.find(c.expected), std::string::npos)
        << "fewha " << c.args << "\nexpected stderr to contain: " << c.expected
        << "\ngot: " << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.args << " left " << out;
    EXPECT_FALSE(fs::exists(out + ".partial")) << c.args;
  }
}

// ------------------------------------------------------------------------------------------
// reconstruct

// Closed-loop slopes of `frames` frames with the reconstructor in the loop (delay line from the
// configuration), and the commands it produced.
void closed_loop_run(const System& sys, ReconstructorOptions opt, int frames,
                     std::vector<float>& slopes, std::vector<float>& commands) {
  Reconstructor rec(sys, reference_kernels<float>(), opt);
  ModelSlopeStream stream(sys, ModelStreamOptions{});
  CommandDelayLine mirror(sys.n_actuators, sys.config.loop.delay_frames);
  slopes.assign(frames * sys.n_slopes, 0.f);
  commands.assign(frames * sys.n_actuators, 0.f);
  for (int f = 0; f < frames; ++f) {
    float* s = &slopes[f * sys.n_slopes];
    float* a = &commands[f * sys.n_actuators];
    stream.closed_loop_slopes(f, mirror.applied().data(), s);
    rec.reconstruct_frame(s, a);
    mirror.push(a);
  }
}

TEST_F(Cli, ReconstructEqualsTheReconstructorOnTheSameSlopes) {
  const System& sys = tiny();
  const int frames = 6;
  std::vector<float> slopes, expected;
  closed_loop_run(sys, ReconstructorOptions::from_config(sys.config), frames, slopes, expected);
  write_npy(path("s.npy"), {std::size_t(frames), sys.n_slopes}, slopes.data());
  const CliResult r = run("reconstruct --config tiny --slopes '" + path("s.npy") + "' --out '" +
                          path("a.npy") + "' --residuals '" + path("r.csv") + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  const NpyArray a = read_npy(path("a.npy"));
  ASSERT_EQ(a.shape, shape({std::size_t(frames), sys.n_actuators}));
  EXPECT_EQ(a.dtype, "float32");
  EXPECT_EQ(first_non_finite(a), NpyArray::npos);
  const std::vector<double> e(expected.begin(), expected.end());
  EXPECT_GT(max_abs(e), 0.0);
  EXPECT_EQ(max_abs_diff(a.data, e), 0.0)
      << "CLI commands differ from Reconstructor::reconstruct_frame (max |a| " << max_abs(e) << ")";
  EXPECT_NE(r.out.find("reconstruct: 6 frames, median"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("mean final residual"), std::string::npos) << r.out;

  // Header and one line per frame.
  const std::string csv = slurp(path("r.csv"));
  std::size_t lines = 0;
  for (char ch : csv) lines += ch == '\n';
  EXPECT_EQ(lines, std::size_t(frames + 1)) << csv;
  EXPECT_EQ(csv.rfind("frame,iterations,", 0), 0u) << csv;
}

TEST_F(Cli, ReconstructOptionsOverrideTheLoopSettings) {
  const System& sys = tiny();
  ReconstructorOptions opt = ReconstructorOptions::from_config(sys.config);
  opt.loop = LoopMode::open;
  opt.iterations = 3;
  opt.gain = 0.5;
  const int frames = 3;
  std::vector<float> slopes, expected;
  closed_loop_run(sys, opt, frames, slopes, expected);
  // One frame as a 1-D array: output (1, n_actuators).
  write_npy(path("s1.npy"), {sys.n_slopes}, slopes.data());
  CliResult r = run("reconstruct --config tiny --loop open --iters 3 --gain 0.5 --slopes '" +
                    path("s1.npy") + "' --out '" + path("a1.npy") + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  const NpyArray a1 = read_npy(path("a1.npy"));
  ASSERT_EQ(a1.shape, shape({1, sys.n_actuators}));
  const std::vector<double> e1(expected.begin(), expected.begin() + sys.n_actuators);
  EXPECT_EQ(max_abs_diff(a1.data, e1), 0.0);

  write_npy(path("s.npy"), {std::size_t(frames), sys.n_slopes}, slopes.data());
  r = run("reconstruct --config tiny --loop open --iters 3 --gain 0.5 --slopes '" +
          path("s.npy") + "' --out '" + path("a.npy") + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  const NpyArray a = read_npy(path("a.npy"));
  ASSERT_EQ(a.shape, shape({std::size_t(frames), sys.n_actuators}));
  EXPECT_EQ(max_abs_diff(a.data, std::vector<double>(expected.begin(), expected.end())), 0.0);
  // The default (closed loop, 2 iterations, gain 0.8) gives different commands.
  r = run("reconstruct --config tiny --slopes '" + path("s.npy") + "' --out '" + path("b.npy") +
          "'");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_GT(max_abs_diff(read_npy(path("b.npy")).data, a.data), 0.0);
}

TEST_F(Cli, ReconstructRejectsNonFiniteSlopesBeforeAnyOutput) {
  const System& sys = tiny();
  const std::size_t frames = 4;
  std::vector<float> slopes(frames * sys.n_slopes, 0.01f);
  const std::size_t k = sys.wfs[1].slope_offset + sys.sh.n_active() + 2;  // LGS2, y, subap 2
  slopes[2 * sys.n_slopes + k] = std::numeric_limits<float>::quiet_NaN();
  slopes[3 * sys.n_slopes] = std::numeric_limits<float>::infinity();  // later: not reported
  write_npy(path("s.npy"), {frames, sys.n_slopes}, slopes.data());
  CliResult r = run("reconstruct --config tiny --slopes '" + path("s.npy") + "' --out '" +
                    path("a.npy") + "' --residuals '" + path("r.csv") + "'");
  EXPECT_NE(r.code, 0);
  const std::string expected = "frame 2, slope index " + std::to_string(k) +
                               " (LGS2, y, subaperture 2";
  EXPECT_NE(r.err.find(expected), std::string::npos) << "expected: " << expected << "\ngot: "
                                                     << r.err;
  EXPECT_NE(r.err.find(") is NaN"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(path("a.npy")));
  EXPECT_FALSE(fs::exists(path("r.csv")));

  // A wrong number of slopes and a missing file.
  write_npy(path("short.npy"), {2, sys.n_slopes - 1}, slopes.data());
  r = run("reconstruct --config tiny --slopes '" + path("short.npy") + "' --out '" +
          path("a.npy") + "'");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("expected shape (*, " + std::to_string(sys.n_slopes) + ")"),
            std::string::npos)
      << r.err;
  r = run("reconstruct --config tiny --slopes '" + path("nope.npy") + "' --out '" +
          path("a.npy") + "'");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("--slopes " + path("nope.npy") + ": cannot open"), std::string::npos)
      << r.err;
  r = run("reconstruct --config tiny --variant nosuch --slopes '" + path("s.npy") + "' --out '" +
          path("a.npy") + "'");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("unknown variant 'nosuch'"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(path("a.npy")));
}

// --bad-frames predict: the same NaN slopes are accepted, the WFS is replaced for that frame
// (reported in the summary and the CSV), and the commands equal the library's with the policy.
TEST_F(Cli, ReconstructPredictPolicyReplacesTheBadWfs) {
  const System& sys = tiny();
  const int frames = 6;
  std::vector<float> slopes, unused;
  closed_loop_run(sys, ReconstructorOptions::from_config(sys.config), frames, slopes, unused);
  const std::size_t k = sys.wfs[1].slope_offset + 3;  // LGS2, x, subaperture 3
  slopes[2 * sys.n_slopes + k] = std::numeric_limits<float>::quiet_NaN();
  ReconstructorOptions opt = ReconstructorOptions::from_config(sys.config);
  opt.bad_frames = BadFramePolicy::predict;
  Reconstructor rec(sys, reference_kernels<float>(), opt);
  std::vector<float> expected(frames * sys.n_actuators);
  for (int f = 0; f < frames; ++f)
    rec.reconstruct_frame(&slopes[f * sys.n_slopes], &expected[f * sys.n_actuators]);
  write_npy(path("s.npy"), {std::size_t(frames), sys.n_slopes}, slopes.data());
  const CliResult r = run("reconstruct --config tiny --bad-frames predict --slopes '" +
                          path("s.npy") + "' --out '" + path("a.npy") + "' --residuals '" +
                          path("r.csv") + "'");
  ASSERT_EQ(r.code, 0) << r.err;
  const NpyArray a = read_npy(path("a.npy"));
  EXPECT_EQ(first_non_finite(a), NpyArray::npos);
  EXPECT_EQ(max_abs_diff(a.data, std::vector<double>(expected.begin(), expected.end())), 0.0);
  EXPECT_NE(r.out.find("1 frames had WFSs replaced by the prediction (1 WFS-frames)"),
            std::string::npos)
      << r.out;
  const std::string csv = slurp(path("r.csv"));
  EXPECT_NE(csv.find("replaced_wfs,frame_skipped,recovered"), std::string::npos) << csv;
  // Frame 2's line has replaced_wfs = 1.
  std::size_t line_start = 0;
  for (int line = 0; line < 3; ++line) line_start = csv.find('\n', line_start) + 1;
  const std::string frame2 = csv.substr(line_start, csv.find('\n', line_start) - line_start);
  EXPECT_EQ(frame2.rfind("2,", 0), 0u) << frame2;
  int commas = 0;
  std::size_t field = 0;
  for (std::size_t i = 0; i < frame2.size() && commas < 8; ++i)
    if (frame2[i] == ',' && ++commas == 8) field = i + 1;
  EXPECT_EQ(frame2.substr(field, 1), "1") << "replaced_wfs of frame 2: " << frame2;
}

}  // namespace
}  // namespace fewha
