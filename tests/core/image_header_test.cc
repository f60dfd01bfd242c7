// Tests for percept/core/image_header.h on real images written by OpenCV
// (JPEG, PNG, BMP, PNM, TIFF), the embedded Herz-Jesu-P8 JPEGs, and
// truncated or malformed files.
#include "percept/core/image_header.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <regex>
#include <string>
#include <vector>

namespace percept {
namespace {

namespace fs = std::filesystem;

class ImageHeaderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    static int counter = 0;
    dir_ = fs::temp_directory_path() /
           ("percept_image_header_test_" + std::to_string(::getpid()) + "_" +
            std::to_string(counter++));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  std::string Path(const std::string& name) const {
    return (dir_ / name).string();
  }

  // A deterministic image with smooth structure plus noise, so encoders
  // produce real entropy-coded data.
  static cv::Mat MakeImage(int width, int height, int type, uint64_t seed) {
    cv::Mat m(height, width, type);
    cv::RNG rng(seed);
    rng.fill(m, cv::RNG::UNIFORM, cv::Scalar::all(0), cv::Scalar::all(256));
    return m;
  }

  std::string WriteImage(const std::string& name, const cv::Mat& image,
                         const std::vector<int>& params = {}) {
    const std::string path = Path(name);
    EXPECT_TRUE(cv::imwrite(path, image, params)) << path;
    return path;
  }

  std::string WriteBytes(const std::string& name, const std::string& bytes) {
    const std::string path = Path(name);
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    EXPECT_TRUE(out.good()) << path;
    return path;
  }

  static std::string ReadBytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in),
                       std::istreambuf_iterator<char>());
  }

  fs::path dir_;
};

void ExpectHeader(const std::string& path, const std::string& format,
                  uint32_t width, uint32_t height, int channels) {
  SCOPED_TRACE(path);
  StatusOr<ImageHeader> h = ReadImageHeader(path);
  ASSERT_TRUE(h.ok()) << h.status().message();
  EXPECT_EQ(h->format, format);
  EXPECT_EQ(h->width, width);
  EXPECT_EQ(h->height, height);
  EXPECT_EQ(h->channels, channels);
}

// The status is an error whose message names `path` and a byte offset that
// lies within [0, file_size]. Returns the offset (or -1).
long ExpectErrorWithOffset(const std::string& path, size_t file_size) {
  SCOPED_TRACE(path);
  StatusOr<ImageHeader> h = ReadImageHeader(path);
  EXPECT_FALSE(h.ok()) << "accepted as " << (h.ok() ? h->format : "");
  if (h.ok()) return -1;
  const std::string& msg = h.status().message();
  EXPECT_NE(msg.find(path), std::string::npos) << msg;
  std::smatch m;
  if (!std::regex_search(msg, m, std::regex("byte ([0-9]+)"))) {
    ADD_FAILURE() << "no byte offset in: " << msg;
    return -1;
  }
  const long offset = std::stol(m[1].str());
  EXPECT_LE(static_cast<size_t>(offset), file_size) << msg;
  return offset;
}

// Offset of the JPEG start-of-scan marker (FF DA), found by walking the
// marker segments.
size_t FindStartOfScan(const std::string& jpeg) {
  size_t off = 2;
  while (off + 4 <= jpeg.size()) {
    EXPECT_EQ(static_cast<uint8_t>(jpeg[off]), 0xFF) << "at " << off;
    const uint8_t marker = static_cast<uint8_t>(jpeg[off + 1]);
    if (marker == 0xDA) return off;
    const size_t len = (static_cast<uint8_t>(jpeg[off + 2]) << 8) |
                       static_cast<uint8_t>(jpeg[off + 3]);
    off += 2 + len;
  }
  ADD_FAILURE() << "no SOS marker";
  return 0;
}

TEST_F(ImageHeaderTest, JpegGrey) {
  ExpectHeader(WriteImage("grey.jpg", MakeImage(53, 31, CV_8UC1, 1)), "jpeg",
               53, 31, 1);
}

TEST_F(ImageHeaderTest, JpegColour) {
  ExpectHeader(WriteImage("colour.jpg", MakeImage(67, 29, CV_8UC3, 2)), "jpeg",
               67, 29, 3);
}

TEST_F(ImageHeaderTest, JpegProgressiveAndUpperCaseExtension) {
  const std::string path =
      WriteImage("prog.JPEG", MakeImage(41, 77, CV_8UC3, 3),
                 {cv::IMWRITE_JPEG_PROGRESSIVE, 1});
  ExpectHeader(path, "jpeg", 41, 77, 3);
}

