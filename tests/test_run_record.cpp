// The run record every result file carries and the default output directory
// (roofline/machine_info.hpp; docs/benchmarks.md, "The run record"): one schema with every field,
// the compiler spelled one way, the commit of the last build, and results in
// fewha-results/<host>/ of the current directory, never in the source tree.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <string>

#include "core/source_dir.hpp"
#include "roofline/machine_info.hpp"

namespace fewha {
namespace {

namespace fs = std::filesystem;

// A fresh temporary directory, removed at the end of the test.
class RunRecordOutput : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string templ = (fs::temp_directory_path() / "fewha_test_run_record_XXXXXX").string();
    ASSERT_NE(mkdtemp(templ.data()), nullptr);
    dir_ = fs::canonical(templ);
    cwd_ = fs::current_path();
  }
  void TearDown() override {
    fs::current_path(cwd_);
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  fs::path dir_, cwd_;
};

TEST(RunRecord, EveryFieldOfTheSchema) {
  const char* argv[] = {"prog", "--config", "tiny", "a b"};
  begin_run_record("test_run_record", 4, argv);
  const nlohmann::json j = machine_json();
  const char* keys[] = {"schema", "schema_version", "program", "command_line", "host",
                        "cpu_model", "physical_cores", "hardware_threads", "allowed_cores",
                        "caches_bytes_per_instance", "isa", "library_compiled_for", "variants",
                        "compiler", "flags", "commit", "commit_dirty", "date_utc",
                        "load_average_start", "load_average_end"};
  for (const char* key : keys) EXPECT_TRUE(j.contains(key)) << "the record lacks " << key;
  EXPECT_EQ(j.size(), std::size(keys)) << "a key not in the schema (raise the version): " << j;
  EXPECT_EQ(j["schema"], "fewha-run-record");
  EXPECT_EQ(j["schema_version"], kRunRecordSchemaVersion);
  EXPECT_EQ(j["program"], "test_run_record");
  EXPECT_EQ(j["command_line"], "prog --config tiny 'a b'");
  EXPECT_EQ(j["host"], short_hostname());
  EXPECT_GE(j["physical_cores"].get<int>(), 1);
  EXPECT_FALSE(j["variants"].empty());
  const std::string compiler = j["compiler"];
  EXPECT_TRUE(std::regex_match(compiler, std::regex("(GCC|Clang) [0-9]+\\.[0-9]+\\.[0-9]+")))
      << compiler;
  EXPECT_EQ(compiler, compiler_id());
  const std::string commit = j["commit"];
  EXPECT_TRUE(commit == "unknown" || std::regex_match(commit, std::regex("[0-9a-f]{12}")))
      << commit;
  EXPECT_TRUE(j["commit_dirty"].is_boolean());
  EXPECT_TRUE(std::regex_match(j["date_utc"].get<std::string>(),
                               std::regex("[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}Z")))
      << j["date_utc"];
  EXPECT_EQ(j["load_average_start"].size(), 3u);
  EXPECT_EQ(j["load_average_end"].size(), 3u);

  const std::string md = machine_markdown();
  for (const std::string& part : {compiler, "commit `" + commit + "`", std::string("load average"),
                                  j["date_utc"].get<std::string>(), std::string("'a b'")})
    EXPECT_NE(md.find(part), std::string::npos) << "'" << part << "' missing in: " << md;
}

// The commit is the source tree's HEAD at the last build (cmake/build_info.cmake), not at the
// configure step: after a commit and a rebuild the record names the new commit.
TEST(RunRecord, CommitOfTheLastBuild) {
  const std::string cmd =
      std::string("git -C '") + fewha::source_dir() + "' rev-parse --short=12 HEAD 2>/dev/null";
  FILE* p = popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  char buf[64] = {};
  const bool got = std::fgets(buf, sizeof buf, p) != nullptr;
  const int status = pclose(p);
  if (!got || status != 0) GTEST_SKIP() << "the source tree is not a git checkout";
  std::string head(buf);
  while (!head.empty() && (head.back() == '\n' || head.back() == ' ')) head.pop_back();
  EXPECT_EQ(build_commit(), head) << "rebuild after committing: the record names the commit of "
                                     "the last build";
}

TEST_F(RunRecordOutput, DefaultResultsDirIsInTheCurrentDirectory) {
  fs::current_path(dir_);
  const fs::path expected = dir_ / "fewha-results" / short_hostname();
  EXPECT_EQ(default_results_dir(), expected.string());
  EXPECT_FALSE(fs::exists(dir_ / "fewha-results")) << "created before a program asked for it";
  const std::string source_results = std::string(fewha::source_dir()) + "/results";
  EXPECT_NE(default_results_dir().rfind(source_results, 0), 0u) << default_results_dir();
}

TEST_F(RunRecordOutput, PrepareResultsDirCreatesItOrRefusesAtOnce) {
  const fs::path out = dir_ / "a" / "b";
  prepare_results_dir(out.string());
  EXPECT_TRUE(fs::is_directory(out));
  EXPECT_TRUE(fs::is_empty(out)) << "the write probe was left behind";
  prepare_results_dir(out.string());  // an existing directory is fine

  std::ofstream(dir_ / "file") << "x";
  for (const fs::path& bad : {dir_ / "file", dir_ / "file" / "sub"}) {
    try {
      prepare_results_dir(bad.string(), "--out");
      ADD_FAILURE() << "accepted " << bad;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("--out " + bad.string()), std::string::npos)
          << e.what();
    }
  }
}

}  // namespace
}  // namespace fewha
