// perf_gate's instruction-count checks, end to end with the real programs (perf_gate runs
// perf_gate_count under callgrind) on the small `tiny` system: the counts written into a
// baseline pass against it and repeat exactly, 5 % injected instructions fail, a baseline 10 %
// too low fails, and refreshing only the counts keeps the rest of the baseline.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "file_test_support.hpp"

#ifdef FEWHA_PERF_GATE
namespace fewha {
namespace {

using nlohmann::json;

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kSanitizerBuild = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
constexpr bool kSanitizerBuild = true;
#else
constexpr bool kSanitizerBuild = false;
#endif
#else
constexpr bool kSanitizerBuild = false;
#endif
using testing::slurp;

class PerfGateInstructions : public testing::TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    if (std::system("valgrind --version >/dev/null 2>&1") != 0) GTEST_SKIP() << "no valgrind";
    if (kSanitizerBuild)
      GTEST_SKIP() << "sanitizer build: valgrind cannot run sanitizer-instrumented programs "
                      "(the normal build runs this test)";
  }
  // Exit status of perf_gate --only instructions on tiny (scalar and avx2) with `extra` options.
  int gate(const std::string& extra, const std::string& env = "") const {
    const std::string cmd = env + " '" FEWHA_PERF_GATE "' --only instructions --instruction-config "
                            "tiny --instruction-variants scalar,avx2 " + extra + " >'" +
                            path("out.txt") + "' 2>&1";
    const int status = std::system(cmd.c_str());
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  std::string output() const { return slurp(path("out.txt")); }
};

TEST_F(PerfGateInstructions, CountsPassRepeatAndFailWhenTheyGrow) {
  // A baseline with a timing entry that refreshing the counts must keep.
  const json old_baseline = {{"format", "fewha perf_gate baseline 1"},
                             {"speedup", {{"frame/avx2", {{"measured", 7.0}, {"min", 3.5}}}}}};
  std::ofstream(path("old.json")) << old_baseline.dump();
  ASSERT_EQ(gate("--baseline '" + path("old.json") + "' --write-baseline '" + path("base.json") + "'"), 0)
      << output();
  const json base = json::parse(slurp(path("base.json")));
  EXPECT_EQ(base.at("speedup"), old_baseline.at("speedup"));  // timing entries untouched
  const json& counts = base.at("instruction_counts").at("tiny");
  for (const char* region : {"frame/scalar", "apply_M/scalar", "frame/avx2", "apply_M/avx2"})
    ASSERT_GT(counts.value(region, 0.0), 1e4) << region;
  EXPECT_FALSE(counts.contains("frame/openmp"));  // not asked for
  EXPECT_DOUBLE_EQ(base.at("rules").at("instructions_rel_tol").get<double>(), 0.03);

  // The same build counts the same instructions: every check passes, at +0.00 %.
  ASSERT_EQ(gate("--baseline '" + path("base.json") + "'"), 0) << output();
  EXPECT_NE(output().find("instructions frame/avx2 tiny"), std::string::npos) << output();

  // 5 % more instructions inside the counted regions fail (limit +3 %).
  ASSERT_EQ(gate("--baseline '" + path("base.json") + "'", "FEWHA_GATE_INJECT_INSTRUCTIONS=5"), 1)
      << output();
  EXPECT_NE(output().find("FAIL instructions frame/scalar tiny"), std::string::npos) << output();
  EXPECT_NE(output().find("above the baseline"), std::string::npos) << output();

  // A baseline whose frame count is 10 % lower than what the code executes fails that check.
  json low = base;
  low["instruction_counts"]["tiny"]["frame/avx2"] = 0.9 * counts.at("frame/avx2").get<double>();
  std::ofstream(path("low.json")) << low.dump();
  ASSERT_EQ(gate("--baseline '" + path("low.json") + "'"), 1) << output();
  EXPECT_NE(output().find("FAIL instructions frame/avx2 tiny"), std::string::npos) << output();
  EXPECT_EQ(output().find("FAIL instructions apply_M/avx2"), std::string::npos) << output();
}

TEST_F(PerfGateInstructions, BadInjectionAndMissingDriverAreSetUpErrors) {
  std::ofstream(path("empty.json")) << "{}";
  EXPECT_EQ(gate("--baseline '" + path("empty.json") + "'", "FEWHA_GATE_INJECT_INSTRUCTIONS=abc"), 2);
  EXPECT_NE(output().find("FEWHA_GATE_INJECT_INSTRUCTIONS"), std::string::npos) << output();
  // Injecting needs baseline counts to take the share of.
  EXPECT_EQ(gate("--baseline '" + path("empty.json") + "'", "FEWHA_GATE_INJECT_INSTRUCTIONS=5"), 2);
  EXPECT_NE(output().find("no instruction counts"), std::string::npos) << output();
  EXPECT_EQ(gate("--baseline '" + path("empty.json") + "' --count-driver '" + path("nothing") + "'"), 2);
  EXPECT_NE(output().find("not found"), std::string::npos) << output();
}

}  // namespace
}  // namespace fewha
#endif
