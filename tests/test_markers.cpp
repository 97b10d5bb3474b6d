// The likwid marker regions of core/markers.hpp: one well-formed, distinct name per phase, and
// the exclusive nesting (an inner region suspends the outer one) that keeps every region's
// counts its own work. Runs without likwid: RegionStack takes the start/stop calls as arguments.
#include <gtest/gtest.h>

#include <cctype>
#include <set>
#include <string>
#include <vector>

#include "core/markers.hpp"

namespace fewha::markers {
namespace {

std::vector<std::string> events;
void record_start(const char* r) { events.push_back(std::string("start ") + r); }
void record_stop(const char* r) { events.push_back(std::string("stop ") + r); }

TEST(Markers, OneDistinctIdentifierPerPhase) {
  std::set<std::string> seen;
  for (const char* r : phase_regions()) {
    const std::string name = r;
    EXPECT_TRUE(seen.insert(name).second) << "duplicate region " << name;
    ASSERT_FALSE(name.empty());
    for (char c : name)  // likwid-perfctr prints region names in its tables and files
      EXPECT_TRUE(std::isalnum(static_cast<unsigned char>(c)) || c == '_') << name;
  }
  EXPECT_EQ(seen.size(), 10u);
  for (const char* phase : {"W_inverse", "propagation", "shack_hartmann", "noise_weight",
                            "shack_hartmann_adjoint", "propagation_adjoint", "W_transpose",
                            "vector_ops", "pol", "fitting"})
    EXPECT_TRUE(seen.count(phase)) << phase;
}

TEST(Markers, InnerRegionSuspendsTheOuterOne) {
  events.clear();
  RegionStack stack(record_start, record_stop);
  stack.open("pol");
  stack.open("propagation");
  EXPECT_EQ(stack.depth(), 2u);
  stack.close();
  stack.open("shack_hartmann");
  stack.close();
  stack.close();
  EXPECT_EQ(stack.depth(), 0u);
  stack.close();  // nothing open: no call
  const std::vector<std::string> want = {
      "start pol",        "stop pol",          "start propagation", "stop propagation",
      "start pol",        "stop pol",          "start shack_hartmann", "stop shack_hartmann",
      "start pol",        "stop pol"};
  EXPECT_EQ(events, want);
}

TEST(Markers, MacrosCompileInEveryBuild) {
  // Without FEWHA_LIKWID the macros are no-ops; with it they open real (inactive) regions.
  FEWHA_REGION(kFitting);
  FEWHA_MARKER_START(kVectorOps);
  FEWHA_MARKER_STOP(kVectorOps);
  SUCCEED();
}

}  // namespace
}  // namespace fewha::markers
