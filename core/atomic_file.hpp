// Writing result files, one helper for every program (fewha, bench_fewha, fewha_soak, the
// roofline and MVM tools, the simulator; core/npy.cpp uses it for write_npy).
//
// What is at the output path decides how it is written:
//   - a new path or a regular file: the bytes go to a temporary with a unique name (mkstemp) in
//     the same directory, which is renamed onto the path only when complete, so a reader never
//     sees half a file and two concurrent runs never share a temporary;
//   - a character device or FIFO (/dev/stdout, a named pipe): written directly, never replaced;
//   - a symbolic link: its final target is written as above and the link is kept;
//   - a directory, a block device or a socket: refused.
// Nothing the user made is ever removed: only the temporaries this process created are.
// install_interrupt_cleanup() makes SIGINT / SIGTERM remove the temporaries too.
#pragma once

#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace fewha {

// Raised by everything here; the message names the path and the reason, e.g.
// "out.npy: cannot write: directory 'x' does not exist (No such file or directory)".
struct OutputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Fails (OutputError "<what> <path>: cannot write: ...") unless `path` can be written as an
// output file: its directory exists and is writable, it is not a directory, an existing target
// is a regular file, character device or FIFO. `what` names the option ("--out"); may be empty.
// Call it before any long computation.
void check_output_file(const std::string& path, const std::string& what);

// Fails unless `dir` is (or, with `create`, can be made) a writable directory. Creates it when
// missing and `create` is set.
void check_output_directory(const std::string& dir, const std::string& what, bool create);

// Fails (OutputError naming both options) when writing `out` would overwrite the file `in`
// (same file after following links: std::filesystem::equivalent, or the same resolved path
// when neither exists yet). Devices and FIFOs are never refused: writing one destroys nothing.
void require_different_files(const std::string& out, const std::string& out_what,
                             const std::string& in, const std::string& in_what);

// Files that belong together: each add() writes its complete temporary at once; commit() renames
// all of them while holding an exclusive lock (flock) on each target directory, so concurrent
// runs writing the same files commit one after the other and the set on disk is always from one
// run. Temporaries not committed are removed by the destructor.
class OutputGroup {
 public:
  OutputGroup();
  OutputGroup(const OutputGroup&) = delete;
  OutputGroup& operator=(const OutputGroup&) = delete;
  ~OutputGroup();

  void add(const std::string& path, const std::string& bytes);
  // The same for data too large to copy into a string: `write` puts the bytes on the file
  // descriptor (write_all does that for one buffer) and returns false on a failed write. For a
  // device or FIFO target it runs at commit().
  using Writer = std::function<bool(int fd)>;
  void add_written(const std::string& path, Writer write);
  void commit();

 private:
  struct Staged;
  std::vector<std::unique_ptr<Staged>> staged_;
};

// Writes all `size` bytes at `data` to `fd` (retrying short writes); false on an error (errno).
bool write_all(int fd, const void* data, std::size_t size);

// One file on its own (an OutputGroup of one).
void write_file_atomically(const std::string& path, const std::string& text);

// SIGINT and SIGTERM remove this process's temporaries, print "<program>: interrupted by
// SIGTERM" on stderr and exit with status 128 + the signal number. Call once at start-up.
void install_interrupt_cleanup(const char* program);

}  // namespace fewha
