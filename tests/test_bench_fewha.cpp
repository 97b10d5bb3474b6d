// bench_fewha: its range parser, statistics, sweep plan and tables (header-only pieces of
// bench/fewha/, tested here directly), the recorded input stream and the shared-preconditioner
// reconstructor it relies on, and one tiny end-to-end run of the real binary writing CSV, JSON,
// Markdown (and the PNGs when /usr/bin/python3 has matplotlib) to a temporary directory.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "bench/fewha/ranges.hpp"
#include "bench/fewha/statistics.hpp"
#include "bench/fewha/sweep_plan.hpp"
#include "bench/fewha/tables.hpp"
#include "core/config.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "roofline/machine_info.hpp"
#include "sim/model_stream.hpp"

namespace fewha::bench {
namespace {

namespace fs = std::filesystem;

std::string range_error(const std::string& text, const std::string& option,
                        const std::string& what, int lo, int hi) {
  try {
    parse_int_range(text, option, what, lo, hi);
  } catch (const RangeError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(BenchRanges, AcceptsRangesListsAndSingleValues) {
  EXPECT_EQ(parse_int_range("1..4", "--threads", "thread counts", 1, 256),
            (std::vector<int>{1, 2, 3, 4}));
  EXPECT_EQ(parse_int_range("1,2,4,8", "--threads", "thread counts", 1, 256),
            (std::vector<int>{1, 2, 4, 8}));
  EXPECT_EQ(parse_int_range("3", "--iters", "iteration counts", 1, 50), (std::vector<int>{3}));
  EXPECT_EQ(parse_int_range("2..2", "--iters", "iteration counts", 1, 50), (std::vector<int>{2}));
  // Lists of ranges and values are sorted and repeats dropped; spaces are ignored.
  EXPECT_EQ(parse_int_range(" 8, 1..3 ,2", "--threads", "thread counts", 1, 256),
            (std::vector<int>{1, 2, 3, 8}));
  EXPECT_EQ(format_int_range({1, 2, 3, 4}), "1..4");
  EXPECT_EQ(format_int_range({1, 2, 4, 8}), "1,2,4,8");
  EXPECT_EQ(format_int_range({5}), "5");
}

TEST(BenchRanges, BadRangesHaveClearMessages) {
  EXPECT_EQ(range_error("0..4", "--threads", "thread counts", 1, 256),
            "--threads 0..4: thread counts must be >= 1");
  EXPECT_EQ(range_error("5..2", "--iters", "iteration counts", 1, 50).rfind(
                "--iters 5..2: empty range", 0),
            0u)
      << range_error("5..2", "--iters", "iteration counts", 1, 50);
  EXPECT_EQ(range_error("1..60", "--iters", "iteration counts", 1, 50),
            "--iters 1..60: iteration counts must be <= 50");
  EXPECT_EQ(range_error("-1", "--threads", "thread counts", 1, 256),
            "--threads -1: thread counts must be >= 1");
  for (const char* bad : {"a..b", "1..", "..4", "1...4", "two", "1.5", "1,,2", "1,", "4-8"}) {
    const std::string msg = range_error(bad, "--threads", "thread counts", 1, 256);
    EXPECT_EQ(msg.rfind(std::string("--threads ") + bad + ": ", 0), 0u) << bad << " -> " << msg;
    EXPECT_NE(msg.find("expected A..B"), std::string::npos) << bad << " -> " << msg;
  }
  EXPECT_NE(range_error("", "--iters", "iteration counts", 1, 50).find("empty value"),
            std::string::npos);
  // Too many digits for an int is refused, not wrapped around.
  EXPECT_NE(range_error("99999999999999", "--threads", "thread counts", 1, 256), "(no error)");
}

TEST(BenchStatistics, MedianPercentileMaximum) {
  EXPECT_DOUBLE_EQ(summarize_times({3, 1, 2}).median, 2.0);
  EXPECT_DOUBLE_EQ(summarize_times({4, 1, 3, 2}).median, 2.5);
  // 1..200 shuffled: p99 by nearest rank is the 198th smallest = the 3rd largest.
  std::vector<double> ordered;
  for (int i = 1; i <= 200; ++i) ordered.push_back(i);
  std::vector<double> shuffled;
  for (int i = 0; i < 200; ++i) shuffled.push_back(ordered[(i * 73) % 200]);  // 73 coprime to 200
  const TimeStatistics s = summarize_times(shuffled);
  EXPECT_EQ(s.count, 200u);
  EXPECT_DOUBLE_EQ(s.median, 100.5);
  EXPECT_DOUBLE_EQ(s.p99, 198.0);
  EXPECT_DOUBLE_EQ(s.max, 200.0);
  EXPECT_DOUBLE_EQ(s.min, 1.0);
  EXPECT_DOUBLE_EQ(s.mean, 100.5);
  EXPECT_NEAR(s.stddev, std::sqrt(200.0 * 201.0 / 12.0), 1e-9);  // sample stddev of 1..n
  // 100 values: p99 is the 99th; fewer than 100: the maximum; one value: itself.
  std::vector<double> hundred(ordered.begin(), ordered.begin() + 100);
  EXPECT_DOUBLE_EQ(summarize_times(hundred).p99, 99.0);
  std::vector<double> fifty(ordered.begin(), ordered.begin() + 50);
  EXPECT_DOUBLE_EQ(summarize_times(fifty).p99, 50.0);
  EXPECT_DOUBLE_EQ(summarize_times({0.25}).p99, 0.25);
  EXPECT_DOUBLE_EQ(summarize_times({0.25}).stddev, 0.0);
  // One slow frame shows in the maximum and (with 100 or fewer frames) in p99, not the median.
  std::vector<double> spike(100, 1e-3);
  spike[37] = 0.5;
  const TimeStatistics sp = summarize_times(spike);
  EXPECT_DOUBLE_EQ(sp.median, 1e-3);
  EXPECT_DOUBLE_EQ(sp.p99, 1e-3);
  EXPECT_DOUBLE_EQ(sp.max, 0.5);
  EXPECT_THROW(summarize_times({}), std::invalid_argument);
}

TEST(BenchSweepPlan, TablesAndDeduplicatedRuns) {
  const SweepPlan p = make_sweep_plan({"scalar", "hybrid"}, {1, 2, 3, 4}, {1, 2, 3}, 2);
  EXPECT_EQ(p.iterations_table_threads, 2) << p.iterations_table_threads_reason;
  EXPECT_NE(p.iterations_table_threads_reason.find("not oversubscribed"), std::string::npos);
  EXPECT_EQ(p.threads_table_iterations, (std::vector<int>{2, 4}));
  // Per variant: (2,1) (2,3) from table 1, (t,2) and (t,4) for t = 1..4 from table 2; (2,2) once.
  EXPECT_EQ(p.runs.size(), 2u * 10u);
  for (std::size_t i = 0; i < p.runs.size(); ++i)
    for (std::size_t j = i + 1; j < p.runs.size(); ++j)
      EXPECT_FALSE(p.runs[i] == p.runs[j]) << "run repeated: " << p.runs[i].variant << " "
                                           << p.runs[i].threads << " " << p.runs[i].iterations;
  EXPECT_TRUE(p.oversubscribed(3));
  EXPECT_FALSE(p.oversubscribed(2));

  const SweepPlan single = make_sweep_plan({"scalar"}, {1, 2}, {3}, 2);
  EXPECT_EQ(single.threads_table_iterations, (std::vector<int>{2, 3, 4}));
  const SweepPlan all_over = make_sweep_plan({"scalar"}, {4, 8}, {2}, 2);
  EXPECT_EQ(all_over.iterations_table_threads, 4);
  EXPECT_NE(all_over.iterations_table_threads_reason.find("all are oversubscribed"),
            std::string::npos);
}

RunResult fake_run(const std::string& v, int threads, int iters, double median_s, bool over) {
  RunResult r;
  r.variant = v;
  r.threads = threads;
  r.iterations = iters;
  r.oversubscribed = over;
  r.time.median = median_s;
  r.time.p99 = 2 * median_s;
  r.time.max = 3 * median_s;
  r.time.mean = median_s;
  r.frames_per_second = 1.0 / median_s;
  r.mean_relative_residual = 0.01 / iters;
  return r;
}

TEST(BenchTables, TextAndMarkdownLayout) {
  Table t;
  t.title = "T";
  t.header = {"name", "value"};
  t.right_aligned = {false, true};
  t.rows = {{"a", "1.5"}, {"longer", "12.25"}};
  EXPECT_EQ(format_text_table(t),
            "T\n"
            "name    value\n"
            "-------------\n"
            "a         1.5\n"
            "longer  12.25\n");
  t.header = {"|r|/|b|", "x"};
  EXPECT_EQ(format_markdown_table(t),
            "**T**\n\n"
            "| \\|r\\|/\\|b\\| | x |\n"
            "| :--- | ---: |\n"
            "| a | 1.5 |\n"
            "| longer | 12.25 |\n");
  EXPECT_EQ(format_ms(0.00125), "1.250");
  EXPECT_EQ(format_fixed(2.0, 1), "2.0");
}

TEST(BenchTables, ScalabilityTablesPickTheirRuns) {
  const SweepPlan p = make_sweep_plan({"scalar"}, {1, 2, 3}, {1, 2}, 2);
  std::vector<RunResult> runs;
  for (const RunSpec& s : p.runs)
    runs.push_back(fake_run(s.variant, s.threads, s.iterations, 1e-3 * s.iterations / s.threads,
                            p.oversubscribed(s.threads)));
  const Table it = iterations_table(p, runs);
  ASSERT_EQ(it.rows.size(), 2u);
  EXPECT_NE(it.title.find("2 threads"), std::string::npos) << it.title;
  EXPECT_EQ(it.rows[0][1], "1");
  EXPECT_EQ(it.rows[0][2], "0.500");  // median ms = 1 iteration / 2 threads
  EXPECT_EQ(it.rows[0][3], "1.000");  // p99 beside it
  EXPECT_EQ(it.rows[0][4], "1.500");  // max
  EXPECT_EQ(it.rows[0][5], "2000.0");  // fps
  const Table th = threads_table(p, runs);
  ASSERT_EQ(th.rows.size(), 6u);  // 3 thread counts x {2, 4} iterations
  EXPECT_NE(th.title.find("2 and 4 PCG iterations"), std::string::npos) << th.title;
  int marked = 0;
  for (const auto& row : th.rows) {
    EXPECT_EQ(row.back() == "oversubscribed", row[2] == "3") << format_text_table(th);
    marked += row.back() == "oversubscribed";
  }
  EXPECT_EQ(marked, 2);
  // The text form puts the note on the oversubscribed rows only.
  const std::string text = format_text_table(th);
  EXPECT_NE(text.find("oversubscribed"), std::string::npos) << text;
}

const System& tiny() {
  static const System sys = build_system(load_config("tiny"));
  return sys;
}

// Recorded open-loop slopes minus the DM's are ModelSlopeStream's closed-loop slopes.
TEST(BenchInputStream, RecordedClosedLoopMatchesTheModelStream) {
  const System& sys = tiny();
  ModelStreamOptions o;
  o.seed = 7;
  RecordedSlopeStream rec(sys, o, 6, reference_kernels<float>());
  ModelSlopeStream direct(sys, o);
  std::vector<float> a(sys.n_actuators), s_rec(sys.n_slopes), s_dir(sys.n_slopes);
  double worst = 0, scale = 0;
  for (int i = 0; i < 6; ++i) {
    for (std::size_t k = 0; k < a.size(); ++k) a[k] = 1e-7f * std::sin(0.37f * k + i);
    rec.closed_loop_slopes(i, a.data(), s_rec.data());
    direct.closed_loop_slopes(i, a.data(), s_dir.data());
    for (std::size_t k = 0; k < s_rec.size(); ++k) {
      worst = std::max(worst, std::abs(double(s_rec[k]) - s_dir[k]));
      scale = std::max(scale, std::abs(double(s_dir[k])));
    }
  }
  ASSERT_GT(scale, 0);
  EXPECT_LT(worst, 1e-5 * scale) << "max |recorded - direct| " << worst << ", max |s| " << scale;
  EXPECT_THROW(rec.closed_loop_slopes(6, a.data(), s_rec.data()), std::out_of_range);
  EXPECT_EQ(rec.bytes(), 6 * sys.n_slopes * sizeof(float));
}

// A shared preconditioner gives the same reconstructor as one set up by the constructor.
TEST(BenchSharedPreconditioner, SameCommandsAsTheOwnSetUp) {
  const System& sys = tiny();
  const JacobiPreconditioner jacobi = make_reconstructor_preconditioner(sys);
  ReconstructorOptions opt = ReconstructorOptions::from_config(sys.config);
  Reconstructor own(sys, reference_kernels<float>(), opt);
  Reconstructor shared(sys, reference_kernels<float>(), opt, jacobi);
  EXPECT_EQ(own.inverse_jacobi(), shared.inverse_jacobi());
  RecordedSlopeStream stream(sys, ModelStreamOptions{}, 5, reference_kernels<float>());
  CommandDelayLine mirror(sys.n_actuators, opt.delay_frames);
  std::vector<float> s(sys.n_slopes), c_own(sys.n_actuators), c_shared(sys.n_actuators);
  for (int i = 0; i < 5; ++i) {
    stream.closed_loop_slopes(i, mirror.applied().data(), s.data());
    own.reconstruct_frame(s.data(), c_own.data());
    shared.reconstruct_frame(s.data(), c_shared.data());
    ASSERT_EQ(c_own, c_shared) << "frame " << i;
    mirror.push(c_own.data());
  }
  // A preconditioner of another system (a finer top layer: more unknowns) is refused.
  Config finer = load_config("tiny");
  finer.layers[1].levels = 4;
  const System other = build_system(finer);
  ASSERT_NE(other.n_coeffs, sys.n_coeffs);
  EXPECT_THROW(Reconstructor(other, reference_kernels<float>(), opt, jacobi),
               std::invalid_argument);
}

// ---- the real binary ----

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// bench_fewha is built next to the fewha CLI: <build>/bench/bench_fewha.
fs::path bench_binary() { return fs::path(FEWHA_CLI).parent_path() / "bench" / "bench_fewha"; }

struct BenchRun {
  int code = -1;
  std::string out, err;
};

class BenchBinary : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(fs::exists(bench_binary()))
        << bench_binary() << " not found: build the bench_fewha target first";
    std::string templ = (fs::temp_directory_path() / "fewha_test_bench_XXXXXX").string();
    ASSERT_NE(mkdtemp(templ.data()), nullptr) << "mkdtemp failed";
    dir_ = templ;
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  BenchRun run(const std::string& args) const {
    const fs::path out = dir_ / "stdout.txt", err = dir_ / "stderr.txt";
    const std::string cmd = "'" + bench_binary().string() + "' " + args + " >'" + out.string() +
                            "' 2>'" + err.string() + "'";
    const int status = std::system(cmd.c_str());
    BenchRun r;
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = slurp(out);
    r.err = slurp(err);
    return r;
  }
  fs::path dir_;
};

TEST_F(BenchBinary, TinySweepWritesCsvJsonMarkdownAndPlots) {
  const fs::path out = dir_ / "results";
  const BenchRun r = run("--config tiny --variant scalar --threads 1..2 --iters 1,3 --frames 6 "
                    "--warmup 2 --out '" + out.string() + "'");
  ASSERT_EQ(r.code, 0) << r.out << r.err;
  // Runs: (2 threads, 1 and 3 iterations) for table 1, (1 and 2 threads, 2 and 4) for table 2.
  const std::string csv = slurp(out / "bench_fewha_tiny.csv");
  std::vector<std::string> lines;
  std::stringstream ss(csv);
  for (std::string line; std::getline(ss, line);) lines.push_back(line);
  ASSERT_EQ(lines.size(), 1u + 6u) << csv;
  EXPECT_EQ(lines[0].rfind("config,variant,threads,iterations,oversubscribed,", 0), 0u);
  EXPECT_NE(lines[0].find("median_ms,p99_ms,max_ms"), std::string::npos);

  const nlohmann::json j = nlohmann::json::parse(slurp(out / "bench_fewha_tiny.json"));
  EXPECT_EQ(j["tool"], "bench_fewha");
  EXPECT_EQ(j["config"], "tiny");
  // The run record of roofline/machine_info.hpp, as in every other result file.
  const nlohmann::json& m = j["machine"];
  EXPECT_EQ(m["schema"], "fewha-run-record");
  EXPECT_EQ(m["schema_version"], kRunRecordSchemaVersion);
  EXPECT_GE(m["allowed_cores"].get<int>(), 1);
  // The predicted balance of the parallel variants' partitions, per run and per phase.
  EXPECT_NE(lines[0].find(",partition_balance"), std::string::npos) << lines[0];
  ASSERT_TRUE(j.contains("partition_balance")) << "no partition_balance section";
  for (const auto& row : j["partition_balance"]["rows"]) {
    EXPECT_GE(row["frame_balance"].get<double>(), 1.0) << row["variant"] << " " << row["threads"];
    EXPECT_FALSE(row["phases"].empty());
  }
  EXPECT_EQ(m["program"], "bench_fewha");
  EXPECT_NE(m["command_line"].get<std::string>().find("--config tiny"), std::string::npos) << m;
  EXPECT_GE(m["physical_cores"].get<int>(), 1);
  EXPECT_FALSE(m["compiler"].get<std::string>().empty());
  EXPECT_FALSE(m["commit"].get<std::string>().empty());
  EXPECT_TRUE(m["commit_dirty"].is_boolean());
  EXPECT_EQ(m["date_utc"].get<std::string>().size(), 20u) << m["date_utc"];
  EXPECT_EQ(m["load_average_start"].size(), 3u) << m;
  EXPECT_EQ(m["load_average_end"].size(), 3u) << m;
  // The full effective configuration reads back to the same system.
  EXPECT_EQ(dump_toml(parse_config(j["config_toml"].get<std::string>(), "json")),
            j["config_toml"].get<std::string>());
  EXPECT_GT(j["memory"]["total_bytes"].get<std::size_t>(), 0u);
  EXPECT_EQ(j["memory"]["paper_maory_mb"].get<double>(), 16.0);
  EXPECT_GT(j["setup_seconds"]["preconditioner"].get<double>(), 0.0);
  ASSERT_EQ(j["runs"].size(), 6u);
  for (const auto& run : j["runs"]) {
    const auto& t = run["time_per_frame_ms"];
    EXPECT_GT(t["median"].get<double>(), 0.0);
    EXPECT_LE(t["median"].get<double>(), t["p99"].get<double>());
    EXPECT_LE(t["p99"].get<double>(), t["max"].get<double>());
    // With 6 timed frames p99 (nearest rank) is the maximum.
    EXPECT_EQ(t["p99"].get<double>(), t["max"].get<double>());
    const double rel = run["mean_relative_residual"].get<double>();
    EXPECT_TRUE(rel > 0 && rel < 1) << "mean |r|/|b| " << rel << " at " << run["iterations"];
    EXPECT_EQ(run["frames"], 6);
    // The raw per-frame times: one per timed frame, their maximum is the reported maximum.
    ASSERT_EQ(run["frame_times_ms"].size(), 6u);
    double max_ms = 0;
    for (const auto& ms : run["frame_times_ms"]) max_ms = std::max(max_ms, ms.get<double>());
    EXPECT_EQ(max_ms, t["max"].get<double>());
  }
  // More iterations reach a smaller residual (same stream, same thread count).
  double r1 = 0, r3 = 0;
  for (const auto& run : j["runs"]) {
    if (run["threads"] != 2) continue;
    if (run["iterations"] == 1) r1 = run["mean_relative_residual"].get<double>();
    if (run["iterations"] == 3) r3 = run["mean_relative_residual"].get<double>();
  }
  EXPECT_LT(r3, r1) << "|r|/|b| 3 iterations " << r3 << " vs 1 iteration " << r1;

  const std::string md = slurp(out / "bench_fewha_tiny.md");
  EXPECT_NE(md.find("Time per frame versus PCG iterations"), std::string::npos) << md;
  EXPECT_NE(md.find("Time per frame versus threads"), std::string::npos) << md;
  EXPECT_NE(r.out.find("Time per frame versus threads"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("(the paper reports 16 MB for FEWHA on MAORY)"), std::string::npos);
  EXPECT_NE(r.out.find("preconditioner set-up"), std::string::npos);
  for (const auto& e : fs::directory_iterator(out))
    EXPECT_NE(e.path().extension(), ".tmp") << "temporary left: " << e.path();
  // Progress (core/progress.hpp, log mode: stderr is a file) and the health of every frame.
  EXPECT_NE(r.err.find("bench_fewha sweep: "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("; run 1 of 6 ("), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("bench_fewha sweep: 48/48 (100.0 %)"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("bench_fewha: health: 48 frames, 0 skipped, 0 with WFSs replaced"),
            std::string::npos)
      << r.err;

  // Plots: drawn when /usr/bin/python3 has matplotlib, else the command is printed.
  const bool matplotlib =
      std::system("/usr/bin/python3 -c 'import matplotlib' >/dev/null 2>&1") == 0;
  if (matplotlib) {
    EXPECT_GT(fs::file_size(out / "bench_fewha_tiny_iterations.png"), 1000u) << r.out;
    EXPECT_GT(fs::file_size(out / "bench_fewha_tiny_threads.png"), 1000u) << r.out;
  } else {
    EXPECT_NE(r.out.find("draw them later"), std::string::npos) << r.out;
  }
}

TEST_F(BenchBinary, BadOptionsFailBeforeWritingAnything) {
  const fs::path out = dir_ / "never";
  const std::string o = " --config tiny --frames 2 --warmup 0 --no-plots --out '" + out.string() + "'";
  BenchRun r = run("--threads 0..4" + o);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--threads 0..4: thread counts must be >= 1"), std::string::npos) << r.err;
  r = run("--iters 5..2" + o);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("--iters 5..2: empty range"), std::string::npos) << r.err;
  r = run("--variant nosuch" + o);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("unknown variant 'nosuch'"), std::string::npos) << r.err;
  r = run("--config no_such_config_file.toml --threads 1 --iters 1 --variant scalar --frames 2 "
          "--warmup 0 --no-plots --out '" + (dir_ / "cfg").string() + "'");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_FALSE(fs::exists(out)) << "an error run created " << out;
}

TEST_F(BenchBinary, HelpExplainsRangesTimingAndOutputs) {
  const BenchRun r = run("--help");
  EXPECT_EQ(r.code, 0);
  for (const char* s : {"A..B", "1,2,4,8", "reconstruct_frame", "oversubscribed", ".csv",
                        ".json", "plot_scaling.py", "--show-binding", "p99"})
    EXPECT_NE(r.out.find(s), std::string::npos) << "--help lacks '" << s << "'";
}

}  // namespace
}  // namespace fewha::bench
