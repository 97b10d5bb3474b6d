// The static partitions (core/schedule.hpp) and the execution of a frame on a team
// (core/execution.hpp): deterministic checks, no timing.
#include <gtest/gtest.h>

#include <dirent.h>

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/frame_balance.hpp"
#include "core/prior.hpp"
#include "core/reconstructor.hpp"
#include "core/schedule.hpp"
#include "core/system.hpp"
#include "sim/model_stream.hpp"
#include "tests/variant_test_support.hpp"

namespace fewha {
namespace {

const System& maory() {
  static const std::unique_ptr<System> sys =
      std::make_unique<System>(build_system(load_config("maory")));
  return *sys;
}

TEST(PartitionPhase, SequenceSplitKeepsOrderAndCoversEveryUnitOnce) {
  // Items of 10, 30 and 20 rows of unit cost on 4 threads: 15 rows each.
  std::vector<WorkUnit> units;
  for (int item = 0, rows[] = {10, 30, 20}; item < 3; ++item)
    for (int r = 0; r < rows[item]; ++r) units.push_back({item, r, 1.0});
  const PhasePartition p = partition_phase("test", units, 4, Split::by_sequence);
  ASSERT_EQ(p.tiles.size(), 4u);
  for (double c : p.cost) EXPECT_DOUBLE_EQ(c, 15.0);
  EXPECT_DOUBLE_EQ(p.balance(), 1.0);
  // Thread 0: all of item 0 and rows 0..4 of item 1; thread 3: rows 5..19 of item 2.
  ASSERT_EQ(p.tiles[0].size(), 2u);
  EXPECT_EQ(p.tiles[0][0].item, 0);
  EXPECT_EQ(p.tiles[0][0].end, 10);
  EXPECT_EQ(p.tiles[0][1].item, 1);
  EXPECT_EQ(p.tiles[0][1].end, 5);
  ASSERT_EQ(p.tiles[3].size(), 1u);
  EXPECT_EQ(p.tiles[3][0].item, 2);
  EXPECT_EQ(p.tiles[3][0].begin, 5);
  EXPECT_EQ(p.tiles[3][0].end, 20);
}

TEST(PartitionPhase, ItemRowSplitGivesEveryThreadAPieceOfEveryItem) {
  std::vector<WorkUnit> units;
  for (int item = 0; item < 2; ++item)
    for (int r = 0; r < 9; ++r) units.push_back({item, r, 1.0});
  const PhasePartition p = partition_phase("test", units, 3, Split::by_item_rows);
  for (const auto& tiles : p.tiles) {
    ASSERT_EQ(tiles.size(), 2u);
    EXPECT_EQ(tiles[0].end - tiles[0].begin, 3);
    EXPECT_EQ(tiles[1].item, 1);
  }
}

TEST(PartitionPhase, WholeItemsGoBySequenceEvenForTheLocalStrategy) {
  std::vector<WorkUnit> units;
  for (int item = 0; item < 4; ++item) units.push_back({item, 0, 1.0});
  const PhasePartition p = partition_phase("test", units, 2, Split::by_item_rows);
  EXPECT_EQ(p.tiles[0].size(), 2u);
  EXPECT_EQ(p.tiles[1].size(), 2u);
}

// The predicted balance of a MAORY frame (2 PCG iterations, closed loop) from the partitions
// themselves, for 1 to 16 threads: the largest thread's FLOPs over the mean, summed over the
// phases the barriers separate. The project's target is 1.10 at every thread count; it holds up
// to 11 threads for hybrid; openmp, which cuts every kernel call into a piece per thread, stays
// within 1.12 up to 9 threads (the paper's thread count). Beyond, the noise
// weighting, which takes a whole WFS per thread (its tip-tilt removal needs all of a WFS's
// slopes), leaves threads idle: 9 WFSs on 12-16 threads. Those counts are held to the bounds
// the current partition reaches (docs/parallel-execution.md), so that a regression shows.
TEST(FrameBalance, MaoryPartitionsAreBalancedFrom1To16Threads) {
  const System& sys = maory();
  for (const char* variant : {"openmp", "hybrid"}) {
    const VariantInfo* info = nullptr;
    const std::vector<VariantInfo> all = variants();
    for (const VariantInfo& v : all)
      if (v.name == variant) info = &v;
    ASSERT_NE(info, nullptr);
    if (!info->available) continue;
    Tomography<float> op(sys, make_prior(sys), sys.config.reconstructor.alpha, *info->kernels);
    for (int threads = 1; threads <= 16; ++threads) {
      const FrameBalance f = frame_balance(op.schedule(threads), sys.n_coeffs, 2, 2, true);
      std::printf("  %-6s %2d threads: frame balance %.3f\n", variant, threads, f.frame());
      const bool hybrid = std::string(variant) == "hybrid";
      const double bound = hybrid ? (threads <= 11 ? 1.10 : 1.17) : (threads <= 9 ? 1.12 : 1.25);
      if (threads == 1) {
        EXPECT_DOUBLE_EQ(f.frame(), 1.0);
      } else {
        EXPECT_LE(f.frame(), bound) << variant << " at " << threads << " threads";
      }
    }
  }
}

// The fused per-WFS data term takes whole WFSs per thread: on MAORY's 9 WFSs the automatic
// choice fuses at 1 to 3 threads and at 9, and keeps the phases' row tiles where whole WFSs
// would leave the busiest thread more than kFusedLoadMargin over them (6 to 8, 10 and more).
TEST(FusedDataTerm, MaoryFusesWhereWholeWfsSplitsBalance) {
  const System& sys = maory();
  Tomography<float> op(sys, make_prior(sys), sys.config.reconstructor.alpha,
                       reference_kernels<float>());
  for (int threads = 1; threads <= 16; ++threads) {
    const OperatorSchedule& s = op.schedule(threads);
    const double phased = s.pupils.largest() + s.slopes.largest() + s.weights.largest() +
                          s.pupil_adjoints.largest();
    EXPECT_NEAR(s.fused_wfs.total(), s.pupils.total() + s.slopes.total() + s.weights.total() +
                                         s.pupil_adjoints.total(), 1e-6 * s.fused_wfs.total());
    for (const auto& tiles : s.fused_wfs.tiles)
      for (const Tile& t : tiles) EXPECT_EQ(t.end - t.begin, 1) << "a fused unit is a whole WFS";
    EXPECT_EQ(s.fuse_data_term,
              s.fused_wfs.largest() <= (1 + Tomography<float>::kFusedLoadMargin) * phased)
        << threads << " threads";
    const bool expected = threads <= 3 || threads == 9;
    EXPECT_EQ(s.fuse_data_term, expected) << threads << " threads";
    op.set_data_term_pass(DataTermPass::phased);
    EXPECT_FALSE(op.fuses_data_term(s));
    op.set_data_term_pass(DataTermPass::fused);
    EXPECT_TRUE(op.fuses_data_term(s));
    op.set_data_term_pass(DataTermPass::automatic);
    EXPECT_EQ(op.fuses_data_term(s), expected);
  }
}

int threads_of_this_process() {
  int n = 0;
  if (DIR* d = opendir("/proc/self/task")) {
    while (const dirent* e = readdir(d)) n += e->d_name[0] != '.';
    closedir(d);
  }
  return n;
}

// After the first frame, frames create no threads: the team comes from the runtime's pool and
// nothing nests a team inside it.
TEST(TeamExecution, FramesCreateNoThreadsAfterTheFirst) {
  const System sys = build_system(load_config("tiny"));
  testing::ThreadCountGuard guard;
  for (const std::string& name : testing::available_variants()) {
    set_threads(2);
    Reconstructor rec(sys, select_variant(name), ReconstructorOptions::from_config(sys.config));
    ModelSlopeStream stream(sys, ModelStreamOptions{});
    std::vector<float> s(sys.n_slopes), a(sys.n_actuators);
    stream.open_loop_slopes(0, s.data());
    rec.reconstruct_frame(s.data(), a.data());
    const int before = threads_of_this_process();
    for (int i = 1; i <= 100; ++i) {
      stream.open_loop_slopes(i, s.data());
      rec.reconstruct_frame(s.data(), a.data());
    }
    EXPECT_EQ(threads_of_this_process(), before) << name << ": threads created during 100 frames";
  }
}

}  // namespace
}  // namespace fewha
