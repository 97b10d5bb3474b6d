// Result files that never appear half-written: the text goes to path.tmp, which is renamed onto
// path only when complete. Used by every program that writes results (bench_fewha, the roofline
// and MVM tools); core/npy.cpp has its own variant that raises NpyError.
#pragma once

#include <string>

namespace fewha {

// Throws std::runtime_error naming the path and the system's reason; on failure nothing new is
// left at `path` and the temporary is removed.
void write_file_atomically(const std::string& path, const std::string& text);

}  // namespace fewha
