#include "percept/core/colmap_io.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "percept/core/atomic_file.h"
#include "percept/core/reconstruction.h"

namespace percept {
namespace {

namespace fs = std::filesystem;

const std::string kHerzJesu =
    std::string(PERCEPT_SHARED_DATASETS) + "/sfm/colmap-models/herz-jesus-p8";

const char* const kTextFiles[] = {"cameras.txt", "images.txt", "points3D.txt"};
const char* const kBinaryFiles[] = {"cameras.bin", "images.bin",
                                    "points3D.bin"};

uint64_t Bits(double v) {
  uint64_t u;
  std::memcpy(&u, &v, sizeof(u));
  return u;
}

std::string MustRead(const std::string& path) {
  StatusOr<std::string> data = ReadFile(path);
  EXPECT_TRUE(data.ok()) << data.status().message();
  return data.ok() ? *data : std::string();
}

void MustWrite(const std::string& path, const std::string& data) {
  const Status s = WriteFileAtomic(path, data);
  ASSERT_TRUE(s.ok()) << s.message();
}

// All test folders of this process live under one root, removed at exit.
std::string TempRoot() {
  std::string tmp = ::testing::TempDir();
  while (tmp.size() > 1 && tmp.back() == '/') tmp.pop_back();
  return tmp + "/percept_colmap_io_" + std::to_string(::getpid());
}

class RemoveTempRoot : public ::testing::Environment {
 public:
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(TempRoot(), ec);
  }
};
::testing::Environment* const kRemoveTempRoot =
    ::testing::AddGlobalTestEnvironment(new RemoveTempRoot);

// A fresh, empty folder for one test.
std::string FreshDir(const std::string& name) {
  const ::testing::TestInfo* info =
      ::testing::UnitTest::GetInstance()->current_test_info();
  const std::string dir = TempRoot() + "/" + info->test_suite_name() + "_" +
                          info->name() + "_" + name;
  std::error_code ec;
  fs::remove_all(dir, ec);
  fs::create_directories(dir);
  return dir;
}

void ExpectSameCamera(const Camera& a, const Camera& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.model, b.model);
  EXPECT_EQ(a.width, b.width);
  EXPECT_EQ(a.height, b.height);
  ASSERT_EQ(a.params.size(), b.params.size());
  for (size_t i = 0; i < a.params.size(); ++i) {
    EXPECT_EQ(Bits(a.params[i]), Bits(b.params[i])) << "camera " << a.id;
  }
}

void ExpectSameImage(const Image& a, const Image& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.camera_id, b.camera_id);
  EXPECT_EQ(a.name, b.name);
  const Eigen::Quaterniond& qa = a.cam_from_world.rotation;
  const Eigen::Quaterniond& qb = b.cam_from_world.rotation;
  for (int k = 0; k < 4; ++k) {
    EXPECT_EQ(Bits(qa.coeffs()[k]), Bits(qb.coeffs()[k])) << "image " << a.id;
  }
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(Bits(a.cam_from_world.translation[k]),
              Bits(b.cam_from_world.translation[k]))
        << "image " << a.id;
  }
  ASSERT_EQ(a.points2D.size(), b.points2D.size()) << "image " << a.id;
  for (size_t i = 0; i < a.points2D.size(); ++i) {
    const Point2D& pa = a.points2D[i];
    const Point2D& pb = b.points2D[i];
    if (Bits(pa.xy.x()) != Bits(pb.xy.x()) ||
        Bits(pa.xy.y()) != Bits(pb.xy.y()) || pa.point3D_id != pb.point3D_id) {
      ADD_FAILURE() << "image " << a.id << " keypoint " << i << " differs";
      return;
    }
  }
}

void ExpectSamePoint(const Point3D& a, const Point3D& b) {
  EXPECT_EQ(a.id, b.id);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(Bits(a.xyz[k]), Bits(b.xyz[k])) << "point " << a.id;
  }
  EXPECT_EQ(a.color, b.color) << "point " << a.id;
  EXPECT_EQ(Bits(a.error), Bits(b.error)) << "point " << a.id;
  ASSERT_EQ(a.track.size(), b.track.size()) << "point " << a.id;
  for (size_t i = 0; i < a.track.size(); ++i) {
    EXPECT_EQ(a.track[i].image_id, b.track[i].image_id) << "point " << a.id;
    EXPECT_EQ(a.track[i].point2D_idx, b.track[i].point2D_idx)
        << "point " << a.id;
  }
}

