// Static partitions of the operators' phases over the threads of a team, computed once per thread
// count at set-up (never per frame), with the predicted load of every thread.
//
// A phase is a list of work units in a fixed order (a row of a WFS's pupil, a row of a layer, a
// whole WFS...), each with its cost in the FLOP model of roofline/kernel_costs.hpp. Units of one
// item (a WFS, a layer) are consecutive rows. Two ways to split a phase:
//  - by_sequence: the unit sequence is cut into `threads` contiguous pieces of near-equal cost,
//    so a thread takes whole items (WFSs, layers) and splits one only at the ends of its piece:
//    the paper's global decomposition, load-balanced (the `global` strategy);
//  - by_item_rows: every item's rows are cut into `threads` pieces: each kernel call is shared by
//    all threads (the `local` strategy). Phases whose items are single units always go
//    by_sequence.
// Consecutive units of one item that land on one thread merge into one tile (a row range).
#pragma once

#include <string>
#include <vector>

#include "kernels/kernel_table.hpp"

namespace fewha {

struct WorkUnit {
  int item = 0;      // WFS, layer or DM index (phase-dependent)
  int row = 0;       // row within the item (0 for a whole-item unit)
  double cost = 0;   // FLOPs
};

// One thread's piece of an item: rows [begin, end).
struct Tile {
  int item = 0, begin = 0, end = 0;
};

struct PhasePartition {
  std::string name;
  std::vector<std::vector<Tile>> tiles;  // [thread]
  std::vector<double> cost;              // [thread], FLOPs
  double total() const;
  double largest() const;
  // Largest thread's share over the mean share (1 = perfect; 0 for an empty phase).
  double balance() const;
};

enum class Split { by_sequence, by_item_rows };

PhasePartition partition_phase(std::string name, const std::vector<WorkUnit>& units, int threads,
                               Split split);

// The split a strategy uses for phases of many rows per item.
Split row_split(ParallelStrategy strategy);

}  // namespace fewha
