// Exact COLMAP model I/O (cameras, images, points3D; text and binary), as
// written by COLMAP 3.8. Text is written with 17 significant digits, as COLMAP
// does, so a model COLMAP wrote is reproduced byte for byte. Errors name the
// file and the line:col (text) or byte offset (binary) and what was expected.
#pragma once

#include <string>

#include "percept/core/reconstruction.h"
#include "percept/core/status.h"

namespace percept {

enum class ColmapFormat { kText, kBinary };

// Reads DIR/{cameras,images,points3D}.{txt,bin}. With `format` unset the
// format is detected from which files exist (binary preferred, as COLMAP).
StatusOr<Reconstruction> ReadColmapModel(const std::string& dir);
StatusOr<Reconstruction> ReadColmapModel(const std::string& dir, ColmapFormat format);

// Writes the three files atomically (each to a temporary file, then renamed).
// Creates DIR if needed.
Status WriteColmapModel(const Reconstruction& rec, const std::string& dir,
                        ColmapFormat format);

// Single-file readers/writers, for tests and tools.
Status ReadCamerasText(const std::string& path, Reconstruction* rec);
Status ReadImagesText(const std::string& path, Reconstruction* rec);
Status ReadPoints3DText(const std::string& path, Reconstruction* rec);
Status ReadCamerasBinary(const std::string& path, Reconstruction* rec);
Status ReadImagesBinary(const std::string& path, Reconstruction* rec);
Status ReadPoints3DBinary(const std::string& path, Reconstruction* rec);

std::string CamerasText(const Reconstruction& rec);
std::string ImagesText(const Reconstruction& rec);
std::string Points3DText(const Reconstruction& rec);
std::string CamerasBinary(const Reconstruction& rec);
std::string ImagesBinary(const Reconstruction& rec);
std::string Points3DBinary(const Reconstruction& rec);

}  // namespace percept