// Compares two models by content, element by element matched by id (bitwise
// for doubles). With `same_order`, the stored order must agree too.
void ExpectSameModel(const Reconstruction& a, const Reconstruction& b,
                     bool same_order) {
  ASSERT_EQ(a.cameras().size(), b.cameras().size());
  ASSERT_EQ(a.images().size(), b.images().size());
  ASSERT_EQ(a.points3D().size(), b.points3D().size());
  for (const Camera& c : a.cameras()) {
    const Camera* other = b.cameras().Find(c.id);
    ASSERT_NE(other, nullptr) << "camera " << c.id;
    ExpectSameCamera(c, *other);
  }
  for (const Image& im : a.images()) {
    const Image* other = b.images().Find(im.id);
    ASSERT_NE(other, nullptr) << "image " << im.id;
    ExpectSameImage(im, *other);
  }
  for (const Point3D& p : a.points3D()) {
    const Point3D* other = b.points3D().Find(p.id);
    ASSERT_NE(other, nullptr) << "point " << p.id;
    ExpectSamePoint(p, *other);
  }
  if (same_order) {
    std::vector<uint64_t> ia, ib;
    for (const Camera& c : a.cameras()) ia.push_back(c.id.value());
    for (const Camera& c : b.cameras()) ib.push_back(c.id.value());
    EXPECT_EQ(ia, ib);
    ia.clear();
    ib.clear();
    for (const Image& im : a.images()) ia.push_back(im.id.value());
    for (const Image& im : b.images()) ib.push_back(im.id.value());
    EXPECT_EQ(ia, ib);
    ia.clear();
    ib.clear();
    for (const Point3D& p : a.points3D()) ia.push_back(p.id.value());
    for (const Point3D& p : b.points3D()) ib.push_back(p.id.value());
    EXPECT_EQ(ia, ib);
  }
}

// ---------------------------------------------------------------------------
// The model COLMAP 3.8 wrote.

class ColmapHerzJesu : public ::testing::Test {
 protected:
  void SetUp() override {
    for (const char* f : kTextFiles) {
      if (!fs::is_regular_file(kHerzJesu + "/txt/" + f)) {
        GTEST_SKIP() << "COLMAP model not found: " << kHerzJesu << "/txt/" << f;
      }
    }
    for (const char* f : kBinaryFiles) {
      if (!fs::is_regular_file(kHerzJesu + "/bin/" + f)) {
        GTEST_SKIP() << "COLMAP model not found: " << kHerzJesu << "/bin/" << f;
      }
    }
  }
};

TEST_F(ColmapHerzJesu, ReadsTextAndBinaryWithTheSameContent) {
  StatusOr<Reconstruction> text =
      ReadColmapModel(kHerzJesu + "/txt", ColmapFormat::kText);
  ASSERT_TRUE(text.ok()) << text.status().message();
  StatusOr<Reconstruction> bin =
      ReadColmapModel(kHerzJesu + "/bin", ColmapFormat::kBinary);
  ASSERT_TRUE(bin.ok()) << bin.status().message();

  for (const Reconstruction* rec : {&*text, &*bin}) {
    EXPECT_EQ(rec->cameras().size(), 1u);
    EXPECT_EQ(rec->images().size(), 8u);
    EXPECT_EQ(rec->points3D().size(), 7546u);
    EXPECT_EQ(rec->MeanObservationsPerImage(), 3913.875);
    const Camera& cam = rec->cameras().at(CameraId(1));
    EXPECT_EQ(cam.model, CameraModelId::kPinhole);
    EXPECT_EQ(cam.width, 3072u);
    EXPECT_EQ(cam.height, 2048u);
    EXPECT_EQ(cam.params,
              (std::vector<double>{2759.48, 2764.16, 1520.69, 1006.81}));
    EXPECT_NE(rec->FindImageByName("0000.jpg"), nullptr);
    EXPECT_NE(rec->FindImageByName("0007.jpg"), nullptr);
  }
  // %.17g round-trips doubles, so the two formats agree bit for bit. The
  // stored order differs between COLMAP's text and binary files.
  ExpectSameModel(*text, *bin, /*same_order=*/false);
}

TEST_F(ColmapHerzJesu, DetectsTheFormat) {
  StatusOr<Reconstruction> text = ReadColmapModel(kHerzJesu + "/txt");
  ASSERT_TRUE(text.ok()) << text.status().message();
  StatusOr<Reconstruction> bin = ReadColmapModel(kHerzJesu + "/bin");
  ASSERT_TRUE(bin.ok()) << bin.status().message();
  // Text order as in the files: images 8..1.
  EXPECT_EQ(text->images().begin()->id, ImageId(8));
  EXPECT_EQ(bin->images().begin()->id, ImageId(1));

  // With both formats in one folder, binary wins (as in COLMAP).
  const std::string both = FreshDir("both");
  for (const char* f : kBinaryFiles) {
    fs::copy_file(kHerzJesu + "/bin/" + f, both + "/" + f);
  }
  for (const char* f : kTextFiles) {
    fs::copy_file(kHerzJesu + "/txt/" + f, both + "/" + f);
  }
  StatusOr<Reconstruction> detected = ReadColmapModel(both);
  ASSERT_TRUE(detected.ok()) << detected.status().message();
  EXPECT_EQ(detected->images().begin()->id, ImageId(1));
}

