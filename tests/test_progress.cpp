// The one progress printer (core/progress.hpp) of bench_fewha, fewha reconstruct and fewha sim:
// into a file (a line per 10 % and a final line), into a pseudo-terminal (one rewritten line),
// silent when disabled or for a short run with silent_for, the caller's detail and time left.
#include "core/progress.hpp"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <thread>
#include <stdexcept>
#include <string>
#include <vector>

namespace fewha {
namespace {

std::vector<std::string> lines_of(std::FILE* f) {
  std::fflush(f);
  std::rewind(f);
  std::vector<std::string> lines;
  std::string line;
  for (int c; (c = std::fgetc(f)) != EOF;) {
    if (c == '\n') {
      lines.push_back(line);
      line.clear();
    } else {
      line.push_back(static_cast<char>(c));
    }
  }
  if (!line.empty()) lines.push_back(line + "<no newline>");
  return lines;
}

TEST(Progress, LogModePrintsDecilesAndAFinalLine) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    Progress p("LS interaction matrix", 9203, true, f);
    for (long k = 0; k <= 9203; ++k) p.update(k);
    p.update(9203);  // repeated: nothing new
    p.finish();
    p.finish();  // idempotent
    EXPECT_GE(p.elapsed_seconds(), 0.0);
  }  // the destructor adds nothing after finish()
  const auto lines = lines_of(f);
  std::fclose(f);
  ASSERT_EQ(lines.size(), 10u) << "expected 9 decile lines and the final one";
  for (const auto& l : lines) {
    EXPECT_EQ(l.find('\r'), std::string::npos) << l;
    EXPECT_EQ(l.rfind("LS interaction matrix: ", 0), 0u) << l;
  }
  EXPECT_NE(lines[0].find("921/9203 (10.0 %)"), std::string::npos) << lines[0];
  EXPECT_NE(lines[0].find("s left"), std::string::npos) << lines[0];
  EXPECT_NE(lines[4].find("4602/9203 (50.0 %)"), std::string::npos) << lines[4];
  EXPECT_NE(lines[9].find("9203/9203 (100.0 %)"), std::string::npos) << lines[9];
  EXPECT_NE(lines[9].find("s total"), std::string::npos) << lines[9];
}

TEST(Progress, DestructorFinishesAndDisabledIsSilent) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    Progress p("frames", 4, true, f);
    for (long k = 1; k <= 4; ++k) p.update(k);
  }
  auto lines = lines_of(f);
  ASSERT_EQ(lines.size(), 4u);  // 25 %, 50 %, 75 % and the destructor's final line
  EXPECT_NE(lines[2].find("frames: 3/4 (75.0 %)"), std::string::npos) << lines[2];
  EXPECT_NE(lines[3].find("frames: 4/4 (100.0 %)"), std::string::npos) << lines[3];
  std::fclose(f);

  f = std::tmpfile();
  {
    Progress p("quiet", 10, false, f);
    for (long k = 0; k <= 10; ++k) p.update(k);
  }
  EXPECT_TRUE(lines_of(f).empty());
  std::fclose(f);
}

TEST(Progress, AnExceptionSaysStopped) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  try {
    Progress p("solve", 100, true, f);
    p.update(5);
    throw std::runtime_error("boom");
  } catch (const std::runtime_error&) {
  }
  const auto lines = lines_of(f);
  std::fclose(f);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0].rfind("solve: stopped after ", 0), 0u) << lines[0];
  EXPECT_NE(lines[0].find(" at 5/100"), std::string::npos) << lines[0];
}

TEST(Progress, ZeroTotalAndOutOfRangeValues) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    Progress p("nothing", 0, true, f);
    p.update(5);  // clamped to the total, no decile line for an empty job
  }
  const auto lines = lines_of(f);
  std::fclose(f);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_NE(lines[0].find("nothing: 0/0 (100.0 %)"), std::string::npos) << lines[0];
}

