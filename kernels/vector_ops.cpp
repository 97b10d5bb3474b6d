// Reference vector operations of the PCG loop (docs/mathematics.md, "System, preconditioner and solver"). dot accumulates in double so that
// float vectors still give accurate residual norms and PCG step lengths.
#include "kernels/vector_ops.hpp"

#include <algorithm>

namespace fewha::kernels {

template <class T>
double dot(std::size_t n, const T* x, const T* y) {
  double sum = 0;
  for (std::size_t i = 0; i < n; ++i) sum += static_cast<double>(x[i]) * static_cast<double>(y[i]);
  return sum;
}

template <class T>
void block_dots(std::size_t begin, std::size_t end, std::size_t block, const T* x, int count,
                const T* const* y, double* out, std::size_t stride) {
  for (std::size_t i = begin, b = 0; i < end; i += block, ++b) {
    const std::size_t len = std::min(block, end - i);
    for (int d = 0; d < count; ++d) out[d * stride + b] = dot(len, x + i, y[d] + i);
  }
}

template <class T>
void axpy(std::size_t n, T a, const T* x, T* y) {
  for (std::size_t i = 0; i < n; ++i) y[i] += a * x[i];
}

template <class T>
void axpys(std::size_t begin, std::size_t end, int count, const T* a, const T* const* x, T* y) {
  for (int j = 0; j < count; ++j) axpy(end - begin, a[j], x[j] + begin, y + begin);
}

template <class T>
void xpay(std::size_t n, const T* x, T a, T* y) {
  for (std::size_t i = 0; i < n; ++i) y[i] = x[i] + a * y[i];
}

template <class T>
void pointwise_mult(std::size_t n, const T* d, const T* x, T* y) {
  for (std::size_t i = 0; i < n; ++i) y[i] = d[i] * x[i];
}

template <class T>
void copy(std::size_t n, const T* x, T* y) {
  for (std::size_t i = 0; i < n; ++i) y[i] = x[i];
}

template <class T>
void fill(std::size_t n, T value, T* y) {
  for (std::size_t i = 0; i < n; ++i) y[i] = value;
}

#define FEWHA_INSTANTIATE_VECTOR_OPS(T)                               \
  template double dot<T>(std::size_t, const T*, const T*);            \
  template void block_dots<T>(std::size_t, std::size_t, std::size_t, const T*, int, \
                              const T* const*, double*, std::size_t);  \
  template void axpy<T>(std::size_t, T, const T*, T*);                \
  template void axpys<T>(std::size_t, std::size_t, int, const T*, const T* const*, T*); \
  template void xpay<T>(std::size_t, const T*, T, T*);                \
  template void pointwise_mult<T>(std::size_t, const T*, const T*, T*); \
  template void copy<T>(std::size_t, const T*, T*);                   \
  template void fill<T>(std::size_t, T, T*);

FEWHA_INSTANTIATE_VECTOR_OPS(float)
FEWHA_INSTANTIATE_VECTOR_OPS(double)
#undef FEWHA_INSTANTIATE_VECTOR_OPS

}  // namespace fewha::kernels
