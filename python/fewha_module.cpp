// The `fewha` Python module (pybind11): configurations, the system's sizes and geometry, every
// operator of `fewha op`, and a Reconstructor whose step() runs one frame (docs/python.md).
//
// step() reads the caller's float32 C-contiguous slopes in place (no copy) and releases the GIL
// for the frame; other dtypes or layouts are refused with a message saying how to convert, so
// that a per-frame copy never happens unnoticed. Each step() also times its C++ frame call
// (last_frame_seconds), so that the binding's own per-frame cost is the difference of two clocks
// read in one process around the same frame (python/bench_step.py).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/geometry.hpp"
#include "core/npy.hpp"
#include "core/operators.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"
#include "core/threads.hpp"
#include "core/units.hpp"
#include "python/build_info.hpp"
#include "variants/registry.hpp"

namespace py = pybind11;

namespace {

using fewha::Config;
using fewha::System;

// A Config from a shipped name or a TOML file path (load_config), or a Config already built.
Config to_config(const py::object& c) {
  if (py::isinstance<Config>(c)) return c.cast<Config>();
  if (py::isinstance<py::str>(c)) return fewha::load_config(c.cast<std::string>());
  throw py::type_error("config must be a fewha.Config, a shipped configuration name or a TOML "
                       "file path (str)");
}

std::shared_ptr<System> to_system(const py::object& s) {
  if (py::isinstance<System>(s)) return s.cast<std::shared_ptr<System>>();
  return std::make_shared<System>(fewha::build_system(to_config(s)));
}

std::string dtype_text(const py::array& a) { return py::str(a.dtype()).cast<std::string>(); }

std::string shape_text(const py::array& a) {
  std::vector<std::size_t> shape(a.shape(), a.shape() + a.ndim());
  return fewha::format_shape(shape);
}

std::vector<std::size_t> array_shape(const py::array& a) {
  return std::vector<std::size_t>(a.shape(), a.shape() + a.ndim());
}

// The slopes or output array of step(): float32, C-contiguous, `n` values, else a clear error.
void require_frame_array(const py::array& a, std::size_t n, const char* what, bool writeable) {
  if (!py::isinstance<py::array_t<float>>(a) || a.dtype().kind() != 'f' || a.itemsize() != 4)
    throw py::type_error(std::string(what) + " must be float32, got " + dtype_text(a) +
                         " (convert once with np.asarray(x, dtype=np.float32); the frame reads "
                         "float32 in place, without a copy)");
  if (!(a.flags() & py::array::c_style))
    throw py::value_error(std::string(what) + " must be C-contiguous (use np.ascontiguousarray)");
  if (static_cast<std::size_t>(a.size()) != n || a.ndim() != 1)
    throw py::value_error(std::string(what) + ": expected shape (" + std::to_string(n) +
                          ",), got " + shape_text(a));
  if (writeable && !a.writeable())
    throw py::value_error(std::string(what) + " is read-only");
}

py::dict layer_dict(const fewha::LayerGrid& l) {
  py::dict d;
  d["altitude"] = l.altitude;
  d["cn2_fraction"] = l.cn2_fraction;
  d["levels"] = l.levels;
  d["n"] = l.n;
  d["spacing"] = l.spacing;
  d["offset"] = l.offset;
  return d;
}

py::dict dm_dict(const fewha::DmGrid& m) {
  py::dict d;
  d["altitude"] = m.altitude;
  d["n_act"] = m.n_act;
  d["pitch"] = m.pitch;
  d["offset"] = m.offset;
  return d;
}

py::dict wfs_dict(const fewha::WavefrontSensor& w) {
  py::dict d;
  d["label"] = w.label;
  d["kind"] = w.is_lgs() ? "lgs" : "ngs";
  d["theta_x"] = w.theta_x;
  d["theta_y"] = w.theta_y;
  d["height"] = w.height;
  d["n_slopes"] = w.n_slopes;
  d["slope_offset"] = w.slope_offset;
  d["sigma"] = w.sigma;
  return d;
}

py::array_t<double> to_numpy(const std::vector<std::size_t>& shape, const std::vector<double>& v) {
  py::array_t<double> a(shape);
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

// `fewha op NAME` on a NumPy array: float32 runs the variant's kernels, float64 the double
// reference, as on the command line. Returns the output (and W^-1 c for solve with nodal=True).
template <class T>
py::object apply_typed(const fewha::OperatorSpec& spec, const System& sys, fewha::Selection sel,
                       const fewha::KernelTable<T>& k, const py::array& x,
                       const fewha::SolveSettings& settings, bool nodal) {
  const fewha::Shapes shapes = fewha::operator_shapes(spec.kind, sys, sel);
  if (array_shape(x) != shapes.in)
    throw py::value_error(std::string(spec.name) + ": expected input shape " +
                          fewha::format_shape(shapes.in) + " for config " + sys.config.name +
                          ", got " + shape_text(x));
  const py::array_t<T, py::array::c_style> in(x);  // a copy only when not C-contiguous
  std::vector<T> values(in.data(), in.data() + in.size());
  fewha::OpResult<T> r;
  {
    py::gil_scoped_release release;
    r = fewha::apply_operator<T>(spec.kind, sys, sel, k, values, shapes, settings);
  }
  py::array_t<T> out(shapes.out);
  std::copy(r.out.begin(), r.out.end(), out.mutable_data());
  if (!nodal) return std::move(out);
  py::array_t<T> w(std::vector<std::size_t>{sys.n_coeffs});
  std::copy(r.nodal.begin(), r.nodal.end(), w.mutable_data());
  return py::make_tuple(out, w);
}

int wfs_index(const System& sys, const py::object& wfs) {
  if (py::isinstance<py::int_>(wfs)) {
    const int g = wfs.cast<int>();
    if (g < 0 || g >= static_cast<int>(sys.wfs.size()))
      throw py::index_error("wfs " + std::to_string(g) + " out of range (config " +
                            sys.config.name + " has " + std::to_string(sys.wfs.size()) + ")");
    return g;
  }
  const std::string label = wfs.cast<std::string>();
  for (std::size_t g = 0; g < sys.wfs.size(); ++g)
    if (sys.wfs[g].label == label) return static_cast<int>(g);
  throw py::value_error("no WFS labelled '" + label + "' in config " + sys.config.name);
}

fewha::Selection selection(const fewha::OperatorSpec& spec, const System& sys,
                           const py::object& wfs, const py::object& layer) {
  fewha::Selection sel;
  if (!wfs.is_none() && !spec.uses_wfs)
    throw py::value_error(std::string("wfs is not used by operator ") + spec.name);
  if (!layer.is_none() && !spec.uses_layer)
    throw py::value_error(std::string("layer is not used by operator ") + spec.name);
  if (spec.uses_wfs) {
    if (!wfs.is_none())
      sel.wfs = wfs_index(sys, wfs);
    else if (spec.kind != fewha::OpKind::noise_weight)
      sel.wfs = 0;
  }
  if (!layer.is_none()) {
    sel.layer = layer.cast<int>();
    if (sel.layer < 0 || sel.layer >= static_cast<int>(sys.layers.size()))
      throw py::index_error("layer " + std::to_string(sel.layer) + " out of range (config " +
                            sys.config.name + " has " + std::to_string(sys.layers.size()) + ")");
  }
  return sel;
}

// The per-frame driver with its system; one frame at a time (the mutex: step() runs without the
// GIL, so two Python threads could otherwise enter the same reconstructor).
class PyReconstructor {
 public:
  PyReconstructor(const py::object& config, const std::string& variant, int threads, bool pin,
                  const py::object& loop, const py::object& iterations, const py::object& gain,
                  const py::object& bad_frames) {
    Config cfg = to_config(config);
    if (!loop.is_none()) cfg.loop.mode = loop.cast<std::string>();
    if (!iterations.is_none()) cfg.loop.iterations = iterations.cast<int>();
    if (!gain.is_none()) cfg.loop.gain = gain.cast<double>();
    if (!bad_frames.is_none()) cfg.reconstructor.bad_frames = bad_frames.cast<std::string>();
    fewha::validate(cfg);
    const fewha::KernelTable<float>& kernels = fewha::select_variant(variant);
    fewha::set_pinning(pin);
    threads_ = threads > 0 ? threads : fewha::machine_topology().allowed_cores;
    fewha::set_threads(threads_);
    variant_ = variant;
    sys_ = std::make_shared<System>(fewha::build_system(cfg));
    py::gil_scoped_release release;  // the preconditioner set-up takes seconds on MAORY
    rec_ = std::make_unique<fewha::Reconstructor>(
        *sys_, kernels, fewha::ReconstructorOptions::from_config(cfg));
  }

  // One frame into `out` (allocated when None); returns the commands.
  py::array step(const py::array& slopes, py::object out) {
    require_frame_array(slopes, sys_->n_slopes, "slopes", false);
    py::array commands = out.is_none() ? py::array(py::array_t<float>(sys_->n_actuators))
                                       : out.cast<py::array>();
    if (!out.is_none()) require_frame_array(commands, sys_->n_actuators, "out", true);
    const float* s = static_cast<const float*>(slopes.data());
    float* a = static_cast<float*>(commands.mutable_data());
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      // OpenMP's thread count is per calling thread: a step from another Python thread gets it.
      if (omp_get_max_threads() != threads_) omp_set_num_threads(threads_);
      // Exactly the C++ frame call is timed: everything else step() does is the binding's cost.
      const auto t0 = std::chrono::steady_clock::now();
      fewha::FrameReport report = rec_->reconstruct_frame(s, a);
      const auto t1 = std::chrono::steady_clock::now();
      last_ = std::move(report);
      last_frame_seconds_.store(std::chrono::duration<double>(t1 - t0).count());
    }
    return commands;
  }

  // Seconds of the C++ frame call of the last step() that returned; None before the first.
  py::object last_frame_seconds() const {
    const double t = last_frame_seconds_.load();
    return t < 0 ? py::object(py::none()) : py::object(py::float_(t));
  }

  py::dict last_report() const {
    fewha::FrameReport last;
    {  // a copy under the lock: another Python thread may be inside step() (GIL released)
      std::lock_guard<std::mutex> lock(mutex_);
      last = last_;
    }
    py::dict d;
    d["iterations"] = last.pcg.iterations;
    d["rhs_norm"] = last.rhs_norm;
    d["initial_residual"] = last.pcg.initial_residual;
    d["final_residual"] = last.pcg.final_residual;
    d["breakdown"] = last.pcg.broke_down();
    d["termination"] = to_string(last.pcg.termination);
    d["replaced_wfs"] = last.replaced_wfs;
    d["frame_skipped"] = last.frame_skipped;
    d["recovered"] = last.recovered();
    return d;
  }

  void reset() {
    std::lock_guard<std::mutex> lock(mutex_);
    rec_->reset();
  }
  std::shared_ptr<System> system() const { return sys_; }
  const std::string& variant() const { return variant_; }
  int threads() const { return threads_; }

 private:
  std::shared_ptr<System> sys_;
  std::unique_ptr<fewha::Reconstructor> rec_;
  mutable std::mutex mutex_;
  fewha::FrameReport last_;
  // Atomic: written by a stepping thread without the GIL, read by any thread holding it.
  std::atomic<double> last_frame_seconds_{-1.0};
  std::string variant_;
  int threads_ = 1;
};

}  // namespace

