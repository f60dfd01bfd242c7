// EXIF focal lengths for camera priors: JPEGs with EXIF written by libexif
// into a copy of an embedded image, then read by ReadExifFocal and by the
// import_images stage.
#include "percept/stages/exif.h"

#include <libexif/exif-data.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "percept/core/atomic_file.h"
#include "percept/pipeline/config.h"
#include "percept/pipeline/runner.h"
#include "percept/stages/core.h"

namespace percept::stages {
namespace {

namespace fs = std::filesystem;
const std::string kImage = std::string(PERCEPT_SOURCE_DIR) + "/datasets/herz-jesus-p8/images/0000.jpg";

void AddShort(ExifData* ed, ExifIfd ifd, ExifTag tag, uint16_t v) {
  ExifEntry* e = exif_entry_new();
  exif_content_add_entry(ed->ifd[ifd], e);
  exif_entry_initialize(e, tag);
  exif_set_short(e->data, exif_data_get_byte_order(ed), v);
  exif_entry_unref(e);
}

void AddRational(ExifData* ed, ExifIfd ifd, ExifTag tag, uint32_t num, uint32_t den) {
  ExifEntry* e = exif_entry_new();
  exif_content_add_entry(ed->ifd[ifd], e);
  exif_entry_initialize(e, tag);
  exif_set_rational(e->data, exif_data_get_byte_order(ed), ExifRational{num, den});
  exif_entry_unref(e);
}

// Copies the embedded JPEG with an APP1 EXIF segment built by `fill`.
template <typename Fill>
std::string JpegWithExif(const std::string& name, Fill fill) {
  ExifData* ed = exif_data_new();
  exif_data_set_byte_order(ed, EXIF_BYTE_ORDER_INTEL);
  fill(ed);
  unsigned char* buf = nullptr;
  unsigned int size = 0;
  exif_data_save_data(ed, &buf, &size);
  exif_data_unref(ed);
  const std::string jpeg = *ReadFile(kImage);
  std::string out = jpeg.substr(0, 2);  // SOI
  const unsigned len = size + 2;
  out += "\xFF\xE1";
  out += static_cast<char>(len >> 8);
  out += static_cast<char>(len & 0xFF);
  out.append(reinterpret_cast<char*>(buf), size);
  std::free(buf);
  out += jpeg.substr(2);
  const std::string path = (fs::path(::testing::TempDir()) / "exif" / name).string();
  EXPECT_TRUE(WriteFileAtomic(path, out).ok());
  return path;
}

TEST(Exif, FocalFrom35mmEquivalent) {
  const std::string path = JpegWithExif("f35.jpg", [](ExifData* ed) {
    AddShort(ed, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM, 28);
  });
  auto f = ReadExifFocal(path, 1536, 1024);
  ASSERT_TRUE(f.has_value());
  EXPECT_NEAR(f->focal_px, 28.0 / 36.0 * 1536.0, 1e-9);
  EXPECT_EQ(f->source, "FocalLengthIn35mmFilm");
}

TEST(Exif, FocalFromFocalPlaneResolution) {
  // 10 mm lens; 200 px per mm on a sensor that wrote 3072 px wide images;
  // the file is 1536 wide, so 10 * 200 / 2 = 1000 px.
  const std::string path = JpegWithExif("fplane.jpg", [](ExifData* ed) {
    AddRational(ed, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH, 10, 1);
    AddRational(ed, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_PLANE_X_RESOLUTION, 200, 1);
    AddShort(ed, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_PLANE_RESOLUTION_UNIT, 4);
    ExifEntry* e = exif_entry_new();
    exif_content_add_entry(ed->ifd[EXIF_IFD_EXIF], e);
    exif_entry_initialize(e, EXIF_TAG_PIXEL_X_DIMENSION);
    exif_set_long(e->data, EXIF_BYTE_ORDER_INTEL, 3072);
    exif_entry_unref(e);
  });
  auto f = ReadExifFocal(path, 1536, 1024);
  ASSERT_TRUE(f.has_value());
  EXPECT_NEAR(f->focal_px, 1000.0, 1e-9);
}

TEST(Exif, NoExifOrNoFile) {
  EXPECT_FALSE(ReadExifFocal(kImage, 1536, 1024).has_value());
  EXPECT_FALSE(ReadExifFocal("/no/such/file.jpg", 1536, 1024).has_value());
  const std::string zero = JpegWithExif("zero.jpg", [](ExifData* ed) {
    AddRational(ed, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH, 0, 0);
  });
  EXPECT_FALSE(ReadExifFocal(zero, 1536, 1024).has_value());
}

TEST(Exif, ImportImagesUsesExifThenThePrior) {
  const fs::path dir = fs::path(::testing::TempDir()) / "exif_import";
  fs::remove_all(dir);
  fs::create_directories(dir / "images");
  fs::copy_file(JpegWithExif("a.jpg", [](ExifData* ed) {
                  AddShort(ed, EXIF_IFD_EXIF, EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM, 50);
                }),
                dir / "images/a.jpg");
  fs::copy_file(kImage, dir / "images/b.jpg");
  pipeline::StageRegistry registry;
  ASSERT_TRUE(RegisterCoreStages(registry).ok());
  pipeline::ConfigOverrides o;
  o.workspace = (dir / "ws").string();
  auto loaded = pipeline::LoadConfigFromString(
      "version: 1\nstages:\n  - import_images: {path: images, camera: {model: SIMPLE_RADIAL}}\n",
      (dir / "c.yaml").string(), registry, o);
  ASSERT_TRUE(loaded.ok());
  auto report = pipeline::RunPipeline(*loaded.config, registry, {});
  ASSERT_TRUE(report.status.ok()) << report.status.message();
  std::ifstream in(dir / "ws/import_images/images.json");
  const auto j = nlohmann::json::parse(in);
  ASSERT_EQ(j["cameras"].size(), 2u);
  EXPECT_EQ(j["cameras"][0]["focal_source"], "exif");
  EXPECT_NEAR(j["cameras"][0]["params"][0].get<double>(), 50.0 / 36.0 * 1536.0, 1e-9);
  EXPECT_EQ(j["cameras"][1]["focal_source"], "default");
  EXPECT_NEAR(j["cameras"][1]["params"][0].get<double>(), 1.2 * 1536.0, 1e-9);
  EXPECT_DOUBLE_EQ(j["cameras"][1]["params"][1].get<double>(), 768.0);
  EXPECT_EQ(report.stages[0].metrics["cameras_with_known_focal"], 1);
}

}  // namespace
}  // namespace percept::stages
