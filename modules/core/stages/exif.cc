#include "percept/stages/exif.h"

#include <libexif/exif-data.h>

#include <algorithm>
#include <cmath>
#include <memory>

namespace percept::stages {
namespace {

struct ExifDeleter {
  void operator()(ExifData* d) const { exif_data_unref(d); }
};

ExifEntry* Find(ExifData* data, ExifTag tag) {
  for (int ifd = 0; ifd < EXIF_IFD_COUNT; ++ifd) {
    if (ExifEntry* e = exif_content_get_entry(data->ifd[ifd], tag)) return e;
  }
  return nullptr;
}

std::optional<double> Number(ExifData* data, ExifTag tag) {
  ExifEntry* e = Find(data, tag);
  if (e == nullptr || e->data == nullptr || e->components < 1) return std::nullopt;
  const ExifByteOrder order = exif_data_get_byte_order(data);
  switch (e->format) {
    case EXIF_FORMAT_SHORT: return static_cast<double>(exif_get_short(e->data, order));
    case EXIF_FORMAT_LONG: return static_cast<double>(exif_get_long(e->data, order));
    case EXIF_FORMAT_RATIONAL: {
      const ExifRational r = exif_get_rational(e->data, order);
      if (r.denominator == 0) return std::nullopt;
      return static_cast<double>(r.numerator) / r.denominator;
    }
    case EXIF_FORMAT_SRATIONAL: {
      const ExifSRational r = exif_get_srational(e->data, order);
      if (r.denominator == 0) return std::nullopt;
      return static_cast<double>(r.numerator) / r.denominator;
    }
    default: return std::nullopt;
  }
}

std::string Text(ExifData* data, ExifTag tag) {
  ExifEntry* e = Find(data, tag);
  if (e == nullptr) return "";
  char buf[256] = {0};
  exif_entry_get_value(e, buf, sizeof(buf));
  std::string s(buf);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
  return s;
}

}  // namespace

std::optional<ExifFocal> ReadExifFocal(const std::string& path, uint32_t width, uint32_t height) {
  std::unique_ptr<ExifData, ExifDeleter> data(exif_data_new_from_file(path.c_str()));
  if (!data) return std::nullopt;
  const double longest = std::max(width, height);
  ExifFocal out;
  const std::string make = Text(data.get(), EXIF_TAG_MAKE), model = Text(data.get(), EXIF_TAG_MODEL);
  out.camera = make.empty() ? model : model.empty() ? make : make + " " + model;
  if (auto f35 = Number(data.get(), EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM); f35 && *f35 > 0) {
    out.focal_px = *f35 / 36.0 * longest;
    out.source = "FocalLengthIn35mmFilm";
    return out;
  }
  const auto f_mm = Number(data.get(), EXIF_TAG_FOCAL_LENGTH);
  const auto xres = Number(data.get(), EXIF_TAG_FOCAL_PLANE_X_RESOLUTION);
  if (f_mm && *f_mm > 0 && xres && *xres > 0) {
    // Resolution is in pixels per unit (2 = inch, 3 = cm, 4 = mm) of the
    // image as the camera wrote it (PixelXDimension wide).
    const double unit = Number(data.get(), EXIF_TAG_FOCAL_PLANE_RESOLUTION_UNIT).value_or(2);
    const double mm_per_unit = unit == 3 ? 10.0 : unit == 4 ? 1.0 : 25.4;
    const double exif_width = Number(data.get(), EXIF_TAG_PIXEL_X_DIMENSION).value_or(width);
    if (exif_width > 0) {
      out.focal_px = *f_mm * (*xres / mm_per_unit) * (width / exif_width);
      out.source = "FocalLength+FocalPlaneXResolution";
      if (std::isfinite(out.focal_px) && out.focal_px > 0) return out;
    }
  }
  return std::nullopt;
}

}  // namespace percept::stages
