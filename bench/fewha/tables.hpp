// The two scalability tables of bench_fewha, as aligned text (stdout) and Markdown (the
// results' .md file, for the README). Header-only so that tests/test_bench_fewha.cpp checks the
// same code.
#pragma once

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include "bench/fewha/run_result.hpp"
#include "bench/fewha/sweep_plan.hpp"

namespace fewha::bench {

struct Table {
  std::string title;
  std::vector<std::string> header;
  std::vector<bool> right_aligned;  // per column
  std::vector<std::vector<std::string>> rows;
};

inline std::string format_fixed(double value, int decimals) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, value);
  return buf;
}

inline std::string format_ms(double seconds) { return format_fixed(1e3 * seconds, 3); }

inline std::string format_general(double value, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", digits, value);
  return buf;
}

// Columns separated by two spaces, each padded to its widest cell; a dashed line under the header.
inline std::string format_text_table(const Table& t) {
  std::vector<std::size_t> width(t.header.size(), 0);
  for (std::size_t c = 0; c < t.header.size(); ++c) width[c] = t.header[c].size();
  for (const auto& row : t.rows)
    for (std::size_t c = 0; c < row.size() && c < width.size(); ++c)
      width[c] = std::max(width[c], row[c].size());
  auto line = [&](const std::vector<std::string>& cells) {
    std::string s;
    for (std::size_t c = 0; c < width.size(); ++c) {
      const std::string cell = c < cells.size() ? cells[c] : "";
      const std::string pad(width[c] - cell.size(), ' ');
      const bool right = c < t.right_aligned.size() && t.right_aligned[c];
      s += (c ? "  " : "") + (right ? pad + cell : cell + pad);
    }
    while (!s.empty() && s.back() == ' ') s.pop_back();
    return s + "\n";
  };
  std::string out = t.title.empty() ? "" : t.title + "\n";
  out += line(t.header);
  std::size_t total = 0;
  for (std::size_t c = 0; c < width.size(); ++c) total += width[c] + (c ? 2 : 0);
  out += std::string(total, '-') + "\n";
  for (const auto& row : t.rows) out += line(row);
  return out;
}

// GitHub-flavoured Markdown; '|' inside a cell is escaped.
inline std::string format_markdown_table(const Table& t) {
  auto cell = [](std::string s) {
    std::string e;
    for (char ch : s) e += ch == '|' ? std::string("\\|") : std::string(1, ch);
    return e;
  };
  std::string out = t.title.empty() ? "" : "**" + t.title + "**\n\n";
  out += "|";
  for (const auto& h : t.header) out += " " + cell(h) + " |";
  out += "\n|";
  for (std::size_t c = 0; c < t.header.size(); ++c)
    out += (c < t.right_aligned.size() && t.right_aligned[c]) ? " ---: |" : " :--- |";
  out += "\n";
  for (const auto& row : t.rows) {
    out += "|";
    for (std::size_t c = 0; c < t.header.size(); ++c)
      out += " " + cell(c < row.size() ? row[c] : "") + " |";
    out += "\n";
  }
  return out;
}

inline const RunResult* find_run(const std::vector<RunResult>& runs, const std::string& variant,
                                 int threads, int iterations) {
  for (const RunResult& r : runs)
    if (r.variant == variant && r.threads == threads && r.iterations == iterations) return &r;
  return nullptr;
}

namespace table_detail {
inline std::vector<std::string> measured_cells(const RunResult& r) {
  return {format_ms(r.time.median), format_ms(r.time.p99), format_ms(r.time.max),
          format_fixed(r.frames_per_second, 1), format_general(r.mean_relative_residual, 3)};
}
inline const std::vector<std::string> measured_header = {"median ms", "p99 ms", "max ms", "fps",
                                                         "|r|/|b|"};
}  // namespace table_detail

// Table 1: time per frame versus PCG iterations at plan.iterations_table_threads threads.
inline Table iterations_table(const SweepPlan& plan, const std::vector<RunResult>& runs) {
  Table t;
  const int threads = plan.iterations_table_threads;
  t.title = "Time per frame versus PCG iterations, " + std::to_string(threads) +
            (threads == 1 ? " thread" : " threads") + " (" + plan.iterations_table_threads_reason +
            ")";
  t.header = {"variant", "iters"};
  for (const auto& h : table_detail::measured_header) t.header.push_back(h);
  t.header.push_back("note");
  t.right_aligned = {false, true, true, true, true, true, true, false};
  for (const std::string& v : plan.variants)
    for (int k : plan.iterations) {
      const RunResult* r = find_run(runs, v, threads, k);
      if (!r) continue;
      std::vector<std::string> row = {v, std::to_string(k)};
      for (auto& c : table_detail::measured_cells(*r)) row.push_back(c);
      row.push_back(r->oversubscribed ? "oversubscribed" : "");
      t.rows.push_back(row);
    }
  return t;
}

// Table 2: time per frame versus threads at plan.threads_table_iterations iterations.
inline Table threads_table(const SweepPlan& plan, const std::vector<RunResult>& runs) {
  Table t;
  std::string iters;
  for (std::size_t i = 0; i < plan.threads_table_iterations.size(); ++i)
    iters += (i == 0 ? "" : i + 1 == plan.threads_table_iterations.size() ? " and " : ", ") +
             std::to_string(plan.threads_table_iterations[i]);
  t.title = "Time per frame versus threads, " + iters + " PCG iterations (" +
            std::to_string(plan.physical_cores) + " physical cores)";
  t.header = {"variant", "iters", "threads"};
  for (const auto& h : table_detail::measured_header) t.header.push_back(h);
  t.header.push_back("note");
  t.right_aligned = {false, true, true, true, true, true, true, true, false};
  for (const std::string& v : plan.variants)
    for (int k : plan.threads_table_iterations)
      for (int th : plan.threads) {
        const RunResult* r = find_run(runs, v, th, k);
        if (!r) continue;
        std::vector<std::string> row = {v, std::to_string(k), std::to_string(th)};
        for (auto& c : table_detail::measured_cells(*r)) row.push_back(c);
        row.push_back(r->oversubscribed ? "oversubscribed" : "");
        t.rows.push_back(row);
      }
  return t;
}

}  // namespace fewha::bench
