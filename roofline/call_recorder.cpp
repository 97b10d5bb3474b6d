#include "roofline/call_recorder.hpp"

#include <algorithm>
#include <stdexcept>

namespace fewha::roofline {

namespace {

// The active recorder's state (function pointers in a KernelTable cannot carry any).
std::vector<RecordedCall>* g_calls = nullptr;
const KernelTable<float>* g_inner = nullptr;

void record(const char* kernel, const KernelCost& cost) { g_calls->push_back({kernel, cost}); }

void rec_dwt2_forward(int n, int levels, const float* in, float* out, float* work) {
  record("dwt2_forward", dwt2_cost(n, levels));
  g_inner->dwt2_forward(n, levels, in, out, work);
}
void rec_dwt2_inverse(int n, int levels, const float* in, float* out, float* work) {
  record("dwt2_inverse", dwt2_cost(n, levels));
  g_inner->dwt2_inverse(n, levels, in, out, work);
}
void rec_bilinear(const kernels::BilinearPlan& p, const float* in, float* out) {
  record("bilinear_apply_add", bilinear_cost(p));
  g_inner->bilinear_apply_add(p, in, out);
}
void rec_bilinear_adjoint(const kernels::BilinearPlan& p, const float* out, float* in) {
  record("bilinear_adjoint_add", bilinear_adjoint_cost(p));
  g_inner->bilinear_adjoint_add(p, out, in);
}
void rec_sh(const kernels::ShackHartmannPlan& p, const float* phase, float* slopes) {
  record("shack_hartmann", shack_hartmann_cost(p));
  g_inner->shack_hartmann(p, phase, slopes);
}
void rec_sh_adjoint(const kernels::ShackHartmannPlan& p, const float* slopes, float* phase) {
  record("shack_hartmann_adjoint", shack_hartmann_adjoint_cost(p));
  g_inner->shack_hartmann_adjoint(p, slopes, phase);
}
void rec_ngs_bin(const kernels::NgsBinningPlan& p, const float* fine, float* coarse) {
  record("ngs_bin", ngs_bin_cost(p));
  g_inner->ngs_bin(p, fine, coarse);
}
void rec_ngs_bin_adjoint(const kernels::NgsBinningPlan& p, const float* coarse, float* fine) {
  record("ngs_bin_adjoint", ngs_bin_adjoint_cost(p));
  g_inner->ngs_bin_adjoint(p, coarse, fine);
}
void rec_noise_weight(const kernels::NoiseWeightPlan& p, const float* in, float* out) {
  record("noise_weight", noise_weight_cost(p));
  g_inner->noise_weight(p, in, out);
}
double rec_dot(std::size_t n, const float* x, const float* y) {
  record("dot", dot_cost(n));
  return g_inner->dot(n, x, y);
}
// Recorded per block it computes, as a multi-dot: x read once for all its dots, each y that is
// not x once (multi_dot_cost).
void rec_block_dots(std::size_t begin, std::size_t end, std::size_t block, const float* x,
                    int count, const float* const* y, double* out, std::size_t stride) {
  int other_vectors = 0;
  for (int d = 0; d < count; ++d) other_vectors += y[d] != x;
  for (std::size_t i = begin; i < end; i += block)
    record("dot", multi_dot_cost(std::min(block, end - i), count, other_vectors));
  g_inner->block_dots(begin, end, block, x, count, y, out, stride);
}
void rec_axpy(std::size_t n, float a, const float* x, float* y) {
  record("axpy", axpy_cost(n));
  g_inner->axpy(n, a, x, y);
}
// Recorded as the axpys it stands for.
void rec_axpys(std::size_t begin, std::size_t end, int count, const float* a,
               const float* const* x, float* y) {
  for (int j = 0; j < count; ++j) record("axpy", axpy_cost(end - begin));
  g_inner->axpys(begin, end, count, a, x, y);
}
void rec_xpay(std::size_t n, const float* x, float a, float* y) {
  record("xpay", xpay_cost(n));
  g_inner->xpay(n, x, a, y);
}
void rec_pointwise_mult(std::size_t n, const float* d, const float* x, float* y) {
  record("pointwise_mult", pointwise_mult_cost(n));
  g_inner->pointwise_mult(n, d, x, y);
}
void rec_copy(std::size_t n, const float* x, float* y) {
  record("copy", copy_cost(n));
  g_inner->copy(n, x, y);
}

// The cost of rows [b, e) of a kernel whose whole cost is `whole`: FLOPs and bytes in the
// proportion of the rows' FLOPs (the serial schedule calls every tile over all rows).
KernelCost rows_cost(const KernelCost& whole, const std::vector<double>& row_flops, int b, int e) {
  double all = 0, part = 0;
  for (std::size_t i = 0; i < row_flops.size(); ++i) {
    all += row_flops[i];
    if (static_cast<int>(i) >= b && static_cast<int>(i) < e) part += row_flops[i];
  }
  if (b <= 0 && e >= static_cast<int>(row_flops.size())) return whole;
  return all > 0 ? (part / all) * whole : KernelCost{};
}

int log2_of(int n) {
  int l = 0;
  while ((1 << l) < n) ++l;
  return l;
}

// A DWT is recorded once, whole, at the pass that touches the full n x n array first (forward:
// the row pass at m = n, whose source stride is n) or last (inverse: the row pass at m = n).
void rec_dwt_analyse_rows(int m, const float* src, int stride, float* dst, int r0, int r1,
                          float* line) {
  if (m == stride && r0 == 0) record("dwt2_forward", dwt2_cost(m, log2_of(m)));
  g_inner->dwt_analyse_rows(m, src, stride, dst, r0, r1, line);
}
void rec_dwt_analyse_columns(int m, const float* src, float* dst, int stride, int i0, int i1) {
  g_inner->dwt_analyse_columns(m, src, dst, stride, i0, i1);
}
void rec_dwt_synthesise_columns(int m, const float* approx, const float* details, int stride,
                                float* dst, int y0, int y1) {
  g_inner->dwt_synthesise_columns(m, approx, details, stride, dst, y0, y1);
}
void rec_dwt_synthesise_rows(int m, const float* src, float* dst, int stride, int y0, int y1,
                             float* line) {
  if (m == stride && y0 == 0) record("dwt2_inverse", dwt2_cost(m, log2_of(m)));
  g_inner->dwt_synthesise_rows(m, src, dst, stride, y0, y1, line);
}
void rec_bilinear_rows(const kernels::BilinearPlan& p, const float* in, float* out, int b, int e) {
  record("bilinear_apply_add", rows_cost(bilinear_cost(p), bilinear_row_flops(p), b, e));
  g_inner->bilinear_apply_add_rows(p, in, out, b, e);
}
void rec_bilinear_set_rows(const kernels::BilinearPlan& p, const float* in, float* out, int b,
                           int e) {  // the same P, recorded under the same name
  record("bilinear_apply_add", rows_cost(bilinear_cost(p), bilinear_row_flops(p), b, e));
  g_inner->bilinear_apply_rows(p, in, out, b, e);
}
void rec_bilinear_adjoint_rows(const kernels::BilinearPlan& p, const float* out, float* in, int b,
                               int e) {
  record("bilinear_adjoint_add",
         rows_cost(bilinear_adjoint_cost(p), bilinear_adjoint_row_flops(p), b, e));
  g_inner->bilinear_adjoint_add_rows(p, out, in, b, e);
}
void rec_bilinear_adjoint_set_rows(const kernels::BilinearPlan& p, const float* out, float* in,
                                   int b, int e) {  // the same P^T, recorded under the same name
  record("bilinear_adjoint_add",
         rows_cost(bilinear_adjoint_cost(p), bilinear_adjoint_row_flops(p), b, e));
  g_inner->bilinear_adjoint_rows(p, out, in, b, e);
}
void rec_sh_rows(const kernels::ShackHartmannPlan& p, const float* phase, float* slopes, int b,
                 int e) {
  record("shack_hartmann", rows_cost(shack_hartmann_cost(p), shack_hartmann_row_flops(p), b, e));
  g_inner->shack_hartmann_rows(p, phase, slopes, b, e);
}
void rec_sh_adjoint_rows(const kernels::ShackHartmannPlan& p, const float* slopes, float* phase,
                         int b, int e) {
  record("shack_hartmann_adjoint",
         rows_cost(shack_hartmann_adjoint_cost(p), shack_hartmann_adjoint_row_flops(p), b, e));
  g_inner->shack_hartmann_adjoint_rows(p, slopes, phase, b, e);
}

KernelTable<float> make_recording_table() {
  KernelTable<float> t;
  t.name = "recording";
  t.strategy = ParallelStrategy::serial;
  t.dwt2_forward = rec_dwt2_forward;
  t.dwt2_inverse = rec_dwt2_inverse;
  t.bilinear_apply_add = rec_bilinear;
  t.bilinear_adjoint_add = rec_bilinear_adjoint;
  t.shack_hartmann = rec_sh;
  t.shack_hartmann_adjoint = rec_sh_adjoint;
  t.ngs_bin = rec_ngs_bin;
  t.ngs_bin_adjoint = rec_ngs_bin_adjoint;
  t.noise_weight = rec_noise_weight;
  t.dot = rec_dot;
  t.block_dots = rec_block_dots;
  t.axpy = rec_axpy;
  t.axpys = rec_axpys;
  t.xpay = rec_xpay;
  t.pointwise_mult = rec_pointwise_mult;
  t.copy = rec_copy;
  t.dwt_analyse_rows = rec_dwt_analyse_rows;
  t.dwt_analyse_columns = rec_dwt_analyse_columns;
  t.dwt_synthesise_columns = rec_dwt_synthesise_columns;
  t.dwt_synthesise_rows = rec_dwt_synthesise_rows;
  t.bilinear_apply_add_rows = rec_bilinear_rows;
  t.bilinear_adjoint_add_rows = rec_bilinear_adjoint_rows;
  t.bilinear_apply_rows = rec_bilinear_set_rows;
  t.bilinear_adjoint_rows = rec_bilinear_adjoint_set_rows;
  t.shack_hartmann_rows = rec_sh_rows;
  t.shack_hartmann_adjoint_rows = rec_sh_adjoint_rows;
  return t;
}

const KernelTable<float>& recording_table() {
  static const KernelTable<float> t = make_recording_table();
  return t;
}

}  // namespace

CallRecorder::CallRecorder(const KernelTable<float>& forward_to) {
  if (g_calls) throw std::logic_error("CallRecorder: another recorder is active");
  g_calls = &calls_;
  g_inner = &forward_to;
}

CallRecorder::~CallRecorder() {
  g_calls = nullptr;
  g_inner = nullptr;
}

const KernelTable<float>& CallRecorder::kernels() const { return recording_table(); }

KernelCost CallRecorder::total() const {
  KernelCost c;
  for (const auto& call : calls_) c += call.cost;
  return c;
}

}  // namespace fewha::roofline
