// Tests of core/fits and core/array_file: round trips through files, hand-written FITS files
// (fuzz/corpus/fits, written after the standard by fuzz/corpus/make_fits_seeds.py, not by
// cfitsio), axis order, refusals with their messages, and the choice by extension.
#include "core/fits.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "core/array_file.hpp"
#include "core/atomic_file.hpp"
#include "core/source_dir.hpp"
#include "file_test_support.hpp"

namespace {

using fewha::NpyArray;
using fewha::NpyError;

std::string seed(const std::string& name) {
  return std::string(fewha::source_dir()) + "/fuzz/corpus/fits/" + name;
}

std::string error_of(const std::function<void()>& action) {
  try {
    action();
  } catch (const NpyError& e) {
    return e.what();
  }
  return "<no NpyError thrown>";
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

class FitsFiles : public fewha::testing::TempDirTest {};

TEST_F(FitsFiles, RoundTripsBothDtypesAndKeepsTheCShape) {
  const std::vector<std::size_t> shape = {2, 3, 4};
  std::vector<double> d(24);
  for (std::size_t i = 0; i < d.size(); ++i) d[i] = 0.25 * static_cast<double>(i) - 3.0;
  d[5] = std::nan("");
  const std::vector<float> f(d.begin(), d.end());
  fewha::write_file_atomically(path("d.fits"), fewha::array_bytes(path("d.fits"), shape, d.data()));
  fewha::write_file_atomically(path("f.FITS"), fewha::array_bytes(path("f.FITS"), shape, f.data()));
  const NpyArray a = fewha::read_array(path("d.fits"));
  const NpyArray b = fewha::read_array(path("f.FITS"));
  EXPECT_EQ(a.dtype, "float64");
  EXPECT_EQ(b.dtype, "float32");
  EXPECT_EQ(a.shape, shape);
  EXPECT_EQ(b.shape, shape);
  for (std::size_t i = 0; i < d.size(); ++i) {
    if (i == 5) {
      EXPECT_TRUE(std::isnan(a.data[i]) && std::isnan(b.data[i]));
      continue;
    }
    EXPECT_EQ(a.data[i], d[i]);
    EXPECT_EQ(b.data[i], static_cast<double>(f[i]));
  }
  // Whole 2880-byte blocks, as the standard requires.
  EXPECT_EQ(fewha::testing::slurp(path("d.fits")).size() % 2880, 0u);
}

TEST(FitsRead, HandWrittenFilesAfterTheStandard) {
  const NpyArray line = fewha::read_fits(seed("f64_1d.fits"));
  EXPECT_EQ(line.shape, (std::vector<std::size_t>{7}));
  EXPECT_EQ(line.data, (std::vector<double>{0, 1, 2, 3, 4, 5, 6}));
  // NAXIS1 = 5 is the fastest axis: C shape (3, 5).
  EXPECT_EQ(fewha::read_fits(seed("f32_2d.fits")).shape, (std::vector<std::size_t>{3, 5}));
  EXPECT_EQ(fewha::read_fits(seed("f32_2d.fits")).dtype, "float32");
  const NpyArray ext = fewha::read_fits(seed("empty_primary_then_image.fits"));
  EXPECT_EQ(ext.shape, (std::vector<std::size_t>{2, 2}));
  EXPECT_EQ(ext.data, (std::vector<double>{1, 1, 1, 1}));
  const NpyArray nan = fewha::read_fits(seed("f64_nan.fits"));
  EXPECT_TRUE(std::isnan(nan.data[1]));
  EXPECT_TRUE(std::isinf(nan.data[2]));
}

TEST(FitsRead, RefusesWithMessagesNamingTheFile) {
  const std::pair<const char*, const char*> refusals[] = {
      {"int16_refused.fits", ": FITS image of BITPIX 16 (int16) is not supported"},
      {"bscale_refused.fits", ": scaled FITS data (BSCALE = 2.0"},
      {"truncated.fits", ": cannot read the FITS image data"},
      {"header_only.fits", ": the FITS file holds no image data"},
      {"not_fits.fits", ": not a FITS file"},
      {"does_not_exist.fits", ": cannot open: No such file or directory"},
  };
  for (const auto& [file, message] : refusals) {
    const std::string p = seed(file);
    const std::string got = error_of([&] { fewha::read_array(p); });
    EXPECT_TRUE(contains(got, p + message)) << "got: " << got;
  }
  EXPECT_TRUE(contains(error_of([] { fewha::parse_fits("m", "", 0); }), "m: not a FITS file"));
}

TEST(FitsWrite, RefusesAZeroDimensionalArray) {
  const double v = 1;
  EXPECT_TRUE(contains(error_of([&] { fewha::fits_bytes("s.fits", {}, &v); }),
                       "s.fits: cannot write a 0-d array as FITS"));
}

TEST(ArrayFile, ChoosesTheFormatByExtension) {
  EXPECT_TRUE(fewha::is_fits_path("a.fits"));
  EXPECT_TRUE(fewha::is_fits_path("dir.npy/A.FIT"));
  EXPECT_TRUE(fewha::is_fits_path("x.fts"));
  EXPECT_FALSE(fewha::is_fits_path("a.npy"));
  EXPECT_FALSE(fewha::is_fits_path("fits"));
  EXPECT_FALSE(fewha::is_fits_path("dir.fits/a"));
  const double v[2] = {1, 2};
  EXPECT_EQ(fewha::array_bytes("a.npy", {2}, v).substr(1, 5), "NUMPY");
  EXPECT_EQ(fewha::array_bytes("a.fits", {2}, v).substr(0, 9), "SIMPLE  =");
}

}  // namespace
