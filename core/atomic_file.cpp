#include "core/atomic_file.hpp"

#include <fcntl.h>
#include <limits.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <set>

namespace fewha {

namespace fs = std::filesystem;

namespace {

// ---- temporaries known to the signal handler ------------------------------------------------
// A fixed table the handler can walk without allocating or locking (async-signal-safe).
constexpr int kSlots = 256;
struct TempSlot {
  std::atomic<int> state{0};  // 0 free, 1 being filled, 2 live
  char path[PATH_MAX];
};
TempSlot g_temps[kSlots];
const char* g_program = "fewha";

int register_temp(const std::string& path) {
  if (path.size() >= PATH_MAX) return -1;
  for (int i = 0; i < kSlots; ++i) {
    int expected = 0;
    if (!g_temps[i].state.compare_exchange_strong(expected, 1)) continue;
    std::memcpy(g_temps[i].path, path.c_str(), path.size() + 1);
    g_temps[i].state.store(2);
    return i;
  }
  return -1;  // table full: the file is still removed on errors, only not on a signal
}

void unregister_temp(int slot) {
  if (slot >= 0) g_temps[slot].state.store(0);
}

void write_stderr(const char* s) {
  const ssize_t ignored = ::write(2, s, std::strlen(s));
  (void)ignored;
}

extern "C" void on_interrupt(int sig) {
  for (TempSlot& t : g_temps)
    if (t.state.load() == 2) ::unlink(t.path);
  write_stderr(g_program);
  write_stderr(sig == SIGINT ? ": interrupted by SIGINT\n" : ": interrupted by SIGTERM\n");
  ::_exit(128 + sig);
}

// Blocks SIGINT / SIGTERM while a temporary is created and registered, so no signal can arrive
// between the two and leave it behind.
class BlockInterrupts {
 public:
  BlockInterrupts() {
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &set, &old_);
  }
  ~BlockInterrupts() { pthread_sigmask(SIG_SETMASK, &old_, nullptr); }

 private:
  sigset_t old_;
};

// ---- what is at an output path ---------------------------------------------------------------
enum class TargetKind { absent, regular, stream };

struct Target {
  std::string path;  // after following symbolic links
  TargetKind kind = TargetKind::absent;
  mode_t mode = 0;  // permissions of an existing regular file, kept by the replacement
};

std::string reason(int err) { return std::strerror(err); }

[[noreturn]] void fail(const std::string& path, const std::string& why) {
  throw OutputError(path + ": cannot write: " + why);
}

std::string directory_of(const std::string& path) {
  const fs::path dir = fs::path(path).parent_path();
  return dir.empty() ? std::string(".") : dir.string();
}

void require_writable_directory(const std::string& path, const std::string& dir) {
  struct stat st;
  if (::stat(dir.c_str(), &st) != 0)
    fail(path, "directory '" + dir + "' does not exist (" + reason(errno) + ")");
  if (!S_ISDIR(st.st_mode)) fail(path, "'" + dir + "' is not a directory");
  if (::access(dir.c_str(), W_OK | X_OK) != 0)
    fail(path, "directory '" + dir + "' is not writable (" + reason(errno) + ")");
}

Target resolve(const std::string& path) {
  if (path.empty()) throw OutputError("cannot write: empty file name");
  Target t;
  t.path = path;
  struct stat st;
  for (int depth = 0;; ++depth) {
    if (::lstat(t.path.c_str(), &st) != 0) {
      if (errno != ENOENT) fail(path, reason(errno));
      require_writable_directory(path, directory_of(t.path));
      t.kind = TargetKind::absent;
      return t;
    }
    if (!S_ISLNK(st.st_mode)) break;
    if (depth == 40) fail(path, "too many levels of symbolic links");
    std::error_code ec;
    const fs::path link = fs::read_symlink(t.path, ec);
    if (ec) fail(path, "cannot read the symbolic link " + t.path + ": " + ec.message());
    t.path = link.is_absolute() ? link.string() : (fs::path(directory_of(t.path)) / link).string();
  }
  if (S_ISDIR(st.st_mode)) fail(path, "is a directory, expected a file name");
  if (S_ISREG(st.st_mode)) {
    require_writable_directory(path, directory_of(t.path));
    t.kind = TargetKind::regular;
    t.mode = st.st_mode & 07777;
    return t;
  }
  if (S_ISCHR(st.st_mode) || S_ISFIFO(st.st_mode)) {
    if (::access(t.path.c_str(), W_OK) != 0) fail(path, reason(errno));
    t.kind = TargetKind::stream;
    return t;
  }
  fail(path, std::string("is a ") + (S_ISBLK(st.st_mode) ? "block device" : "socket") +
                 "; outputs must be regular files, character devices or FIFOs");
}

}  // namespace

