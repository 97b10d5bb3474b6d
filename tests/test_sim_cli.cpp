// `fewha sim` and `fewha sim sweep` run as the real binary (FEWHA_CLI) on the tiny configuration
// with a few frames past the warm-up: the files and their rows, the summary of several runs, the
// sweep's ranking, one shared simulation for all reconstructors, and the error messages with
// nothing written (docs/simulation.md).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

std::vector<std::string> cells_of(const std::string& line) {
  std::vector<std::string> cells;
  std::istringstream in(line);
  for (std::string cell; std::getline(in, cell, ',');) cells.push_back(cell);
  return cells;
}

// Files under `dir` whose name ends in `suffix`, recursively.
std::vector<std::string> files_ending(const fs::path& dir, const std::string& suffix) {
  std::vector<std::string> found;
  std::error_code ec;
  if (!fs::exists(dir, ec)) return found;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name.size() >= suffix.size() &&
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0)
      found.push_back(e.path().string());
  }
  return found;
}

struct Result {
  int code = -1;
  std::string out, err;
};

// Each test gets a fresh directory: the output directory is `out`, the LS cache `cache`.
class SimCli : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string templ = (fs::temp_directory_path() / "fewha_test_sim_cli_XXXXXX").string();
    ASSERT_NE(mkdtemp(templ.data()), nullptr);
    root_ = templ;
    out_ = root_ / "out";
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(root_, ec);
  }

  // `fewha ARGS --no-progress --cache <cache>`, stdout and stderr captured.
  Result run(const std::string& args) const {
    const fs::path so = root_ / "stdout.txt", se = root_ / "stderr.txt";
    const std::string cmd = std::string("'") + FEWHA_CLI + "' " + args +
                            " --no-progress --cache '" + (root_ / "cache").string() + "' >'" +
                            so.string() + "' 2>'" + se.string() + "'";
    const int status = std::system(cmd.c_str());
    Result r;
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = read_text(so);
    r.err = read_text(se);
    return r;
  }
  std::string out() const { return "'" + out_.string() + "'"; }

  fs::path root_, out_;
};

const char* kRunDir = "tiny-r0_0.157-ph_10000";

TEST_F(SimCli, AllReconstructorsInOneRunWriteEveryFile) {
  const Result r =
      run("sim --config tiny --reconstructor all --frames 56 --no-plots --out " + out());
  ASSERT_EQ(r.code, 0) << r.err;
  const fs::path dir = out_ / kRunDir;
  for (const char* f : {"result.json", "strehl.csv", "field.csv"})
    EXPECT_TRUE(fs::exists(dir / f)) << (dir / f);
  EXPECT_TRUE(files_ending(out_, ".partial").empty()) << "staged files left behind";
  EXPECT_FALSE(fs::exists(out_ / "summary.md")) << "one run: no summary";

  const nlohmann::json j = nlohmann::json::parse(read_text(dir / "result.json"));
  EXPECT_EQ(j["settings"]["config"], "tiny");
  EXPECT_EQ(j["settings"]["frames"], 56);
  EXPECT_EQ(j["settings"]["r0_m"], 0.157);
  EXPECT_EQ(j["run"]["variant"], "hybrid");
  EXPECT_NE(j["run"]["command_line"].get<std::string>().find("--reconstructor all"),
            std::string::npos);
  ASSERT_EQ(j["controllers"].size(), 4u) << "all = FEWHA-2, FEWHA-4, MAP, LS";
  const char* labels[] = {"FEWHA-2", "FEWHA-4", "MAP", "LS"};
  for (int i = 0; i < 4; ++i) EXPECT_EQ(j["controllers"][i]["label"], labels[i]);
  EXPECT_EQ(j["controllers"][1]["iterations"], 4);

  const std::vector<std::string> strehl = lines_of(read_text(dir / "strehl.csv"));
  EXPECT_EQ(strehl.size(), 1u + 5u * 56u) << "header + (4 controllers + uncorrected) x 56 frames";
  EXPECT_EQ(cells_of(strehl[0]).size(), 9u);
  const std::vector<std::string> field = lines_of(read_text(dir / "field.csv"));
  EXPECT_EQ(field.size(), 1u + 5u * 4u) << "header + 5 x 4 offsets";

  EXPECT_NE(r.out.find("tiny, r0 0.157 m, photons 10000: LE Strehl centre / field mean: FEWHA-2 "),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("plots skipped (--no-plots)"), std::string::npos) << r.out;
}