TEST_F(ColmapHerzJesu, TextWriteIsByteIdentical) {
  StatusOr<Reconstruction> rec = ReadColmapModel(kHerzJesu + "/txt");
  ASSERT_TRUE(rec.ok()) << rec.status().message();
  const std::string out = FreshDir("out") + "/model";  // created by the writer
  const Status s = WriteColmapModel(*rec, out, ColmapFormat::kText);
  ASSERT_TRUE(s.ok()) << s.message();
  for (const char* f : kTextFiles) {
    const std::string want = MustRead(kHerzJesu + "/txt/" + f);
    const std::string got = MustRead(out + "/" + f);
    EXPECT_EQ(got.size(), want.size()) << f;
    EXPECT_TRUE(got == want) << f << " differs from COLMAP's";
  }
  EXPECT_TRUE(CamerasText(*rec) == MustRead(kHerzJesu + "/txt/cameras.txt"));
}

TEST_F(ColmapHerzJesu, BinaryWriteIsByteIdentical) {
  StatusOr<Reconstruction> rec = ReadColmapModel(kHerzJesu + "/bin");
  ASSERT_TRUE(rec.ok()) << rec.status().message();
  const std::string out = FreshDir("out");
  const Status s = WriteColmapModel(*rec, out, ColmapFormat::kBinary);
  ASSERT_TRUE(s.ok()) << s.message();
  for (const char* f : kBinaryFiles) {
    const std::string want = MustRead(kHerzJesu + "/bin/" + f);
    const std::string got = MustRead(out + "/" + f);
    EXPECT_EQ(got.size(), want.size()) << f;
    EXPECT_TRUE(got == want) << f << " differs from COLMAP's";
  }
  // The binary-read model written as text is COLMAP's text up to the order of
  // the elements: compare by content after reading it back.
  const std::string text_dir = FreshDir("text");
  ASSERT_TRUE(WriteColmapModel(*rec, text_dir, ColmapFormat::kText).ok());
  StatusOr<Reconstruction> again = ReadColmapModel(text_dir);
  ASSERT_TRUE(again.ok()) << again.status().message();
  ExpectSameModel(*rec, *again, /*same_order=*/true);
}

// ---------------------------------------------------------------------------
// Synthetic models.

Reconstruction SyntheticModel() {
  Reconstruction rec;
  const std::vector<std::vector<double>> params = {
      {1234.5, 640.25, 479.75},
      {1000.0 / 3.0, 1001.0 / 7.0, 320.5, 240.125},
      {800.0, 400.0, 300.0, -0.0123456789},
      {900.0, 450.0, 350.0, -0.1, 0.02},
      {1400.1, 1399.9, 1536.0, 1024.0, -0.1, 0.02, 1e-3, -5e-4},
  };
  const CameraModelId models[] = {
      CameraModelId::kSimplePinhole, CameraModelId::kPinhole,
      CameraModelId::kSimpleRadial, CameraModelId::kRadial,
      CameraModelId::kOpenCV};
  for (int i = 0; i < 5; ++i) {
    Camera cam;
    cam.id = CameraId(static_cast<uint32_t>(10 + i));
    cam.model = models[i];
    cam.width = 3072 - static_cast<uint64_t>(i);
    cam.height = 2048;
    cam.params = params[static_cast<size_t>(i)];
    rec.cameras().Insert(cam.id, cam);
  }
  // Images in a non-sorted id order; image 3 has no keypoints.
  const uint32_t image_ids[] = {7, 3, 42, 1, 4000000000u};
  const char* const names[] = {"a.jpg", "empty.png", "sub dir/with space.jpg",
                               "b.JPG", "z"};
  const size_t num_keypoints[] = {6, 0, 5, 4, 3};
  for (int i = 0; i < 5; ++i) {
    Image im;
    im.id = ImageId(image_ids[i]);
    im.camera_id = CameraId(static_cast<uint32_t>(10 + i));
    im.name = names[i];
    Eigen::Quaterniond q(0.3 + i, -0.2 * i, 0.7, 1.0 / (i + 3.0));
    q.normalize();
    im.cam_from_world =
        Rigid3(q, Eigen::Vector3d(-1.0 / 3.0 * i, 1e-300, 2e10));
    for (size_t k = 0; k < num_keypoints[i]; ++k) {
      Point2D p;
      p.xy = Eigen::Vector2d(0.1 * static_cast<double>(k) + i, -0.0);
      im.points2D.push_back(p);  // invalid point id
    }
    rec.images().Insert(im.id, im);
  }
  // Points, with tracks pointing at keypoints; point 0 has an empty track.
  auto add_point = [&](uint64_t id,
                       std::vector<std::pair<uint32_t, uint32_t>> track) {
    Point3D pt;
    pt.id = Point3DId(id);
    pt.xyz = Eigen::Vector3d(id / 7.0, -1e-17, 123456789.125);
    pt.color = {{static_cast<uint8_t>(id % 256), 0, 255}};
    pt.error = id == 0 ? -1.0 : 0.5 / static_cast<double>(id);
    for (const auto& [image, idx] : track) {
      pt.track.push_back(TrackElement{ImageId(image), idx});
      rec.images().at(ImageId(image)).points2D[idx].point3D_id = pt.id;
    }
    rec.points3D().Insert(pt.id, pt);
  };
  add_point(0, {});
  add_point(99, {{7, 0}, {42, 4}, {1, 0}});
  add_point(5, {{7, 5}, {4000000000u, 2}});
  add_point(uint64_t{1} << 40, {{42, 0}, {7, 2}, {1, 3}, {4000000000u, 0}});
  return rec;
}