bool write_all(int fd, const void* data, std::size_t size) {
  const char* p = static_cast<const char*>(data);
  std::size_t left = size;
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  return true;
}

namespace {

mode_t new_file_mode() {
  static const mode_t mode = [] {
    const mode_t mask = ::umask(0);
    ::umask(mask);
    return static_cast<mode_t>(0666 & ~mask);
  }();
  return mode;
}

// Exclusive flock on a directory for the duration of a commit.
class DirectoryLock {
 public:
  explicit DirectoryLock(const std::string& dir)
      : fd_(::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC)) {
    if (fd_ >= 0)
      while (::flock(fd_, LOCK_EX) != 0 && errno == EINTR) {
      }
  }
  ~DirectoryLock() {
    if (fd_ >= 0) ::close(fd_);  // closing releases the lock
  }
  DirectoryLock(const DirectoryLock&) = delete;
  DirectoryLock& operator=(const DirectoryLock&) = delete;

 private:
  int fd_;
};

}  // namespace

// ---- checks ----------------------------------------------------------------------------------

void check_output_file(const std::string& path, const std::string& what) {
  try {
    resolve(path);
  } catch (const OutputError& e) {
    throw OutputError(what.empty() ? e.what() : what + " " + e.what());
  }
}

void check_output_directory(const std::string& dir, const std::string& what, bool create) {
  const std::string name = what.empty() ? dir : what + " " + dir;
  if (dir.empty()) throw OutputError(name + ": cannot write: empty directory name");
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    throw OutputError(name + ": cannot write: exists and is not a directory");
  if (!fs::exists(dir, ec)) {
    if (!create) throw OutputError(name + ": cannot write: directory does not exist");
    fs::create_directories(dir, ec);
    if (ec) throw OutputError(name + ": cannot write: cannot create it: " + ec.message());
  }
  if (::access(dir.c_str(), W_OK | X_OK) != 0)
    throw OutputError(name + ": cannot write: directory is not writable (" + reason(errno) + ")");
}

void require_different_files(const std::string& out, const std::string& out_what,
                             const std::string& in, const std::string& in_what) {
  if (out.empty() || in.empty()) return;
  std::error_code ec;
  const Target t = resolve(out);
  if (t.kind == TargetKind::stream) return;
  bool same = false;
  if (fs::exists(t.path, ec) && fs::exists(in, ec)) {
    same = fs::equivalent(t.path, in, ec) && !ec;
  } else {
    const fs::path a = fs::weakly_canonical(t.path, ec), b = fs::weakly_canonical(in, ec);
    same = !ec && a == b;
  }
  if (same)
    throw OutputError(out_what + " " + out + ": is the same file as " + in_what + " " + in +
                      "; refusing to overwrite it (choose another output name)");
}

// ---- writing ---------------------------------------------------------------------------------

struct OutputGroup::Staged {
  std::string requested;  // the path as given, for messages
  Target target;
  std::string temp;   // regular targets: the complete temporary
  int slot = -1;      // its entry in the signal handler's table
  OutputGroup::Writer write;  // stream targets: run at commit
  bool done = false;
};

OutputGroup::OutputGroup() = default;

OutputGroup::~OutputGroup() {
  for (const auto& s : staged_) {
    if (!s->done && !s->temp.empty()) ::unlink(s->temp.c_str());
    unregister_temp(s->slot);
  }
}

void OutputGroup::add(const std::string& path, const std::string& bytes) {
  // A copy: for a device or FIFO the writer runs only at commit().
  add_written(path, [bytes](int fd) { return write_all(fd, bytes.data(), bytes.size()); });
}

