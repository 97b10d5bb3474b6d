// The frame path's 64-byte aligned buffers (core/aligned_vector.hpp) and the layouts that keep
// their sub-arrays on 64-byte boundaries.
#include "core/aligned_vector.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <string>
#include <utility>

#include "core/config.hpp"
#include "core/system.hpp"

namespace fewha {
namespace {

bool on_boundary(const void* p) {
  return reinterpret_cast<std::uintptr_t>(p) % kBufferAlignment == 0;
}

TEST(AlignedVector, StorageStartsOnA64ByteBoundary) {
  for (std::size_t n : {1u, 3u, 15u, 16u, 17u, 1000u, 24576u}) {
    AlignedVector<float> f(n, 1.f);
    EXPECT_TRUE(on_boundary(f.data())) << n << " floats";
    AlignedVector<double> d(n);
    EXPECT_TRUE(on_boundary(d.data())) << n << " doubles";
    // Copies, growth and moves keep it.
    AlignedVector<float> copy = f;
    EXPECT_TRUE(on_boundary(copy.data()));
    EXPECT_EQ(copy, f);
    f.resize(3 * n + 5, 2.f);
    EXPECT_TRUE(on_boundary(f.data()));
    AlignedVector<float> moved = std::move(f);
    EXPECT_TRUE(on_boundary(moved.data()));
  }
}

// The layers of the coefficient vector are n x n with n a power of two, so with an aligned
// base every layer starts on a boundary, and so does every column i * n_coeffs of the PCG's
// stored directions, on the shipped configurations.
TEST(AlignedVector, ShippedLayerOffsetsAreWholeCacheLines) {
  constexpr std::size_t kFloatsPerLine = kBufferAlignment / sizeof(float);
  for (const char* name : {"maory", "elt-half"}) {
    const System sys = build_system(load_config(name));
    for (const LayerGrid& l : sys.layers)
      EXPECT_EQ(l.offset % kFloatsPerLine, 0u) << name << ": layer of n = " << l.n;
    EXPECT_EQ(sys.n_coeffs % kFloatsPerLine, 0u) << name;
  }
}

}  // namespace
}  // namespace fewha