TEST(ColmapRoundTrip, SyntheticModelIsConsistent) {
  const Reconstruction rec = SyntheticModel();
  const Status s = rec.Check();
  EXPECT_TRUE(s.ok()) << s.message();
}

TEST(ColmapRoundTrip, TextWriteReadWriteIsIdentical) {
  const Reconstruction rec = SyntheticModel();
  const std::string dir1 = FreshDir("1");
  const std::string dir2 = FreshDir("2");
  ASSERT_TRUE(WriteColmapModel(rec, dir1, ColmapFormat::kText).ok());
  StatusOr<Reconstruction> read = ReadColmapModel(dir1);
  ASSERT_TRUE(read.ok()) << read.status().message();
  ExpectSameModel(rec, *read, /*same_order=*/true);
  ASSERT_TRUE(WriteColmapModel(*read, dir2, ColmapFormat::kText).ok());
  for (const char* f : kTextFiles) {
    EXPECT_TRUE(MustRead(dir1 + "/" + f) == MustRead(dir2 + "/" + f)) << f;
  }
  // The exact layout: an image without keypoints has an empty second line, a
  // point with an empty track ends after ERROR, a missing 3D point is -1.
  const std::string images = MustRead(dir1 + "/images.txt");
  EXPECT_NE(images.find(" 11 empty.png\n\n42 "), std::string::npos) << images;
  EXPECT_NE(images.find("\n0 -0 99 0.10000000000000001 -0 -1 "),
            std::string::npos)
      << images;
  EXPECT_NE(images.find(" 12 sub dir/with space.jpg\n"), std::string::npos);
  EXPECT_EQ(images.find(" \n"), std::string::npos) << "trailing space";
  const std::string points = MustRead(dir1 + "/points3D.txt");
  EXPECT_NE(points.find("# Number of points: 4, mean track length: 2.25\n0 0 "
                        "-1.0000000000000001e-17 123456789.125 0 0 255 -1\n"),
            std::string::npos)
      << points;
  EXPECT_EQ(points.find(" \n"), std::string::npos) << "trailing space";
  const std::string cameras = MustRead(dir1 + "/cameras.txt");
  EXPECT_NE(
      cameras.find("\n10 SIMPLE_PINHOLE 3072 2048 1234.5 640.25 479.75\n"),
      std::string::npos)
      << cameras;
  EXPECT_NE(cameras.find("\n14 OPENCV 3068 2048 1400.0999999999999 "
                         "1399.9000000000001 1536 1024 -0.10000000000000001 "
                         "0.02 0.001 -0.00050000000000000001\n"),
            std::string::npos)
      << cameras;
}

TEST(ColmapRoundTrip, BinaryWriteReadIsExact) {
  const Reconstruction rec = SyntheticModel();
  const std::string dir = FreshDir("bin");
  ASSERT_TRUE(WriteColmapModel(rec, dir, ColmapFormat::kBinary).ok());
  StatusOr<Reconstruction> read = ReadColmapModel(dir);
  ASSERT_TRUE(read.ok()) << read.status().message();
  ExpectSameModel(rec, *read, /*same_order=*/true);
  // And the binary files themselves round-trip.
  EXPECT_TRUE(CamerasBinary(*read) == MustRead(dir + "/cameras.bin"));
  EXPECT_TRUE(ImagesBinary(*read) == MustRead(dir + "/images.bin"));
  EXPECT_TRUE(Points3DBinary(*read) == MustRead(dir + "/points3D.bin"));
}

TEST(ColmapRoundTrip, BinaryLayout) {
  Reconstruction rec;
  Camera cam;
  cam.id = CameraId(3);
  cam.model = CameraModelId::kSimplePinhole;
  cam.width = 640;
  cam.height = 480;
  cam.params = {1.0, 2.0, 3.0};
  rec.cameras().Insert(cam.id, cam);
  const std::string bin = CamerasBinary(rec);
  ASSERT_EQ(bin.size(), 8u + 4 + 4 + 8 + 8 + 3 * 8);
  const std::string head(
      "\x01\0\0\0\0\0\0\0\x03\0\0\0\0\0\0\0\x80\x02\0\0\0\0\0\0", 24);
  EXPECT_TRUE(bin.substr(0, 24) == head);

  Image im;
  im.id = ImageId(2);
  im.camera_id = cam.id;
  im.name = "ab";
  im.points2D.resize(1);
  rec.images().Insert(im.id, im);
  const std::string images = ImagesBinary(rec);
  ASSERT_EQ(images.size(), 8u + 4 + 56 + 4 + 3 + 8 + 24);
  EXPECT_TRUE(images.substr(72, 3) == std::string("ab\0", 3));
  EXPECT_TRUE(images.substr(images.size() - 8) == std::string(8, '\xff'));
}

