// Tests of the configuration system (core/config.hpp): defaults, shipped configurations,
// dump/parse round trips, `base =` inheritance and the error messages.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <string>

#include "core/config.hpp"

namespace fewha {
namespace {

using ::testing::HasSubstr;

// Field-by-field equality (exact for doubles: the dump must round-trip bit for bit).
void expect_same_config(const Config& a, const Config& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.telescope.diameter, b.telescope.diameter);
  EXPECT_EQ(a.telescope.obstruction_ratio, b.telescope.obstruction_ratio);
  EXPECT_EQ(a.telescope.n_sub, b.telescope.n_sub);

  EXPECT_EQ(a.lgs.count, b.lgs.count);
  EXPECT_EQ(a.lgs.asterism_diameter_arcsec, b.lgs.asterism_diameter_arcsec);
  EXPECT_EQ(a.lgs.azimuths_deg, b.lgs.azimuths_deg);
  EXPECT_EQ(a.lgs.height, b.lgs.height);
  EXPECT_EQ(a.lgs.na_fwhm, b.lgs.na_fwhm);
  EXPECT_EQ(a.lgs.spot_fwhm_arcsec, b.lgs.spot_fwhm_arcsec);
  EXPECT_EQ(a.lgs.wavelength, b.lgs.wavelength);
  EXPECT_EQ(a.lgs.pixels, b.lgs.pixels);
  EXPECT_EQ(a.lgs.launch_radius, b.lgs.launch_radius);
  EXPECT_EQ(a.lgs.photons, b.lgs.photons);

  EXPECT_EQ(a.ngs.count, b.ngs.count);
  EXPECT_EQ(a.ngs.asterism_diameter_arcsec, b.ngs.asterism_diameter_arcsec);
  EXPECT_EQ(a.ngs.azimuths_deg, b.ngs.azimuths_deg);
  EXPECT_EQ(a.ngs.n_sub, b.ngs.n_sub);
  EXPECT_EQ(a.ngs.wavelength, b.ngs.wavelength);
  EXPECT_EQ(a.ngs.spot_fwhm_arcsec, b.ngs.spot_fwhm_arcsec);
  EXPECT_EQ(a.ngs.photons, b.ngs.photons);

  ASSERT_EQ(a.layers.size(), b.layers.size());
  for (std::size_t l = 0; l < a.layers.size(); ++l) {
    SCOPED_TRACE("layers[" + std::to_string(l) + "]");
    EXPECT_EQ(a.layers[l].altitude, b.layers[l].altitude);
    EXPECT_EQ(a.layers[l].cn2_fraction, b.layers[l].cn2_fraction);
    EXPECT_EQ(a.layers[l].levels, b.layers[l].levels);
    EXPECT_EQ(a.layers[l].spacing, b.layers[l].spacing);
  }
  ASSERT_EQ(a.dms.size(), b.dms.size());
  for (std::size_t l = 0; l < a.dms.size(); ++l) {
    SCOPED_TRACE("dms[" + std::to_string(l) + "]");
    EXPECT_EQ(a.dms[l].altitude, b.dms[l].altitude);
    EXPECT_EQ(a.dms[l].actuators, b.dms[l].actuators);
    EXPECT_EQ(a.dms[l].pitch, b.dms[l].pitch);
  }

  EXPECT_EQ(a.atmosphere.r0, b.atmosphere.r0);
  EXPECT_EQ(a.atmosphere.L0, b.atmosphere.L0);
  EXPECT_EQ(a.atmosphere.wavelength, b.atmosphere.wavelength);
  EXPECT_EQ(a.atmosphere.altitudes, b.atmosphere.altitudes);
  EXPECT_EQ(a.atmosphere.cn2_percent, b.atmosphere.cn2_percent);
  EXPECT_EQ(a.atmosphere.wind_speeds, b.atmosphere.wind_speeds);
  EXPECT_EQ(a.atmosphere.seed, b.atmosphere.seed);

  EXPECT_EQ(a.loop.mode, b.loop.mode);
  EXPECT_EQ(a.loop.rate_hz, b.loop.rate_hz);
  EXPECT_EQ(a.loop.delay_frames, b.loop.delay_frames);
  EXPECT_EQ(a.loop.gain, b.loop.gain);
  EXPECT_EQ(a.loop.iterations, b.loop.iterations);

