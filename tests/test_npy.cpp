// Tests of core/npy: round trips, numpy-made fixtures (tests/data/npy_*, see README_npy.md),
// refusals with their messages, shape checks and atomic writing.
#include "core/npy.hpp"
#include "core/npy_stream.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <unistd.h>

namespace fs = std::filesystem;
using fewha::NpyArray;
using fewha::NpyError;

namespace {

std::string fixture(const std::string& name) { return std::string(FEWHA_TEST_DATA) + "/" + name; }

// The message of the NpyError that `action` throws, or a marker that fails every substring check.
std::string npy_error_of(const std::function<void()>& action) {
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

// A fresh directory per test, removed afterwards.
class NpyFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("fewha_test_npy_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string file(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

template <class T>
void expect_round_trip(const std::string& path, const std::vector<std::size_t>& shape,
                       const std::vector<T>& values, const std::string& dtype) {
  fewha::write_npy(path, shape, values.data());
  EXPECT_FALSE(fs::exists(path + ".tmp")) << "temporary file left behind";
  const NpyArray read = fewha::read_npy(path);
  EXPECT_EQ(read.dtype, dtype);
  EXPECT_EQ(read.shape, shape);
  ASSERT_EQ(read.data.size(), values.size());
  EXPECT_EQ(read.size(), values.size());
  for (std::size_t i = 0; i < values.size(); ++i) {
    if (std::isnan(values[i])) {
      EXPECT_TRUE(std::isnan(read.data[i])) << "index " << i;
    } else {
      EXPECT_EQ(read.data[i], static_cast<double>(values[i])) << "index " << i;  // bit exact
    }
  }
  // Header (a multiple of 64 bytes) plus the raw values, nothing else.
  const std::size_t bytes = fs::file_size(path);
  EXPECT_EQ((bytes - values.size() * sizeof(T)) % 64, 0u) << "file size " << bytes;
}

}  // namespace

TEST_F(NpyFiles, RoundTripFloat32OneAndTwoDimensions) {
  std::vector<float> values;
  for (int i = 0; i < 24; ++i) values.push_back(0.1f * static_cast<float>(i) - 1.3f);
  values[5] = std::numeric_limits<float>::denorm_min();
  values[6] = std::numeric_limits<float>::max();
  values[7] = std::numeric_limits<float>::quiet_NaN();
  expect_round_trip(file("a1.npy"), {24}, values, "float32");
  expect_round_trip(file("a2.npy"), {4, 6}, values, "float32");
}

TEST_F(NpyFiles, RoundTripFloat64OneAndTwoDimensions) {
  std::vector<double> values;
  for (int i = 0; i < 30; ++i) values.push_back(std::sin(0.37 * i) * 1e-7);
  values[3] = std::numeric_limits<double>::lowest();
  values[4] = -std::numeric_limits<double>::infinity();
  expect_round_trip(file("b1.npy"), {30}, values, "float64");
  expect_round_trip(file("b2.npy"), {5, 6}, values, "float64");
}

TEST_F(NpyFiles, RoundTripScalarAndEmpty) {
  expect_round_trip(file("scalar.npy"), {}, std::vector<double>{42.5}, "float64");
  expect_round_trip(file("empty.npy"), {0}, std::vector<float>{}, "float32");
  expect_round_trip(file("empty2.npy"), {3, 0}, std::vector<double>{}, "float64");
}

TEST_F(NpyFiles, OverwritesAnExistingFile) {
  const std::vector<double> first = {1, 2, 3}, second = {9, 8};
  fewha::write_npy(file("x.npy"), {3}, first.data());
  fewha::write_npy(file("x.npy"), {2}, second.data());
  EXPECT_EQ(fewha::read_npy(file("x.npy")).data, second);
}

// What we write must be what numpy reads: shape, dtype and values checked in Python.
TEST_F(NpyFiles, NumpyReadsWhatWeWrite) {
  if (std::system("/usr/bin/python3 -c 'import numpy' >/dev/null 2>&1") != 0) {
    GTEST_SKIP() << "/usr/bin/python3 with numpy is not available";
  }
  std::vector<float> f32(12);
  for (std::size_t i = 0; i < f32.size(); ++i) f32[i] = static_cast<float>(i) / 8 - 0.25f;
  const std::vector<double> f64 = {0.5, -1.25, 3e-300};
  const std::vector<double> scalar = {7.0};
  fewha::write_npy(file("f32.npy"), {3, 4}, f32.data());
  fewha::write_npy(file("f64.npy"), {3}, f64.data());
  fewha::write_npy(file("s.npy"), {}, scalar.data());
  const std::string script =
      "import numpy as np, sys\n"
      "d = sys.argv[1]\n"
      "a = np.load(d + '/f32.npy'); b = np.load(d + '/f64.npy'); s = np.load(d + '/s.npy')\n"
      "ok = (a.dtype == np.float32 and a.shape == (3, 4) and a.flags.c_contiguous\n"
      "      and np.array_equal(a, np.arange(12, dtype=np.float32).reshape(3, 4) / 8 - 0.25)\n"
      "      and b.dtype == np.float64 and list(b) == [0.5, -1.25, 3e-300]\n"
      "      and s.shape == () and s == 7.0)\n"
      "sys.exit(0 if ok else 1)\n";
  {
    std::ofstream(file("check.py")) << script;
  }
  const std::string command = "/usr/bin/python3 " + file("check.py") + " " + dir_.string();
  EXPECT_EQ(std::system(command.c_str()), 0) << "numpy disagreed with the written files";
}

TEST(NpyRead, NumpyFloat32TwoDimensional) {
  const NpyArray a = fewha::read_npy(fixture("npy_f32_2d.npy"));
  EXPECT_EQ(a.dtype, "float32");
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{3, 4}));
  ASSERT_EQ(a.data.size(), 12u);
  for (std::size_t i = 0; i < 12; ++i) EXPECT_EQ(a.data[i], static_cast<double>(i) / 8 - 0.25);
}

