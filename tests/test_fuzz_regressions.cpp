// Replays every input the fuzz targets found a problem with (tests/data/fuzz_regressions/, one
// test per file, README.md there says what each one was) and the seed corpora (fuzz/corpus/)
// through the very checks of the fuzz targets (fuzz/fuzz_checks.hpp): each input must be
// accepted or refused with the parser's documented error, never crash, trip a sanitizer, throw
// another exception type or break a round trip. docs/reliability.md describes the fuzzing.
#include "core/source_dir.hpp"
#include "fuzz/fuzz_checks.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <ostream>
#include <string>
#include <vector>

#include <unistd.h>

namespace fs = std::filesystem;

namespace {

const fs::path kRegressions = fs::path(FEWHA_TEST_DATA) / "fuzz_regressions";
const fs::path kCorpus = fs::path(fewha::source_dir()) / "fuzz" / "corpus";

std::vector<std::uint8_t> slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// Regular files of a directory, sorted (an absent directory has none).
std::vector<fs::path> files_in(const fs::path& dir) {
  std::vector<fs::path> files;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec))
    if (entry.is_regular_file() && entry.path().filename() != "README.md")
      files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  return files;
}

// A scratch directory for the npy write/read round trip, removed afterwards.
class ScratchDir {
 public:
  ScratchDir() {
    path_ = fs::temp_directory_path() /
            ("fewha_test_fuzz_regressions_" + std::to_string(::getpid()));
    fs::create_directories(path_);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  ~ScratchDir() {
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  std::string str() const { return path_.string(); }

 private:
  fs::path path_;
};

// Runs the fuzz target's check on one input file; "" when it passed, else what went wrong.
std::string replay(const std::string& target, const fs::path& input) {
  const std::vector<std::uint8_t> bytes = slurp(input);
  try {
    if (target == "config") {
      fewha::fuzz::check_config_text(std::string(bytes.begin(), bytes.end()));
    } else if (target == "cli_number") {
      const ScratchDir scratch;
      fewha::fuzz::check_cli_number_text(std::string(bytes.begin(), bytes.end()), scratch.str());
    } else if (target == "fits") {
      fewha::fuzz::check_fits_bytes(bytes.data(), bytes.size());
    } else {
      const ScratchDir scratch;
      fewha::fuzz::check_npy_bytes(bytes.data(), bytes.size(), scratch.str());
    }
  } catch (const fewha::fuzz::FuzzFinding& e) {
    return "broken guarantee: " + std::string(e.what());
  } catch (const std::exception& e) {
    return "unexpected exception (not the parser's documented error type): " +
           std::string(e.what());
  } catch (...) {
    return "unexpected non-std exception";
  }
  return "";
}

struct RegressionInput {
  std::string target;  // "config" or "npy"
  fs::path path;
};

// How GoogleTest prints the parameter (instead of its bytes).
void PrintTo(const RegressionInput& input, std::ostream* out) {
  *out << input.target << ": " << input.path.filename().string();
}

std::vector<RegressionInput> regression_inputs() {
  std::vector<RegressionInput> inputs;
  for (const char* target : {"config", "npy"})
    for (const fs::path& path : files_in(kRegressions / target)) inputs.push_back({target, path});
  return inputs;
}

class FuzzRegression : public ::testing::TestWithParam<RegressionInput> {};

TEST_P(FuzzRegression, IsAcceptedOrRefusedCleanly) {
  const RegressionInput& input = GetParam();
  const std::string problem = replay(input.target, input.path);
  EXPECT_EQ(problem, "") << "fuzz_" << input.target << " regression input " << input.path;
}

// Test names from the file names: "npy/zero_extent_stride_overflow.npy" ->
// "npy_zero_extent_stride_overflow_npy".
std::string input_name(const ::testing::TestParamInfo<RegressionInput>& info) {
  std::string name = info.param.target + "_" + info.param.path.filename().string();
  for (char& c : name)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return name;
}

INSTANTIATE_TEST_SUITE_P(Saved, FuzzRegression, ::testing::ValuesIn(regression_inputs()),
                         input_name);

TEST(FuzzRegressions, EveryTargetHasItsDirectory) {
  // An emptied or moved directory must not turn the replay into a test of nothing.
  for (const char* target : {"config", "npy"}) {
    EXPECT_TRUE(fs::is_directory(kRegressions / target)) << kRegressions / target;
  }
  EXPECT_GE(regression_inputs().size(), 2u)
      << "tests/data/fuzz_regressions/ should hold the findings listed in its README.md";
}

// The seed corpora hold the shipped configurations, the npy fixtures and edge cases: all of them
// must pass the same checks (and some must really be accepted, so the round trips are exercised).
TEST(FuzzCorpus, ConfigSeedsAreAcceptedOrRefusedCleanly) {
  const std::vector<fs::path> seeds = files_in(kCorpus / "config");
  ASSERT_GE(seeds.size(), 10u) << "seed corpus missing: " << kCorpus / "config";
  int accepted = 0;
  for (const fs::path& seed : seeds) {
    EXPECT_EQ(replay("config", seed), "") << seed;
    const std::vector<std::uint8_t> bytes = slurp(seed);
    try {
      fewha::parse_config(std::string(bytes.begin(), bytes.end()), seed.string());
      ++accepted;
    } catch (const fewha::ConfigError&) {
    }
  }
  EXPECT_GE(accepted, 5) << "of " << seeds.size() << " config seeds (the shipped ones and the "
                         << "valid edge cases) only " << accepted << " were accepted";
}

TEST(FuzzCorpus, CliNumberSeedsAreAcceptedOrRefusedCleanly) {
  const std::vector<fs::path> seeds = files_in(kCorpus / "cli_number");
  ASSERT_GE(seeds.size(), 10u) << "seed corpus missing: " << kCorpus / "cli_number";
  for (const fs::path& seed : seeds) EXPECT_EQ(replay("cli_number", seed), "") << seed;
}

TEST(FuzzCorpus, NpySeedsAreAcceptedOrRefusedCleanly) {
  const std::vector<fs::path> seeds = files_in(kCorpus / "npy");
  ASSERT_GE(seeds.size(), 10u) << "seed corpus missing: " << kCorpus / "npy";
  for (const fs::path& seed : seeds) EXPECT_EQ(replay("npy", seed), "") << seed;
}

TEST(FuzzCorpus, FitsSeedsAreAcceptedOrRefusedCleanly) {
  const std::vector<fs::path> seeds = files_in(kCorpus / "fits");
  ASSERT_GE(seeds.size(), 5u) << "seed corpus missing: " << kCorpus / "fits";
  int accepted = 0;
  for (const fs::path& seed : seeds) {
    EXPECT_EQ(replay("fits", seed), "") << seed;
    try {
      fewha::read_fits(seed.string());
      ++accepted;
    } catch (const fewha::NpyError&) {
    }
  }
  EXPECT_GE(accepted, 3) << "of the FITS seeds only " << accepted << " were accepted";
}

}  // namespace