TEST_F(SimCli, EveryReconstructorSeesTheSameAtmosphereAndNoise) {
  // FEWHA-2 alone and FEWHA-2 beside FEWHA-4, MAP and LS: one shared simulation (lockstep), so
  // its per-frame figures must be identical.
  ASSERT_EQ(run("sim --config tiny --reconstructor fewha --iters 2 --frames 53 --no-plots --out " +
                out() + "/alone")
                .code,
            0);
  ASSERT_EQ(
      run("sim --config tiny --reconstructor all --frames 53 --no-plots --out " + out() + "/all")
          .code,
      0);
  auto fewha2_rows = [&](const char* sub) {
    std::string rows;
    for (const std::string& line : lines_of(read_text(out_ / sub / kRunDir / "strehl.csv")))
      if (line.find(",FEWHA-2,") != std::string::npos) rows += line + "\n";
    return rows;
  };
  const std::string alone = fewha2_rows("alone"), all = fewha2_rows("all");
  EXPECT_EQ(lines_of(alone).size(), 53u);
  EXPECT_EQ(alone, all);
}

TEST_F(SimCli, SeveralFluxesWriteASummary) {
  const Result r = run(
      "sim --config tiny --reconstructor fewha --iters 2 --photons 10000,500 --r0 0.2 --frames 52 "
      "--no-plots --out " +
      out());
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(fs::exists(out_ / "tiny-r0_0.2-ph_10000" / "result.json"));
  EXPECT_TRUE(fs::exists(out_ / "tiny-r0_0.2-ph_500" / "result.json"));
  const nlohmann::json s = nlohmann::json::parse(read_text(out_ / "summary.json"));
  ASSERT_EQ(s["runs"].size(), 2u);
  EXPECT_EQ(s["runs"][1]["photons"]["lgs"], 500.0);
  EXPECT_EQ(s["runs"][1]["photons"]["ngs"], 500.0) << "--photons sets LGS and NGS";
  EXPECT_EQ(s["runs"][0]["r0_m"], 0.2);
  EXPECT_EQ(s["runs"][1]["dir"], "tiny-r0_0.2-ph_500");
  const std::vector<std::string> md = lines_of(read_text(out_ / "summary.md"));
  ASSERT_EQ(md.size(), 2u + 2u + 4u + 2u)
      << "caption, blank, header, rule, 2 runs x (FEWHA-2, uncorrected), blank, machine";
  EXPECT_EQ(md.back().rfind("Machine: host `", 0), 0u) << md.back();
  EXPECT_EQ(md[4].rfind("| tiny | 0.2 | 10000 | FEWHA-2 |", 0), 0u) << md[4];
  EXPECT_EQ(md[6].rfind("| tiny | 0.2 | 500 | FEWHA-2 |", 0), 0u) << md[6];
  EXPECT_EQ(lines_of(read_text(out_ / "summary.csv")).size(), 1u + 4u);
  EXPECT_NE(r.out.find("| config | r0 [m] | photons | controller |"), std::string::npos)
      << "the summary table is printed";
}

TEST_F(SimCli, SweepRanksEveryCombinationOfOneSimulation) {
  const Result r = run(
      "sim sweep --config tiny --alpha 0.5,2 --gain 0.5,0.8 --frames 52 --no-plots --out " + out());
  ASSERT_EQ(r.code, 0) << r.err;
  const std::vector<std::string> csv = lines_of(read_text(out_ / "sweep.csv"));
  ASSERT_EQ(csv.size(), 1u + 4u) << "2 alpha x 2 gain";
  const std::vector<std::string> header = cells_of(csv[0]);
  const auto column = [&](const std::string& name) {
    for (std::size_t c = 0; c < header.size(); ++c)
      if (header[c] == name) return c;
    ADD_FAILURE() << "no column " << name;
    return std::size_t{0};
  };
  const std::size_t rank = column("rank"), best = column("best"),
                    mean = column("le_strehl_field_mean"), alpha = column("alpha");
  int bests = 0;
  double previous = 2.0;
  for (std::size_t i = 1; i < csv.size(); ++i) {
    const std::vector<std::string> row = cells_of(csv[i]);
    EXPECT_EQ(row[rank], std::to_string(i));
    bests += row[best] == "1";
    const double m = std::stod(row[mean]);
    EXPECT_LE(m, previous) << "rows sorted by the field mean, highest first: row " << i;
    previous = m;
    EXPECT_TRUE(row[alpha] == "0.5" || row[alpha] == "2") << row[alpha];
  }
  EXPECT_EQ(bests, 1);
  const nlohmann::json j = nlohmann::json::parse(read_text(out_ / "sweep.json"));
  EXPECT_EQ(j["swept"]["alpha"], nlohmann::json({0.5, 2.0}));
  EXPECT_EQ(j["swept"]["gain"], nlohmann::json({0.5, 0.8}));
  EXPECT_EQ(j["settings"]["frames"], 52);
  EXPECT_TRUE(j["best"].is_object());
  EXPECT_TRUE(fs::exists(out_ / "sweep.md"));
  EXPECT_TRUE(fs::exists(out_ / "result.json"));
  EXPECT_NE(r.out.find("**best**"), std::string::npos) << r.out;
}

