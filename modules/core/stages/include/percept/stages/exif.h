// EXIF focal length of an image (via libexif), in pixels of the image's
// longest side, for camera priors.
#pragma once

#include <optional>
#include <string>

namespace percept::stages {

struct ExifFocal {
  double focal_px = 0.0;
  std::string source;  // "FocalLengthIn35mmFilm" or "FocalLength+FocalPlaneXResolution"
  std::string camera;  // "Make Model" when present
};

// Focal length in pixels for an image of width x height, from the 35 mm
// equivalent focal length (f_px = f35 / 36 mm * max(w, h)) or else from the
// focal length and the focal-plane resolution. nullopt when the file has no
// usable EXIF.
std::optional<ExifFocal> ReadExifFocal(const std::string& path, uint32_t width, uint32_t height);

}  // namespace percept::stages