TEST_F(ImageHeaderTest, JpegLargerThanFourKilobytes) {
  // Larger than the window in which the end marker is searched.
  const std::string path =
      WriteImage("big.jpg", MakeImage(400, 300, CV_8UC3, 4),
                 {cv::IMWRITE_JPEG_QUALITY, 95});
  ASSERT_GT(fs::file_size(path), 8192u);
  ExpectHeader(path, "jpeg", 400, 300, 3);
}

TEST_F(ImageHeaderTest, PngOneThreeFourChannels) {
  ExpectHeader(WriteImage("g.png", MakeImage(17, 9, CV_8UC1, 5)), "png", 17, 9,
               1);
  ExpectHeader(WriteImage("c.png", MakeImage(33, 65, CV_8UC3, 6)), "png", 33,
               65, 3);
  ExpectHeader(WriteImage("a.png", MakeImage(70, 12, CV_8UC4, 7)), "png", 70,
               12, 4);
}

TEST_F(ImageHeaderTest, Png16Bit) {
  ExpectHeader(WriteImage("deep.png", MakeImage(21, 13, CV_16UC3, 8)), "png",
               21, 13, 3);
}

TEST_F(ImageHeaderTest, Bmp) {
  ExpectHeader(WriteImage("c.bmp", MakeImage(45, 27, CV_8UC3, 9)), "bmp", 45,
               27, 3);
  ExpectHeader(WriteImage("g.bmp", MakeImage(19, 38, CV_8UC1, 10)), "bmp", 19,
               38, 1);
}

TEST_F(ImageHeaderTest, PgmAndPpmBinary) {
  ExpectHeader(WriteImage("g.pgm", MakeImage(23, 11, CV_8UC1, 11)), "pnm", 23,
               11, 1);
  ExpectHeader(WriteImage("c.ppm", MakeImage(12, 34, CV_8UC3, 12)), "pnm", 12,
               34, 3);
}

TEST_F(ImageHeaderTest, PgmAndPpmAscii) {
  const std::vector<int> ascii = {cv::IMWRITE_PXM_BINARY, 0};
  ExpectHeader(WriteImage("ga.pgm", MakeImage(7, 5, CV_8UC1, 13), ascii), "pnm",
               7, 5, 1);
  ExpectHeader(WriteImage("ca.ppm", MakeImage(6, 9, CV_8UC3, 14), ascii), "pnm",
               6, 9, 3);
}

TEST_F(ImageHeaderTest, HandWrittenPnmWithComments) {
  const std::string pgm = WriteBytes(
      "hand.pgm", "P2\n# a comment line\n  5 # width\n# another\n4\n255\n" +
                      std::string(20, '1'));
  ExpectHeader(pgm, "pnm", 5, 4, 1);
  const std::string pbm =
      WriteBytes("hand.pbm", "P1\n# bitmap\n7 3\n" + std::string(21, '0'));
  ExpectHeader(pbm, "pnm", 7, 3, 1);
  const std::string ppm =
      WriteBytes("hand.ppm", "P6 2 1 255\n" + std::string(6, '\x7f'));
  ExpectHeader(ppm, "pnm", 2, 1, 3);
}

TEST_F(ImageHeaderTest, Tiff) {
  if (!cv::haveImageWriter(".tiff"))
    GTEST_SKIP() << "OpenCV built without TIFF support";
  ExpectHeader(WriteImage("g.tiff", MakeImage(31, 17, CV_8UC1, 15)), "tiff", 31,
               17, 1);
  ExpectHeader(WriteImage("c.tif", MakeImage(29, 43, CV_8UC3, 16)), "tiff", 29,
               43, 3);
  ExpectHeader(WriteImage("a.tif", MakeImage(300, 2, CV_8UC4, 17)), "tiff", 300,
               2, 4);
}

// A big-endian TIFF written by hand: header, then one directory with
// ImageWidth (LONG), ImageLength (SHORT) and SamplesPerPixel (SHORT).
TEST_F(ImageHeaderTest, HandWrittenBigEndianTiff) {
  std::string t = {'M', 'M', 0, 42, 0, 0, 0, 8};
  auto be16 = [&](uint32_t v) {
    t.push_back(static_cast<char>(v >> 8));
    t.push_back(static_cast<char>(v & 0xFF));
  };
  auto be32 = [&](uint32_t v) {
    be16(v >> 16);
    be16(v & 0xFFFF);
  };
  // A 12-byte entry; a SHORT value is left-justified in the 4-byte field.
  auto entry = [&](uint32_t tag, uint32_t type, uint32_t value) {
    be16(tag);
    be16(type);
    be32(1);
    if (type == 3) {
      be16(value);
      be16(0);
    } else {
      be32(value);
    }
  };
  be16(3);
  entry(256, 4, 70000);  // ImageWidth, LONG
  entry(257, 3, 321);    // ImageLength, SHORT
  entry(277, 3, 3);      // SamplesPerPixel, SHORT
  be32(0);               // no next directory
  ExpectHeader(WriteBytes("hand.tif", t), "tiff", 70000, 321, 3);
}

