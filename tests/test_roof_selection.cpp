// Which bandwidth roof a kernel is held against (roofline/roof_selection.hpp): the level of its
// working set, the L1/L2 boundary, the raise when a kernel beats its roof, the flag when it beats
// every roof, and the level roofs read from a ceilings document.
#include <gtest/gtest.h>

#include <limits>

#include "roofline/kernel_costs.hpp"
#include "roofline/roof_selection.hpp"

namespace fewha::roofline {
namespace {

const double kInf = std::numeric_limits<double>::infinity();

// A 48 KiB L1 and a 1 MiB L2 per core (this project's VM): bands as level_bands makes them.
std::vector<LevelRoof> vm_levels() {
  return {{"L1", 0, 24576, 240, "triad"},
          {"L2", 98304, 524288, 180, "triad"},
          {"L3", 2097152, 266e6, 85, "read"},
          {"DRAM", 483e6, kInf, 20, "triad"}};
}

TEST(RoofSelection, WorkingSetPicksItsLevel) {
  const auto levels = vm_levels();
  RoofChoice c = home_roof(levels, 16e3);  // below L1
  EXPECT_EQ(c.home, "L1");
  EXPECT_EQ(c.level, "L1");
  EXPECT_DOUBLE_EQ(c.GBps, 240);
  c = home_roof(levels, 200e3);
  EXPECT_EQ(c.home, "L2");
  EXPECT_DOUBLE_EQ(c.GBps, 180);
  c = home_roof(levels, 8e6);
  EXPECT_EQ(c.home, "L3");
  c = home_roof(levels, 1e9);
  EXPECT_EQ(c.home, "DRAM");
  EXPECT_DOUBLE_EQ(c.GBps, 20);
}

TEST(RoofSelection, BoundaryBetweenBandsTakesTheFasterLevel) {
  // 48 KB: more than half the L1, less than twice it: partly in L1, partly in L2.
  const RoofChoice c = home_roof(vm_levels(), 48e3);
  EXPECT_EQ(c.home, "L1/L2");
  EXPECT_EQ(c.level, "L1");
  EXPECT_DOUBLE_EQ(c.GBps, 240);
  EXPECT_EQ(home_roof(vm_levels(), 1.5e6).home, "L2/L3");
}

TEST(RoofSelection, AKernelBelowItsRoofKeepsIt) {
  const RoofChoice c = choose_roof(vm_levels(), 200e3, 150);
  EXPECT_EQ(c.level, "L2");
  EXPECT_FALSE(c.raised);
  EXPECT_FALSE(c.exceeds);
}

TEST(RoofSelection, AKernelAboveItsRoofIsHeldAgainstOneItDoesNotExceed) {
  // The measured situation: axpy on a 197 KB working set at 215 GB/s against an L2 triad roof of
  // 180 GB/s (118 %). It must get a roof it does not exceed.
  const RoofChoice c = choose_roof(vm_levels(), 197e3, 215);
  EXPECT_TRUE(c.raised);
  EXPECT_FALSE(c.exceeds);
  EXPECT_EQ(c.level, "L1");
  EXPECT_GE(c.GBps, 215);
  EXPECT_EQ(c.home, "L2");  // still reported as an L2 working set
  // A DRAM-sized kernel above the DRAM roof goes to the slowest faster roof that bounds it.
  const RoofChoice d = choose_roof(vm_levels(), 1e9, 50);
  EXPECT_EQ(d.level, "L3");
  EXPECT_TRUE(d.raised);
}

TEST(RoofSelection, AKernelAboveEveryRoofIsFlagged) {
  const RoofChoice c = choose_roof(vm_levels(), 200e3, 300);
  EXPECT_TRUE(c.exceeds);
  EXPECT_EQ(c.level, "L1");  // the highest roof there is
  EXPECT_LT(c.GBps, 300);
}

TEST(RoofSelection, WorkingSetOfInPlaceUpdates) {
  // axpy / xpay: 12 B of traffic per element on x and y (8 B); the others touch what they count.
  EXPECT_DOUBLE_EQ(working_set_bytes("axpy", axpy_cost(1000)), 8000);
  EXPECT_DOUBLE_EQ(working_set_bytes("xpay", xpay_cost(1000)), 8000);
  EXPECT_DOUBLE_EQ(working_set_bytes("dot", dot_cost(1000)), 8000);
  EXPECT_DOUBLE_EQ(working_set_bytes("pointwise_mult", pointwise_mult_cost(1000)), 12000);
  EXPECT_DOUBLE_EQ(working_set_bytes("copy", copy_cost(1000)), 8000);
}

TEST(RoofSelection, LevelRoofsFromACeilingsDocument) {
  // The highest bandwidth kernel of each band is the level's roof; a level without any
  // bandwidth is left out.
  const nlohmann::json entry = {
      {"roofs",
       {{"1",
         {{"bands",
           {{{"level", "L1"}, {"min_bytes_per_thread", 0.0}, {"max_bytes_per_thread", 24576.0}},
            {{"level", "L2"}, {"min_bytes_per_thread", 98304.0}, {"max_bytes_per_thread", 524288.0}},
            {{"level", "L3"}, {"min_bytes_per_thread", 2e6}, {"max_bytes_per_thread", 3e6}},
            {{"level", "DRAM"}, {"min_bytes_per_thread", 5e8}, {"max_bytes_per_thread", -1.0}}}},
          {"bandwidth_GBps",
           {{"L1", {{"read", 160.0}, {"triad", 231.0}, {"update", 250.0}}},
            {"L2", {{"read", 207.0}, {"triad", 180.0}, {"update", 200.0}}},
            {"DRAM", {{"triad", 19.7}}}}}}}}}};
  const auto levels = level_roofs(entry, 1, "roofs");
  ASSERT_EQ(levels.size(), 3u);
  EXPECT_EQ(levels[0].level, "L1");
  EXPECT_DOUBLE_EQ(levels[0].GBps, 250);
  EXPECT_EQ(levels[0].kernel, "update");
  EXPECT_EQ(levels[1].kernel, "read");
  EXPECT_EQ(levels[2].level, "DRAM");
  EXPECT_TRUE(std::isinf(levels[2].max_bytes));
  EXPECT_THROW(level_roofs(entry, 2, "roofs"), std::out_of_range);
  EXPECT_THROW(home_roof({}, 1e3), std::invalid_argument);
}

TEST(RoofSelection, EachIsaHasItsOwnBandwidthRoofs) {
  // avx512 variants are held against the roofs of the 512-bit kernels, the others against the
  // default ones; an ISA the ceilings did not measure, or an old file, gives the default roofs.
  const nlohmann::json bands = {
      {{"level", "L1"}, {"min_bytes_per_thread", 0.0}, {"max_bytes_per_thread", 24576.0}},
      {{"level", "L2"}, {"min_bytes_per_thread", 98304.0}, {"max_bytes_per_thread", 524288.0}}};
  const nlohmann::json avx2 = {{"L1", {{"triad", 340.0}, {"update", 338.0}}},
                               {"L2", {{"update", 280.0}}}};
  const nlohmann::json avx512 = {{"L1", {{"triad", 610.0}, {"update", 600.0}}},
                                 {"L2", {{"update", 300.0}}}};
  nlohmann::json entry;
  entry["roofs"]["1"] = {{"bands", bands},
                         {"bandwidth_GBps", avx2},
                         {"bandwidth_GBps_by_isa", {{"avx2", avx2}, {"avx512", avx512}}}};
  EXPECT_DOUBLE_EQ(level_roofs(entry, 1, "roofs")[0].GBps, 340);
  EXPECT_DOUBLE_EQ(level_roofs(entry, 1, "roofs", "avx2")[0].GBps, 340);
  const auto wide = level_roofs(entry, 1, "roofs", "avx512");
  ASSERT_EQ(wide.size(), 2u);
  EXPECT_DOUBLE_EQ(wide[0].GBps, 610);
  EXPECT_EQ(wide[0].kernel, "triad");
  EXPECT_DOUBLE_EQ(wide[1].GBps, 300);
  EXPECT_DOUBLE_EQ(level_roofs(entry, 1, "roofs", "sse2")[0].GBps, 340);
  entry["roofs"]["1"].erase("bandwidth_GBps_by_isa");
  EXPECT_DOUBLE_EQ(level_roofs(entry, 1, "roofs", "avx512")[0].GBps, 340);
}

}  // namespace
}  // namespace fewha::roofline
