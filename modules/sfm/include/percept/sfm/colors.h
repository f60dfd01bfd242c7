// Point colours from the images: the mean RGB over each point's track,
// sampled at the observed pixel (bilinear). Images are read one at a time.
#pragma once

#include <map>
#include <string>

#include "percept/core/reconstruction.h"
#include "percept/core/status.h"

namespace percept::sfm {

// image_paths: the file of every registered image. An image that cannot be
// read is an error naming the file.
Status ColorPoints(const std::map<ImageId, std::string>& image_paths, Reconstruction* rec);

}  // namespace percept::sfm
