// The small vocabulary of vector operations the PCG loop is written in (PETSc style).
// The reference accumulates dot products in double.
#pragma once

#include <cstddef>

namespace fewha::kernels {

template <class T> double dot(std::size_t n, const T* x, const T* y);           // x^T y
// out[d * stride + b] = dot over the b-th block of `block` elements of [begin, end), x against
// y[d] (d < count): the partials of a blocked dot (kernels/kernel_table.hpp).
template <class T>
void block_dots(std::size_t begin, std::size_t end, std::size_t block, const T* x, int count,
                const T* const* y, double* out, std::size_t stride);
template <class T> void axpy(std::size_t n, T a, const T* x, T* y);             // y += a x
// y += a[j] x[j] for j < count in turn, on [begin, end) (kernels/kernel_table.hpp).
template <class T>
void axpys(std::size_t begin, std::size_t end, int count, const T* a, const T* const* x, T* y);
template <class T> void xpay(std::size_t n, const T* x, T a, T* y);             // y = x + a y
template <class T> void pointwise_mult(std::size_t n, const T* d, const T* x, T* y);  // y = d .* x
template <class T> void copy(std::size_t n, const T* x, T* y);                  // y = x
template <class T> void fill(std::size_t n, T value, T* y);                    // y = value

}  // namespace fewha::kernels