void OutputGroup::add_written(const std::string& path, Writer write) {
  auto s = std::make_unique<Staged>();
  s->requested = path;
  s->target = resolve(path);
  for (const auto& other : staged_)
    if (other->target.path == s->target.path)
      fail(path, "named twice among the outputs of one run");
  if (s->target.kind == TargetKind::stream) {
    s->write = std::move(write);
    staged_.push_back(std::move(s));
    return;
  }
  const std::string name = fs::path(s->target.path).filename().string();
  std::string templ =
      (fs::path(directory_of(s->target.path)) / ("." + name + ".XXXXXX.tmp")).string();
  int fd;
  {
    BlockInterrupts blocked;
    fd = ::mkstemps(templ.data(), 4);
    if (fd < 0)
      fail(path, "cannot create a temporary file in '" + directory_of(s->target.path) +
                     "': " + reason(errno));
    s->temp = templ;
    s->slot = register_temp(templ);
  }
  Staged& staged = *s;
  staged_.push_back(std::move(s));  // from here on the destructor removes the temporary
  const mode_t mode =
      staged.target.kind == TargetKind::regular ? staged.target.mode : new_file_mode();
  const bool written = write(fd) && ::fchmod(fd, mode) == 0 && ::fsync(fd) == 0;
  const int write_errno = errno;
  const bool closed = ::close(fd) == 0;
  if (!written || !closed)
    fail(path, "writing " + staged.temp + " failed: " + reason(written ? errno : write_errno));
}

void OutputGroup::commit() {
  // Devices and FIFOs are opened first: one that cannot be opened fails the commit before any
  // regular file is replaced (opening a FIFO waits for its reader, the temporaries still there).
  std::vector<int> fds(staged_.size(), -1);
  struct CloseAll {
    std::vector<int>& fds;
    ~CloseAll() {
      for (int fd : fds)
        if (fd >= 0) ::close(fd);
    }
  } close_all{fds};
  for (std::size_t i = 0; i < staged_.size(); ++i) {
    const Staged& s = *staged_[i];
    if (s.target.kind != TargetKind::stream) continue;
    do {
      fds[i] = ::open(s.target.path.c_str(), O_WRONLY | O_NOCTTY | O_CLOEXEC);
    } while (fds[i] < 0 && errno == EINTR);
    if (fds[i] < 0) fail(s.requested, reason(errno));
  }
  {
    std::set<std::string> dirs;
    for (const auto& s : staged_)
      if (s->target.kind != TargetKind::stream) dirs.insert(directory_of(s->target.path));
    std::vector<std::unique_ptr<DirectoryLock>> locks;  // sorted order: no lock-order deadlock
    for (const std::string& d : dirs) locks.push_back(std::make_unique<DirectoryLock>(d));
    for (const auto& s : staged_) {
      if (s->target.kind == TargetKind::stream) continue;
      if (::rename(s->temp.c_str(), s->target.path.c_str()) != 0)
        fail(s->requested, "cannot rename " + s->temp + " onto it: " + reason(errno));
      s->done = true;
    }
  }
  for (std::size_t i = 0; i < staged_.size(); ++i) {
    Staged& s = *staged_[i];
    if (fds[i] < 0) continue;
    if (!s.write(fds[i])) fail(s.requested, reason(errno));
    s.done = true;
  }
}

void write_file_atomically(const std::string& path, const std::string& text) {
  OutputGroup group;
  group.add(path, text);
  group.commit();
}

void install_interrupt_cleanup(const char* program) {
  g_program = program;
  new_file_mode();  // umask read now, not inside a write
  struct sigaction sa;
  std::memset(&sa, 0, sizeof sa);
  sa.sa_handler = on_interrupt;
  sigemptyset(&sa.sa_mask);
  sigaddset(&sa.sa_mask, SIGINT);
  sigaddset(&sa.sa_mask, SIGTERM);
  for (int sig : {SIGINT, SIGTERM}) {
    struct sigaction old;
    // A signal ignored by the parent (`nohup`, a background job) stays ignored.
    if (::sigaction(sig, nullptr, &old) == 0 && old.sa_handler == SIG_IGN) continue;
    ::sigaction(sig, &sa, nullptr);
  }
}

}  // namespace fewha
