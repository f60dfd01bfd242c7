// Tests for percept/core/atomic_file.h: atomic writes, discarded writes,
// failures that name the path, ReadFile and MakeDirs.
#include "test_util.h"
#include "percept/core/atomic_file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <string>

namespace percept {
namespace {

namespace fs = std::filesystem;

class TempDir : public test::TempDir {
 public:
  TempDir() : test::TempDir("percept_atomic_file_test") {}
};

using test::Slurp;

using test::Spit;

// The names of the entries of a folder.
std::set<std::string> Entries(const std::string& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir))
    names.insert(e.path().filename().string());
  return names;
}

bool Contains(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

TEST(AtomicFileTest, WriteCreatesParentsAndWritesExactBytes) {
  TempDir dir;
  const std::string path = dir.Sub("a/b/c/out.bin");
  std::string data("head\0\0mid\0tail\xff\x01", 16);
  data += std::string(100000, '\0');
  data += "end";
  ASSERT_FALSE(fs::exists(dir.Sub("a")));

  Status s = WriteFileAtomic(path, data);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_TRUE(fs::is_directory(dir.Sub("a/b/c")));
  EXPECT_EQ(fs::file_size(path), data.size());
  EXPECT_EQ(Slurp(path), data);
  // Only the destination is left in the folder: no temporary file.
  EXPECT_EQ(Entries(dir.Sub("a/b/c")), std::set<std::string>({"out.bin"}));
}

TEST(AtomicFileTest, WriteEmptyFile) {
  TempDir dir;
  const std::string path = dir.Sub("empty.txt");
  ASSERT_TRUE(WriteFileAtomic(path, "").ok());
  ASSERT_TRUE(fs::exists(path));
  EXPECT_EQ(fs::file_size(path), 0u);
}

TEST(AtomicFileTest, WriteReplacesExistingFile) {
  TempDir dir;
  const std::string path = dir.Sub("f.txt");
  Spit(path, "a much longer old content that must disappear completely");
  ASSERT_TRUE(WriteFileAtomic(path, "new").ok());
  EXPECT_EQ(Slurp(path), "new");
  EXPECT_EQ(Entries(dir.Sub("")), std::set<std::string>({"f.txt"}));
}

TEST(AtomicFileTest, CommitInSeveralWrites) {
  TempDir dir;
  const std::string path = dir.Sub("parts.txt");
  AtomicFile file(path);
  EXPECT_EQ(file.path(), path);
  ASSERT_TRUE(file.Open().ok());
  ASSERT_FALSE(file.temp_path().empty());
  EXPECT_NE(file.temp_path(), path);
  EXPECT_TRUE(fs::exists(file.temp_path()));
  // Nothing is visible at the destination before Commit.
  ASSERT_TRUE(file.Write("one,").ok());
  ASSERT_TRUE(file.Write(std::string_view("\0two,", 5)).ok());
  ASSERT_TRUE(file.Write("three").ok());
  EXPECT_FALSE(fs::exists(path));
  ASSERT_TRUE(file.Commit().ok());
  EXPECT_EQ(Slurp(path), std::string("one,\0two,three", 14));
  EXPECT_FALSE(fs::exists(file.temp_path()));
}

TEST(AtomicFileTest, DestroyedWithoutCommitKeepsOldContent) {
  TempDir dir;
  const std::string path = dir.Sub("keep.txt");
  Spit(path, "old content");
  std::string temp;
  {
    AtomicFile file(path);
    ASSERT_TRUE(file.Open().ok());
    temp = file.temp_path();
    ASSERT_TRUE(file.Write("new content that is never committed").ok());
    EXPECT_TRUE(fs::exists(temp));
    EXPECT_EQ(Slurp(path), "old content");
  }
  EXPECT_EQ(Slurp(path), "old content");
  EXPECT_FALSE(fs::exists(temp));
  EXPECT_EQ(Entries(dir.Sub("")), std::set<std::string>({"keep.txt"}));
}

TEST(AtomicFileTest, DestroyedWithoutCommitCreatesNothing) {
  TempDir dir;
  const std::string path = dir.Sub("never.txt");
  {
    AtomicFile file(path);
    ASSERT_TRUE(file.Open().ok());
    ASSERT_TRUE(file.Write("data").ok());
  }
  EXPECT_FALSE(fs::exists(path));
  EXPECT_TRUE(Entries(dir.Sub("")).empty());
}

TEST(AtomicFileTest, AbortRemovesTemporaryAndIsSafeTwice) {
  TempDir dir;
  const std::string path = dir.Sub("aborted.txt");
  Spit(path, "old");
  AtomicFile file(path);
  ASSERT_TRUE(file.Open().ok());
  ASSERT_TRUE(file.Write("new").ok());
  file.Abort();
  EXPECT_FALSE(fs::exists(file.temp_path()));
  file.Abort();
  EXPECT_EQ(Slurp(path), "old");
  EXPECT_EQ(Entries(dir.Sub("")), std::set<std::string>({"aborted.txt"}));
}

TEST(AtomicFileTest, WriteOrCommitBeforeOpenFails) {
  TempDir dir;
  AtomicFile file(dir.Sub("x.txt"));
  EXPECT_FALSE(file.Write("data").ok());
  EXPECT_FALSE(file.Commit().ok());
  EXPECT_FALSE(fs::exists(dir.Sub("x.txt")));
}

TEST(AtomicFileTest, TwoOpenFilesUseDifferentTemporaries) {
  TempDir dir;
  AtomicFile a(dir.Sub("same.txt"));
  AtomicFile b(dir.Sub("same.txt"));
  ASSERT_TRUE(a.Open().ok());
  ASSERT_TRUE(b.Open().ok());
  EXPECT_NE(a.temp_path(), b.temp_path());
  ASSERT_TRUE(a.Write("from a").ok());
  ASSERT_TRUE(b.Write("from b").ok());
  ASSERT_TRUE(a.Commit().ok());
  ASSERT_TRUE(b.Commit().ok());
  EXPECT_EQ(Slurp(dir.Sub("same.txt")), "from b");
  EXPECT_EQ(Entries(dir.Sub("")), std::set<std::string>({"same.txt"}));
}

TEST(AtomicFileTest, PathBelowRegularFileFailsNamingThePath) {
  TempDir dir;
  const std::string blocker = dir.Sub("blocker");
  Spit(blocker, "I am a file");
  const std::string path = blocker + "/sub/out.txt";
  Status s = WriteFileAtomic(path, "data");
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), path)) << s.message();
  EXPECT_EQ(Slurp(blocker), "I am a file");
  EXPECT_EQ(Entries(dir.Sub("")), std::set<std::string>({"blocker"}));
}

