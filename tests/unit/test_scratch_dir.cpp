// The tests' scratch folders: removed with their owner, kept (and named on stderr) when asked, when the
// test failed, or when METABENCH_KEEP_TEST_DIRS=1.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <utility>

#include "tests/fixtures/scratch_dir.h"
#include "tests/fixtures/test_dir.h"

namespace fs = std::filesystem;
using metabench::testing::ScratchDir;
using metabench::testing::TestDir;

namespace {

fs::path expectedPath(const std::string& name, pid_t pid = ::getpid()) {
  return fs::temp_directory_path() / ("metabench-" + name + "-" + std::to_string(pid));
}

std::string readFile(const fs::path& path) {
  std::ifstream in(path);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

bool keep() {
  return true;
}
bool removeIt() {
  return false;
}

// Sets METABENCH_KEEP_TEST_DIRS for one scope and puts back what was there.
class KeepAllFor {
 public:
  explicit KeepAllFor(const char* value) {
    if (const char* old = std::getenv("METABENCH_KEEP_TEST_DIRS")) old_ = old;
    ::setenv("METABENCH_KEEP_TEST_DIRS", value, 1);
  }
  ~KeepAllFor() {
    if (old_.empty())
      ::unsetenv("METABENCH_KEEP_TEST_DIRS");
    else
      ::setenv("METABENCH_KEEP_TEST_DIRS", old_.c_str(), 1);
  }

 private:
  std::string old_;
};

}  // namespace

TEST(ScratchDir, IsAnEmptyFolderOfItsNameAndPidRemovedWithItsOwner) {
  const fs::path path = expectedPath("scratch-removed");
  fs::create_directories(path);
  std::ofstream(path / "stale.txt") << "left by an earlier process of this pid\n";
  {
    ScratchDir dir("scratch-removed");
    EXPECT_EQ(dir.path(), path);
    EXPECT_EQ(dir / "a.db", path / "a.db");
    EXPECT_EQ(dir.string(), path.string());
    EXPECT_TRUE(fs::is_directory(path));
    EXPECT_FALSE(fs::exists(path / "stale.txt"));
    std::ofstream(dir / "a.db") << "rows\n";
    fs::create_directories(dir / "sub" / "deeper");
  }
  EXPECT_FALSE(fs::exists(path));
}

TEST(ScratchDir, KeptWhenAskedOrWhenItsPredicateSaysSo) {
  const fs::path asked = expectedPath("scratch-asked"), kept = expectedPath("scratch-kept"),
                 removed = expectedPath("scratch-predicate-removes");
  {
    ScratchDir a("scratch-asked");
    a.keep();
    ScratchDir b("scratch-kept", &keep);
    ScratchDir c("scratch-predicate-removes", &removeIt);
  }
  EXPECT_TRUE(fs::is_directory(asked));
  EXPECT_TRUE(fs::is_directory(kept));
  EXPECT_FALSE(fs::exists(removed));
  fs::remove_all(asked);
  fs::remove_all(kept);
}

TEST(ScratchDir, TheEnvironmentKeepsThemAll) {
  const fs::path path = expectedPath("scratch-env");
  {
    KeepAllFor env("1");
    ScratchDir dir("scratch-env");
  }
  EXPECT_TRUE(fs::is_directory(path));
  fs::remove_all(path);
  {
    KeepAllFor env("0");  // only 1 keeps
    ScratchDir dir("scratch-env");
  }
  EXPECT_FALSE(fs::exists(path));
}

TEST(ScratchDir, MovingHandsTheFolderOnAndAssigningReleasesTheOldOne) {
  const fs::path first = expectedPath("scratch-first"), second = expectedPath("scratch-second");
  {
    ScratchDir outer;
    EXPECT_TRUE(outer.path().empty());
    {
      ScratchDir dir("scratch-first");
      outer = std::move(dir);
    }
    EXPECT_TRUE(fs::is_directory(first)) << "the moved-from folder went with its old owner";
    EXPECT_EQ(outer.path(), first);
    outer = ScratchDir("scratch-second");
    EXPECT_FALSE(fs::exists(first)) << "assigning another folder keeps the old one";
    EXPECT_TRUE(fs::is_directory(second));
    ScratchDir moved(std::move(outer));
    EXPECT_EQ(moved.path(), second);
  }
  EXPECT_FALSE(fs::exists(second));
}

TEST(TestDir, APassingTestRemovesItsFolder) {
  const fs::path path = expectedPath("testdir-passing");
  {
    TestDir dir("testdir-passing");
    std::ofstream(dir / "out.png") << "picture\n";
  }
  EXPECT_FALSE(fs::exists(path));
}

TEST(TestDir, AFailingTestKeepsItsFolderAndSaysWhere) {
  TestDir here("testdir-parent");
  const fs::path err = here / "child.err";
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    // The child's copy of this test fails (the parent's result is its own) with the folder in scope.
    std::freopen("/dev/null", "w", stdout);
    std::freopen(err.c_str(), "w", stderr);
    {
      TestDir dir("testdir-failing");
      std::ofstream(dir / "left.txt") << "what the failure left\n";
      ADD_FAILURE() << "the child's failure";
    }
    std::fflush(stderr);
    ::_exit(0);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  const fs::path kept = expectedPath("testdir-failing", pid);
  EXPECT_EQ(readFile(kept / "left.txt"), "what the failure left\n");
  EXPECT_NE(readFile(err).find("kept scratch folder " + kept.string()), std::string::npos) << readFile(err);
  fs::remove_all(kept);
}

TEST(TestDir, NamesOfTheRunningTest) {
  EXPECT_EQ(metabench::testing::testDirName("report"), "report-NamesOfTheRunningTest");
}
