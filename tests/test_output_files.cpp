// core/atomic_file.hpp, the output helper of every program: what is at the target decides how it
// is written (regular file / new path: temporary + rename; device or FIFO: directly; symbolic
// link: its target), nothing the user made is removed, concurrent runs never mix their files,
// and SIGTERM / SIGINT remove the temporaries and exit with 128 + the signal.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/atomic_file.hpp"
#include "tests/file_test_support.hpp"

namespace fewha {
namespace {

namespace fs = std::filesystem;

using testing::slurp;

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const OutputError& e) {
    return e.what();
  }
  return "(no OutputError)";
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

class OutputFiles : public testing::TempDirTest {
 protected:
  // Every name in the directory (hidden temporaries included).
  std::set<std::string> names() const {
    std::set<std::string> n;
    for (const auto& e : fs::directory_iterator(dir_)) n.insert(e.path().filename().string());
    return n;
  }
};

TEST_F(OutputFiles, NewAndExistingRegularFilesLeaveNoTemporary) {
  write_file_atomically(path("a.txt"), "first");
  EXPECT_EQ(slurp(path("a.txt")), "first");
  ::chmod(path("a.txt").c_str(), 0640);
  write_file_atomically(path("a.txt"), "second");
  EXPECT_EQ(slurp(path("a.txt")), "second");
  EXPECT_EQ(fs::status(path("a.txt")).permissions() & fs::perms::all,
            fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read)
      << "the replaced file keeps its permissions";
  EXPECT_EQ(names(), std::set<std::string>{"a.txt"});
}

TEST_F(OutputFiles, SymbolicLinkKeptAndItsTargetWritten) {
  fs::create_directory(path("real"));
  write_file_atomically(path("real/target.txt"), "old");
  fs::create_symlink("real/target.txt", path("link.txt"));  // relative to the link's directory
  write_file_atomically(path("link.txt"), "new");
  EXPECT_TRUE(fs::is_symlink(path("link.txt")));
  EXPECT_EQ(slurp(path("real/target.txt")), "new");

  // A dangling link: its target is created, the link stays a link.
  fs::create_symlink(path("real/later.txt"), path("dangling.txt"));
  write_file_atomically(path("dangling.txt"), "made");
  EXPECT_TRUE(fs::is_symlink(path("dangling.txt")));
  EXPECT_EQ(slurp(path("real/later.txt")), "made");
  EXPECT_EQ(names(), (std::set<std::string>{"real", "link.txt", "dangling.txt"}));
}

TEST_F(OutputFiles, FifoWrittenDirectlyNotReplaced) {
  const std::string fifo = path("pipe");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::string received;
  std::thread reader([&] { received = slurp(fifo); });  // blocks until the writer opens
  const std::string text(200000, 'x');                  // more than a pipe buffer
  write_file_atomically(fifo, text);
  reader.join();
  EXPECT_EQ(received, text);
  EXPECT_TRUE(fs::is_fifo(fifo)) << "the FIFO was replaced by a file";
  EXPECT_EQ(names(), std::set<std::string>{"pipe"});
}

TEST_F(OutputFiles, CharacterDeviceWrittenDirectlyNotReplaced) {
  if (::geteuid() != 0) GTEST_SKIP() << "mknod of a character device needs root";
  const std::string dev = path("null");
  if (::mknod(dev.c_str(), S_IFCHR | 0666, makedev(1, 3)) != 0)
    GTEST_SKIP() << "mknod refused here (" << std::strerror(errno) << ")";
  write_file_atomically(dev, "discarded");
  EXPECT_TRUE(fs::is_character_file(dev)) << "the device node was replaced by a file";
  EXPECT_EQ(names(), std::set<std::string>{"null"});
}

TEST_F(OutputFiles, DirectoriesAndMissingDirectoriesRefusedBeforeWriting) {
  fs::create_directory(path("d"));
  EXPECT_TRUE(contains(message_of([&] { check_output_file(path("d"), "--out"); }),
                       "--out " + path("d") + ": cannot write: is a directory"));
  EXPECT_TRUE(contains(message_of([&] { check_output_file(path("no/x.npy"), "--out"); }),
                       "directory '" + path("no") + "' does not exist"));
  EXPECT_TRUE(
      contains(message_of([&] { write_file_atomically(path("d"), "x"); }), "is a directory"));
  EXPECT_TRUE(fs::is_directory(path("d")));
  EXPECT_NO_THROW(check_output_file(path("new.npy"), "--out"));
  EXPECT_EQ(names(), std::set<std::string>{"d"}) << "a check creates nothing";
  if (::geteuid() != 0) {
    ::chmod(path("d").c_str(), 0500);
    EXPECT_TRUE(contains(message_of([&] { check_output_file(path("d/x.npy"), "--out"); }),
                         "is not writable"));
    ::chmod(path("d").c_str(), 0700);
  }
}

TEST_F(OutputFiles, NothingTheUserMadeIsRemoved) {
  // Names an older version used for its staging files: they belong to the user now.
  fs::create_directory(path("out.npy.partial"));
  write_file_atomically(path("out.npy.tmp"), "user's");
  {
    OutputGroup g;
    g.add(path("out.npy"), "abandoned");  // never committed
  }
  {
    OutputGroup g;
    g.add(path("out.npy"), "kept");
    g.commit();
  }
  EXPECT_EQ(slurp(path("out.npy")), "kept");
  EXPECT_TRUE(fs::is_directory(path("out.npy.partial")));
  EXPECT_EQ(slurp(path("out.npy.tmp")), "user's");
  EXPECT_EQ(names(), (std::set<std::string>{"out.npy", "out.npy.partial", "out.npy.tmp"}));
}

TEST_F(OutputFiles, OutputEqualToInputRefused) {
  write_file_atomically(path("in.npy"), "input");
  fs::create_symlink(path("in.npy"), path("alias.npy"));
  const std::string m =
      message_of([&] { require_different_files(path("in.npy"), "--out", path("in.npy"), "--in"); });
  EXPECT_TRUE(contains(m, "--out " + path("in.npy") + ": is the same file as --in")) << m;
  EXPECT_TRUE(contains(message_of([&] {
                         require_different_files(path("alias.npy"), "--out", path("in.npy"),
                                                 "--in");
                       }),
                       "is the same file as --in"));
  EXPECT_TRUE(contains(message_of([&] {
                         require_different_files(path("./x/../in.npy"), "--out", path("in.npy"),
                                                 "--in");
                       }),
                       "directory"))
      << "a path through a missing directory is refused as unwritable";
  EXPECT_TRUE(contains(message_of([&] {
                         require_different_files(path("new.npy"), "--a", path("./new.npy"), "--b");
                       }),
                       "is the same file as --b"))
      << "two names of one new file";
  EXPECT_NO_THROW(require_different_files(path("other.npy"), "--out", path("in.npy"), "--in"));
  EXPECT_NO_THROW(require_different_files("/dev/null", "--out", "/dev/null", "--in"))
      << "writing a device destroys nothing";
  EXPECT_EQ(slurp(path("in.npy")), "input");
}

// Data too large to copy (the MVM cache) is streamed by a writer; a writer that fails leaves
// nothing, and the old file stays.
TEST_F(OutputFiles, StreamedWriterAllOrNothing) {
  const std::vector<float> big(1 << 20, 2.5f);
  {
    OutputGroup g;
    g.add_written(path("cache.bin"), [&](int fd) {
      return write_all(fd, "HDR", 3) && write_all(fd, big.data(), big.size() * sizeof(float));
    });
    g.commit();
  }
  EXPECT_EQ(fs::file_size(path("cache.bin")), 3 + big.size() * sizeof(float));
  const std::string m = message_of([&] {
    OutputGroup g;
    g.add_written(path("cache.bin"), [](int fd) {
      errno = ENOSPC;
      return write_all(fd, "partial", 7) && false;
    });
    g.commit();
  });
  EXPECT_TRUE(contains(m, path("cache.bin") + ": cannot write: writing ")) << m;
  EXPECT_EQ(fs::file_size(path("cache.bin")), 3 + big.size() * sizeof(float)) << "old file kept";
  EXPECT_EQ(names(), std::set<std::string>{"cache.bin"});
}

// Several processes commit the same set of files at once. A reader holding a shared flock on
// the directory (the commit holds it exclusively, core/atomic_file.hpp) must always find one
// complete set from one writer; no writer fails and no temporary is left.
TEST_F(OutputFiles, ConcurrentWritersNeverMixTheirFiles) {
  constexpr int kWriters = 4, kRounds = 15, kFiles = 16;
  auto name = [&](int f) { return path("part" + std::to_string(f) + ".csv"); };
  std::vector<pid_t> children;
  for (int w = 0; w < kWriters; ++w) {
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      const std::string payload(20000 + w, static_cast<char>('a' + w));
      int status = 0;
      for (int round = 0; round < kRounds; ++round) {
        try {
          OutputGroup g;
          for (int f = 0; f < kFiles; ++f) g.add(name(f), payload);
          g.commit();
        } catch (...) {
          status = 1;
        }
      }
      ::_exit(status);
    }
    children.push_back(pid);
  }
  // Watch until every writer is done.
  int mixed = 0, checks = 0;
  const int dir_fd = ::open(dir_.c_str(), O_RDONLY | O_DIRECTORY);
  ASSERT_GE(dir_fd, 0);
  std::vector<int> statuses(children.size(), -1);
  for (std::size_t done = 0; done < children.size();) {
    ::flock(dir_fd, LOCK_SH);
    std::set<std::string> contents;
    for (int f = 0; f < kFiles; ++f) contents.insert(slurp(name(f)));
    ::flock(dir_fd, LOCK_UN);
    ++checks;
    const std::string any = *contents.begin();
    if (contents.size() > 1 || (!any.empty() && any.find_first_not_of(any[0]) != std::string::npos))
      ++mixed;
    for (std::size_t w = 0; w < children.size(); ++w)
      if (statuses[w] < 0 && ::waitpid(children[w], &statuses[w], WNOHANG) == children[w]) ++done;
  }
  ::close(dir_fd);
  for (int status : statuses)
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "a writer failed";
  EXPECT_EQ(mixed, 0) << "of " << checks << " looks at the set, " << mixed
                      << " found files of different runs or a half-written file";
  std::set<std::string> last;
  for (int f = 0; f < kFiles; ++f) last.insert(slurp(name(f)));
  EXPECT_EQ(last.size(), 1u) << "the final set mixes runs";
  EXPECT_EQ(names().size(), std::size_t(kFiles)) << "a temporary was left";
}

