#include "bench/latency/latency_report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <sstream>

#include <nlohmann/json.hpp>

#include "core/atomic_file.hpp"
#include "roofline/machine_info.hpp"

namespace fewha::latency {

Stats stats_of(std::vector<double> v) {
  Stats s;
  s.n = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  // Nearest rank: the smallest value with at least q of the samples at or below it.
  auto rank = [&](double q) {
    const std::size_t k = static_cast<std::size_t>(std::ceil(q * v.size()));
    return v[std::min(v.size() - 1, k > 0 ? k - 1 : 0)];
  };
  s.median = v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  s.p99 = rank(0.99);
  s.p999 = rank(0.999);
  s.max = v.back();
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / v.size();
  double sq = 0;
  for (double x : v) sq += (x - s.mean) * (x - s.mean);
  s.rms_jitter = std::sqrt(sq / v.size());
  return s;
}

namespace {

using Field = std::function<double(const FrameSample&)>;

std::vector<double> values(const ModeResult& m, const Field& f, bool clean_only) {
  std::vector<double> v;
  v.reserve(m.frames.size());
  for (const FrameSample& s : m.frames)
    if (!clean_only || s.clean) v.push_back(f(s));
  return v;
}

nlohmann::json stats_json(const Stats& s) {
  return {{"n", s.n},           {"median", s.median}, {"p99", s.p99},
          {"p99.9", s.p999},    {"max", s.max},       {"mean", s.mean},
          {"rms_jitter", s.rms_jitter}};
}

const Field kLatency = [](const FrameSample& s) { return s.latency_us; };
const Field kCompute = [](const FrameSample& s) { return s.compute_us; };
const Field kLastShare = [](const FrameSample& s) { return s.last_share_us; };
const Field kFinish = [](const FrameSample& s) { return s.finish_us; };

std::size_t clean_count(const ModeResult& m) {
  return static_cast<std::size_t>(
      std::count_if(m.frames.begin(), m.frames.end(), [](const FrameSample& s) { return s.clean; }));
}

std::string json_text(const LatencyResult& r) {
  using nlohmann::json;
  const LatencyOptions& o = r.options;
  json modes = json::array();
  for (const ModeResult& m : r.modes) {
    json packets = json::array();
    for (std::size_t k = 0; k < r.order.size(); ++k) {
      const Field f = [k](const FrameSample& s) { return double(s.arrival_to_command_us[k]); };
      packets.push_back({{"position", k},
                         {"all", stats_json(stats_of(values(m, f, false)))},
                         {"clean", stats_json(stats_of(values(m, f, true)))}});
    }
    json clean_flags = json::array();
    for (const FrameSample& s : m.frames) clean_flags.push_back(s.clean ? 1 : 0);
    modes.push_back({{"mode", to_string(m.mode)},
                     {"frames", m.frames.size()},
                     {"clean_frames", clean_count(m)},
                     {"latency_us", {{"all", stats_json(stats_of(values(m, kLatency, false)))},
                                     {"clean", stats_json(stats_of(values(m, kLatency, true)))}}},
                     {"compute_us", {{"all", stats_json(stats_of(values(m, kCompute, false)))},
                                     {"clean", stats_json(stats_of(values(m, kCompute, true)))}}},
                     {"last_packet_add_wfs_us",
                      {{"all", stats_json(stats_of(values(m, kLastShare, false)))},
                       {"clean", stats_json(stats_of(values(m, kLastShare, true)))}}},
                     {"finish_us", {{"all", stats_json(stats_of(values(m, kFinish, false)))},
                                    {"clean", stats_json(stats_of(values(m, kFinish, true)))}}},
                     {"arrival_to_command_us", packets},
                     {"frame_latency_us", values(m, kLatency, false)},
                     {"frame_clean", clean_flags}});
  }
  std::vector<std::string> order_labels;
  for (int g : r.order) order_labels.push_back(r.wfs_labels[static_cast<std::size_t>(g)]);
  json j = {
      {"schema", "fewha-bench/latency"},
      {"machine", machine_json()},
      {"run",
       {{"config", o.config},
        {"variant", o.variant},
        {"threads", o.threads},
        {"iterations", o.iterations},
        {"frames", o.frames},
        {"warmup", o.warmup},
        {"recorded_frames", o.recorded_frames},
        {"readout_us", o.readout_us},
        {"order", o.order},
        {"order_wfs", order_labels},
        {"release_us", r.release_us},
        {"producer", r.producer_binding},
        {"thread_binding", r.thread_binding},
        {"wait_signal", r.wait_signal},
        {"clean_rule", "no thread of the process waited for a CPU longer than 2 % of the frame's "
                       "span (first packet to commands)"},
        {"setup_seconds", r.setup_seconds},
        {"loop_seconds", r.loop_seconds}}},
      {"modes", modes}};
  return j.dump(1) + "\n";
}

std::string csv_text(const LatencyResult& r) {
  std::ostringstream out;
  out << "mode,frame,latency_us,compute_us,last_share_us,finish_us,span_us,clean";
  for (std::size_t k = 0; k < r.order.size(); ++k) out << ",arrival_to_command_us_" << k;
  out << "\n";
  char buf[64];
  for (const ModeResult& m : r.modes)
    for (std::size_t i = 0; i < m.frames.size(); ++i) {
      const FrameSample& s = m.frames[i];
      std::snprintf(buf, sizeof buf, ",%.3f,%.3f,%.3f,%.3f,%.3f,%d", s.latency_us, s.compute_us,
                    s.last_share_us, s.finish_us, s.span_us, s.clean ? 1 : 0);
      out << to_string(m.mode) << "," << i << buf;
      for (float a : s.arrival_to_command_us) {
        std::snprintf(buf, sizeof buf, ",%.3f", a);
        out << buf;
      }
      out << "\n";
    }
  return out.str();
}

std::string row(const char* what, const Stats& s) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "| %s | %zu | %.1f | %.1f | %.1f | %.1f | %.1f |\n", what, s.n,
                s.median, s.p99, s.p999, s.max, s.rms_jitter);
  return buf;
}