TEST(ColmapRoundTrip, EmptyModel) {
  const Reconstruction rec;
  EXPECT_EQ(ImagesText(rec),
            "# Image list with two lines of data per image:\n"
            "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
            "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
            "# Number of images: 0, mean observations per image: 0\n");
  for (ColmapFormat format : {ColmapFormat::kText, ColmapFormat::kBinary}) {
    const std::string dir = FreshDir(format == ColmapFormat::kText ? "t" : "b");
    ASSERT_TRUE(WriteColmapModel(rec, dir, format).ok());
    StatusOr<Reconstruction> read = ReadColmapModel(dir);
    ASSERT_TRUE(read.ok()) << read.status().message();
    EXPECT_TRUE(read->cameras().empty());
    EXPECT_TRUE(read->images().empty());
    EXPECT_TRUE(read->points3D().empty());
  }
}

TEST(ColmapRoundTrip, TextToleratesCommentsBlankLinesCrlfAndWhitespace) {
  const Reconstruction rec = SyntheticModel();
  const std::string clean = FreshDir("clean");
  ASSERT_TRUE(WriteColmapModel(rec, clean, ColmapFormat::kText).ok());
  const std::string messy = FreshDir("messy");
  for (const char* f : kTextFiles) {
    const std::string text = MustRead(clean + "/" + f);
    std::string out = "\r\n  # leading comment\r\n\r\n";
    size_t start = 0;
    int line = 0;
    while (start < text.size()) {
      const size_t end = text.find('\n', start);
      std::string l = text.substr(start, end - start);
      start = end + 1;
      ++line;
      // Widen the gaps between fields (but not inside image names).
      std::string wide;
      int spaces = 0;
      for (char c : l) {
        if (c == ' ' && spaces < 9 && l[0] != '#') {
          wide += (spaces % 2 == 0) ? " \t " : "  ";
          ++spaces;
        } else {
          wide += c;
        }
      }
      out += "\t" + wide + "  \r\n";
      // Comments and blank lines between records. In images.txt the keypoint
      // line follows its image line, so only comments may go in between.
      const bool is_image_line =
          std::string(f) == "images.txt" && l[0] != '#' && (line % 2) == 1;
      out += is_image_line ? "# between image and keypoints\r\n"
                           : "\r\n   \r\n# a comment\r\n";
    }
    MustWrite(messy + "/" + f, out);
  }
  StatusOr<Reconstruction> read = ReadColmapModel(messy, ColmapFormat::kText);
  ASSERT_TRUE(read.ok()) << read.status().message();
  ExpectSameModel(rec, *read, /*same_order=*/true);
}

TEST(ColmapRoundTrip, QuaternionIsKeptOrNormalized) {
  const std::string dir = FreshDir("q");
  MustWrite(dir + "/cameras.txt", "1 PINHOLE 10 10 1 1 5 5\n");
  MustWrite(dir + "/points3D.txt", "");
  MustWrite(dir + "/images.txt",
            "1 0.99999990000000005 0 0 0 0 0 0 1 near.jpg\n\n"
            "2 2 0 0 0 0 0 0 1 far.jpg\n\n");
  StatusOr<Reconstruction> rec = ReadColmapModel(dir);
  ASSERT_TRUE(rec.ok()) << rec.status().message();
  EXPECT_EQ(rec->images().at(ImageId(1)).cam_from_world.rotation.w(),
            0.99999990000000005);
  EXPECT_EQ(rec->images().at(ImageId(2)).cam_from_world.rotation.w(), 1.0);
}

// ---------------------------------------------------------------------------
// Bad input.

class ColmapBadInput : public ::testing::Test {
 protected:
  void SetUp() override {
    good_ = FreshDir("good");
    bad_ = FreshDir("bad");
    ASSERT_TRUE(
        WriteColmapModel(SyntheticModel(), good_, ColmapFormat::kBinary).ok());
    ASSERT_TRUE(
        WriteColmapModel(SyntheticModel(), good_, ColmapFormat::kText).ok());
  }
  std::string Good(const std::string& f) { return MustRead(good_ + "/" + f); }
  std::string Bad(const std::string& f) { return bad_ + "/" + f; }

  // Reads one corrupt file with the reader for its name.
  Status ReadOne(const std::string& f, const std::string& data) {
    const std::string path = Bad(f);
    MustWrite(path, data);
    Reconstruction rec;
    if (f == "cameras.bin") return ReadCamerasBinary(path, &rec);
    if (f == "images.bin") return ReadImagesBinary(path, &rec);
    if (f == "points3D.bin") return ReadPoints3DBinary(path, &rec);
    if (f == "cameras.txt") return ReadCamerasText(path, &rec);
    if (f == "images.txt") return ReadImagesText(path, &rec);
    return ReadPoints3DText(path, &rec);
  }