// A child stages an output, then SIGTERM / SIGINT arrives before the commit: the temporary is
// removed, nothing appears at the target and the exit status is 128 + the signal.
void expect_interrupt_cleans_up(const fs::path& dir, int sig) {
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const std::string target = (dir / "big.npy").string();
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::signal(SIGINT, SIG_DFL);   // as in a program started from a terminal, even under a
    ::signal(SIGTERM, SIG_DFL);  // test runner that ignores them
    install_interrupt_cleanup("test_output_files");
    OutputGroup g;
    g.add(target, std::string(1 << 20, 'z'));
    const char c = 1;
    if (::write(ready[1], &c, 1) != 1) ::_exit(99);
    for (;;) ::pause();  // the signal ends it here, between the write and the commit
  }
  char c = 0;
  ASSERT_EQ(::read(ready[0], &c, 1), 1);
  ::close(ready[0]);
  ::close(ready[1]);
  std::size_t temporaries = 0;
  for (const auto& e : fs::directory_iterator(dir)) temporaries += e.path() != target;
  EXPECT_EQ(temporaries, 1u) << "the staged temporary exists before the signal";
  ::kill(pid, sig);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status)) << "killed instead of exiting";
  EXPECT_EQ(WEXITSTATUS(status), 128 + sig);
  EXPECT_TRUE(fs::is_empty(dir)) << "a temporary or a partial output was left";
}

TEST_F(OutputFiles, SigtermDuringWriteRemovesTemporaries) {
  expect_interrupt_cleans_up(dir_, SIGTERM);
}

TEST_F(OutputFiles, SigintDuringWriteRemovesTemporaries) {
  expect_interrupt_cleans_up(dir_, SIGINT);
}

}  // namespace
}  // namespace fewha
