// fewha_soak's per-iteration statistics, which come from the solver's monitor (PcgMonitor): one
// contraction |r_k| / |r_(k-1)| per PCG step index, every step of every frame counted.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "tests/file_test_support.hpp"

namespace fewha {
namespace {

using testing::slurp;

class SoakMonitor : public testing::TempDirTest {};

#ifdef FEWHA_SOAK
TEST_F(SoakMonitor, RecordsEveryPcgStep) {
  const int frames = 40;
  const std::string cmd = std::string(FEWHA_SOAK) +
                          " --config tiny --variant scalar --frames " + std::to_string(frames) +
                          " --recorded 16 --sample-every 4 --true-residual-every 8 --out '" +
                          path("soak") + "' 2>&1";
  FILE* pipe = popen(cmd.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string out;
  char buf[512];
  while (std::fgets(buf, sizeof buf, pipe)) out += buf;
  pclose(pipe);
  EXPECT_NE(out.find("PCG steps without |r| decrease"), std::string::npos) << out;

  std::string json_path;
  for (const auto& e : std::filesystem::directory_iterator(path("soak")))
    if (e.path().extension() == ".json") json_path = e.path().string();
  ASSERT_FALSE(json_path.empty()) << out;
  const nlohmann::json solver = nlohmann::json::parse(slurp(json_path)).at("solver");
  // tiny runs loop.iterations = 2 (the MAORY default) with no tolerance: 2 steps per frame.
  const auto contraction = solver.at("step_contraction").get<std::vector<double>>();
  ASSERT_EQ(contraction.size(), 2u);
  for (double c : contraction) {
    EXPECT_GT(c, 0.0);
    EXPECT_LT(c, 1.5) << "a PCG step on a healthy loop shrinks |r| on average";
  }
  EXPECT_EQ(solver.at("pcg_steps").get<long long>(), 2LL * frames);
  EXPECT_LE(solver.at("stagnant_steps").get<long long>(), 2LL * frames);
  EXPECT_GE(solver.at("max_step_growth").get<double>(), 0.0);
}
#endif

}  // namespace
}  // namespace fewha