  EXPECT_EQ(a.reconstructor.alpha, b.reconstructor.alpha);
  EXPECT_EQ(a.reconstructor.alpha_eta, b.reconstructor.alpha_eta);
  EXPECT_EQ(a.reconstructor.tau, b.reconstructor.tau);
  EXPECT_EQ(a.reconstructor.prior_scale, b.reconstructor.prior_scale);
  EXPECT_EQ(a.reconstructor.tip_tilt_removal, b.reconstructor.tip_tilt_removal);
  EXPECT_EQ(a.reconstructor.bad_frames, b.reconstructor.bad_frames);
  EXPECT_EQ(a.reconstructor.saturation_limit_arcsec, b.reconstructor.saturation_limit_arcsec);
  EXPECT_EQ(a.reconstructor.wfs_field_of_view_arcsec, b.reconstructor.wfs_field_of_view_arcsec);
  EXPECT_EQ(a.reconstructor.dm_stroke_um, b.reconstructor.dm_stroke_um);

  EXPECT_EQ(a.sim.samples_per_subap, b.sim.samples_per_subap);
  EXPECT_EQ(a.sim.profile_layers, b.sim.profile_layers);
  EXPECT_EQ(a.sim.subharmonics, b.sim.subharmonics);
  EXPECT_EQ(a.sim.lgs_tip_tilt_rms_arcsec, b.sim.lgs_tip_tilt_rms_arcsec);
  EXPECT_EQ(a.sim.psf_padding, b.sim.psf_padding);
  EXPECT_EQ(a.sim.warmup_frames, b.sim.warmup_frames);
  EXPECT_EQ(a.sim.ls_condition, b.sim.ls_condition);
  EXPECT_EQ(a.sim.ls_gain, b.sim.ls_gain);
  EXPECT_EQ(a.sim.noise_seed, b.sim.noise_seed);

  EXPECT_EQ(a.science.wavelength, b.science.wavelength);
  EXPECT_EQ(a.science.offsets_arcsec, b.science.offsets_arcsec);
}

// The message of the ConfigError that `f` throws ("" and a test failure if it throws none).
template <class F>
std::string config_error(F&& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected a ConfigError";
  return "";
}

std::string parse_error(const std::string& text) {
  return config_error([&] { parse_config(text, "test.toml"); });
}

std::string validate_error(const Config& cfg) {
  return config_error([&] { validate(cfg); });
}

// A file in the test's temporary directory, removed at the end of the test.
class TempFile {
 public:
  TempFile(const std::string& name, const std::string& text)
      : path_(std::filesystem::temp_directory_path() /
              ("fewha_test_config_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
               "_" + name)) {
    std::ofstream(path_) << text;
  }
  ~TempFile() { std::filesystem::remove(path_); }
  std::string path() const { return path_.string(); }
  std::string stem() const { return path_.stem().string(); }

