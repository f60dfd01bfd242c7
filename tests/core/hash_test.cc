// Tests for percept/core/hash.h: SHA-256 against the FIPS 180-2 / NIST test
// vectors, streaming equivalence, and file / folder hashes.
#include "percept/core/hash.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

namespace percept {
namespace {

namespace fs = std::filesystem;

// FIPS 180-2 appendix B and the NIST example values.
constexpr char kEmptyDigest[] =
    "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855";
constexpr char kAbcDigest[] =
    "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
constexpr char k448BitMessage[] =
    "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
constexpr char k448BitDigest[] =
    "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1";
constexpr char k896BitMessage[] =
    "abcdefghbcdefghicdefghijdefghijkefghijklfghijklmghijklmnhijklmnoijklmnopjk"
    "lmnopqklmnopqrlmnopqr"
    "smnopqrstnopqrstu";
constexpr char k896BitDigest[] =
    "cf5b16a778af8380036ce59e7b0492370b249b11e8f07a51afac45037afee9d1";
constexpr char kMillionADigest[] =
    "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0";

// A fresh folder under the system temp folder, removed at the end of the test.
class TempDir {
 public:
  TempDir() {
    static int counter = 0;
    path_ = fs::temp_directory_path() /
            ("percept_hash_test_" + std::to_string(::getpid()) + "_" +
             std::to_string(counter++));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string path() const { return path_.string(); }
  std::string Sub(const std::string& rel) const {
    return (path_ / rel).string();
  }

 private:
  fs::path path_;
};

void WriteBytes(const std::string& path, const std::string& bytes) {
  fs::create_directories(fs::path(path).parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << path;
}

std::string HashOrDie(const std::string& path) {
  StatusOr<std::string> h = HashPath(path);
  EXPECT_TRUE(h.ok()) << h.status().message();
  return h.ok() ? h.value() : std::string();
}

TEST(Sha256Test, EmptyMessage) {
  EXPECT_EQ(Sha256Hex(""), kEmptyDigest);
  Sha256 h;
  EXPECT_EQ(h.HexDigest(), kEmptyDigest);
}

TEST(Sha256Test, Abc) { EXPECT_EQ(Sha256Hex("abc"), kAbcDigest); }

TEST(Sha256Test, TwoBlockMessage448Bits) {
  ASSERT_EQ(std::string(k448BitMessage).size() * 8, 448u);
  EXPECT_EQ(Sha256Hex(k448BitMessage), k448BitDigest);
}

TEST(Sha256Test, Message896Bits) {
  ASSERT_EQ(std::string(k896BitMessage).size() * 8, 896u);
  EXPECT_EQ(Sha256Hex(k896BitMessage), k896BitDigest);
}

TEST(Sha256Test, OneMillionAOneShot) {
  EXPECT_EQ(Sha256Hex(std::string(1000000, 'a')), kMillionADigest);
}

TEST(Sha256Test, OneMillionAInUnevenChunks) {
  const std::vector<size_t> pattern = {1,   7,    63,   64, 65, 0,
                                       127, 1000, 4097, 3,  55, 56};
  Sha256 h;
  size_t fed = 0;
  for (size_t k = 0; fed < 1000000; ++k) {
    const size_t n =
        std::min(pattern[k % pattern.size()], size_t{1000000} - fed);
    const std::string chunk(n, 'a');
    h.Update(chunk.data(), chunk.size());
    fed += n;
  }
  EXPECT_EQ(fed, 1000000u);
  EXPECT_EQ(h.HexDigest(), kMillionADigest);
}

// Lengths around the padding boundaries (55/56 bytes: the length field fits
// or does not fit in the last block). Digests from coreutils sha256sum.
TEST(Sha256Test, PaddingBoundaries) {
  const std::vector<std::pair<size_t, std::string>> cases = {
      {55, "9f4390f8d30c2dd92ec9f095b65e2b9ae9b0a925a5258e241c9f1e910f734318"},
      {56, "b35439a4ac6f0948b6d6f9e3c6af0f5f590ce20f1bde7090ef7970686ec6738a"},
      {63, "7d3e74a05d7db15bce4ad9ec0658ea98e3f06eeecf16b4c6fff2da457ddc2f34"},
      {64, "ffe054fe7ae0cb6dc65c3af9b61d5209f439851db43d0ba5997337df154668eb"},
      {65, "635361c48bb9eab14198e76ea8ab7f1a41685d6ad62aa9146d301d4f17eb0ae0"},
      {119, "31eba51c313a5c08226adf18d4a359cfdfd8d2e816b13f4af952f7ea6584dcfb"},
      {120, "2f3d335432c70b580af0e8e1b3674a7c020d683aa5f73aaaedfdc55af904c21c"},
      {128, "6836cf13bac400e9105071cd6af47084dfacad4e5e302c94bfed24e013afb73e"},
  };
  for (const auto& [n, digest] : cases) {
    EXPECT_EQ(Sha256Hex(std::string(n, 'a')), digest) << n << " bytes";
  }
}

TEST(Sha256Test, DigestIsLowercaseHex) {
  const std::string d = Sha256Hex("percept");
  ASSERT_EQ(d.size(), 64u);
  for (char c : d) {
    EXPECT_TRUE((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f')) << d;
  }
}

TEST(Sha256Test, StreamingInRandomChunksEqualsOneShot) {
  std::mt19937 rng(1234);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int trial = 0; trial < 20; ++trial) {
    const size_t size = std::uniform_int_distribution<size_t>(0, 5000)(rng);
    std::string data(size, '\0');
    for (char& c : data) c = static_cast<char>(byte(rng));
    const std::string one_shot = Sha256Hex(data);

    Sha256 h;
    std::uniform_int_distribution<size_t> chunk(0, 150);
    size_t off = 0;
    while (off < size) {
      const size_t n = std::min(chunk(rng), size - off);
      h.Update(data.data() + off, n);
      off += n;
    }
    EXPECT_EQ(h.HexDigest(), one_shot)
        << "trial " << trial << ", " << size << " bytes";
  }
}

TEST(Sha256Test, DifferentInputsDiffer) {
  EXPECT_NE(Sha256Hex("abc"), Sha256Hex("abd"));
  EXPECT_NE(Sha256Hex(std::string("a\0b", 3)), Sha256Hex("ab"));
}

TEST(HashFileTest, MatchesKnownDigests) {
  TempDir dir;
  WriteBytes(dir.Sub("abc.txt"), "abc");
  WriteBytes(dir.Sub("empty.bin"), "");
  WriteBytes(dir.Sub("million.txt"), std::string(1000000, 'a'));

  StatusOr<std::string> abc = HashFile(dir.Sub("abc.txt"));
  ASSERT_TRUE(abc.ok()) << abc.status().message();
  EXPECT_EQ(abc.value(), kAbcDigest);

  StatusOr<std::string> empty = HashFile(dir.Sub("empty.bin"));
  ASSERT_TRUE(empty.ok()) << empty.status().message();
  EXPECT_EQ(empty.value(), kEmptyDigest);

  StatusOr<std::string> million = HashFile(dir.Sub("million.txt"));
  ASSERT_TRUE(million.ok()) << million.status().message();
  EXPECT_EQ(million.value(), kMillionADigest);
}

TEST(HashFileTest, FileLargerThanReadBufferWithBinaryBytes) {
  TempDir dir;
  std::string data((1 << 20) * 2 + 37, '\0');
  std::mt19937 rng(7);
  for (char& c : data) c = static_cast<char>(rng() & 0xFF);
  WriteBytes(dir.Sub("big.bin"), data);
  StatusOr<std::string> h = HashFile(dir.Sub("big.bin"));
  ASSERT_TRUE(h.ok()) << h.status().message();
  EXPECT_EQ(h.value(), Sha256Hex(data));
}

TEST(HashFileTest, MissingFileErrorNamesThePath) {
  TempDir dir;
  const std::string missing = dir.Sub("does_not_exist.bin");
  StatusOr<std::string> h = HashFile(missing);
  ASSERT_FALSE(h.ok());
  EXPECT_NE(h.status().message().find(missing), std::string::npos)
      << h.status().message();
}

TEST(HashPathTest, FileEqualsHashFile) {
  TempDir dir;
  WriteBytes(dir.Sub("abc.txt"), "abc");
  EXPECT_EQ(HashOrDie(dir.Sub("abc.txt")), kAbcDigest);
}

TEST(HashPathTest, MissingPathErrorNamesThePath) {
  TempDir dir;
  const std::string missing = dir.Sub("no/such/folder");
  StatusOr<std::string> h = HashPath(missing);
  ASSERT_FALSE(h.ok());
  EXPECT_NE(h.status().message().find(missing), std::string::npos)
      << h.status().message();
}

// Writes the same tree into two folders in opposite orders.
TEST(HashPathTest, FolderIndependentOfCreationOrder) {
  TempDir dir;
  const std::vector<std::pair<std::string, std::string>> files = {
      {"a.txt", "alpha"},    {"b/c.bin", std::string("x\0y", 3)},
      {"b/d/e.txt", "deep"}, {"z.txt", ""},
      {"m/n.txt", "middle"}, {"b/a.txt", "alpha"},
  };
  for (size_t i = 0; i < files.size(); ++i) {
    WriteBytes(dir.Sub("one/" + files[i].first), files[i].second);
  }
  for (size_t i = files.size(); i-- > 0;) {
    WriteBytes(dir.Sub("two/" + files[i].first), files[i].second);
  }
  const std::string one = HashOrDie(dir.Sub("one"));
  const std::string two = HashOrDie(dir.Sub("two"));
  ASSERT_EQ(one.size(), 64u);
  EXPECT_EQ(one, two);
  // Hashing again gives the same value.
  EXPECT_EQ(HashOrDie(dir.Sub("one")), one);
  // Empty subfolders hold no files and do not change the hash.
  fs::create_directories(dir.Sub("two/empty/sub"));
  EXPECT_EQ(HashOrDie(dir.Sub("two")), one);
  // The folder's hash is not the hash of one of its files.
  EXPECT_NE(one, Sha256Hex("alpha"));
}

TEST(HashPathTest, FolderChangesWithContent) {
  TempDir dir;
  WriteBytes(dir.Sub("f/a.txt"), "alpha");
  WriteBytes(dir.Sub("f/sub/b.txt"), "beta");
  const std::string before = HashOrDie(dir.Sub("f"));

  WriteBytes(dir.Sub("f/sub/b.txt"), "betb");
  const std::string changed = HashOrDie(dir.Sub("f"));
  EXPECT_NE(changed, before);

  WriteBytes(dir.Sub("f/sub/b.txt"), "beta");
  EXPECT_EQ(HashOrDie(dir.Sub("f")), before);
}

TEST(HashPathTest, FolderChangesWithName) {
  TempDir dir;
  WriteBytes(dir.Sub("f/a.txt"), "alpha");
  WriteBytes(dir.Sub("f/sub/b.txt"), "beta");
  const std::string before = HashOrDie(dir.Sub("f"));

  fs::rename(dir.Sub("f/sub/b.txt"), dir.Sub("f/sub/c.txt"));
  const std::string renamed = HashOrDie(dir.Sub("f"));
  EXPECT_NE(renamed, before);

  // Same name, moved to another folder.
  fs::create_directories(dir.Sub("f/other"));
  fs::rename(dir.Sub("f/sub/c.txt"), dir.Sub("f/other/b.txt"));
  const std::string moved = HashOrDie(dir.Sub("f"));
  EXPECT_NE(moved, before);
  EXPECT_NE(moved, renamed);

  fs::rename(dir.Sub("f/other/b.txt"), dir.Sub("f/sub/b.txt"));
  EXPECT_EQ(HashOrDie(dir.Sub("f")), before);
}

TEST(HashPathTest, FolderChangesWhenFileAdded) {
  TempDir dir;
  WriteBytes(dir.Sub("f/a.txt"), "alpha");
  const std::string before = HashOrDie(dir.Sub("f"));
  WriteBytes(dir.Sub("f/b.txt"), "");
  EXPECT_NE(HashOrDie(dir.Sub("f")), before);
}

// Moving content between a file's name and its bytes must not collide.
TEST(HashPathTest, NameAndContentAreSeparated) {
  TempDir dir;
  WriteBytes(dir.Sub("p/ab"), "c");
  WriteBytes(dir.Sub("q/a"), "bc");
  EXPECT_NE(HashOrDie(dir.Sub("p")), HashOrDie(dir.Sub("q")));
}

}  // namespace
}  // namespace percept
