#include "core/schedule.hpp"

#include <algorithm>
#include <stdexcept>

namespace fewha {

namespace {

// Appends unit u to thread t's tiles, extending the last tile when it is the next row of the
// same item.
void add_unit(PhasePartition& p, int t, const WorkUnit& u) {
  std::vector<Tile>& tiles = p.tiles[t];
  if (!tiles.empty() && tiles.back().item == u.item && tiles.back().end == u.row)
    ++tiles.back().end;
  else
    tiles.push_back({u.item, u.row, u.row + 1});
  p.cost[t] += u.cost;
}

// Cuts units [first, last) into `threads` contiguous pieces of near-equal cost: a unit goes to
// the thread whose share [t W / T, (t + 1) W / T) holds the middle of the unit's cost interval.
void split_sequence(PhasePartition& p, const std::vector<WorkUnit>& units, std::size_t first,
                    std::size_t last, int threads) {
  double total = 0;
  for (std::size_t i = first; i < last; ++i) total += units[i].cost;
  double before = 0;
  for (std::size_t i = first; i < last; ++i) {
    const double middle = before + 0.5 * units[i].cost;
    int t = total > 0 ? static_cast<int>(middle / total * threads)
                      : static_cast<int>((i - first) * threads / (last - first));
    t = std::clamp(t, 0, threads - 1);
    add_unit(p, t, units[i]);
    before += units[i].cost;
  }
}

}  // namespace

double PhasePartition::total() const {
  double s = 0;
  for (double c : cost) s += c;
  return s;
}

double PhasePartition::largest() const {
  return cost.empty() ? 0 : *std::max_element(cost.begin(), cost.end());
}

double PhasePartition::balance() const {
  const double t = total();
  return t > 0 ? largest() / (t / static_cast<double>(cost.size())) : 0;
}

Split row_split(ParallelStrategy strategy) {
  return strategy == ParallelStrategy::local ? Split::by_item_rows : Split::by_sequence;
}

PhasePartition partition_phase(std::string name, const std::vector<WorkUnit>& units, int threads,
                               Split split) {
  if (threads < 1) throw std::invalid_argument("partition_phase: threads must be >= 1");
  PhasePartition p;
  p.name = std::move(name);
  p.tiles.resize(threads);
  p.cost.assign(threads, 0.0);
  bool single_units = true;  // every item one unit: nothing to split within items
  for (std::size_t i = 1; i < units.size(); ++i)
    if (units[i].item == units[i - 1].item) single_units = false;
  if (split == Split::by_sequence || single_units) {
    split_sequence(p, units, 0, units.size(), threads);
    return p;
  }
  for (std::size_t first = 0; first < units.size();) {
    std::size_t last = first + 1;
    while (last < units.size() && units[last].item == units[first].item) ++last;
    split_sequence(p, units, first, last, threads);
    first = last;
  }
  return p;
}

}  // namespace fewha