TEST_F(SimCli, PlotsAreDrawnWhenMatplotlibIsThere) {
  if (std::system("/usr/bin/python3 -c 'import matplotlib' >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "/usr/bin/python3 has no matplotlib";
  const Result r = run("sim --config tiny --reconstructor fewha,ls --frames 52 --out " + out());
  ASSERT_EQ(r.code, 0) << r.err;
  for (const char* png : {"strehl_time.png", "strehl_field.png"}) {
    const std::string bytes = read_text(out_ / kRunDir / png);
    ASSERT_GT(bytes.size(), 8u) << png << " missing or empty; stderr:\n" << r.err;
    EXPECT_EQ(bytes.substr(1, 3), "PNG") << png;
  }
  EXPECT_TRUE(files_ending(out_, ".tmp").empty());
}

TEST_F(SimCli, MissingPythonIsAWarningNotAnError) {
  const Result r = run("sim --config tiny --reconstructor fewha --frames 51 --python " +
                       (root_ / "no-python").string() + " --out " + out());
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("warning: plots not drawn"), std::string::npos) << r.err;
  EXPECT_TRUE(fs::exists(out_ / kRunDir / "result.json"));
}

TEST_F(SimCli, BadOptionsAreRefusedBeforeAnythingIsWritten) {
  struct Case {
    std::string args, message;
    int code;
  };
  const std::vector<Case> cases = {
      {"sim --config tiny --reconstructor fewha,foo",
       "unknown reconstructor 'foo' (known: fewha, map, ls, all)", 1},
      {"sim --config tiny", "--reconstructor is required", 1},
      {"sim --config tiny --reconstructor all --frames 50",
       "--frames 50: must exceed sim.warmup_frames = 50 of config tiny", 1},
      {"sim --config tiny --reconstructor all --frames 60 --r0 0.1,-2", "--r0 -2", 1},
      {"sim --config tiny --reconstructor all --frames 60 --r0 0.1,x", "'x' is not a finite number",
       1},
      {"sim --config tiny --reconstructor all --frames 60 --photons 0", "must be > 0", 1},
      {"sim --config tiny --reconstructor all --frames 60 --photons 100,,5", "empty item", 1},
      {"sim --config tiny --reconstructor all --frames 60 --alpha 1,2", "fewha sim sweep", 1},
      {"sim --config tiny --reconstructor map,ls --frames 60 --iters 2", "runs no FEWHA", 1},
      {"sim --config tiny --reconstructor fewha --frames 60 --iters 0", "[1, 50]", 1},
      {"sim --config tiny --reconstructor ls --frames 60 --alpha 2", "applies to FEWHA and MAP", 1},
      {"sim --config tiny --reconstructor fewha --frames 60 --alpha-eta 1.5", "in [0, 1]", 1},
      {"sim --config tiny --reconstructor fewha --frames 60 --variant nope", "nope", 1},
      {"sim --config no-such-config --reconstructor fewha --frames 60", "no-such-config", 2},
      {"sim sweep --config tiny --frames 60 --reconstructor map", "fewha or ls", 1},
      {"sim sweep --config tiny --frames 60 --r0 0.1,0.2", "one value", 1},
      {"sim sweep --config tiny --frames 60 --reconstructor ls --gain 0.3", "--ls-gain", 1},
  };
  for (const Case& c : cases) {
    const std::string args =
        c.args + (c.args.find("--out") == std::string::npos ? " --out " + out() : "");
    const Result r = run(args);
    EXPECT_EQ(r.code, c.code) << args << "\n" << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos)
        << args << ": expected '" << c.message << "' in:\n"
        << r.err;
    EXPECT_FALSE(fs::exists(out_)) << args << ": the output directory was created";
  }
  // CLI11's own range check.
  const Result r = run("sim --config tiny --reconstructor all --frames 0 --out " + out());
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("--frames"), std::string::npos) << r.err;
}

