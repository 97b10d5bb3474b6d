#include "sim/seed_report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace fewha::sim {

namespace {

using nlohmann::json;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

json number_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

// The interval of samples that may hold a diverged run's NaN: NaN mean instead of an error.
MeanInterval interval_or_nan(const std::vector<double>& v) {
  for (double x : v)
    if (!std::isfinite(x)) {
      MeanInterval m;
      m.n = static_cast<int>(v.size());
      m.mean = m.stddev = m.half_width = kNaN;
      return m;
    }
  return mean_interval(v, kSeedConfidence);
}

// LE Strehl per offset and the field mean last, one vector per seed.
std::vector<double> le_values(const ControllerRun& run) {
  std::vector<double> v;
  double sum = 0;
  for (const FieldPoint& p : run.field) {
    v.push_back(p.le_strehl);
    sum += p.le_strehl;
  }
  v.push_back(run.field.empty() ? kNaN : sum / run.field.size());
  return v;
}

const ControllerRun& controller_of(const SimResult& r, std::size_t c) {
  return c < r.runs.size() ? r.runs[c] : r.uncorrected;
}

std::vector<std::string> position_names(const SeedSummary& s) {
  std::vector<std::string> p;
  for (double o : s.offsets_arcsec) p.push_back(fmt("%g", o));
  p.push_back("field_mean");
  return p;
}

json interval_json(const MeanInterval& m) {
  return {{"n", m.n},
          {"mean", number_or_null(m.mean)},
          {"lower", number_or_null(m.lower())},
          {"upper", number_or_null(m.upper())},
          {"stddev", number_or_null(m.stddev)}};
}

std::string md_mean(const MeanInterval& m) {
  if (!std::isfinite(m.mean)) return "-";
  if (!std::isfinite(m.half_width)) return fmt("%.3f", m.mean);
  return fmt("%.3f", m.mean) + " ± " + fmt("%.3f", m.half_width);
}

std::string md_difference(const MeanInterval& d) {
  if (!std::isfinite(d.mean)) return "-";
  std::string s = fmt("%+.3f", d.mean);
  if (std::isfinite(d.half_width)) s += " [" + fmt("%+.3f", d.lower()) + ", " + fmt("%+.3f", d.upper()) + "]";
  return s + " " + paired_verdict(d);
}

std::string md_row(const std::vector<std::string>& cells) {
  std::string s = "|";
  for (const std::string& c : cells) s += " " + c + " |";
  return s + "\n";
}

}  // namespace

std::string paired_verdict(const MeanInterval& d) {
  if (!d.excludes_zero()) return "n.s.";
  return d.mean > 0 ? "beats" : "below";
}

SeedSummary summarise_seeds(const std::vector<SimResult>& runs) {
  if (runs.empty()) throw std::invalid_argument("seed summary of no runs");
  const SimResult& first = runs.front();
  SeedSummary s;
  s.config_name = first.config_name;
  s.r0 = first.r0;
  s.lgs_photons = first.lgs_photons;
  s.ngs_photons = first.ngs_photons;
  s.wavelength = first.wavelength;
  s.frames = first.frames;
  s.warmup_frames = first.warmup_frames;
  s.offsets_arcsec = first.offsets_arcsec;
  for (const SimResult& r : runs) {
    if (r.runs.size() != first.runs.size() || r.offsets_arcsec != first.offsets_arcsec ||
        r.config_name != first.config_name || r.r0 != first.r0 ||
        r.lgs_photons != first.lgs_photons || r.ngs_photons != first.ngs_photons)
      throw std::invalid_argument("seed summary: the runs differ in setting or controllers");
    for (std::size_t c = 0; c < r.runs.size(); ++c)
      if (r.runs[c].label != first.runs[c].label)
        throw std::invalid_argument("seed summary: controller " + r.runs[c].label + " against " +
                                    first.runs[c].label);
    s.seeds.push_back(r.seed);
  }
  // values[c][seed][position]
  const std::size_t n_ctrl = first.runs.size() + 1, n_pos = first.offsets_arcsec.size() + 1;
  std::vector<std::vector<std::vector<double>>> values(n_ctrl);
  for (std::size_t c = 0; c < n_ctrl; ++c) {
    SeedControllerStats st;
    st.label = c < first.runs.size() ? first.runs[c].label : "uncorrected";
    st.kind = c < first.runs.size() ? first.runs[c].spec.kind_name() : "uncorrected";
    for (const SimResult& r : runs) {
      values[c].push_back(le_values(controller_of(r, c)));
      st.stable = st.stable && controller_of(r, c).stable;
    }
    for (std::size_t p = 0; p < n_pos; ++p) {
      std::vector<double> v;
      for (const auto& seed : values[c]) v.push_back(seed[p]);
      st.le.push_back(interval_or_nan(v));
      st.samples.push_back(v);
    }
    s.controllers.push_back(st);
  }
  // Paired differences: each FEWHA against LS, then against MAP (the first of each kind).
  for (const char* ref : {"ls", "map"}) {
    std::size_t b = first.runs.size();
    for (std::size_t c = 0; c < first.runs.size(); ++c)
      if (first.runs[c].spec.kind_name() == ref) {
        b = c;
        break;
      }
    if (b == first.runs.size()) continue;
    for (std::size_t a = 0; a < first.runs.size(); ++a) {
      if (first.runs[a].spec.kind != ControllerSpec::Kind::fewha) continue;
      SeedComparison cmp{first.runs[a].label, first.runs[b].label, {}};
      for (std::size_t p = 0; p < n_pos; ++p) {
        std::vector<double> d;
        for (std::size_t k = 0; k < runs.size(); ++k) d.push_back(values[a][k][p] - values[b][k][p]);
        cmp.diff.push_back(interval_or_nan(d));
      }
      s.comparisons.push_back(cmp);
    }
  }
  return s;
}