TEST(NpyRead, NumpyFloat64OneDimensional) {
  const NpyArray a = fewha::read_npy(fixture("npy_f64_1d.npy"));
  EXPECT_EQ(a.dtype, "float64");
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{9}));
  ASSERT_EQ(a.data.size(), 9u);
  for (std::size_t i = 0; i < 9; ++i) EXPECT_EQ(a.data[i], -1.0 + 0.25 * static_cast<double>(i));
}

TEST(NpyRead, NumpyScalarIsZeroDimensional) {
  const NpyArray a = fewha::read_npy(fixture("npy_f64_scalar.npy"));
  EXPECT_TRUE(a.shape.empty());
  EXPECT_EQ(a.size(), 1u);
  ASSERT_EQ(a.data.size(), 1u);
  EXPECT_EQ(a.data[0], 2.5);
}

// 182-byte header: the case xtensor 0.24.3's own reader fails on.
TEST(NpyRead, NumpyLongHeader) {
  const NpyArray a = fewha::read_npy(fixture("npy_f32_20d.npy"));
  EXPECT_EQ(a.shape.size(), 20u);
  EXPECT_EQ(a.shape.back(), 2u);
  EXPECT_EQ(a.data, (std::vector<double>{3.0, -4.0}));
}

TEST(NpyRead, NumpyFormatVersion2) {
  const NpyArray a = fewha::read_npy(fixture("npy_f64_v2.npy"));
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{2, 2}));
  EXPECT_EQ(a.data, (std::vector<double>{1, 2, 3, 4}));
}

TEST(NpyRead, NonFiniteValuesAreKept) {
  const NpyArray a = fewha::read_npy(fixture("npy_f64_nonfinite.npy"));
  ASSERT_EQ(a.data.size(), 4u);
  EXPECT_TRUE(std::isnan(a.data[2]));
  EXPECT_TRUE(std::isinf(a.data[3]));
  EXPECT_EQ(fewha::first_non_finite(a), 2u);
}

// np.save of data from astropy.io.fits is big-endian ('>f8'): read by swapping the bytes.
TEST(NpyRead, BigEndianFloat64IsByteSwapped) {
  const NpyArray a = fewha::read_npy(fixture("npy_big_endian.npy"));
  EXPECT_EQ(a.dtype, "float64");
  EXPECT_EQ(a.shape, (std::vector<std::size_t>{3}));
  EXPECT_EQ(a.data, (std::vector<double>{0, 1, 2}));
}