  // Expects a parse error whose message starts with the path and contains
  // every fragment.
  void ExpectParseError(const std::string& f, const std::string& data,
                        const std::vector<std::string>& fragments) {
    const Status s = ReadOne(f, data);
    ASSERT_FALSE(s.ok()) << f;
    EXPECT_EQ(s.code(), StatusCode::kParseError) << s.message();
    EXPECT_EQ(s.message().rfind(Bad(f), 0), 0u) << s.message();
    for (const std::string& frag : fragments) {
      EXPECT_NE(s.message().find(frag), std::string::npos)
          << "'" << frag << "' not in: " << s.message();
    }
  }

  std::string good_, bad_;
};

void PutU64(std::string* s, size_t at, uint64_t v) {
  for (int i = 0; i < 8; ++i)
    (*s)[at + static_cast<size_t>(i)] =
        static_cast<char>((v >> (8 * i)) & 0xFF);
}
void PutU32(std::string* s, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i)
    (*s)[at + static_cast<size_t>(i)] =
        static_cast<char>((v >> (8 * i)) & 0xFF);
}

TEST_F(ColmapBadInput, EmptyBinaryFiles) {
  ExpectParseError("cameras.bin", "",
                   {"byte 0: expected 8 bytes for the number of cameras",
                    "(file has 0 bytes)"});
  ExpectParseError("images.bin", "", {"byte 0:", "(file has 0 bytes)"});
  ExpectParseError("points3D.bin", "", {"byte 0:", "(file has 0 bytes)"});
}

TEST_F(ColmapBadInput, TruncatedBinaryFiles) {
  for (const char* f : kBinaryFiles) {
    const std::string good = Good(f);
    std::vector<size_t> cuts = {1,
                                7,
                                8,
                                12,
                                good.size() / 3,
                                good.size() / 2,
                                good.size() - 9,
                                good.size() - 1};
    for (size_t cut : cuts) {
      SCOPED_TRACE(std::string(f) + " cut at " + std::to_string(cut));
      ExpectParseError(f, good.substr(0, cut),
                       {": byte ", "expected",
                        "(file has " + std::to_string(cut) + " bytes)"});
    }
  }
  // A cut exactly after a field reports the next field at that offset.
  const std::string cams = Good("cameras.bin");
  ExpectParseError("cameras.bin", cams.substr(0, cams.size() - 8),
                   {"byte " + std::to_string(cams.size() - 64) +
                        ": expected 64 bytes for 8 OPENCV parameters",
                    "of camera 14"});
}

TEST_F(ColmapBadInput, TruncatedInsideAName) {
  // The last image is "z" (id 4000000000) with 3 keypoints: its name starts
  // 8 + 1 + 1 + 3 * 24 bytes before the end.
  const std::string good = Good("images.bin");
  const size_t name_at = good.size() - (8 + 3 * 24) - 2;
  ASSERT_EQ(good[name_at], 'z');
  ExpectParseError("images.bin", good.substr(0, name_at + 1),
                   {"byte " + std::to_string(name_at) + ": expected the name",
                    "image 4000000000", "'\\0'"});
  // And a longer name, cut in its middle.
  Reconstruction rec = SyntheticModel();
  for (Image& im : rec.images()) im.name = "a_rather_long_image_name.jpg";
  std::string bin = ImagesBinary(rec);
  const size_t at = bin.rfind("a_rather_long");
  ExpectParseError("images.bin", bin.substr(0, at + 10),
                   {"byte " + std::to_string(at) + ": expected the name"});
}

TEST_F(ColmapBadInput, AbsurdCounts) {
  // num_points2D of the first image (name "a.jpg").
  std::string images = Good("images.bin");
  const size_t count_at = 8 + 4 + 56 + 4 + 6;
  PutU64(&images, count_at, uint64_t{1} << 60);
  ExpectParseError("images.bin", images,
                   {"byte " + std::to_string(count_at) +
                        ": expected a count of points2D of image 7",
                    "got 1152921504606846976"});
  PutU64(&images, count_at, std::numeric_limits<uint64_t>::max());
  ExpectParseError("images.bin", images, {"byte " + std::to_string(count_at)});

  std::string points = Good("points3D.bin");
  PutU64(&points, 0, std::numeric_limits<uint64_t>::max());
  ExpectParseError("points3D.bin", points,
                   {"byte 0: expected a count of points"});
  points = Good("points3D.bin");
  // The first point (id 0) has an empty track: track_length at 8+8+24+3+8.
  const size_t track_at = 8 + 8 + 24 + 3 + 8;
  PutU64(&points, track_at, uint64_t{1} << 62);
  ExpectParseError("points3D.bin", points,
                   {"byte " + std::to_string(track_at) +
                    ": expected a count of track elements of point 0"});
  std::string cams = Good("cameras.bin");
  PutU64(&cams, 0, 1000);
  ExpectParseError("cameras.bin", cams,
                   {"byte 0: expected a count of cameras"});
}