json seeds_json(const SeedSummary& s) {
  json j = {{"config", s.config_name},
            {"r0_m", s.r0},
            {"photons", {{"lgs", s.lgs_photons}, {"ngs", s.ngs_photons}}},
            {"science_wavelength_m", s.wavelength},
            {"frames", s.frames},
            {"warmup_frames", s.warmup_frames},
            {"seeds", s.seeds},
            {"confidence", kSeedConfidence},
            {"offsets_arcsec", s.offsets_arcsec},
            {"interval", "Student t over the seeds; differences paired over the seeds"}};
  json ctrl = json::array();
  for (const SeedControllerStats& c : s.controllers) {
    json le = json::array();
    for (std::size_t p = 0; p + 1 < c.le.size(); ++p) le.push_back(interval_json(c.le[p]));
    ctrl.push_back({{"label", c.label}, {"kind", c.kind}, {"stable_on_every_seed", c.stable},
                    {"le_strehl", le}, {"le_strehl_field_mean", interval_json(c.le.back())}});
  }
  j["controllers"] = ctrl;
  json cmp = json::array();
  for (const SeedComparison& c : s.comparisons) {
    json d = json::array();
    for (std::size_t p = 0; p + 1 < c.diff.size(); ++p) {
      json e = interval_json(c.diff[p]);
      e["verdict"] = paired_verdict(c.diff[p]);
      d.push_back(e);
    }
    json fm = interval_json(c.diff.back());
    fm["verdict"] = paired_verdict(c.diff.back());
    cmp.push_back({{"a", c.a}, {"b", c.b}, {"le_strehl_difference", d},
                   {"le_strehl_field_mean_difference", fm}});
  }
  j["paired_differences"] = cmp;
  return j;
}

std::string seeds_csv(const std::vector<SeedSummary>& settings) {
  std::string out =
      "config,r0_m,lgs_photons,ngs_photons,what,name,position,n,mean,lower,upper,stddev,verdict\n";
  auto g = [](double v) { return std::isfinite(v) ? fmt("%.6g", v) : std::string(); };
  for (const SeedSummary& s : settings) {
    const std::vector<std::string> pos = position_names(s);
    const std::string head = s.config_name + "," + g(s.r0) + "," + g(s.lgs_photons) + "," +
                             g(s.ngs_photons) + ",";
    auto row = [&](const std::string& what, const std::string& name, std::size_t p,
                   const MeanInterval& m, const std::string& verdict) {
      out += head + what + "," + name + "," + pos[p] + "," + std::to_string(m.n) + "," +
             g(m.mean) + "," + g(m.lower()) + "," + g(m.upper()) + "," + g(m.stddev) + "," +
             verdict + "\n";
    };
    for (const SeedControllerStats& c : s.controllers)
      for (std::size_t p = 0; p < c.le.size(); ++p) row("controller", c.label, p, c.le[p], "");
    for (const SeedComparison& c : s.comparisons)
      for (std::size_t p = 0; p < c.diff.size(); ++p)
        row("difference", c.a + " - " + c.b, p, c.diff[p], paired_verdict(c.diff[p]));
  }
  return out;
}

