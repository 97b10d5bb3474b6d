// Shack-Hartmann operator Gamma, its adjoint, and the NGS binning B (docs/mathematics.md, "Shack-Hartmann Gamma").
#include "kernels/shack_hartmann.hpp"

#include <algorithm>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <utility>

namespace fewha::kernels {

namespace {

// Gamma^T's pieces of every corner row (kernels/shack_hartmann.hpp, AdjointPiece): stretches of
// at least kPieceWidth corners that read the same runs the same way become kZero / kPlain
// pieces, the corners between them kEdge pieces of up to kPieceWidth.
constexpr int kPieceWidth = 8;

void build_adjoint_pieces(ShackHartmannPlan& plan) {
  const int n_sub = plan.n_sub, n_corner = n_sub + 1;
  plan.adjoint_pieces.clear();
  plan.row_pieces.assign(static_cast<std::size_t>(n_corner) + 1, 0);
  // The run of subaperture row r holding column c (-1: inactive, off the grid, or no row r).
  std::vector<int> up_run(static_cast<std::size_t>(n_sub) + 2), down_run(up_run.size());
  const auto fill = [&](std::vector<int>& run_at, int r) {  // run_at[c + 1] for c in [-1, n_sub]
    std::fill(run_at.begin(), run_at.end(), -1);
    if (r < 0 || r >= n_sub) return;
    for (int k = plan.row_runs[r]; k < plan.row_runs[r + 1]; ++k)
      for (int q = 0; q < plan.runs[k].length; ++q) run_at[plan.runs[k].col + q + 1] = k;
  };
  struct Reads {  // the runs corner c reads: columns c - 1 and c of the up and down rows
    int up_left, up_here, down_left, down_here;
    bool operator==(const Reads& o) const {
      return up_left == o.up_left && up_here == o.up_here && down_left == o.down_left &&
             down_here == o.down_here;
    }
    bool plain() const { return up_left == up_here && down_left == down_here; }
  };
  std::vector<Reads> reads(static_cast<std::size_t>(n_corner));
  std::vector<int> same_from(static_cast<std::size_t>(n_corner) + 1, 0);  // plain corners alike from c
  const auto slope_at = [&](int run) { return run < 0 ? 0 : plan.runs[run].first - plan.runs[run].col; };
  for (int i = 0; i <= n_sub; ++i) {
    fill(up_run, i - 1);
    fill(down_run, i);
    for (int c = 0; c < n_corner; ++c)
      reads[c] = {up_run[c], up_run[c + 1], down_run[c], down_run[c + 1]};
    same_from[n_corner] = 0;
    for (int c = n_corner - 1; c >= 0; --c)
      same_from[c] = !reads[c].plain() ? 0
                     : c + 1 < n_corner && reads[c + 1] == reads[c] ? same_from[c + 1] + 1
                                                                    : 1;
    int c = 0;
    while (c < n_corner) {
      AdjointPiece piece;
      piece.col = c;
      const Reads r = reads[c];
      if (same_from[c] >= kPieceWidth) {
        piece.length = same_from[c];
        piece.up_here = r.up_here >= 0;
        piece.down_here = r.down_here >= 0;
        piece.kind = piece.up_here || piece.down_here ? AdjointPiece::kPlain : AdjointPiece::kZero;
        piece.up_at = slope_at(r.up_here);
        piece.down_at = slope_at(r.down_here);
      } else {
        // Up to kPieceWidth corners reading one run per row: those before the next long
        // stretch, then the first of that stretch as long as at least kPieceWidth of it remain
        // (fewer blocks for the plain piece after it).
        int up = -1, down = -1;
        int e = c;
        for (; e < n_corner && e - c < kPieceWidth &&
               (e == c || same_from[e] < kPieceWidth || same_from[e] > kPieceWidth);
             ++e) {
          const Reads& re = reads[e];
          const int u = re.up_left >= 0 ? re.up_left : re.up_here;
          const int d = re.down_left >= 0 ? re.down_left : re.down_here;
          if ((u >= 0 && up >= 0 && u != up) || (d >= 0 && down >= 0 && d != down)) break;
          if (u >= 0) up = u;
          if (d >= 0) down = d;
          const unsigned char bit = static_cast<unsigned char>(1u << (e - c));
          if (re.up_left >= 0) piece.up_left |= bit;
          if (re.up_here >= 0) piece.up_here |= bit;
          if (re.down_left >= 0) piece.down_left |= bit;
          if (re.down_here >= 0) piece.down_here |= bit;
        }
        piece.kind = AdjointPiece::kEdge;
        piece.length = e - c;
        piece.up_at = slope_at(up);
        piece.down_at = slope_at(down);
      }
      plan.adjoint_pieces.push_back(piece);
      c += piece.length;
    }
    plan.row_pieces[i + 1] = static_cast<int>(plan.adjoint_pieces.size());
  }
}

}  // namespace

void finalize_plan(ShackHartmannPlan& plan) {
  const int n_sub = plan.n_sub;
  if (n_sub < 0) throw std::invalid_argument("finalize_plan: negative n_sub");
  plan.runs.clear();
  plan.row_runs.assign(static_cast<std::size_t>(n_sub) + 1, 0);
  const int n_active = plan.n_active();
  for (int m = 0; m < n_active; ++m) {
    const int s = plan.active[m];
    if (s < 0 || s >= n_sub * n_sub || (m > 0 && s <= plan.active[m - 1]))
      throw std::invalid_argument("finalize_plan: active[" + std::to_string(m) + "] = " +
                                  std::to_string(s) + " is out of range or not ascending");
    const int i = s / n_sub, j = s % n_sub;
    ActiveRun* last = plan.runs.empty() ? nullptr : &plan.runs.back();
    if (last && last->row == i && last->col + last->length == j)
      ++last->length;
    else
      plan.runs.push_back({i, j, 1, m});
  }
  // row_runs[i] = first run of row >= i (runs are row-major).
  std::size_t r = 0;
  for (int i = 0; i <= n_sub; ++i) {
    while (r < plan.runs.size() && plan.runs[r].row < i) ++r;
    plan.row_runs[i] = static_cast<int>(r);
  }
  build_adjoint_pieces(plan);
  plan.runs_for_n_active = n_active;
}

// Subaperture (i, j) has corners phi_{i,j}, phi_{i,j+1}, phi_{i+1,j}, phi_{i+1,j+1} on the
// (n_sub+1)^2 grid; s^x averages the two x differences, s^y the two y differences.
namespace {
// Active indices [first, last) of the subapertures in rows [r0, r1) (active is ascending).
std::pair<std::size_t, std::size_t> active_in_rows(const ShackHartmannPlan& plan, int r0, int r1) {
  const auto begin = plan.active.begin();
  const auto first = std::lower_bound(begin, plan.active.end(), r0 * plan.n_sub);
  const auto last = std::lower_bound(first, plan.active.end(), r1 * plan.n_sub);
  return {static_cast<std::size_t>(first - begin), static_cast<std::size_t>(last - begin)};
}
}  // namespace

template <class T>
void shack_hartmann_rows(const ShackHartmannPlan& plan, const T* phase, T* slopes, int r0,
                         int r1) {
  const int n_sub = plan.n_sub;
  const std::size_t stride = static_cast<std::size_t>(n_sub) + 1;
  const std::size_t n_active = plan.active.size();
  T* sx = slopes;
  T* sy = slopes + n_active;
  const T half = T(0.5);
  const auto [first, last] = active_in_rows(plan, r0, r1);
  for (std::size_t m = first; m < last; ++m) {
    const int s = plan.active[m];
    const std::size_t i = static_cast<std::size_t>(s / n_sub);
    const std::size_t j = static_cast<std::size_t>(s % n_sub);
    const T* top = phase + i * stride + j;  // phi_{i,j}, phi_{i,j+1}
    const T* bottom = top + stride;         // phi_{i+1,j}, phi_{i+1,j+1}
    sx[m] = half * ((top[1] - top[0]) + (bottom[1] - bottom[0]));
    sy[m] = half * ((bottom[0] - top[0]) + (bottom[1] - top[1]));
  }
}

template <class T>
void shack_hartmann(const ShackHartmannPlan& plan, const T* phase, T* slopes) {
  shack_hartmann_rows(plan, phase, slopes, 0, plan.n_sub);
}

// Gamma^T: each active subaperture scatters its two slopes onto its four corners with the
// signs of the forward differences. On corner rows [r0, r1) only the subaperture rows
// r0 - 1 .. r1 - 1 that touch them scatter, and only into those rows.
template <class T>
void shack_hartmann_adjoint_rows(const ShackHartmannPlan& plan, const T* slopes, T* phase,
                                 int r0, int r1) {
  const int n_sub = plan.n_sub;
  const std::size_t stride = static_cast<std::size_t>(n_sub) + 1;
  const std::size_t n_active = plan.active.size();
  std::fill(phase + r0 * stride, phase + r1 * stride, T(0));
  const T* sx = slopes;
  const T* sy = slopes + n_active;
  const T half = T(0.5);
  const auto [first, last] = active_in_rows(plan, std::max(r0 - 1, 0), std::min(r1, n_sub));
  for (std::size_t m = first; m < last; ++m) {
    const int s = plan.active[m];
    const int i = s / n_sub;
    const std::size_t j = static_cast<std::size_t>(s % n_sub);
    T* top = phase + i * stride + j;
    T* bottom = top + stride;
    const T a = half * sx[m];
    const T b = half * sy[m];
    if (i >= r0) {
      top[0] += -a - b;
      top[1] += a - b;
    }
    if (i + 1 < r1) {
      bottom[0] += -a + b;
      bottom[1] += a + b;
    }
  }
}

template <class T>
void shack_hartmann_adjoint(const ShackHartmannPlan& plan, const T* slopes, T* phase) {
  shack_hartmann_adjoint_rows(plan, slopes, phase, 0, plan.n_sub + 1);
}

void finalize_ngs_binning(NgsBinningPlan& plan) {
  std::vector<int> owners(static_cast<std::size_t>(std::max(plan.n_fine_active, 0)), 0);
  for (const std::vector<int>& members : plan.members)
    for (int m : members) {
      if (m < 0 || m >= plan.n_fine_active)
        throw std::invalid_argument("finalize_ngs_binning: member " + std::to_string(m) +
                                    " is not a fine active index in [0, " +
                                    std::to_string(plan.n_fine_active) + ")");
      ++owners[m];
    }
  plan.disjoint = true;
  plan.unbinned.clear();
  for (int m = 0; m < plan.n_fine_active; ++m) {
    if (owners[m] > 1) plan.disjoint = false;
    if (owners[m] == 0) plan.unbinned.push_back(m);
  }
  plan.member_runs.clear();
  plan.big_runs.assign(1, 0);
  for (const std::vector<int>& members : plan.members) {
    for (std::size_t q = 0; q < members.size(); ++q) {
      MemberRun* last = q == 0 ? nullptr : &plan.member_runs.back();
      if (last && members[q] == last->first + last->length)
        ++last->length;
      else
        plan.member_runs.push_back({members[q], 1});
    }
    plan.big_runs.push_back(static_cast<int>(plan.member_runs.size()));
  }
  plan.derived_for_n_fine = plan.n_fine_active;
  plan.derived_for_n_big = plan.n_big_active();
}

// Mean of the members' fine slopes, x block then y block. A big subaperture without members
// (not produced by build_system) would have an undefined mean; it reads as 0 here.
template <class T>
void ngs_bin(const NgsBinningPlan& plan, const T* fine, T* coarse) {
  const std::size_t n_big = plan.members.size();
  const T* fine_y = fine + plan.n_fine_active;
  for (std::size_t b = 0; b < n_big; ++b) {
    const std::vector<int>& members = plan.members[b];
    T sum_x = 0, sum_y = 0;
    for (int m : members) {
      sum_x += fine[m];
      sum_y += fine_y[m];
    }
    const T inv = members.empty() ? T(0) : T(1) / static_cast<T>(members.size());
    coarse[b] = sum_x * inv;
    coarse[n_big + b] = sum_y * inv;
  }
}

// B^T: each coarse slope, divided by the member count, goes to each of its members.
template <class T>
void ngs_bin_adjoint(const NgsBinningPlan& plan, const T* coarse, T* fine) {
  const std::size_t n_big = plan.members.size();
  const std::size_t n_fine = static_cast<std::size_t>(plan.n_fine_active);
  std::fill(fine, fine + 2 * n_fine, T(0));
  T* fine_y = fine + n_fine;
  for (std::size_t b = 0; b < n_big; ++b) {
    const std::vector<int>& members = plan.members[b];
    if (members.empty()) continue;
    const T inv = T(1) / static_cast<T>(members.size());
    const T cx = coarse[b] * inv;
    const T cy = coarse[n_big + b] * inv;
    for (int m : members) {
      fine[m] += cx;
      fine_y[m] += cy;
    }
  }
}

template void shack_hartmann_rows<float>(const ShackHartmannPlan&, const float*, float*, int, int);
template void shack_hartmann_rows<double>(const ShackHartmannPlan&, const double*, double*, int,
                                          int);
template void shack_hartmann_adjoint_rows<float>(const ShackHartmannPlan&, const float*, float*,
                                                 int, int);
template void shack_hartmann_adjoint_rows<double>(const ShackHartmannPlan&, const double*,
                                                  double*, int, int);
template void shack_hartmann<float>(const ShackHartmannPlan&, const float*, float*);
template void shack_hartmann<double>(const ShackHartmannPlan&, const double*, double*);
template void shack_hartmann_adjoint<float>(const ShackHartmannPlan&, const float*, float*);
template void shack_hartmann_adjoint<double>(const ShackHartmannPlan&, const double*, double*);
template void ngs_bin<float>(const NgsBinningPlan&, const float*, float*);
template void ngs_bin<double>(const NgsBinningPlan&, const double*, double*);
template void ngs_bin_adjoint<float>(const NgsBinningPlan&, const float*, float*);
template void ngs_bin_adjoint<double>(const NgsBinningPlan&, const double*, double*);

}  // namespace fewha::kernels