TEST_F(ColmapBadInput, UnknownOrUnsupportedModelId) {
  std::string cams = Good("cameras.bin");
  PutU32(&cams, 12, 5);
  ExpectParseError(
      "cameras.bin", cams,
      {"byte 12: camera model id 5 (OPENCV_FISHEYE) is not supported",
       "0 SIMPLE_PINHOLE"});
  PutU32(&cams, 12, 77);
  ExpectParseError("cameras.bin", cams,
                   {"byte 12: camera model id 77 is unknown"});
  PutU32(&cams, 12, static_cast<uint32_t>(-1));
  ExpectParseError("cameras.bin", cams, {"byte 12: camera model id -1"});
}

TEST_F(ColmapBadInput, TrailingGarbageAndDuplicates) {
  for (const char* f : kBinaryFiles) {
    const std::string good = Good(f);
    ExpectParseError(f, good + "xyz",
                     {"byte " + std::to_string(good.size()) +
                          ": expected end of file after the last",
                      "got 3 more bytes"});
  }
  // Second camera (after SIMPLE_PINHOLE: 24 + 3 * 8 bytes) gets the first id.
  std::string cams = Good("cameras.bin");
  PutU32(&cams, 8 + 48, 10);
  ExpectParseError("cameras.bin", cams,
                   {"byte 56: expected a unique, valid camera_id, got 10 again "
                    "(first at byte 8)"});
  // Second point (id 99), right after the first (51 bytes, empty track).
  std::string points = Good("points3D.bin");
  PutU64(&points, 8 + 51, 0);
  ExpectParseError("points3D.bin", points, {"byte 59: expected a unique"});
}

TEST_F(ColmapBadInput, NonNumericTextTokens) {
  ExpectParseError(
      "cameras.txt", "# cameras\n\n1 PINHOLE 640 480 500 500 320 abc\n",
      {":3:31: expected a camera parameter (a number), got 'abc'"});
  ExpectParseError(
      "cameras.txt", "x PINHOLE 640 480 500 500 320 240\n",
      {":1:1: expected CAMERA_ID (an integer from 0 to 4294967294), "
       "got 'x'"});
  ExpectParseError("cameras.txt", "1 PINHOLE -640 480 500 500 320 240\r\n",
                   {":1:11: expected WIDTH (an integer", "got '-640'"});
  ExpectParseError("images.txt", "1 1 0 0 0 0 0 0 1 a.jpg\n1.5 2.5 -1 3 4x 7\n",
                   {":2:14: expected Y (a number), got '4x'"});
  ExpectParseError("images.txt", "1 1 0 0 0 0 0 0 1 a.jpg\n1.5 2.5 foo\n",
                   {":2:9: expected POINT3D_ID (an integer, or -1 for none), "
                    "got 'foo'"});
  ExpectParseError("images.txt", "1 1 0 0 0 0 0 0 1 a.jpg\n1.5 2.5 -1 3 4\n",
                   {":2:15: expected POINT3D_ID", "got end of line"});
  ExpectParseError("images.txt", "1 1 0 0 zero 0 0 0 1 a.jpg\n\n",
                   {":1:9: expected QZ (a number), got 'zero'"});
  ExpectParseError("images.txt", "1 0 0 0 0 0 0 0 1 a.jpg\n\n",
                   {":1:3: expected a nonzero, finite quaternion"});
  ExpectParseError("images.txt", "\n\n1 1 0 0 0 0 0 0 1\n\n",
                   {":3:18: expected NAME, got end of line"});
  ExpectParseError(
      "images.txt", "1 1 0 0 0 0 0 0 1 a.jpg\n",
      {":2:1: expected the POINTS2D line of image 1, got end of file"});
  ExpectParseError("points3D.txt", "5 1 2 3 255 256 0 0.5\n",
                   {":1:13: expected G (an integer from 0 to 255), got '256'"});
  ExpectParseError(
      "points3D.txt", "5 1 2 3 1 2 3 0.5 1 2 3\n",
      {":1:24: expected POINT2D_IDX of a track element", "got end of line"});
  ExpectParseError("points3D.txt", "5 1 2 3 1 2 3\n",
                   {":1:14: expected ERROR (a number), got end of line"});
}

TEST_F(ColmapBadInput, BinaryBytesInTextAreShownEscaped) {
  ExpectParseError("cameras.txt", std::string("\x01\xff\0z PINHOLE\n", 12),
                   {":1:1: expected CAMERA_ID", "got '\\x01\\xff\\x00z'"});
  // A binary file given to the text reader.
  ExpectParseError("images.txt", Good("images.bin"),
                   {":1:1: expected IMAGE_ID"});
}