TEST_F(ImageHeaderTest, HerzJesuImages) {
  const fs::path dir =
      fs::path(PERCEPT_SOURCE_DIR) / "datasets/herz-jesus-p8/images";
  ASSERT_TRUE(fs::is_directory(dir)) << dir;
  std::vector<std::string> images;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (HasImageExtension(e.path().string()))
      images.push_back(e.path().string());
  }
  std::sort(images.begin(), images.end());
  ASSERT_EQ(images.size(), 8u);
  for (const std::string& path : images)
    ExpectHeader(path, "jpeg", 1536, 1024, 3);
}

TEST_F(ImageHeaderTest, EmptyFile) {
  const std::string path = WriteBytes("empty.jpg", "");
  EXPECT_EQ(ExpectErrorWithOffset(path, 0), 0);
}

TEST_F(ImageHeaderTest, Garbage) {
  std::string garbage;
  cv::RNG rng(99);
  for (int i = 0; i < 1000; ++i)
    garbage.push_back(static_cast<char>(rng.uniform(0, 256)));
  garbage[0] = 'x';  // not a signature byte of any supported format
  const std::string path = WriteBytes("garbage.png", garbage);
  EXPECT_EQ(ExpectErrorWithOffset(path, garbage.size()), 0);
}

TEST_F(ImageHeaderTest, UnknownSignatures) {
  const std::vector<std::pair<std::string, std::string>> files = {
      {"anim.gif",
       std::string("GIF89a\x10\0\x10\0\x80\0\0", 13) + std::string(40, '\0')},
      {"photo.webp",
       std::string("RIFF\x24\0\0\0WEBPVP8 ", 16) + std::string(40, '\0')},
      {"text.jpg", "this is plain text, not an image\n"},
      {"p9.pgm", "P9\n5 5\n255\n"},
  };
  for (const auto& [name, bytes] : files) {
    const std::string path = WriteBytes(name, bytes);
    EXPECT_EQ(ExpectErrorWithOffset(path, bytes.size()), 0) << name;
  }
}

TEST_F(ImageHeaderTest, MissingFile) {
  const std::string path = Path("no_such_image.jpg");
  StatusOr<ImageHeader> h = ReadImageHeader(path);
  ASSERT_FALSE(h.ok());
  EXPECT_NE(h.status().message().find(path), std::string::npos)
      << h.status().message();
}

TEST_F(ImageHeaderTest, TruncatedJpeg) {
  const std::string full_path =
      WriteImage("full.jpg", MakeImage(160, 120, CV_8UC3, 20),
                 {cv::IMWRITE_JPEG_QUALITY, 90});
  const std::string full = ReadBytes(full_path);
  ExpectHeader(full_path, "jpeg", 160, 120, 3);
  ASSERT_GT(full.size(), 2000u);
  const size_t sos = FindStartOfScan(full);
  ASSERT_GT(sos, 100u);
  const size_t sos_len = (static_cast<uint8_t>(full[sos + 2]) << 8) |
                         static_cast<uint8_t>(full[sos + 3]);

  const std::vector<std::pair<std::string, size_t>> cuts = {
      {"soi_only", 3},
      {"in_app0", 12},
      {"in_tables", sos / 2},
      {"header_only", sos},
      {"after_sos_header", sos + 2 + sos_len},
      {"mid_scan", sos + (full.size() - sos) / 2},
      {"before_eoi", full.size() - 2},
      {"half_eoi", full.size() - 1},
  };
  for (const auto& [name, size] : cuts) {
    SCOPED_TRACE(name);
    ASSERT_LT(size, full.size());
    const std::string path =
        WriteBytes("cut_" + name + ".jpg", full.substr(0, size));
    ExpectErrorWithOffset(path, size);
  }
}

// 0xFF fill bytes may precede a marker.
TEST_F(ImageHeaderTest, JpegWithFillBytesBeforeMarkers) {
  const std::string full =
      ReadBytes(WriteImage("plain.jpg", MakeImage(38, 26, CV_8UC3, 24)));
  ASSERT_EQ(static_cast<uint8_t>(full[2]), 0xFF);
  const std::string filled =
      full.substr(0, 2) + "\xFF\xFF\xFF" + full.substr(2);
  ExpectHeader(WriteBytes("filled.jpg", filled), "jpeg", 38, 26, 3);
}