std::string seeds_markdown(const SeedSummary& s) {
  const int n = static_cast<int>(s.seeds.size());
  std::vector<std::string> header = {"controller"};
  for (double o : s.offsets_arcsec) header.push_back(fmt("%g", o) + "\"");
  header.push_back("field mean");
  std::string rule = "|";
  for (std::size_t i = 0; i < header.size(); ++i) rule += "---|";
  rule += "\n";
  std::string photons = s.lgs_photons == s.ngs_photons
                            ? fmt("%g", s.lgs_photons)
                            : fmt("%g", s.lgs_photons) + "/" + fmt("%g", s.ngs_photons);
  std::string out = s.config_name + ", r0 " + fmt("%g", s.r0) + " m, " + photons +
                    " photons: LE Strehl at " + fmt("%g", s.wavelength * 1e6) + " um after " +
                    std::to_string(s.frames) + " frames (" + std::to_string(s.warmup_frames) +
                    " warm-up), mean ± half-width of the 95 % Student t interval over " +
                    std::to_string(n) + " seed" + (n == 1 ? "" : "s") + ".\n\n";
  out += md_row(header) + rule;
  for (const SeedControllerStats& c : s.controllers) {
    std::vector<std::string> row = {c.label + (c.stable ? "" : " (unstable on a seed)")};
    for (const MeanInterval& m : c.le) row.push_back(md_mean(m));
    out += md_row(row);
  }
  if (s.comparisons.empty()) return out;
  header[0] = "paired difference";
  out += "\nPaired differences (same atmosphere and noise on each seed): mean [95 % interval]; "
         "\"beats\" only where the interval lies above zero, \"below\" where it lies under it, "
         "\"n.s.\" where it contains zero.\n\n";
  out += md_row(header) + rule;
  for (const SeedComparison& c : s.comparisons) {
    std::vector<std::string> row = {c.a + " - " + c.b};
    for (const MeanInterval& d : c.diff) row.push_back(md_difference(d));
    out += md_row(row);
  }
  // One sentence per comparison: where the claim holds.
  const std::vector<std::string> pos = position_names(s);
  out += "\n";
  for (const SeedComparison& c : s.comparisons) {
    std::string beats, not_shown;
    auto append = [](std::string& list, const std::string& item) {
      list += (list.empty() ? "" : ", ") + item;
    };
    for (std::size_t p = 0; p + 1 < c.diff.size(); ++p)
      append(paired_verdict(c.diff[p]) == "beats" ? beats : not_shown, pos[p] + "\"");
    if (beats.empty())
      out += "- " + c.a + " does not beat " + c.b + " at any position (paired interval).\n";
    else
      out += "- " + c.a + " beats " + c.b + " at " + beats +
             (not_shown.empty() ? "" : "; not shown at " + not_shown) + ".\n";
  }
  return out;
}

std::string seed_ranking_markdown(const SeedSummary& s) {
  std::vector<std::size_t> order;
  for (std::size_t c = 0; c < s.controllers.size(); ++c)
    if (s.controllers[c].kind != "uncorrected") order.push_back(c);
  auto key = [&](std::size_t c) {
    const double m = s.controllers[c].le.back().mean;
    return std::isfinite(m) ? m : -1.0;
  };
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return key(a) > key(b); });
  std::string out = "Ranked by the field-mean LE Strehl, mean over " + std::to_string(s.seeds.size()) +
                    " seeds ± the 95 % half-width; the difference to the best is paired over the "
                    "seeds (\"tie\" where its interval contains zero).\n\n";
  out += md_row({"rank", "controller", "centre", "field mean", "field mean - best", ""});
  out += "|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < order.size(); ++i) {
    const SeedControllerStats& c = s.controllers[order[i]];
    std::string diff = "-", verdict = "best";
    if (i > 0) {
      const MeanInterval d = interval_or_nan([&] {
        std::vector<double> v;
        const auto& best = s.controllers[order[0]].samples.back();
        for (std::size_t k = 0; k < best.size(); ++k) v.push_back(c.samples.back()[k] - best[k]);
        return v;
      }());
      diff = std::isfinite(d.mean) ? fmt("%+.4f", d.mean) +
                                         (std::isfinite(d.half_width) ? " ± " + fmt("%.4f", d.half_width) : "")
                                   : "-";
      verdict = d.excludes_zero() ? "worse" : "tie";
    }
    out += md_row({std::to_string(i + 1), c.label + (c.stable ? "" : " (unstable on a seed)"),
                   md_mean(c.le.front()), md_mean(c.le.back()), diff, verdict});
  }
  return out;
}

}  // namespace fewha::sim