TEST_F(NpyFiles, BigEndianFloat32IsByteSwapped) {
  const std::string header = "{'descr': '>f4', 'fortran_order': False, 'shape': (2,), }";
  std::string text = header + std::string(128 - 10 - header.size() - 1, ' ') + "\n";
  std::string bytes = std::string("\x93NUMPY\x01\x00", 8);
  bytes += static_cast<char>(text.size());
  bytes += '\0';
  bytes += text;
  bytes += std::string("\x3f\xc0\x00\x00\xc1\x20\x00\x00", 8);  // 1.5f, -10.0f big-endian
  std::ofstream(file("be32.npy"), std::ios::binary) << bytes;
  const NpyArray a = fewha::read_npy(file("be32.npy"));
  EXPECT_EQ(a.dtype, "float32");
  EXPECT_EQ(a.data, (std::vector<double>{1.5, -10.0}));
}

struct Refusal {
  const char* file;
  const char* message;  // expected substring (after "<path>: ")
};

TEST(NpyRead, RefusesUnsupportedAndBrokenFiles) {
  const Refusal refusals[] = {
      {"npy_int64.npy", ": dtype int64 is not supported (need float32 or float64)"},
      {"npy_fortran.npy",
       ": Fortran-ordered arrays are not supported; save with np.ascontiguousarray"},
      {"npy_object.npy", ": dtype object is not supported (need float32 or float64)"},
      {"npy_truncated.npy", ": file is truncated: header says 1000 values, found 12"},
      {"npy_truncated_header.npy", ": file is truncated: header length says 118 header bytes, found 30"},
      {"npy_not_npy.npy", ": not an npy file: it does not start with the \\x93NUMPY magic"},
      {"npy_does_not_exist.npy", ": cannot open: No such file or directory"},
  };
  for (const Refusal& r : refusals) {
    const std::string path = fixture(r.file);
    const std::string message = npy_error_of([&] { fewha::read_npy(path); });
    EXPECT_TRUE(contains(message, path + r.message)) << "got: " << message;
  }
  const std::string message = npy_error_of([] { fewha::read_npy(FEWHA_TEST_DATA); });
  EXPECT_TRUE(contains(message, ": cannot read: is a directory")) << "got: " << message;
}

TEST_F(NpyFiles, RefusesHandMadeBrokenFiles) {
  const std::vector<double> values = {1, 2, 3};
  fewha::write_npy(file("extra.npy"), {3}, values.data());
  std::ofstream(file("extra.npy"), std::ios::app | std::ios::binary) << "junk";
  std::string message = npy_error_of([&] { fewha::read_npy(file("extra.npy")); });
  EXPECT_TRUE(contains(message, "extra.npy: file has 4 bytes after the 3 values")) << message;

  const std::string bad_header = "{'descr': '<f8', 'fortran_order': maybe, 'shape': (3,), }\n";
  std::string bytes = std::string("\x93NUMPY\x01\x00", 8);
  bytes += static_cast<char>(bad_header.size());
  bytes += '\0';
  bytes += bad_header;
  std::ofstream(file("badheader.npy"), std::ios::binary) << bytes;
  message = npy_error_of([&] { fewha::read_npy(file("badheader.npy")); });
  EXPECT_TRUE(contains(message, "badheader.npy: not a valid npy file: bad header")) << message;

  std::ofstream(file("empty.npy"), std::ios::binary).close();
  message = npy_error_of([&] { fewha::read_npy(file("empty.npy")); });
  EXPECT_TRUE(contains(message, "empty.npy: not an npy file: the file is empty")) << message;

  std::ofstream(file("archive.npz"), std::ios::binary) << "PK\x03\x04rest";
  message = npy_error_of([&] { fewha::read_npy(file("archive.npz")); });
  EXPECT_TRUE(contains(message, ".npz archive, which is not supported")) << message;
}

TEST(NpyShape, AcceptsMatchingShapesAndWildcards) {
  NpyArray a;
  a.shape = {100, 3};
  EXPECT_NO_THROW(fewha::require_shape(a, {100, 3}, "x.npy"));
  EXPECT_NO_THROW(fewha::require_shape(a, {-1, 3}, "x.npy"));
  EXPECT_NO_THROW(fewha::require_shape(a, {-1, -1}, "x.npy"));
  NpyArray scalar;
  EXPECT_NO_THROW(fewha::require_shape(scalar, {}, "s.npy"));
}

