// std::vector whose storage starts on a 64-byte boundary: a cache line, and one AVX-512 vector.
// The frame path's float buffers (the solver's vectors and directions, the operator's nodal,
// pupil, slope and DWT scratch buffers) use it. std::vector's default allocator gives what
// malloc gives, 16 bytes on x86-64: unless such a buffer happens to start on a line, every
// 64-byte access of an AVX-512 kernel streaming through it straddles two cache lines, and costs
// two cache accesses.
// A sub-array starts on a boundary too when its offset is a multiple of kBufferAlignment /
// sizeof(T) elements: the layers of a coefficient vector are n x n with n a power of two, so
// every layer after one of n >= 4 does. Only where data sit changes, not what is computed: the
// kernels give the same bits at any alignment.
#pragma once

#include <cstddef>
#include <new>
#include <vector>

namespace fewha {

inline constexpr std::size_t kBufferAlignment = 64;

template <class T>
struct AlignedAllocator {
  static_assert(alignof(T) <= kBufferAlignment);
  using value_type = T;

  AlignedAllocator() noexcept = default;
  template <class U>
  AlignedAllocator(const AlignedAllocator<U>&) noexcept {}

  T* allocate(std::size_t n) {
    if (n > static_cast<std::size_t>(-1) / sizeof(T)) throw std::bad_array_new_length();
    return static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t{kBufferAlignment}));
  }
  // The unsized aligned delete: clang declares the sized one only with -fsized-deallocation.
  void deallocate(T* p, std::size_t) noexcept {
    ::operator delete(p, std::align_val_t{kBufferAlignment});
  }

  // Stateless: any instance frees what another allocated.
  friend bool operator==(const AlignedAllocator&, const AlignedAllocator&) noexcept {
    return true;
  }
  friend bool operator!=(const AlignedAllocator&, const AlignedAllocator&) noexcept {
    return false;
  }
};

template <class T>
using AlignedVector = std::vector<T, AlignedAllocator<T>>;

}  // namespace fewha
