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

// Every packet's release error (actual minus scheduled) pooled over the frames, or each frame's
// largest.
std::vector<double> release_errors(const ModeResult& m, bool clean_only) {
  std::vector<double> v;
  for (const FrameSample& s : m.frames)
    if (!clean_only || s.clean)
      for (float e : s.release_error_us) v.push_back(e);
  return v;
}
double frame_release_error_max(const FrameSample& s) {
  double worst = 0;
  for (float e : s.release_error_us) worst = std::max(worst, double(e));
  return worst;
}
const Field kReleaseErrorMax = frame_release_error_max;

std::vector<double> probe_durations(const ProbeResult& p, bool clean_only) {
  std::vector<double> v;
  v.reserve(p.samples.size());
  for (const ProbeSample& s : p.samples)
    if (!clean_only || s.clean) v.push_back(s.duration_us);
  return v;
}
std::size_t probe_clean_count(const ProbeResult& p) {
  return probe_durations(p, true).size();
}
// The probe's work in words.
std::string probe_work(const ProbeResult& p) {
  return std::to_string(p.repeats) + " x M on a fixed input";
}

nlohmann::json probe_json(const LatencyResult& r) {
  const ProbeResult& p = r.noise_probe;
  if (!p.enabled) return {{"enabled", false}};
  std::vector<int> clean_flags;
  clean_flags.reserve(p.samples.size());
  for (const ProbeSample& s : p.samples) clean_flags.push_back(s.clean ? 1 : 0);
  return {{"enabled", true},
          {"work", "apply_M of the reconstructor's operator on one fixed coefficient vector, " +
                       std::to_string(p.repeats) + " times per sample, on the frame's threads"},
          {"repeats", p.repeats},
          {"calibration", p.calibration},
          {"output_identical", p.output_identical},
          {"samples", p.samples.size()},
          {"clean_samples", probe_clean_count(p)},
          {"duration_us", {{"all", stats_json(stats_of(probe_durations(p, false)))},
                           {"clean", stats_json(stats_of(probe_durations(p, true)))}}},
          {"verdict", noise_floor_verdict(r)},
          {"sample_duration_us", probe_durations(p, false)},
          {"sample_clean", clean_flags}};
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
                     {"release_error_us",
                      {{"all", stats_json(stats_of(release_errors(m, false)))},
                       {"clean", stats_json(stats_of(release_errors(m, true)))},
                       {"frame_max",
                        {{"all", stats_json(stats_of(values(m, kReleaseErrorMax, false)))},
                         {"clean", stats_json(stats_of(values(m, kReleaseErrorMax, true)))}}}}},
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
        {"producer_mode", to_string(o.producer)},
        {"producer_cpu_seconds", r.producer_cpu_seconds},
        {"thread_binding", r.thread_binding},
        {"wait_signal", r.wait_signal},
        {"clean_rule", "no thread of the process waited for a CPU longer than 2 % of the frame's "
                       "span (first packet to commands)"},
        {"setup_seconds", r.setup_seconds},
        {"loop_seconds", r.loop_seconds}}},
      {"modes", modes},
      {"noise_probe", probe_json(r)}};
  return j.dump(1) + "\n";
}