std::string markdown_text(const LatencyResult& r) {
  const LatencyOptions& o = r.options;
  std::ostringstream md;
  md << "# bench_latency: " << o.config << ", " << o.variant << ", " << o.threads
     << " thread(s), " << o.iterations << " PCG iterations\n\n"
     << "Packets of " << r.order.size() << " WFSs released within " << o.readout_us
     << " us (order " << o.order << ") by a producer on " << r.producer_binding << "; "
     << o.frames << " frames per mode after " << o.warmup
     << " warm-up, the modes alternating frame by frame. Clean samples: " << r.wait_signal
     << " under 2 % of the frame's span.\n\n"
     << "| latency from the last packet to the commands, us | n | median | p99 | p99.9 | max | "
        "RMS jitter |\n|---|---|---|---|---|---|---|\n";
  for (const ModeResult& m : r.modes) {
    md << row((std::string(to_string(m.mode)) + ", all").c_str(),
              stats_of(values(m, kLatency, false)));
    md << row((std::string(to_string(m.mode)) + ", clean").c_str(),
              stats_of(values(m, kLatency, true)));
  }
  md << "\n| compute time per frame, us | n | median | p99 | p99.9 | max | RMS jitter |\n"
        "|---|---|---|---|---|---|---|\n";
  for (const ModeResult& m : r.modes) {
    md << row((std::string(to_string(m.mode)) + ", all").c_str(),
              stats_of(values(m, kCompute, false)));
    md << row((std::string(to_string(m.mode)) + ", clean").c_str(),
              stats_of(values(m, kCompute, true)));
  }
  md << "\nThe critical path after the last packet (clean samples, us): its add_wfs (streaming) "
        "and end_frame (one-shot: the whole reconstruct_frame).\n\n"
        "| | n | median | p99 | p99.9 | max | RMS jitter |\n|---|---|---|---|---|---|---|\n";
  for (const ModeResult& m : r.modes) {
    if (m.mode == Mode::streaming)
      md << row("streaming, last packet's add_wfs", stats_of(values(m, kLastShare, true)));
    md << row((std::string(to_string(m.mode)) +
               (m.mode == Mode::streaming ? ", end_frame" : ", reconstruct_frame"))
                  .c_str(),
              stats_of(values(m, kFinish, true)));
  }
  md << "\nMedian arrival-to-command time of each packet (all samples), us:\n\n| packet | WFS |";
  for (const ModeResult& m : r.modes) md << " " << to_string(m.mode) << " |";
  md << "\n|---|---|";
  for (std::size_t m = 0; m < r.modes.size(); ++m) md << "---|";
  md << "\n";
  for (std::size_t k = 0; k < r.order.size(); ++k) {
    md << "| " << k << " | " << (o.order == "random" ? std::string("random")
                                                    : r.wfs_labels[static_cast<std::size_t>(
                                                          r.order[k])])
       << " |";
    for (const ModeResult& m : r.modes) {
      const Field f = [k](const FrameSample& s) { return double(s.arrival_to_command_us[k]); };
      char buf[32];
      std::snprintf(buf, sizeof buf, " %.1f |", stats_of(values(m, f, false)).median);
      md << buf;
    }
    md << "\n";
  }
  md << "\nMachine: " << machine_markdown() << "\n";
  return md.str();
}

}  // namespace

std::vector<std::string> write_latency_report(const LatencyResult& r, const std::string& dir,
                                              const std::string& stem) {
  const std::string base = dir + "/" + stem;
  write_file_atomically(base + ".json", json_text(r));
  write_file_atomically(base + ".csv", csv_text(r));
  write_file_atomically(base + ".md", markdown_text(r));
  return {base + ".json", base + ".csv", base + ".md"};
}

std::string latency_summary(const LatencyResult& r) {
  std::ostringstream out;
  char buf[256];
  const ModeResult* one_shot = nullptr;
  const ModeResult* streaming = nullptr;
  for (const ModeResult& m : r.modes) {
    (m.mode == Mode::one_shot ? one_shot : streaming) = &m;
    const Stats all = stats_of(values(m, kLatency, false));
    const Stats clean = stats_of(values(m, kLatency, true));
    std::snprintf(buf, sizeof buf,
                  "%-9s latency median %.1f us, p99.9 %.1f us, max %.1f us; clean (%zu of %zu): "
                  "median %.1f us, p99.9 %.1f us, RMS jitter %.1f us\n",
                  to_string(m.mode), all.median, all.p999, all.max, clean.n, all.n, clean.median,
                  clean.p999, clean.rms_jitter);
    out << buf;
  }
  if (one_shot && streaming) {
    // Clean medians when both modes have clean samples (a loaded machine may leave none).
    const bool clean = clean_count(*one_shot) > 0 && clean_count(*streaming) > 0;
    const double frame = stats_of(values(*one_shot, kCompute, clean)).median;
    const double latency = stats_of(values(*streaming, kLatency, clean)).median;
    std::snprintf(buf, sizeof buf,
                  "streaming latency / one-shot frame time (%s): %.2f\n",
                  clean ? "clean medians" : "all-sample medians: a mode had no clean sample",
                  frame > 0 ? latency / frame : 0.0);
    out << buf;
  }
  return out.str();
}

}  // namespace fewha::latency
