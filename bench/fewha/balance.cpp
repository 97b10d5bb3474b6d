#include "bench/fewha/balance.hpp"

#include <algorithm>

#include "core/prior.hpp"
#include "variants/registry.hpp"

namespace fewha::bench {

std::vector<int> balance_thread_counts(const std::vector<int>& sweep_threads) {
  std::vector<int> t = sweep_threads;
  for (int n : {2, 4, 8, 9, 12, 16}) t.push_back(n);
  std::sort(t.begin(), t.end());
  t.erase(std::unique(t.begin(), t.end()), t.end());
  return t;
}

std::vector<BalanceRow> partition_balances(const System& sys, const std::vector<std::string>& variants,
                                           const std::vector<int>& threads, int iterations) {
  std::vector<BalanceRow> rows;
  const std::vector<double> prior = make_prior(sys);
  for (const std::string& name : variants) {
    const KernelTable<float>& k = select_variant(name);
    if (k.strategy == ParallelStrategy::serial) continue;
    Tomography<float> op(sys, prior, sys.config.reconstructor.alpha, k);
    for (int t : threads) {
      BalanceRow row;
      row.variant = name;
      row.threads = t;
      row.iterations = iterations;
      row.balance = frame_balance(op.schedule(t), sys.n_coeffs, iterations, iterations, true);
      double total = 0;
      for (const PhaseLoad& p : row.balance.phases) total += p.calls * p.mean * t;
      for (const PhaseLoad& p : row.balance.phases)
        if (p.calls * p.mean * t >= 0.05 * total && p.balance() > row.worst_phase_balance) {
          row.worst_phase = p.name;
          row.worst_phase_balance = p.balance();
        }
      rows.push_back(std::move(row));
    }
  }
  return rows;
}

double frame_balance_of(const std::vector<BalanceRow>& rows, const std::string& variant,
                        int threads) {
  for (const BalanceRow& r : rows)
    if (r.variant == variant && r.threads == threads) return r.balance.frame();
  return 1.0;
}

Table balance_table(const std::vector<BalanceRow>& rows, int physical_cores) {
  Table t;
  t.title = "Predicted load balance of the static partitions (FLOP model, " +
            std::to_string(rows.empty() ? 2 : rows.front().iterations) +
            " PCG iterations): largest thread's share / mean share";
  t.header = {"variant", "threads", "frame balance", "speed-up bound",
              "least balanced large phase", "its balance", ""};
  t.right_aligned = {false, true, true, true, false, true, false};
  for (const BalanceRow& r : rows)
    t.rows.push_back({r.variant, std::to_string(r.threads), format_fixed(r.balance.frame(), 3),
                      format_fixed(r.threads / r.balance.frame(), 2) + "x", r.worst_phase,
                      format_fixed(r.worst_phase_balance, 3),
                      r.threads > physical_cores ? "more threads than cores here" : ""});
  return t;
}

}  // namespace fewha::bench