// Fill bytes up to the end of the file: the parser must not read past it.
TEST_F(ImageHeaderTest, JpegFillBytesRunToTheEnd) {
  const std::string cases[] = {
      std::string("\xFF\xD8\xFF\xFF\xFF\xFF", 6),
      std::string("\xFF\xD8\xFF\xFF\xFF\xC0", 6),
      std::string("\xFF\xD8\xFF\xFF\xFF\xC0\x00", 7),
      std::string("\xFF\xD8\xFF\xE0\x00", 5),
  };
  int k = 0;
  for (const std::string& bytes : cases) {
    const std::string path =
        WriteBytes("fill" + std::to_string(k++) + ".jpg", bytes);
    ExpectErrorWithOffset(path, bytes.size());
  }
}

TEST_F(ImageHeaderTest, TruncatedLargeJpeg) {
  // The scan is much longer than 4 KiB, so the cut is far from the header.
  const std::string full_path =
      WriteImage("large.jpg", MakeImage(640, 480, CV_8UC3, 21),
                 {cv::IMWRITE_JPEG_QUALITY, 95});
  const std::string full = ReadBytes(full_path);
  ExpectHeader(full_path, "jpeg", 640, 480, 3);
  for (size_t size : {full.size() / 3, full.size() / 2, full.size() - 5000,
                      full.size() - 100}) {
    const std::string path = WriteBytes(
        "large_cut_" + std::to_string(size) + ".jpg", full.substr(0, size));
    ExpectErrorWithOffset(path, size);
  }
}

TEST_F(ImageHeaderTest, TruncatedPng) {
  const std::string full_path =
      WriteImage("full.png", MakeImage(40, 30, CV_8UC4, 22));
  const std::string full = ReadBytes(full_path);
  ExpectHeader(full_path, "png", 40, 30, 4);
  ASSERT_GT(full.size(), 100u);
  // The file ends with the 12-byte IEND chunk.
  ASSERT_EQ(full.substr(full.size() - 8, 4), "IEND");
  for (size_t size : {size_t{8}, size_t{20}, size_t{33}, full.size() / 2,
                      full.size() - 12, full.size() - 4, full.size() - 1}) {
    SCOPED_TRACE(size);
    const std::string path = WriteBytes("cut_" + std::to_string(size) + ".png",
                                        full.substr(0, size));
    ExpectErrorWithOffset(path, size);
  }
}

TEST_F(ImageHeaderTest, TruncatedOtherFormats) {
  const std::string bmp =
      ReadBytes(WriteImage("full.bmp", MakeImage(8, 8, CV_8UC3, 23)));
  const std::string bmp_cut = WriteBytes("cut.bmp", bmp.substr(0, 20));
  ExpectErrorWithOffset(bmp_cut, 20);

  const std::string pgm_cut_bytes = "P5\n# only a comment\n12";
  ExpectErrorWithOffset(WriteBytes("cut.pgm", pgm_cut_bytes),
                        pgm_cut_bytes.size());

  const std::string pgm_bad_bytes = "P5\nwidth 12\n";
  EXPECT_EQ(ExpectErrorWithOffset(WriteBytes("bad.pgm", pgm_bad_bytes),
                                  pgm_bad_bytes.size()),
            3);

  // Directory offset past the end of the file.
  const std::string tiff_bad =
      WriteBytes("bad.tif", std::string("II*\0\x00\x10\x00\x00", 8) +
                                std::string(8, '\0'));
  ExpectErrorWithOffset(tiff_bad, 16);
}

TEST(HasImageExtensionTest, KnownExtensionsAnyCase) {
  for (const char* p :
       {"a.jpg", "a.JPG", "b.jpeg", "b.JpEg", "c.png", "c.PNG", "d.bmp",
        "e.pgm", "e.PPM", "f.pbm", "f.pnm", "g.tif", "g.TIF", "h.tiff",
        "dir.with.dots/i.Tiff", "/abs/path/0000.jpg"}) {
    EXPECT_TRUE(HasImageExtension(p)) << p;
  }
}

TEST(HasImageExtensionTest, OtherNames) {
  for (const char* p : {"", "jpg", "a.gif", "a.webp", "a.jpg.txt", "a.jp",
                        "a.pngx", "images.jpg/readme", "a_jpg", "a.heic"}) {
    EXPECT_FALSE(HasImageExtension(p)) << p;
  }
}

}  // namespace
}  // namespace percept