TEST_F(SimCli, SeedsWriteEverySeedAndThePairedStatistics) {
  const Result r = run("sim --config tiny --reconstructor fewha,ls --frames 52 --seeds 2 "
                       "--no-plots --out " + out());
  ASSERT_EQ(r.code, 0) << r.err;
  const fs::path dir = out_ / kRunDir;
  for (const char* seed : {"seed_0", "seed_1"})
    EXPECT_TRUE(fs::exists(dir / seed / "result.json")) << seed;
  for (const char* f : {"seeds.json", "seeds.csv", "seeds.md"}) EXPECT_TRUE(fs::exists(dir / f)) << f;
  for (const char* f : {"seeds-summary.json", "seeds-summary.csv", "seeds-summary.md"})
    EXPECT_TRUE(fs::exists(out_ / f)) << f;
  EXPECT_FALSE(fs::exists(out_ / "summary.json")) << "several seeds: the summary is seeds-summary";
  const nlohmann::json s0 = nlohmann::json::parse(read_text(dir / "seed_0" / "result.json"));
  const nlohmann::json s1 = nlohmann::json::parse(read_text(dir / "seed_1" / "result.json"));
  EXPECT_EQ(s0["settings"]["seed"]["index"], 0);
  EXPECT_EQ(s1["settings"]["seed"]["index"], 1);
  EXPECT_NE(s0["settings"]["seed"]["atmosphere"], s1["settings"]["seed"]["atmosphere"]);
  EXPECT_NE(s0["uncorrected"]["le_strehl_field_mean"], s1["uncorrected"]["le_strehl_field_mean"])
      << "another seed, another atmosphere";
  const nlohmann::json st = nlohmann::json::parse(read_text(dir / "seeds.json"))["statistics"];
  EXPECT_EQ(st["seeds"], (nlohmann::json{0, 1}));
  ASSERT_EQ(st["paired_differences"].size(), 1u) << "FEWHA-2 - LS (no MAP ran)";
  EXPECT_EQ(st["paired_differences"][0]["a"], "FEWHA-2");
  EXPECT_EQ(st["paired_differences"][0]["b"], "LS");
  // The paired mean is the mean of the per-seed differences in the seeds' own files.
  auto centre = [](const nlohmann::json& j, int c) {
    return j["controllers"][c]["le_strehl_centre"].get<double>();
  };
  const double expected = 0.5 * ((centre(s0, 0) - centre(s0, 1)) + (centre(s1, 0) - centre(s1, 1)));
  EXPECT_NEAR(st["paired_differences"][0]["le_strehl_difference"][0]["mean"].get<double>(),
              expected, 1e-12);
  EXPECT_NE(read_text(dir / "seeds.md").find("Paired differences"), std::string::npos);
  EXPECT_NE(r.out.find("seed 1: tiny"), std::string::npos) << r.out;

  const Result sw = run("sim sweep --config tiny --alpha 1,3 --frames 52 --seeds 2 --no-plots "
                        "--out " + out() + "/sweep");
  ASSERT_EQ(sw.code, 0) << sw.err;
  EXPECT_TRUE(fs::exists(out_ / "sweep" / "seed_1" / "sweep.md"));
  const std::string ranking = read_text(out_ / "sweep" / "sweep-seeds.md");
  EXPECT_NE(ranking.find("| 1 | FEWHA-2 alpha="), std::string::npos) << ranking;
  EXPECT_NE(ranking.find("| best |"), std::string::npos) << ranking;

  const Result bad = run("sim --config tiny --reconstructor fewha --frames 52 --seeds 0 --out " + out() + "/x");
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.err.find("--seeds"), std::string::npos) << bad.err;
}

TEST_F(SimCli, OutputPathThatIsAFileIsRefused) {
  std::ofstream(root_ / "file") << "x";
  const Result r = run("sim --config tiny --reconstructor fewha --frames 51 --out '" +
                       (root_ / "file").string() + "'");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("exists and is not a directory"), std::string::npos) << r.err;
  EXPECT_EQ(read_text(root_ / "file"), "x");
}

}  // namespace
