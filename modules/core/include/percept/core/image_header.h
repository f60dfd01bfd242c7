// Reads the size of an image from its header without decoding the pixels:
// JPEG, PNG, BMP, PNM (PGM/PPM) and TIFF. Also reports a JPEG that is missing
// its end marker (a truncated file).
#pragma once

#include <cstdint>
#include <string>

#include "percept/core/status.h"

namespace percept {

struct ImageHeader {
  std::string format;  // "jpeg", "png", "bmp", "pnm", "tiff"
  uint32_t width = 0;
  uint32_t height = 0;
  int channels = 0;
};

// Errors name the file, the byte offset and what was expected.
StatusOr<ImageHeader> ReadImageHeader(const std::string& path);

// True for the extensions ReadImageHeader understands (case-insensitive).
bool HasImageExtension(const std::string& path);

}  // namespace percept