TEST_F(ColmapBadInput, WrongCameraParamCount) {
  ExpectParseError("cameras.txt", "1 PINHOLE 640 480 500 500 320\n",
                   {":1:30: expected 4 parameters for camera model PINHOLE "
                    "(fx, fy, cx, cy), got 3"});
  ExpectParseError("cameras.txt",
                   "1 SIMPLE_RADIAL 640 480 500 320 240 0.1 7 8\n",
                   {":1:41: expected 4 parameters for camera model "
                    "SIMPLE_RADIAL (f, cx, cy, k), got 6"});
}

TEST_F(ColmapBadInput, UnsupportedTextModel) {
  ExpectParseError("cameras.txt", "1 OPENCV_FISHEYE 640 480 1 1 1 1 0 0 0 0\n",
                   {":1:3: camera model OPENCV_FISHEYE is not supported",
                    "SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV"});
  ExpectParseError("cameras.txt", "1 PINHOL 640 480 1 1 1 1\n",
                   {":1:3: expected MODEL (one of", "got 'PINHOL'"});
}

TEST_F(ColmapBadInput, DuplicateTextIds) {
  ExpectParseError(
      "cameras.txt",
      "1 PINHOLE 640 480 1 1 1 1\n# x\n1 PINHOLE 640 480 1 1 1 1\n",
      {":3:1: expected a unique CAMERA_ID (already defined on "
       "line 1), got '1'"});
  ExpectParseError("images.txt",
                   "1 1 0 0 0 0 0 0 1 a.jpg\n\n 1 1 0 0 0 0 0 0 1 b.jpg\n\n",
                   {":3:2: expected a unique IMAGE_ID (already defined on line "
                    "1)"});
  ExpectParseError("points3D.txt", "5 1 2 3 1 2 3 0.5\n5 1 2 3 1 2 3 0.5\n",
                   {":2:1: expected a unique POINT3D_ID"});
}

TEST_F(ColmapBadInput, MissingFilesAndFolders) {
  Reconstruction rec;
  const Status s = ReadCamerasText(bad_ + "/nope.txt", &rec);
  EXPECT_EQ(s.code(), StatusCode::kNotFound);
  EXPECT_NE(s.message().find(bad_ + "/nope.txt"), std::string::npos)
      << s.message();

  StatusOr<Reconstruction> none = ReadColmapModel(bad_);
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.status().code(), StatusCode::kNotFound);
  EXPECT_NE(none.status().message().find(bad_), std::string::npos);
  EXPECT_NE(none.status().message().find("cameras.bin"), std::string::npos);
  EXPECT_NE(none.status().message().find("points3D.txt"), std::string::npos);

  MustWrite(bad_ + "/cameras.txt", Good("cameras.txt"));
  none = ReadColmapModel(bad_);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.status().message().find("found only cameras.txt"),
            std::string::npos)
      << none.status().message();

  none = ReadColmapModel(bad_ + "/missing_folder");
  EXPECT_EQ(none.status().code(), StatusCode::kNotFound);
  EXPECT_NE(none.status().message().find("missing_folder"), std::string::npos);

  // Explicit format with a missing file.
  none = ReadColmapModel(bad_, ColmapFormat::kText);
  EXPECT_EQ(none.status().code(), StatusCode::kNotFound);
  EXPECT_NE(none.status().message().find(bad_ + "/images.txt"),
            std::string::npos)
      << none.status().message();
}

TEST_F(ColmapBadInput, InconsistentModelNamesTheFolder) {
  for (const char* f : kTextFiles) MustWrite(bad_ + "/" + f, Good(f));
  // Drop the last point: tracks still refer to it from images.txt.
  std::string points = Good("points3D.txt");
  points.erase(points.rfind('\n', points.size() - 2) + 1);
  MustWrite(bad_ + "/points3D.txt", points);
  StatusOr<Reconstruction> rec = ReadColmapModel(bad_);
  ASSERT_FALSE(rec.ok());
  EXPECT_EQ(rec.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(rec.status().message().rfind(bad_, 0), 0u)
      << rec.status().message();
  EXPECT_NE(rec.status().message().find("not in the model"), std::string::npos)
      << rec.status().message();
}

TEST_F(ColmapBadInput, WriterRejectsWhatCannotBeRead) {
  Reconstruction rec = SyntheticModel();
  rec.cameras().at(CameraId(11)).params.pop_back();
  Status s = WriteColmapModel(rec, bad_ + "/out", ColmapFormat::kBinary);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("camera 11"), std::string::npos) << s.message();

  rec = SyntheticModel();
  rec.images().at(ImageId(7)).name = "two\nlines";
  s = WriteColmapModel(rec, bad_ + "/out", ColmapFormat::kText);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("image 7"), std::string::npos) << s.message();
  // Binary can hold it.
  s = WriteColmapModel(rec, bad_ + "/out", ColmapFormat::kBinary);
  EXPECT_TRUE(s.ok()) << s.message();
}

}  // namespace
}  // namespace percept