PYBIND11_MODULE(fewha, m) {
  m.doc() = "FEWHA: the finite element wavelet hybrid algorithm for MCAO tomography";
  m.attr("__version__") = FEWHA_VERSION;
  py::register_exception<fewha::ConfigError>(m, "ConfigError", PyExc_ValueError);

  m.def("build_info", [] {
    py::dict d;
    d["version"] = FEWHA_VERSION;
    d["compiler"] = fewha::python_build_compiler();
    d["build_type"] = fewha::python_build_type();
    d["flags"] = fewha::python_build_flags();
    d["commit"] = fewha::python_build_commit();
    d["commit_dirty"] = fewha::python_build_commit_dirty();
    return d;
  }, "How this module and its library were built: version, compiler, build type, flags, commit");
  m.def("shipped_configs", &fewha::shipped_config_names, "Names of the shipped configurations");
  m.def("variants", [] {
    std::vector<std::string> names;
    for (const fewha::VariantInfo& v : fewha::variants())
      if (v.available) names.push_back(v.name);
    return names;
  }, "Kernel variants usable on this CPU");
  m.def("operators", [] {
    std::vector<std::string> names;
    for (const fewha::OperatorSpec& s : fewha::operator_specs()) names.push_back(s.name);
    return names;
  }, "Operator names of apply() (as `fewha op`)");

  py::class_<Config>(m, "Config", "A validated configuration (docs/configuration.md)")
      .def(py::init([](const std::string& name_or_path) { return fewha::load_config(name_or_path); }),
           py::arg("name_or_path"), "A shipped configuration's name or a TOML file's path")
      .def_static("from_toml",
                  [](const std::string& text, const std::string& origin) {
                    return fewha::parse_config(text, origin);
                  },
                  py::arg("text"), py::arg("origin") = "<string>", "Parses TOML text")
      .def_property_readonly("name", [](const Config& c) { return c.name; })
      .def("toml", &fewha::dump_toml, "The effective configuration as TOML")
      .def_property_readonly("slope_rad_per_arcsec", &fewha::slope_rad_per_arcsec,
                             "Slope units (rad) per arcsec of tilt across a subaperture")
      .def_property_readonly("command_metres_per_rad", &fewha::command_metres_per_rad,
                             "Metres of wavefront per radian of command")
      .def("__repr__", [](const Config& c) { return "<fewha.Config " + c.name + ">"; });

  py::class_<System, std::shared_ptr<System>>(m, "System", "The discretised AO system")
      .def(py::init([](const py::object& config) {
             return std::make_shared<System>(fewha::build_system(to_config(config)));
           }),
           py::arg("config"))
      .def_property_readonly("config", [](const System& s) { return s.config; })
      .def_readonly("n_slopes", &System::n_slopes)
      .def_readonly("n_actuators", &System::n_actuators)
      .def_readonly("n_coeffs", &System::n_coeffs)
      .def_readonly("n_sub", &System::n_sub)
      .def_readonly("pupil_n", &System::pupil_n)
      .def_readonly("diameter", &System::diameter)
      .def_readonly("subaperture_size", &System::subap_size)
      .def_property_readonly("n_active", [](const System& s) { return s.sh.n_active(); })
      .def_property_readonly("wfs", [](const System& s) {
        py::list l;
        for (const auto& w : s.wfs) l.append(wfs_dict(w));
        return l;
      })
      .def_property_readonly("layers", [](const System& s) {
        py::list l;
        for (const auto& g : s.layers) l.append(layer_dict(g));
        return l;
      })
      .def_property_readonly("dms", [](const System& s) {
        py::list l;
        for (const auto& d : s.dms) l.append(dm_dict(d));
        return l;
      })
      .def("geometry", [](const System& s) {
        py::dict d;
        for (const fewha::GeometryArray& g : fewha::system_geometry(s))
          d[py::str(g.name)] = to_numpy(g.shape, g.data);
        return d;
      }, "Masks, coordinates (m, rad) and slope order, as `fewha geometry` writes them")
      .def("__repr__", [](const System& s) { return "<fewha.System " + s.config.name + ">"; });

  m.def("operator_shapes",
        [](const std::string& name, const py::object& system, const py::object& wfs,
           const py::object& layer) {
          const fewha::OperatorSpec& spec = fewha::find_operator(name);
          const auto sys = to_system(system);
          const fewha::Shapes s = fewha::operator_shapes(spec.kind, *sys,
                                                         selection(spec, *sys, wfs, layer));
          return py::make_tuple(py::tuple(py::cast(s.in)), py::tuple(py::cast(s.out)));
        },
        py::arg("name"), py::arg("system"), py::arg("wfs") = py::none(),
        py::arg("layer") = py::none(), "(input shape, output shape) of an operator");

  m.def("apply",
        [](const std::string& name, const py::object& system, const py::array& x,
           const py::object& wfs, const py::object& layer, const std::string& variant,
           double tol, int max_iters, bool nodal) -> py::object {
          const fewha::OperatorSpec& spec = fewha::find_operator(name);
          if (nodal && spec.kind != fewha::OpKind::solve)
            throw py::value_error("nodal is only used by operator solve");
          const auto sys = to_system(system);
          const fewha::Selection sel = selection(spec, *sys, wfs, layer);
          fewha::SolveSettings settings;
          settings.tol = tol;
          settings.max_iterations = max_iters;
          if (x.dtype().kind() == 'f' && x.itemsize() == 4)
            return apply_typed<float>(spec, *sys, sel, fewha::select_variant(variant), x, settings,
                                      nodal);
          if (x.dtype().kind() == 'f' && x.itemsize() == 8)
            return apply_typed<double>(spec, *sys, sel, fewha::reference_kernels<double>(), x,
                                       settings, nodal);
          throw py::type_error(std::string(spec.name) + ": input must be float32 or float64, got " +
                               dtype_text(x));
        },
        py::arg("name"), py::arg("system"), py::arg("x"), py::arg("wfs") = py::none(),
        py::arg("layer") = py::none(), py::arg("variant") = "scalar", py::arg("tol") = 1e-6,
        py::arg("max_iters") = 500, py::arg("nodal") = false,
        "One operator of `fewha op` (float32: the variant's kernels; float64: the reference)");

  py::class_<PyReconstructor>(m, "Reconstructor", "The per-frame driver (paper Algorithm 1)")
      .def(py::init<const py::object&, const std::string&, int, bool, const py::object&,
                    const py::object&, const py::object&, const py::object&>(),
           py::arg("config"), py::arg("variant") = "scalar", py::arg("threads") = 1,
           py::arg("pin") = false, py::arg("loop") = py::none(),
           py::arg("iterations") = py::none(), py::arg("gain") = py::none(),
           py::arg("bad_frames") = py::none())
      .def("step", &PyReconstructor::step, py::arg("slopes"), py::arg("out") = py::none(),
           "One frame: float32 slopes (n_slopes,) in rad -> float32 commands (n_actuators,)")
      .def_property_readonly("last_report", &PyReconstructor::last_report)
      .def_property_readonly("last_frame_seconds", &PyReconstructor::last_frame_seconds,
                             "Seconds the C++ frame call of the last successful step() took "
                             "(steady clock, without the binding's own work); None before the "
                             "first")
      .def("reset", &PyReconstructor::reset, "Back to the state before the first frame")
      .def_property_readonly("system", &PyReconstructor::system)
      .def_property_readonly("variant", &PyReconstructor::variant)
      .def_property_readonly("threads", &PyReconstructor::threads);
}
