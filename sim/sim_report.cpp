#include "sim/sim_report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>

#include "roofline/machine_info.hpp"

namespace fewha::sim {

namespace {

using nlohmann::json;

// NaN and Inf are not JSON numbers: they become null.
json number_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json series(const std::vector<double>& v) {
  json a = json::array();
  for (double x : v) a.push_back(number_or_null(x));
  return a;
}

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

std::string g6(double v) { return std::isfinite(v) ? fmt("%.6g", v) : std::string(); }
std::string g_short(double v) { return fmt("%g", v); }
std::string fixed3(double v) { return std::isfinite(v) ? fmt("%.3f", v) : std::string("-"); }

// A CSV cell: quoted when it holds a comma, a quote or a line break (RFC 4180).
std::string csv_cell(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

// A Markdown table cell: a '|' would end the cell.
std::string md_cell(const std::string& s) {
  std::string out;
  for (char c : s) out += c == '|' ? std::string("\\|") : std::string(1, c);
  return out;
}

std::string uncorrected_label(const ControllerRun& run) {
  return run.label.empty() ? std::string("uncorrected") : run.label;
}

std::string photons_text(const SimResult& r, const char* separator) {
  return r.lgs_photons == r.ngs_photons
             ? g_short(r.lgs_photons)
             : g_short(r.lgs_photons) + separator + g_short(r.ngs_photons);
}

// The offsets of all results, ascending, each once.
std::vector<double> offset_union(const std::vector<SimResult>& results) {
  std::vector<double> all;
  for (const SimResult& r : results)
    for (double o : r.offsets_arcsec)
      if (std::none_of(all.begin(), all.end(), [&](double a) { return std::abs(a - o) < 1e-9; }))
        all.push_back(o);
  std::sort(all.begin(), all.end());
  return all;
}

// The LE Strehl of `run` at `offset`, NaN when it has no such direction.
double le_strehl_at(const ControllerRun& run, double offset) {
  for (const FieldPoint& p : run.field)
    if (std::abs(p.offset_arcsec - offset) < 1e-9) return p.le_strehl;
  return std::numeric_limits<double>::quiet_NaN();
}

std::string offset_column(double offset) { return "le_strehl_" + g_short(offset) + "arcsec"; }

double centre_le_strehl(const ControllerRun& run) {
  return run.field.empty() ? std::numeric_limits<double>::quiet_NaN() : run.field[0].le_strehl;
}

json overrides_json(const ControllerSpec& s) {
  return {{"alpha", number_or_null(s.alpha)},
          {"alpha_eta", number_or_null(s.alpha_eta)},
          {"tau", number_or_null(s.tau)},
          {"gain", number_or_null(s.gain)},
          {"ls_condition", number_or_null(s.ls_condition)}};
}

json parameters_json(const EffectiveParameters& p) {
  json j = {{"alpha", number_or_null(p.alpha)},
            {"alpha_eta", number_or_null(p.alpha_eta)},
            {"tau", number_or_null(p.tau)},
            {"gain", number_or_null(p.gain)},
            {"ls_condition", number_or_null(p.ls_condition)}};
  if (p.iterations > 0) j["iterations"] = p.iterations;
  return j;
}

json field_json(const ControllerRun& run) {
  json f = json::array();
  for (const FieldPoint& p : run.field)
    f.push_back({{"offset_arcsec", p.offset_arcsec},
                 {"le_strehl", number_or_null(p.le_strehl)},
                 {"le_marechal", number_or_null(p.le_marechal)},
                 {"mean_rms_nm", number_or_null(p.mean_rms_nm)}});
  return f;
}

json per_frame_json(const ControllerRun& run) {
  return {{"se_strehl", series(run.se_strehl_centre)},
          {"se_marechal", series(run.se_marechal_centre)},
          {"le_strehl", series(run.le_strehl_centre)},
          {"rms_nm", series(run.rms_nm_centre)},
          {"slope_rms", series(run.slope_rms)}};
}

// A controller (or the uncorrected reference when `spec` is null) in result.json.
json controller_json(const ControllerRun& run, const ControllerSpec* spec, const Config* cfg) {
  json c;
  c["label"] = spec ? run.label : uncorrected_label(run);
  if (spec) {
    c["kind"] = spec->kind_name();
    if (spec->kind == ControllerSpec::Kind::fewha) c["iterations"] = spec->iterations;
    if (spec->kind == ControllerSpec::Kind::map) {
      c["map_tolerance"] = spec->map_tolerance;
      c["map_max_iterations"] = spec->map_max_iterations;
    }
    c["overrides"] = overrides_json(*spec);
    if (cfg) c["effective"] = parameters_json(effective_parameters(*cfg, *spec));
    c["mean_iterations"] = number_or_null(run.mean_iterations);
    c["median_step_ms"] = number_or_null(run.median_step_ms);
  } else {
    c["kind"] = "uncorrected";
  }
  c["stable"] = run.stable;
  c["le_strehl_centre"] = number_or_null(centre_le_strehl(run));
  c["le_strehl_field_mean"] = number_or_null(field_mean_le_strehl(run));
  c["field"] = field_json(run);
  c["per_frame_centre"] = per_frame_json(run);
  return c;
}

json settings_json(const SimResult& r) {
  return {{"config", r.config_name},
          {"profile", {{"name", r.profile_name}, {"layers", r.profile_layers}}},
          {"r0_m", r.r0},
          {"L0_m", r.L0},
          {"photons", {{"lgs", r.lgs_photons}, {"ngs", r.ngs_photons}}},
          {"science_wavelength_m", r.wavelength},
          {"loop_rate_hz", r.rate_hz},
          {"frames", r.frames},
          {"warmup_frames", r.warmup_frames},
          {"samples_per_subap", r.samples_per_subap},
          {"fft_n", r.fft_n},
          {"seed", {{"index", r.seed}, {"atmosphere", r.atmosphere_seed}, {"noise", r.noise_seed}}},
          {"offsets_arcsec", r.offsets_arcsec},
          {"wall_seconds", r.wall_seconds},
          {"setup_seconds", r.setup_seconds},
          {"loop_seconds",
           {{"atmosphere", r.atmosphere_seconds},
            {"wfs", r.wfs_seconds},
            {"reconstructors", r.reconstructor_seconds},
            {"science", r.science_seconds}}}};
}

json context_json(const ReportContext& ctx) {
  json j = {{"variant", ctx.variant}, {"command_line", ctx.command_line}};
  if (ctx.threads > 0) j["threads"] = ctx.threads;
  return j;
}

// The fields every result file starts with.
json header_json(const char* what, const ReportContext& ctx) {
  json j = {{"tool", "fewha sim"}, {"file", what}};
  j["machine"] = machine_json();
  j["run"] = context_json(ctx);
  return j;
}

std::string markdown_row(const std::vector<std::string>& cells) {
  std::string s = "|";
  for (const std::string& c : cells) s += " " + md_cell(c) + " |";
  return s + "\n";
}

std::string markdown_rule(std::size_t columns) {
  std::string s = "|";
  for (std::size_t c = 0; c < columns; ++c) s += "---|";
  return s + "\n";
}

std::string csv_row(const std::vector<std::string>& cells) {
  std::string s;
  for (std::size_t c = 0; c < cells.size(); ++c) s += (c ? "," : "") + csv_cell(cells[c]);
  return s + "\n";
}

// "-" in a Markdown table for a parameter the controller does not use.
std::string md_parameter(double v) { return std::isfinite(v) ? g_short(v) : std::string("-"); }

}  // namespace


EffectiveParameters effective_parameters(const Config& cfg, const ControllerSpec& spec) {
  auto pick = [](double override_value, double config_value) {
    return std::isnan(override_value) ? config_value : override_value;
  };
  EffectiveParameters p;
  if (spec.kind == ControllerSpec::Kind::ls) {
    p.gain = pick(spec.gain, cfg.sim.ls_gain);
    p.ls_condition = pick(spec.ls_condition, cfg.sim.ls_condition);
    return p;
  }
  if (spec.kind == ControllerSpec::Kind::fewha) p.iterations = spec.iterations;
  p.alpha = pick(spec.alpha, cfg.reconstructor.alpha);
  p.alpha_eta = pick(spec.alpha_eta, cfg.reconstructor.alpha_eta);
  p.tau = pick(spec.tau, cfg.reconstructor.tau);
  p.gain = pick(spec.gain, cfg.loop.gain);
  return p;
}

double field_mean_le_strehl(const ControllerRun& run) {
  if (run.field.empty()) return 0;
  double sum = 0;
  for (const FieldPoint& p : run.field) sum += p.le_strehl;
  return sum / static_cast<double>(run.field.size());
}

json to_json(const SimResult& r, const ReportContext& ctx) {
  json j = header_json("result", ctx);
  j["settings"] = settings_json(r);
  json controllers = json::array();
  for (const ControllerRun& run : r.runs)
    controllers.push_back(controller_json(run, &run.spec, ctx.config));
  j["controllers"] = controllers;
  j["uncorrected"] = controller_json(r.uncorrected, nullptr, nullptr);
  if (ctx.config) j["configuration_toml"] = dump_toml(*ctx.config);
  return j;
}

std::string strehl_csv(const SimResult& r) {
  std::string out =
      "frame,time_s,controller,kind,se_strehl,se_marechal,le_strehl,rms_nm,slope_rms\n";
  auto at = [](const std::vector<double>& v, std::size_t i) {
    return i < v.size() ? g6(v[i]) : std::string();
  };
  auto add = [&](const ControllerRun& run, const std::string& label, const std::string& kind) {
    const std::size_t frames = std::max(
        {run.se_strehl_centre.size(), run.le_strehl_centre.size(), run.rms_nm_centre.size()});
    for (std::size_t i = 0; i < frames; ++i) {
      const double t = r.rate_hz > 0 ? static_cast<double>(i) / r.rate_hz : 0.0;
      out += csv_row({std::to_string(i), g6(t), label, kind, at(run.se_strehl_centre, i),
                      at(run.se_marechal_centre, i), at(run.le_strehl_centre, i),
                      at(run.rms_nm_centre, i), at(run.slope_rms, i)});
    }
  };
  for (const ControllerRun& run : r.runs) add(run, run.label, run.spec.kind_name());
  add(r.uncorrected, uncorrected_label(r.uncorrected), "uncorrected");
  return out;
}

std::string field_csv(const SimResult& r) {
  std::string out = "controller,kind,offset_arcsec,le_strehl,le_marechal,mean_rms_nm\n";
  auto add = [&](const ControllerRun& run, const std::string& label, const std::string& kind) {
    for (const FieldPoint& p : run.field)
      out += csv_row({label, kind, g6(p.offset_arcsec), g6(p.le_strehl), g6(p.le_marechal),
                      g6(p.mean_rms_nm)});
  };
  for (const ControllerRun& run : r.runs) add(run, run.label, run.spec.kind_name());
  add(r.uncorrected, uncorrected_label(r.uncorrected), "uncorrected");
  return out;
}

std::string run_summary_line(const SimResult& r) {
  std::string s = r.config_name + ", r0 " + g_short(r.r0) + " m, photons " + photons_text(r, "/") +
                  ": LE Strehl centre / field mean:";
  for (std::size_t i = 0; i < r.runs.size(); ++i) {
    const ControllerRun& run = r.runs[i];
    s += (i ? ", " : " ") + run.label + " " + fixed3(centre_le_strehl(run)) + " / " +
         fixed3(field_mean_le_strehl(run)) + (run.stable ? "" : " (UNSTABLE)");
  }
  s += "; uncorrected " + fixed3(centre_le_strehl(r.uncorrected)) + " / " +
       fixed3(field_mean_le_strehl(r.uncorrected));
  s += "; " + std::to_string(r.frames) + " frames (" + std::to_string(r.warmup_frames) +
       " warm-up) in " + fmt("%.1f", r.wall_seconds) + " s (set-up " +
       fmt("%.1f", r.setup_seconds) + " s)";
  return s;
}

std::string run_directory_name(const SimResult& r) {
  std::string name = r.config_name;
  for (char& c : name)
    if (c == '/' || c == '\\' || c == ' ') c = '_';
  return name + "-r0_" + g_short(r.r0) + "-ph_" + photons_text(r, "_");
}

json summary_json(const std::vector<SimResult>& results, const std::vector<std::string>& run_dirs,
                  const ReportContext& ctx) {
  json j = header_json("summary", ctx);
  j["offsets_arcsec"] = offset_union(results);
  json runs = json::array();
  for (std::size_t i = 0; i < results.size(); ++i) {
    const SimResult& r = results[i];
    json run = settings_json(r);
    run["dir"] = i < run_dirs.size() ? run_dirs[i] : std::string();
    json controllers = json::array();
    auto add = [&](const ControllerRun& c, const std::string& label, const std::string& kind) {
      controllers.push_back({{"label", label},
                             {"kind", kind},
                             {"stable", c.stable},
                             {"le_strehl_centre", number_or_null(centre_le_strehl(c))},
                             {"le_strehl_field_mean", number_or_null(field_mean_le_strehl(c))},
                             {"field", field_json(c)}});
    };
    for (const ControllerRun& c : r.runs) add(c, c.label, c.spec.kind_name());
    add(r.uncorrected, uncorrected_label(r.uncorrected), "uncorrected");
    run["controllers"] = controllers;
    runs.push_back(run);
  }
  j["runs"] = runs;
  return j;
}

std::string summary_csv(const std::vector<SimResult>& results) {
  const std::vector<double> offsets = offset_union(results);
  std::vector<std::string> header = {"config",      "r0_m",       "lgs_photons",
                                     "ngs_photons", "controller", "kind"};
  for (double o : offsets) header.push_back(offset_column(o));
  header.push_back("le_strehl_field_mean");
  header.push_back("stable");
  std::string out = csv_row(header);
  for (const SimResult& r : results) {
    auto add = [&](const ControllerRun& c, const std::string& label, const std::string& kind) {
      std::vector<std::string> row = {r.config_name,     g6(r.r0), g6(r.lgs_photons),
                                      g6(r.ngs_photons), label,    kind};
      for (double o : offsets) row.push_back(g6(le_strehl_at(c, o)));
      row.push_back(g6(field_mean_le_strehl(c)));
      row.push_back(c.stable ? "1" : "0");
      out += csv_row(row);
    };
    for (const ControllerRun& c : r.runs) add(c, c.label, c.spec.kind_name());
    add(r.uncorrected, uncorrected_label(r.uncorrected), "uncorrected");
  }
  return out;
}

std::string summary_markdown(const std::vector<SimResult>& results) {
  const std::vector<double> offsets = offset_union(results);
  std::vector<std::string> header = {"config", "r0 [m]", "photons", "controller"};
  for (double o : offsets) header.push_back(g_short(o) + "\"");
  header.push_back("field mean");
  std::string out;
  if (!results.empty()) {
    const SimResult& r = results.front();
    out += "LE Strehl at " + g_short(r.wavelength * 1e6) + " um after " + std::to_string(r.frames) +
           " frames (" + std::to_string(r.warmup_frames) +
           " warm-up frames left out) at each off-axis position; photons per subaperture and "
           "frame (LGS/NGS when they differ).\n\n";
  }
  out += markdown_row(header) + markdown_rule(header.size());
  for (const SimResult& r : results) {
    auto add = [&](const ControllerRun& c, const std::string& label) {
      std::vector<std::string> row = {r.config_name, g_short(r.r0), photons_text(r, "/"),
                                      label + (c.stable ? "" : " (unstable)")};
      for (double o : offsets) row.push_back(fixed3(le_strehl_at(c, o)));
      row.push_back(fixed3(field_mean_le_strehl(c)));
      out += markdown_row(row);
    };
    for (const ControllerRun& c : r.runs) add(c, c.label);
    add(r.uncorrected, uncorrected_label(r.uncorrected));
  }
  return out;
}

std::vector<SweepRow> sweep_rows(const SimResult& r, const Config& cfg) {
  std::vector<SweepRow> rows;
  for (std::size_t i = 0; i < r.runs.size(); ++i) {
    const ControllerRun& run = r.runs[i];
    SweepRow row;
    row.run = i;
    row.label = run.label;
    row.kind = run.spec.kind_name();
    row.parameters = effective_parameters(cfg, run.spec);
    row.le_strehl_centre = centre_le_strehl(run);
    row.le_strehl_field_mean = field_mean_le_strehl(run);
    for (double o : r.offsets_arcsec) row.le_strehl.push_back(le_strehl_at(run, o));
    row.stable = run.stable;
    rows.push_back(row);
  }
  // A NaN Strehl (a diverged loop) sorts last.
  auto key = [](const SweepRow& s) {
    return std::isfinite(s.le_strehl_field_mean) ? s.le_strehl_field_mean : -1.0;
  };
  std::stable_sort(rows.begin(), rows.end(),
                   [&](const SweepRow& a, const SweepRow& b) { return key(a) > key(b); });
  for (std::size_t i = 0; i < rows.size(); ++i) rows[i].rank = static_cast<int>(i) + 1;
  for (SweepRow& row : rows)
    if (row.stable) {
      row.best = true;
      break;
    }
  return rows;
}

json sweep_json(const SimResult& r, const Config& cfg, const SweptParameters& swept,
                const ReportContext& ctx) {
  json j = header_json("sweep", ctx);
  j["settings"] = settings_json(r);
  json sw = json::object();
  for (const auto& [name, values] : swept) sw[name] = values;
  j["swept"] = sw;
  json rows = json::array();
  json best = nullptr;
  for (const SweepRow& row : sweep_rows(r, cfg)) {
    json jr = {{"rank", row.rank},
               {"best", row.best},
               {"label", row.label},
               {"kind", row.kind},
               {"parameters", parameters_json(row.parameters)},
               {"le_strehl_centre", number_or_null(row.le_strehl_centre)},
               {"le_strehl_field_mean", number_or_null(row.le_strehl_field_mean)},
               {"le_strehl", series(row.le_strehl)},
               {"mean_iterations", number_or_null(r.runs[row.run].mean_iterations)},
               {"stable", row.stable}};
    if (row.best) best = jr;
    rows.push_back(jr);
  }
  j["rows"] = rows;
  j["best"] = best;
  j["uncorrected"] = {
      {"le_strehl_centre", number_or_null(centre_le_strehl(r.uncorrected))},
      {"le_strehl_field_mean", number_or_null(field_mean_le_strehl(r.uncorrected))}};
  j["configuration_toml"] = dump_toml(cfg);
  return j;
}

std::string sweep_csv(const SimResult& r, const Config& cfg) {
  std::vector<std::string> header = {
      "rank",       "best",         "controller",       "kind",
      "iterations", "alpha",        "alpha_eta",        "tau",
      "gain",       "ls_condition", "le_strehl_centre", "le_strehl_field_mean"};
  for (double o : r.offsets_arcsec) header.push_back(offset_column(o));
  header.push_back("stable");
  std::string out = csv_row(header);
  for (const SweepRow& row : sweep_rows(r, cfg)) {
    const EffectiveParameters& p = row.parameters;
    std::vector<std::string> cells = {
        std::to_string(row.rank),
        row.best ? "1" : "0",
        row.label,
        row.kind,
        p.iterations > 0 ? std::to_string(p.iterations) : std::string(),
        g6(p.alpha),
        g6(p.alpha_eta),
        g6(p.tau),
        g6(p.gain),
        g6(p.ls_condition),
        g6(row.le_strehl_centre),
        g6(row.le_strehl_field_mean)};
    for (double s : row.le_strehl) cells.push_back(g6(s));
    cells.push_back(row.stable ? "1" : "0");
    out += csv_row(cells);
  }
  return out;
}

std::string sweep_markdown(const SimResult& r, const Config& cfg) {
  const std::vector<SweepRow> rows = sweep_rows(r, cfg);
  // Parameter columns no row uses (e.g. ls_condition in a FEWHA sweep) are left out.
  struct Column {
    const char* name;
    double EffectiveParameters::*field;
  };
  const Column all[] = {{"alpha", &EffectiveParameters::alpha},
                        {"alpha_eta", &EffectiveParameters::alpha_eta},
                        {"tau", &EffectiveParameters::tau},
                        {"gain", &EffectiveParameters::gain},
                        {"ls_condition", &EffectiveParameters::ls_condition}};
  std::vector<Column> used;
  for (const Column& c : all)
    if (std::any_of(rows.begin(), rows.end(),
                    [&](const SweepRow& s) { return std::isfinite(s.parameters.*c.field); }))
      used.push_back(c);
  const bool any_iterations = std::any_of(
      rows.begin(), rows.end(), [](const SweepRow& s) { return s.parameters.iterations > 0; });

  std::string out = "Sweep on " + r.config_name + ": r0 " + g_short(r.r0) + " m, photons " +
                    photons_text(r, "/") + " per subaperture and frame, " +
                    std::to_string(r.frames) + " frames (" + std::to_string(r.warmup_frames) +
                    " warm-up); LE Strehl at " + g_short(r.wavelength * 1e6) +
                    " um, sorted by the field mean (mean over the off-axis positions). "
                    "Uncorrected: centre " +
                    fixed3(centre_le_strehl(r.uncorrected)) + ", field mean " +
                    fixed3(field_mean_le_strehl(r.uncorrected)) + ".\n\n";
  std::vector<std::string> header = {"rank", "", "controller"};
  if (any_iterations) header.push_back("iterations");
  for (const Column& c : used) header.push_back(c.name);
  header.push_back("LE centre");
  header.push_back("LE field mean");
  for (double o : r.offsets_arcsec) header.push_back(g_short(o) + "\"");
  header.push_back("stable");
  out += markdown_row(header) + markdown_rule(header.size());
  for (const SweepRow& row : rows) {
    std::vector<std::string> cells = {std::to_string(row.rank), row.best ? "**best**" : "",
                                      row.label};
    if (any_iterations)
      cells.push_back(row.parameters.iterations > 0 ? std::to_string(row.parameters.iterations)
                                                    : "-");
    for (const Column& c : used) cells.push_back(md_parameter(row.parameters.*c.field));
    cells.push_back(fixed3(row.le_strehl_centre));
    cells.push_back(fixed3(row.le_strehl_field_mean));
    for (double s : row.le_strehl) cells.push_back(fixed3(s));
    cells.push_back(row.stable ? "yes" : "no");
    out += markdown_row(cells);
  }
  return out;
}

}  // namespace fewha::sim