TEST(Progress, DetailUnitAndTheCallersTimeLeft) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    Progress p("sweep", 20, true, f);
    p.unit("frames");
    EXPECT_FALSE(p.due(1)) << "below the first 10 %";
    EXPECT_TRUE(p.due(2));
    p.update(2, "run 1 of 2 (avx2, 1 thread): frame 2 / 10", 123.0);
    EXPECT_FALSE(p.due(3)) << "the 10 % line is printed";
    p.update(10, "run 2 of 2 (scalar, 1 thread): frame 0 / 10");  // estimated from the rate
  }
  const auto lines = lines_of(f);
  std::fclose(f);
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_NE(lines[0].find("sweep: 2/20 (10.0 %), "), std::string::npos) << lines[0];
  EXPECT_NE(lines[0].find(" frames/s, "), std::string::npos) << lines[0];
  EXPECT_NE(lines[0].find("~123.0 s left; run 1 of 2 (avx2, 1 thread): frame 2 / 10"),
            std::string::npos)
      << lines[0];
  EXPECT_NE(lines[1].find("10/20 (50.0 %)"), std::string::npos) << lines[1];
  EXPECT_NE(lines[1].find("s left; run 2 of 2"), std::string::npos) << lines[1];
  EXPECT_NE(lines[2].find("20/20 (100.0 %)"), std::string::npos) << lines[2];
}

TEST(Progress, SilentForAShortRun) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    Progress p("frames", 10, true, f);
    p.silent_for(60);
    for (long k = 0; k <= 10; ++k) p.update(k);
  }
  EXPECT_TRUE(lines_of(f).empty()) << "a run shorter than silent_for prints nothing";
  std::fclose(f);

  f = std::tmpfile();
  {
    Progress p("frames", 10, true, f);
    p.silent_for(0.2);
    p.update(5);  // within the silent time
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    p.update(6);
  }
  const auto lines = lines_of(f);
  std::fclose(f);
  ASSERT_EQ(lines.size(), 2u) << "the 60 % line once the silent time is over, and the final one";
  EXPECT_NE(lines[0].find("frames: 6/10 (60.0 %)"), std::string::npos) << lines[0];
  EXPECT_NE(lines[1].find("frames: 10/10 (100.0 %)"), std::string::npos) << lines[1];
}

TEST(Progress, TerminalModeRewritesOneLine) {
  // A pseudo-terminal makes isatty() true for the progress output.
  const int master = posix_openpt(O_RDWR | O_NOCTTY);
  ASSERT_GE(master, 0);
  ASSERT_EQ(grantpt(master), 0);
  ASSERT_EQ(unlockpt(master), 0);
  std::FILE* tty = std::fopen(ptsname(master), "w");
  ASSERT_NE(tty, nullptr);
  {
    Progress p("screens", 100, true, tty);
    p.update(10);  // within the first 0.5 s: not shown
    std::this_thread::sleep_for(std::chrono::milliseconds(600));
    p.update(50);
    p.update(51);  // again within 0.5 s of the last line: not shown
    p.finish();
  }
  std::fclose(tty);
  std::string text;
  char buf[512];
  const int flags = fcntl(master, F_GETFL);
  fcntl(master, F_SETFL, flags | O_NONBLOCK);
  for (ssize_t got; (got = read(master, buf, sizeof buf)) > 0;) text.append(buf, got);
  close(master);
  // Two writes, each starting with a carriage return and clearing the rest of the line; one
  // newline at the very end (the terminal may translate it to \r\n).
  EXPECT_EQ(text.find("screens: 10/100"), std::string::npos) << text;
  EXPECT_EQ(text.find("screens: 51/100"), std::string::npos) << text;
  const auto first = text.find("\rscreens: 50/100 (50.0 %)");
  const auto last = text.find("\rscreens: 100/100 (100.0 %)");
  ASSERT_NE(first, std::string::npos) << text;
  ASSERT_NE(last, std::string::npos) << text;
  EXPECT_LT(first, last);
  EXPECT_EQ(text.find('\n'), text.size() - 1) << text;
  EXPECT_NE(text.find("\033[K"), std::string::npos);
}

}  // namespace
}  // namespace fewha