 private:
  std::filesystem::path path_;
};

TEST(ConfigDefaults, MatchDesignSection3) {
  const Config c;
  EXPECT_EQ(c.name, "maory");
  EXPECT_EQ(c.telescope.diameter, 37.0);
  EXPECT_EQ(c.telescope.n_sub, 74);
  EXPECT_NEAR(c.telescope.obstruction_ratio * c.telescope.obstruction_ratio, 0.11, 0.001)
      << "the obstruction is 11 % of the area";
  EXPECT_EQ(c.lgs.count, 6);
  EXPECT_EQ(c.lgs.asterism_diameter_arcsec, 90.0);
  EXPECT_EQ(c.lgs.azimuths_deg, (std::vector<double>{0, 60, 120, 180, 240, 300}));
  EXPECT_EQ(c.lgs.height, 90000.0);
  EXPECT_EQ(c.lgs.na_fwhm, 11400.0);
  EXPECT_EQ(c.lgs.wavelength, 589e-9);
  EXPECT_EQ(c.lgs.pixels, 12);
  EXPECT_EQ(c.ngs.count, 3);
  EXPECT_EQ(c.ngs.asterism_diameter_arcsec, 110.0);
  EXPECT_EQ(c.ngs.azimuths_deg, (std::vector<double>{60, 180, 300}));
  EXPECT_EQ(c.ngs.n_sub, 2);
  EXPECT_EQ(c.ngs.wavelength, 1650e-9);
  EXPECT_EQ(c.lgs.photons, 10000.0);
  ASSERT_EQ(c.layers.size(), 3u);
  EXPECT_EQ(c.layers[1].altitude, 4000.0);
  EXPECT_EQ(c.layers[0].levels, 7);
  EXPECT_EQ(c.layers[2].cn2_fraction, 0.10);
  EXPECT_EQ(c.layers[2].spacing, 1.0);
  ASSERT_EQ(c.dms.size(), 3u);
  EXPECT_EQ(c.dms[0].actuators, 75);
  EXPECT_EQ(c.dms[1].actuators, 47);
  EXPECT_EQ(c.dms[2].actuators, 37);
  EXPECT_EQ(c.dms[2].altitude, 12700.0);
  EXPECT_EQ(c.atmosphere.r0, 0.157);
  EXPECT_EQ(c.atmosphere.L0, 25.0);
  ASSERT_EQ(c.atmosphere.altitudes.size(), 35u);
  EXPECT_EQ(c.atmosphere.altitudes.back(), 26500.0);
  EXPECT_EQ(c.atmosphere.cn2_percent.front(), 24.2);
  EXPECT_EQ(c.atmosphere.wind_speeds[18], 32.0);
  EXPECT_EQ(c.loop.delay_frames, 2);
  EXPECT_EQ(c.loop.gain, 0.8);
  EXPECT_EQ(c.reconstructor.alpha_eta, 0.2);
  EXPECT_EQ(c.reconstructor.tau, 1.0);  // ours, not the paper's 1e5 (see core/config.hpp)
  EXPECT_EQ(c.science.wavelength, 2.2e-6);
  EXPECT_NO_THROW(validate(c));
}

TEST(ConfigShipped, NamesStartWithMaory) {
  const auto names = shipped_config_names();
  ASSERT_FALSE(names.empty());
  EXPECT_EQ(names.front(), "maory");
  for (const char* expected : {"tiny", "elt-half"})
    EXPECT_NE(std::find(names.begin(), names.end(), expected), names.end()) << expected;
}

TEST(ConfigShipped, EveryOneLoadsValidatesAndIsNamedAfterItsFile) {
  for (const std::string& name : shipped_config_names()) {
    SCOPED_TRACE(name);
    Config cfg;
    ASSERT_NO_THROW(cfg = load_config(name));
    EXPECT_EQ(cfg.name, name);
    EXPECT_NO_THROW(validate(cfg));
  }
}

// maory is the built-in geometry with the parameters tuned for every flux: maory-high-flux's
// (tuned at 10,000 photons with photon noise only) but with the model-error variance of the
// 556-photon finding and the one alpha that goes with it. Nothing else differs from the C++
// defaults.
TEST(ConfigShipped, MaoryIsTheDefaultGeometryWithTheTunedParameters) {
  const Config maory = load_config("maory");
  EXPECT_EQ(maory.reconstructor.alpha, 1.5);
  EXPECT_EQ(maory.reconstructor.alpha_eta, 0.5);
  EXPECT_EQ(maory.reconstructor.tau, 0.3);
  EXPECT_EQ(maory.reconstructor.model_error_lgs, 0.364115);
  EXPECT_EQ(maory.reconstructor.model_error_ngs, 0.000101842);
  EXPECT_EQ(maory.reconstructor.model_error_shape, "elongated");
  EXPECT_EQ(maory.loop.gain, 0.6);
  EXPECT_EQ(maory.sim.ls_condition, 3e4);
  Config expected;
  expected.reconstructor.alpha = 1.5;
  expected.reconstructor.alpha_eta = 0.5;
  expected.reconstructor.tau = 0.3;
  expected.reconstructor.model_error_lgs = 0.364115;
  expected.reconstructor.model_error_ngs = 0.000101842;
  expected.reconstructor.model_error_shape = "elongated";
  expected.loop.gain = 0.6;
  expected.sim.ls_condition = 3e4;
  expect_same_config(maory, expected);
  // The per-flux files are photon noise only (alpha 30 at 10,000 photons).
  Config high = load_config("maory-high-flux");
  EXPECT_EQ(high.reconstructor.alpha, 30.0);
  EXPECT_EQ(high.reconstructor.model_error_lgs, 0.0);
  EXPECT_EQ(high.reconstructor.model_error_ngs, 0.0);
  EXPECT_EQ(high.reconstructor.model_error_shape, "isotropic");
  high.name = "maory";
  high.reconstructor.alpha = 1.5;
  high.reconstructor.model_error_lgs = 0.364115;
  high.reconstructor.model_error_ngs = 0.000101842;
  high.reconstructor.model_error_shape = "elongated";
  expect_same_config(maory, high);
  const Config low = load_config("maory-low-flux");
  EXPECT_EQ(low.reconstructor.model_error_lgs, 0.0);
  EXPECT_EQ(low.reconstructor.alpha, 1.0);
}

TEST(ConfigShipped, TinyAndEltHalfHaveTheirGeometry) {
  const Config tiny = load_config("tiny");
  EXPECT_EQ(tiny.telescope.diameter, 4.0);
  EXPECT_EQ(tiny.telescope.n_sub, 8);
  EXPECT_EQ(tiny.layers.size(), 2u);
  EXPECT_EQ(tiny.lgs.count, 4);
  EXPECT_EQ(tiny.ngs.azimuths_deg, (std::vector<double>{45, 225}));
  EXPECT_EQ(tiny.lgs.photons, Config{}.lgs.photons) << "tiny keeps the MAORY photon flux";
  const Config half = load_config("elt-half");
  EXPECT_EQ(half.telescope.diameter, 18.5);
  EXPECT_EQ(half.telescope.n_sub, 37);
  EXPECT_EQ(half.ngs.n_sub, 1);
  EXPECT_EQ(half.dms[0].actuators, 38);
  EXPECT_EQ(half.lgs.asterism_diameter_arcsec, 90.0);
}

// Every guide star's footprint on every layer, (D/2)(1 - h/H) + h |theta_x| along each axis,
// must lie inside the layer grid [-n/2 delta, (n/2 - 1) delta] (bilinear needs node k + 1).
// build_system checks this too; here it checks the shipped files' numbers.
TEST(ConfigShipped, FootprintsStayInsideTheLayerGrids) {
  const double arcsec = 3.141592653589793 / (180.0 * 3600.0);
  const double degree = 3.141592653589793 / 180.0;
  for (const std::string& name : shipped_config_names()) {
    const Config c = load_config(name);
    struct Star { double radius_arcsec, azimuth_deg, height; };
    std::vector<Star> stars;
    for (double az : c.lgs.azimuths_deg)
      stars.push_back({c.lgs.asterism_diameter_arcsec / 2, az, c.lgs.height});
    for (double az : c.ngs.azimuths_deg)
      stars.push_back({c.ngs.asterism_diameter_arcsec / 2, az,
                       std::numeric_limits<double>::infinity()});
    for (std::size_t l = 0; l < c.layers.size(); ++l) {
      const LayerConfig& layer = c.layers[l];
      const int n = 1 << layer.levels;
      const double lo = -0.5 * n * layer.spacing, hi = (0.5 * n - 1) * layer.spacing;
      for (const Star& s : stars) {
        const double scale = 1.0 - layer.altitude / s.height;
        const double theta = s.radius_arcsec * arcsec;
        for (double shift : {theta * std::cos(s.azimuth_deg * degree),
                             theta * std::sin(s.azimuth_deg * degree)}) {
          const double centre = layer.altitude * shift, half = 0.5 * c.telescope.diameter * scale;
          EXPECT_GE(centre - half, lo) << name << " layer " << l << " azimuth " << s.azimuth_deg;
          EXPECT_LE(centre + half, hi) << name << " layer " << l << " azimuth " << s.azimuth_deg;
        }
      }
    }
  }
}

TEST(ConfigDump, RoundTripsEveryShippedConfig) {
  for (const std::string& name : shipped_config_names()) {
    SCOPED_TRACE(name);
    const Config original = load_config(name);
    const std::string text = dump_toml(original);
    EXPECT_EQ(text.rfind("# Effective FEWHA configuration", 0), 0u) << text.substr(0, 80);
    Config back;
    ASSERT_NO_THROW(back = parse_config(text, "dump of " + name)) << text;
    expect_same_config(back, original);
    EXPECT_EQ(dump_toml(back), text);
  }
}

TEST(ConfigDump, RoundTripsAwkwardValuesExactly) {
  Config c = load_config("tiny");
  c.name = "quote \" backslash \\ tab\t";
  c.telescope.diameter = 0.1 + 0.2;           // 0.30000000000000004 needs 17 digits
  c.telescope.obstruction_ratio = 1.0 / 3.0;
  c.lgs.photons = 6.02214076e8;               // 9 significant digits (in the physical range)
  c.lgs.wavelength = 589.1234567890123e-9;
  c.lgs.launch_radius = -0.0;
  c.lgs.spot_fwhm_arcsec = 10.0 / 3.0;         // above lambda / d = 3.24 arcsec of the 0.3 m pupil
  c.ngs.spot_fwhm_arcsec = 1.0 / 0.3;
  c.layers[1].cn2_fraction = std::nextafter(0.2, 1.0);
  c.layers[0].cn2_fraction = 1.0 - c.layers[1].cn2_fraction;
  c.atmosphere.seed = 4294967295u;
  c.loop.mode = "open";
  c.reconstructor.tip_tilt_removal = false;
  c.reconstructor.tau = 1e6 - 1e-10;
  c.science.offsets_arcsec = {-12.5, 1e-5, 5e-324, 1e300};  // the smallest denormal, a huge one
  c.reconstructor.bad_frames = "predict";
  c.reconstructor.saturation_limit_arcsec = 1.0 / 7.0;
  c.reconstructor.wfs_field_of_view_arcsec = 16.0 + 1e-12;
  c.reconstructor.dm_stroke_um = 0.1 + 0.2;
  c.sim.samples_per_subap = 3;
  c.sim.profile_layers = 7;
  c.sim.subharmonics = false;
  c.sim.psf_padding = 2.0 + 1e-15;
  c.sim.noise_seed = 4294967295u;
  ASSERT_NO_THROW(validate(c));
  const std::string text = dump_toml(c);
  Config back;
  ASSERT_NO_THROW(back = parse_config(text, "awkward")) << text;
  expect_same_config(back, c);
  EXPECT_TRUE(std::signbit(back.lgs.launch_radius));
}

TEST(ConfigDump, PrintsShortValuesShort) {
  const std::string text = dump_toml(Config{});
  EXPECT_THAT(text, HasSubstr("gain = 0.8\n"));
  EXPECT_THAT(text, HasSubstr("diameter = 37.0"));
  EXPECT_THAT(text, HasSubstr("wavelength = 5.89e-7"));
  EXPECT_THAT(text, HasSubstr("obstruction_ratio = 0.332"));
  EXPECT_THAT(text, ::testing::Not(HasSubstr("000000000")));
}

TEST(ConfigParse, BaseStartsFromAShippedConfig) {
  const Config c = parse_config("base = \"tiny\"\n[lgs]\nphotons = 500\n", "test.toml");
  EXPECT_EQ(c.telescope.n_sub, 8);
  EXPECT_EQ(c.layers.size(), 2u);
  EXPECT_EQ(c.lgs.photons, 500.0);
  EXPECT_EQ(c.ngs.photons, 10000.0);
  EXPECT_EQ(c.name, "tiny") << "parse_config keeps the base's name when the text sets none";

  const Config named = parse_config("base = \"elt-half\"\nname = \"mine\"\n", "test.toml");
  EXPECT_EQ(named.name, "mine");
  EXPECT_EQ(named.telescope.n_sub, 37);
}

TEST(ConfigParse, ArraysOfTablesReplaceTheWholeList) {
  const Config c = parse_config(R"(
[[layers]]
altitude = 0
cn2_fraction = 1
levels = 7
spacing = 0.5
[[dms]]
altitude = 0
actuators = 75
pitch = 0.5
)", "test.toml");
  ASSERT_EQ(c.layers.size(), 1u);
  ASSERT_EQ(c.dms.size(), 1u);
  EXPECT_EQ(c.layers[0].cn2_fraction, 1.0) << "an integer is accepted for a double";
}

TEST(ConfigLoad, FileWithBaseAndNoNameIsNamedAfterTheFile) {
  TempFile file("lowflux.toml", "base = \"tiny\"\n[lgs]\nphotons = 500\n[ngs]\nphotons = 500\n");
  const Config c = load_config(file.path());
  EXPECT_EQ(c.name, file.stem());
  EXPECT_EQ(c.telescope.n_sub, 8);
  EXPECT_EQ(c.ngs.photons, 500.0);
}

TEST(ConfigLoad, MissingFileNamesThePathAndTheShippedConfigs) {
  const std::string msg = config_error([] { load_config("/nonexistent/dir/my.toml"); });
  EXPECT_THAT(msg, HasSubstr("cannot read configuration file '/nonexistent/dir/my.toml'"));
  EXPECT_THAT(msg, HasSubstr("No such file"));
  EXPECT_THAT(msg, HasSubstr("maory"));
  EXPECT_THAT(msg, HasSubstr("tiny"));
}

TEST(ConfigLoad, InvalidFileNamesTheFile) {
  TempFile file("bad.toml", "[loop]\ngain = 1.5\n");
  const std::string msg = config_error([&] { load_config(file.path()); });
  EXPECT_THAT(msg, HasSubstr(file.path()));
  EXPECT_THAT(msg, HasSubstr("loop.gain = 1.5: must be in [0, 1]"));
}

TEST(ConfigErrors, UnknownKeyNamesTheKeyPath) {
  const std::string msg = parse_error("[lgs]\nphotonz = 5\n");
  EXPECT_THAT(msg, HasSubstr("lgs.photonz: unknown key"));
  EXPECT_THAT(msg, HasSubstr("photons")) << "lists the known keys";
  EXPECT_THAT(msg, HasSubstr("test.toml:2")) << "names the origin and line";
}

TEST(ConfigErrors, UnknownTableAndKeyInArrayOfTables) {
  EXPECT_THAT(parse_error("[telescop]\ndiameter = 3\n"), HasSubstr("telescop: unknown key"));
  EXPECT_THAT(parse_error("[[dms]]\naltitude = 0\nactuators = 9\npitch = 0.5\nstroke = 3\n"),
              HasSubstr("dms[0].stroke: unknown key"));
}

TEST(ConfigErrors, WrongTypeNamesKeyAndTypes) {
  const std::string msg = parse_error("[lgs]\nphotons = \"many\"\n");
  EXPECT_THAT(msg, HasSubstr("lgs.photons: expected a number, got a string"));
  EXPECT_THAT(parse_error("[telescope]\nn_sub = 8.5\n"),
              HasSubstr("telescope.n_sub: expected an integer, got a float"));
  EXPECT_THAT(parse_error("telescope = 3\n"), HasSubstr("telescope: expected a table"));
  EXPECT_THAT(parse_error("[atmosphere]\naltitudes = [1, \"x\"]\n"),
              HasSubstr("atmosphere.altitudes[1]: expected a number, got a string"));
  EXPECT_THAT(parse_error("[reconstructor]\ntip_tilt_removal = 1\n"),
              HasSubstr("reconstructor.tip_tilt_removal: expected a boolean"));
  EXPECT_THAT(parse_error("[atmosphere]\nseed = -1\n"),
              HasSubstr("atmosphere.seed = -1: must be an integer in [0, 4294967295]"));
}

TEST(ConfigErrors, IncompleteLayerEntry) {
  const std::string msg = parse_error("[[layers]]\naltitude = 0\ncn2_fraction = 1\nlevels = 4\n");
  EXPECT_THAT(msg, HasSubstr("layers[0].spacing: missing"));
}

TEST(ConfigErrors, SyntaxErrorNamesTheLine) {
  const std::string msg = parse_error("name = \"x\"\n[lgs\n");
  EXPECT_THAT(msg, HasSubstr("test.toml:2"));
  EXPECT_THAT(msg, HasSubstr("TOML syntax error"));
}

TEST(ConfigErrors, UnknownBase) {
  const std::string msg = parse_error("base = \"maori\"\n");
  EXPECT_THAT(msg, HasSubstr("base = \"maori\": not a shipped configuration"));
  EXPECT_THAT(msg, HasSubstr("elt-half"));
}

TEST(ConfigErrors, LevelsOutOfRange) {
  const std::string msg = parse_error(R"(base = "tiny"
[[layers]]
altitude = 0
cn2_fraction = 0.8
levels = 4
spacing = 0.5
[[layers]]
altitude = 4000
cn2_fraction = 0.2
levels = 0
spacing = 1.0
)");
  EXPECT_THAT(msg, HasSubstr("layers[1].levels = 0: must be an integer in [1, 12]"));
  Config c;
  c.layers[0].levels = 13;
  EXPECT_THAT(validate_error(c), HasSubstr("layers[0].levels = 13: must be an integer in [1, 12]"));
}

TEST(ConfigErrors, NegativePhotons) {
  EXPECT_THAT(parse_error("[lgs]\nphotons = -5\n"), HasSubstr("lgs.photons = -5: must be > 0"));
  Config c;
  c.ngs.photons = 0;
  EXPECT_THAT(validate_error(c), HasSubstr("ngs.photons = 0: must be > 0"));
}

TEST(ConfigErrors, ObstructionMustBeBelowOne) {
  EXPECT_THAT(parse_error("[telescope]\nobstruction_ratio = 1.2\n"),
              HasSubstr("telescope.obstruction_ratio = 1.2: must be in [0, 1)"));
  Config c;
  c.telescope.obstruction_ratio = 1.0;
  EXPECT_THAT(validate_error(c), HasSubstr("telescope.obstruction_ratio = 1: must be in [0, 1)"));
}

TEST(ConfigErrors, LoopModeHalf) {
  EXPECT_THAT(parse_error("[loop]\nmode = \"half\"\n"),
              HasSubstr("loop.mode = \"half\": must be \"open\" or \"closed\""));
}

TEST(ConfigErrors, DmsMustMatchLayers) {
  const std::string msg = parse_error("[[dms]]\naltitude = 0\nactuators = 75\npitch = 0.5\n");
  EXPECT_THAT(msg, HasSubstr("dms has 1 entries but layers has 3"));
  Config c;
  c.dms[1].altitude = 5000;
  EXPECT_THAT(validate_error(c), HasSubstr("dms[1].altitude = 5000: must equal layers[1].altitude = 4000"));
}

TEST(ConfigErrors, NonFiniteValuesAreRejected) {
  EXPECT_THAT(parse_error("[lgs]\nphotons = nan\n"), HasSubstr("lgs.photons = nan: must be a finite"));
  EXPECT_THAT(parse_error("[telescope]\ndiameter = inf\n"),
              HasSubstr("telescope.diameter = inf: must be a finite"));
  Config c;
  c.atmosphere.wind_speeds[3] = -std::numeric_limits<double>::infinity();
  EXPECT_THAT(validate_error(c), HasSubstr("atmosphere.wind_speeds[3] = -inf"));
  c = Config{};
  c.science.offsets_arcsec[1] = std::nan("");
  EXPECT_THAT(validate_error(c), HasSubstr("science.offsets_arcsec[1] = nan"));
}

TEST(ConfigErrors, OtherRanges) {
  struct Case {
    void (*modify)(Config&);
    const char* expected;
  };
  const Case cases[] = {
      {[](Config& c) { c.telescope.diameter = -1; }, "telescope.diameter = -1: must be > 0"},
      {[](Config& c) { c.telescope.n_sub = 1; }, "telescope.n_sub = 1: must be an integer >= 2"},
      {[](Config& c) { c.lgs.count = 5; }, "lgs.azimuths_deg has 6 entries but lgs.count = 5"},
      {[](Config& c) { c.ngs.count = -1; }, "ngs.count = -1: must be an integer >= 0"},
      {[](Config& c) { c.lgs.height = 12000; },
       "lgs.height = 12000: must be above the highest layer (layers[2].altitude = 12700)"},
      {[](Config& c) { c.ngs.n_sub = 3; }, "ngs.n_sub = 3: must divide telescope.n_sub = 74"},
      {[](Config& c) { c.lgs.wavelength = 0; }, "lgs.wavelength = 0: must be > 0"},
      {[](Config& c) { c.loop.gain = 1.5; }, "loop.gain = 1.5: must be in [0, 1]"},
      {[](Config& c) { c.loop.iterations = 51; }, "loop.iterations = 51: must be an integer in [1, 50]"},
      {[](Config& c) { c.loop.delay_frames = -1; }, "loop.delay_frames = -1: must be an integer in [1, 100]"},
      {[](Config& c) { c.reconstructor.alpha = 0; }, "reconstructor.alpha = 0: must be > 0"},
      {[](Config& c) { c.reconstructor.alpha_eta = 1.1; }, "reconstructor.alpha_eta = 1.1: must be in [0, 1]"},
      {[](Config& c) { c.reconstructor.tau = -1; }, "reconstructor.tau = -1: must be >= 0"},
      {[](Config& c) { c.reconstructor.prior_scale = 0; }, "reconstructor.prior_scale = 0: must be > 0"},
      {[](Config& c) { c.atmosphere.r0 = 0; }, "atmosphere.r0 = 0: must be > 0"},
      {[](Config& c) { c.atmosphere.L0 = -25; }, "atmosphere.L0 = -25: must be > 0"},
      {[](Config& c) { c.atmosphere.cn2_percent[0] = 20; },
       "atmosphere.cn2_percent sums to 95.8: must sum to 100 (within 1 %)"},
      {[](Config& c) { c.atmosphere.wind_speeds.pop_back(); },
       "atmosphere.wind_speeds has 34 entries but atmosphere.altitudes has 35"},
      {[](Config& c) { c.layers[0].cn2_fraction = 0.7; },
       "layers[*].cn2_fraction sums to 0.95: must sum to 1 (within 1 %)"},
      {[](Config& c) { c.layers[0].cn2_fraction = 1.5; }, "layers[0].cn2_fraction = 1.5: must be in [0, 1]"},
      {[](Config& c) { c.layers[2].spacing = 0; }, "layers[2].spacing = 0: must be > 0"},
      {[](Config& c) { c.dms[0].pitch = -0.5; }, "dms[0].pitch = -0.5: must be > 0"},
      {[](Config& c) { c.science.wavelength = 0; }, "science.wavelength = 0: must be > 0"},
      {[](Config& c) { c.name = ""; }, "name = \"\": must not be empty"},
      {[](Config& c) { c.reconstructor.bad_frames = "ignore"; },
       "reconstructor.bad_frames = \"ignore\": must be \"strict\" or \"predict\""},
      {[](Config& c) { c.reconstructor.saturation_limit_arcsec = -1; },
       "reconstructor.saturation_limit_arcsec = -1: must be >= 0"},
      {[](Config& c) { c.sim.samples_per_subap = 0; },
       "sim.samples_per_subap = 0: must be an integer in [1, 16]"},
      {[](Config& c) { c.sim.profile_layers = 36; },
       "sim.profile_layers = 36: must be an integer in [0, 35]"},
      {[](Config& c) { c.sim.psf_padding = 0.5; }, "sim.psf_padding = 0.5: must be in [1, 8]"},
      {[](Config& c) { c.sim.warmup_frames = -1; }, "sim.warmup_frames = -1: must be an integer >= 0"},
      {[](Config& c) { c.sim.ls_condition = 0.5; }, "sim.ls_condition = 0.5: must be in [1, 1000000000000]"},
      {[](Config& c) { c.sim.ls_gain = 2; }, "sim.ls_gain = 2: must be in [0, 1]"},
      // Physical ranges: the message says which physics bounds the value.
      {[](Config& c) { c.lgs.photons = 1e12; },
       "lgs.photons = 1000000000000: must be in [1, 1000000000]: photons per subaperture and frame"},
      {[](Config& c) { c.ngs.photons = 0.01; }, "ngs.photons = 0.01: must be in [1, 1000000000]"},
      {[](Config& c) { c.lgs.spot_fwhm_arcsec = 1e-3; },
       "lgs.spot_fwhm_arcsec = 0.001: must be in [0.243, 16]: a spot is at least the "
       "diffraction limit"},
      {[](Config& c) { c.lgs.spot_fwhm_arcsec = 40; }, "at most the field of view"},
      {[](Config& c) { c.ngs.spot_fwhm_arcsec = 1e-9; }, "ngs.spot_fwhm_arcsec = 1e-9: must be in [0.0184, 16]"},
      {[](Config& c) { c.reconstructor.alpha = 1e30; },
       "reconstructor.alpha = 1e30: must be in [1e-6, 1000000]: the prior's weight"},
      {[](Config& c) { c.reconstructor.tau = 1e300; }, "reconstructor.tau = 1e300: must be in [0, 1000000]"},
      {[](Config& c) { c.reconstructor.prior_scale = 1e-9; },
       "reconstructor.prior_scale = 1e-9: must be in [0.001, 1000]"},
      {[](Config& c) { c.atmosphere.r0 = 1e-5; },
       "atmosphere.r0 = 1e-5: must be in [0.02, 1]: the Fried parameter at 500 nm"},
      {[](Config& c) { c.atmosphere.L0 = 1e9; }, "atmosphere.L0 = 1000000000: must be in [1, 100000]"},
      {[](Config& c) { c.reconstructor.wfs_field_of_view_arcsec = 0; },
       "reconstructor.wfs_field_of_view_arcsec = 0: must be in [0.1, 3600]"},
      {[](Config& c) { c.reconstructor.dm_stroke_um = 1e6; },
       "reconstructor.dm_stroke_um = 1000000: must be in [0.1, 1000]"},
  };
  for (const Case& test : cases) {
    Config c;
    test.modify(c);
    EXPECT_THAT(validate_error(c), HasSubstr(test.expected));
  }
  // Within the 1 % tolerance the sums pass.
  Config c;
  c.layers[0].cn2_fraction = 0.759;
  EXPECT_NO_THROW(validate(c)) << "layer fractions summing to 1.009";
}

// The `fewha config` command, through the real program (FEWHA_CLI is set by tests/CMakeLists).
std::string run_cli(const std::string& args, int& status) {
  const std::string command = std::string(FEWHA_CLI) + " " + args + " 2>&1";
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(popen(command.c_str(), "r"), pclose);
  if (!pipe) {
    status = -1;
    return "";
  }
  std::string out;
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe.get())) > 0) out.append(buf.data(), n);
  status = pclose(pipe.release());
  return out;
}

TEST(ConfigCli, CheckListAndDump) {
  int status = 0;
  EXPECT_EQ(run_cli("config --check --config tiny", status), "ok: tiny\n");
  EXPECT_EQ(status, 0);

  const std::string list = run_cli("config --list", status);
  EXPECT_EQ(status, 0);
  EXPECT_EQ(std::count(list.begin(), list.end(), '\n'),
            static_cast<long>(shipped_config_names().size())) << list;
  EXPECT_EQ(list.rfind("maory", 0), 0u) << list;

  const std::string dump = run_cli("config --dump --config elt-half", status);
  EXPECT_EQ(status, 0);
  EXPECT_EQ(dump, dump_toml(load_config("elt-half")));

  TempFile bad("bad_cli.toml", "[loop]\nmode = \"half\"\n");
  const std::string msg = run_cli("config --check --config " + bad.path(), status);
  EXPECT_NE(status, 0);
  EXPECT_THAT(msg, HasSubstr("loop.mode = \"half\""));
}

}  // namespace
}  // namespace fewha