TEST(NpyShape, MessagesNameFileExpectedAndActualShape) {
  NpyArray a;
  a.shape = {100, 3};
  EXPECT_EQ(npy_error_of([&] {
              fewha::require_shape(a, {24576}, "--in x.npy", "dwt input of config maory");
            }),
            "--in x.npy: expected shape (24576,) for dwt input of config maory, got (100, 3)");
  EXPECT_EQ(npy_error_of([&] { fewha::require_shape(a, {-1, 4}, "--in y.npy"); }),
            "--in y.npy: expected shape (*, 4), got (100, 3)");
  NpyArray scalar;
  EXPECT_EQ(npy_error_of([&] { fewha::require_shape(scalar, {2}, "s.npy"); }),
            "s.npy: expected shape (2,), got ()");
}

TEST_F(NpyFiles, FailedWriteLeavesNothing) {
  const std::vector<float> values = {1, 2};
  const std::string missing_dir = file("no_such_dir") + "/out.npy";
  const std::string message = npy_error_of([&] { fewha::write_npy(missing_dir, {2}, values.data()); });
  EXPECT_TRUE(contains(message, missing_dir + ": cannot write")) << message;
  EXPECT_TRUE(contains(message, "No such file or directory")) << message;
  EXPECT_FALSE(fs::exists(missing_dir));
  EXPECT_FALSE(fs::exists(missing_dir + ".tmp"));

  // A directory is refused before any temporary is made; none is left and the directory stays.
  fs::create_directory(file("a_directory"));
  const std::string onto_dir = file("a_directory");
  const std::string message2 = npy_error_of([&] { fewha::write_npy(onto_dir, {2}, values.data()); });
  EXPECT_TRUE(contains(message2, onto_dir + ": cannot write: is a directory")) << message2;
  EXPECT_FALSE(fs::exists(onto_dir + ".tmp"));
  EXPECT_TRUE(fs::is_directory(onto_dir));

  const std::string message3 =
      npy_error_of([&] { fewha::write_npy(file("null.npy"), {2}, static_cast<const float*>(nullptr)); });
  EXPECT_TRUE(contains(message3, "null.npy: cannot write: no data given for shape (2,)")) << message3;
  EXPECT_FALSE(fs::exists(file("null.npy")));
}

TEST(NpyFinite, FirstNonFinite) {
  NpyArray a;
  EXPECT_EQ(fewha::first_non_finite(a), NpyArray::npos) << "empty array";
  a.shape = {4};
  a.data = {0.0, -1e308, 5e-324, 1.0};
  EXPECT_EQ(fewha::first_non_finite(a), NpyArray::npos) << "all finite";
  a.data[3] = std::nan("");
  EXPECT_EQ(fewha::first_non_finite(a), 3u);
  a.data[1] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(fewha::first_non_finite(a), 1u);
  a.data[0] = -std::numeric_limits<double>::infinity();
  EXPECT_EQ(fewha::first_non_finite(a), 0u);
  EXPECT_EQ(NpyArray::npos, std::string::npos);
}

// npy_header + the raw values are npy_bytes exactly (the streamed least-squares cache relies on
// it), for both dtypes, 1-3 dimensions, and shapes whose header text needs different padding.
TEST(NpyStream, HeaderPlusValuesEqualsNpyBytes) {
  const std::vector<std::vector<std::size_t>> shapes = {
      {5}, {3, 4}, {2, 3, 7}, {123456, 0}, {9203, 0}, {1, 1, 1}};
  for (const auto& shape : shapes) {
    std::size_t count = 1;
    for (std::size_t e : shape) count *= e;
    std::vector<double> d(count);
    std::vector<float> f(count);
    for (std::size_t i = 0; i < count; ++i) d[i] = f[i] = 0.25f * static_cast<float>(i) - 3;
    const std::string dh = fewha::npy_header(shape, true), fh = fewha::npy_header(shape, false);
    EXPECT_EQ(dh + std::string(reinterpret_cast<const char*>(d.data()), count * sizeof(double)),
              fewha::npy_bytes("x.npy", shape, d.data()))
        << fewha::format_shape(shape);
    EXPECT_EQ(fh + std::string(reinterpret_cast<const char*>(f.data()), count * sizeof(float)),
              fewha::npy_bytes("x.npy", shape, f.data()))
        << fewha::format_shape(shape);
    EXPECT_EQ(dh.size() % 64, 0u) << fewha::format_shape(shape);
  }
  EXPECT_THROW(fewha::npy_header({std::size_t(1) << 40, std::size_t(1) << 40}, true), NpyError);
}