TEST(AtomicFileTest, ParentIsRegularFileFailsNamingThePath) {
  TempDir dir;
  const std::string blocker = dir.Sub("blocker");
  Spit(blocker, "I am a file");
  const std::string path = blocker + "/out.txt";
  Status s = WriteFileAtomic(path, "data");
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), path)) << s.message();
  EXPECT_EQ(Slurp(blocker), "I am a file");
}

TEST(AtomicFileTest, DestinationIsFolderFailsAndLeavesNoTemporary) {
  TempDir dir;
  const std::string path = dir.Sub("target");
  fs::create_directories(path + "/inside");
  Status s = WriteFileAtomic(path, "data");
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), path)) << s.message();
  EXPECT_TRUE(fs::is_directory(path + "/inside"));
  EXPECT_EQ(Entries(dir.Sub("")), std::set<std::string>({"target"}));
}

TEST(ReadFileTest, ReadsExactBytes) {
  TempDir dir;
  const std::string path = dir.Sub("bytes.bin");
  std::string data;
  for (int i = 0; i < 256; ++i) data.push_back(static_cast<char>(i));
  data += std::string(3, '\0');
  Spit(path, data);
  StatusOr<std::string> read = ReadFile(path);
  ASSERT_TRUE(read.ok()) << read.status().message();
  EXPECT_EQ(read.value(), data);
}

TEST(ReadFileTest, RoundTripWithWriteFileAtomic) {
  TempDir dir;
  const std::string path = dir.Sub("rt/file.txt");
  const std::string data("line 1\nline\0 2\r\n", 16);
  ASSERT_TRUE(WriteFileAtomic(path, data).ok());
  StatusOr<std::string> read = ReadFile(path);
  ASSERT_TRUE(read.ok()) << read.status().message();
  EXPECT_EQ(read.value(), data);
}

TEST(ReadFileTest, EmptyFile) {
  TempDir dir;
  Spit(dir.Sub("empty"), "");
  StatusOr<std::string> read = ReadFile(dir.Sub("empty"));
  ASSERT_TRUE(read.ok()) << read.status().message();
  EXPECT_TRUE(read.value().empty());
}

TEST(ReadFileTest, MissingFileIsNotFoundNamingThePath) {
  TempDir dir;
  const std::string path = dir.Sub("missing.txt");
  StatusOr<std::string> read = ReadFile(path);
  ASSERT_FALSE(read.ok());
  EXPECT_EQ(read.status().code(), StatusCode::kNotFound);
  EXPECT_TRUE(Contains(read.status().message(), path))
      << read.status().message();
}

TEST(ReadFileTest, FolderIsAnErrorNamingThePath) {
  TempDir dir;
  const std::string path = dir.Sub("folder");
  fs::create_directories(path);
  StatusOr<std::string> read = ReadFile(path);
  ASSERT_FALSE(read.ok());
  EXPECT_NE(read.status().code(), StatusCode::kOk);
  EXPECT_TRUE(Contains(read.status().message(), path))
      << read.status().message();
}

TEST(MakeDirsTest, CreatesNestedFolders) {
  TempDir dir;
  const std::string path = dir.Sub("x/y/z");
  ASSERT_TRUE(MakeDirs(path).ok());
  EXPECT_TRUE(fs::is_directory(path));
  // Existing folders are fine.
  EXPECT_TRUE(MakeDirs(path).ok());
  EXPECT_TRUE(MakeDirs(dir.Sub("x")).ok());
  EXPECT_TRUE(fs::is_directory(path));
}

TEST(MakeDirsTest, EmptyPathIsOk) { EXPECT_TRUE(MakeDirs("").ok()); }

TEST(MakeDirsTest, BelowRegularFileFailsNamingTheFolder) {
  TempDir dir;
  const std::string blocker = dir.Sub("blocker");
  Spit(blocker, "file");
  Status s = MakeDirs(blocker + "/sub/deeper");
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), blocker + "/sub")) << s.message();
  EXPECT_FALSE(fs::is_directory(blocker));
}

TEST(MakeDirsTest, ExistingRegularFileIsNotAFolder) {
  TempDir dir;
  const std::string file = dir.Sub("plain");
  Spit(file, "file");
  Status s = MakeDirs(file);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(Contains(s.message(), file)) << s.message();
  EXPECT_EQ(Slurp(file), "file");
}

}  // namespace
}  // namespace percept