std::string csv_text(const LatencyResult& r) {
  std::ostringstream out;
  out << "mode,frame,latency_us,compute_us,last_share_us,finish_us,span_us,clean,"
         "release_error_max_us";
  for (std::size_t k = 0; k < r.order.size(); ++k) out << ",arrival_to_command_us_" << k;
  out << "\n";
  char buf[64];
  for (const ModeResult& m : r.modes)
    for (std::size_t i = 0; i < m.frames.size(); ++i) {
      const FrameSample& s = m.frames[i];
      std::snprintf(buf, sizeof buf, ",%.3f,%.3f,%.3f,%.3f,%.3f,%d,%.3f", s.latency_us,
                    s.compute_us, s.last_share_us, s.finish_us, s.span_us, s.clean ? 1 : 0,
                    frame_release_error_max(s));
      out << to_string(m.mode) << "," << i << buf;
      for (float a : s.arrival_to_command_us) {
        std::snprintf(buf, sizeof buf, ",%.3f", a);
        out << buf;
      }
      out << "\n";
    }
  // The probe's samples: compute, finish and span are its duration; it has no packets.
  const std::string no_packets(r.order.size(), ',');
  for (std::size_t i = 0; i < r.noise_probe.samples.size(); ++i) {
    const ProbeSample& s = r.noise_probe.samples[i];
    std::snprintf(buf, sizeof buf, ",,%.3f,,%.3f,%.3f,%d,", s.duration_us, s.duration_us,
                  s.duration_us, s.clean ? 1 : 0);
    out << "noise-probe," << i << buf << no_packets << "\n";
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
     << " us (order " << o.order << ") by a producer on " << r.producer_binding << " ("
     << (o.producer == ProducerKind::spin ? "busy-waiting" : "sleeping") << " until each release); "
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
  const ProbeResult& p = r.noise_probe;
  if (p.enabled) {
    md << "\nThe machine's noise floor: the same work every sample (" << probe_work(p) << ", "
       << p.calibration << "), timed after each frame pair and marked clean as the frames are; "
       << "every sample's output equal to the first bit for bit: "
       << (p.output_identical ? "yes" : "NO") << ".\n\n"
       << "| identical work (noise probe), us | n | median | p99 | p99.9 | max | RMS jitter |\n"
          "|---|---|---|---|---|---|---|\n"
       << row("noise probe, all", stats_of(probe_durations(p, false)))
       << row("noise probe, clean", stats_of(probe_durations(p, true))) << "\n";
    std::istringstream verdict(noise_floor_verdict(r));
    for (std::string line; std::getline(verdict, line);) md << "- " << line << "\n";
  }
  md << "\nRelease time error of the packets (actual minus scheduled release), us:\n\n"
        "| | n | median | p99 | p99.9 | max | RMS jitter |\n|---|---|---|---|---|---|---|\n";
  for (const ModeResult& m : r.modes) {
    const std::string mode = to_string(m.mode);
    md << row((mode + ", every packet, all").c_str(), stats_of(release_errors(m, false)));
    md << row((mode + ", every packet, clean").c_str(), stats_of(release_errors(m, true)));
    md << row((mode + ", worst packet of each frame, all").c_str(),
              stats_of(values(m, kReleaseErrorMax, false)));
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
  for (const ModeResult& m : r.modes) {
    const Stats e = stats_of(release_errors(m, false));
    std::snprintf(buf, sizeof buf,
                  "%-9s release error (%s producer): median %.1f us, p99.9 %.1f us, max %.1f us\n",
                  to_string(m.mode), to_string(r.options.producer), e.median, e.p999, e.max);
    out << buf;
  }
  if (r.noise_probe.enabled) {
    const Stats all = stats_of(probe_durations(r.noise_probe, false));
    const Stats clean = stats_of(probe_durations(r.noise_probe, true));
    std::snprintf(buf, sizeof buf,
                  "noise probe (%s) median %.1f us, p99.9 %.1f us, max %.1f us; clean (%zu of "
                  "%zu): median %.1f us, p99.9 %.1f us, RMS jitter %.1f us\n",
                  probe_work(r.noise_probe).c_str(), all.median, all.p999, all.max, clean.n,
                  all.n, clean.median, clean.p999, clean.rms_jitter);
    out << buf << noise_floor_verdict(r);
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

std::string noise_floor_verdict(const LatencyResult& r) {
  const ProbeResult& p = r.noise_probe;
  if (!p.enabled || p.samples.empty()) return {};
  // Clean samples when there are any (a loaded machine may leave none).
  const bool clean = probe_clean_count(p) > 0;
  const Stats floor = stats_of(probe_durations(p, clean));
  const double tail = floor.median > 0 ? floor.p999 / floor.median : 0;
  std::ostringstream out;
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "noise floor: the machine's own jitter for identical work (%s, median %.1f us) "
                "is %.1f us RMS, p99.9 %.2fx the median (%s samples): ",
                probe_work(p).c_str(), floor.median, floor.rms_jitter, tail,
                clean ? "clean" : "all");
  out << buf;
  if (floor.rms_jitter > kJitterTargetUs)
    std::snprintf(buf, sizeof buf,
                  "a jitter target below %.1f us (such as %.0f us) cannot be verified here",
                  floor.rms_jitter, kJitterTargetUs);
  else
    std::snprintf(buf, sizeof buf, "below the %.0f us jitter target, which can be verified here",
                  kJitterTargetUs);
  out << buf;
  if (tail > kTailTargetRatio)
    std::snprintf(buf, sizeof buf, "; nor a p99.9 below %.2fx the median (target %.1fx)\n", tail,
                  kTailTargetRatio);
  else
    std::snprintf(buf, sizeof buf, "; its p99.9 is within the %.1fx target\n", kTailTargetRatio);
  out << buf;
  for (const ModeResult& m : r.modes) {
    const bool mode_clean = clean_count(m) > 0;
    const double j = stats_of(values(m, kLatency, mode_clean)).rms_jitter;
    if (j > floor.rms_jitter)
      std::snprintf(buf, sizeof buf,
                    "%s: latency RMS jitter %.1f us (%s) against the machine's %.1f us: %.1f us "
                    "beyond it (in quadrature) is the reconstructor's\n",
                    to_string(m.mode), j, mode_clean ? "clean" : "all", floor.rms_jitter,
                    std::sqrt(j * j - floor.rms_jitter * floor.rms_jitter));
    else
      std::snprintf(buf, sizeof buf,
                    "%s: latency RMS jitter %.1f us (%s), within the machine's own %.1f us\n",
                    to_string(m.mode), j, mode_clean ? "clean" : "all", floor.rms_jitter);
    out << buf;
  }
  return out.str();
}

}  // namespace fewha::latency
