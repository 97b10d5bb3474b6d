// Helpers shared by the `fewha op` and `fewha reconstruct` sub-commands: naming guide stars,
// layers and slope indices in messages, input checks, and writing several output files so that
// either all of them appear or none does.
#pragma once

#include <CLI/CLI.hpp>
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "core/atomic_file.hpp"
#include "core/npy.hpp"
#include "core/reconstructor.hpp"
#include "core/system.hpp"

namespace fewha::cli {

// "0 = LGS1, 1 = LGS2, ..." for messages and help texts.
std::string wfs_list(const System& sys);

// --wfs: a 0-based index ("3") or a label ("NGS1", any case). Throws std::invalid_argument
// naming the option value and listing the labels.
int parse_wfs(const System& sys, const std::string& text);

// --layer: a 0-based layer index. Throws std::invalid_argument listing the layers.
int check_layer(const System& sys, int layer);

// Where slope k of the concatenated slope vector comes from, e.g.
// "LGS2, x, subaperture 17 at row 2, column 5" (docs/mathematics.md, Shack-Hartmann Gamma
// ordering).
std::string describe_slope(const System& sys, std::size_t k);

// "NaN", "+Inf" or "-Inf" for a non-finite value.
std::string non_finite_name(double v);

// C-order multi-index of flat index i: "17" for 1-D, "(3, 7)" otherwise.
std::string index_text(const std::vector<std::size_t>& shape, std::size_t i);

// Throws std::invalid_argument if `a` holds a NaN or Inf: "<what>: value at index 17
// (<detail(17)>) is NaN". `detail` may be empty.
void require_finite(const NpyArray& a, const std::string& what,
                    const std::function<std::string(std::size_t)>& detail = {});

// Fails early (OutputError naming the option) when `path` cannot be an output file: its
// directory does not exist or is not writable, it is a directory, ... (check_output_file).
void require_writable_path(const std::string& path, const std::string& option);

// True when `path` names an existing file (--config may be a shipped name instead).
bool is_file(const std::string& path);

// Output files written together (core/atomic_file.hpp, OutputGroup): each add_* writes the
// complete file under a unique temporary name next to it; commit() renames all of them onto
// their paths. Temporaries not committed are removed, so an error part-way leaves no new output.
// add_npy writes FITS when the path ends in .fits / .fit / .fts (core/array_file.hpp).
class StagedOutputs {
 public:
  void add_npy(const std::string& path, const std::vector<std::size_t>& shape, const float* data);
  void add_npy(const std::string& path, const std::vector<std::size_t>& shape, const double* data);
  void add_text(const std::string& path, const std::string& text);
  void commit();

 private:
  OutputGroup group_;
};

// --threads N (default: the allowed cores), --no-pin and --show-binding, shared by every
// sub-command that runs kernels. apply() sets the OpenMP thread count, pins the threads with hwloc
// (unless --no-pin; core/threads.hpp has the rules) and prints the binding on request (stderr).
struct ThreadOptions {
  int threads = 0;  // 0: the cores this process may run on
  bool no_pin = false;
  bool show_binding = false;
  void add_to(CLI::App& app);
  void apply() const;
};

// Median of a sample (0 when empty).
double median(std::vector<double> v);

}  // namespace fewha::cli
