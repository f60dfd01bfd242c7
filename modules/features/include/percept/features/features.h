// Feature extraction: SIFT (default), RootSIFT, ORB and AKAZE through OpenCV,
// behind an Eigen/std-only interface. Keypoints are reported in the original
// image's pixels with COLMAP's convention (the centre of the top-left pixel is
// (0.5, 0.5)), whatever downscaling was used for detection.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "percept/core/status.h"

namespace percept::features {

enum class FeatureType : uint8_t { kSift = 0, kRootSift = 1, kOrb = 2, kAkaze = 3 };

const char* FeatureTypeName(FeatureType type);  // "sift", "rootsift", "orb", "akaze"
StatusOr<FeatureType> FeatureTypeFromName(const std::string& name);
// Binary descriptors are compared by Hamming distance, others by L2.
bool IsBinaryDescriptor(FeatureType type);
// Bytes per descriptor: 128 (SIFT, RootSIFT), 32 (ORB), 61 (AKAZE, 486 bits).
size_t DescriptorBytes(FeatureType type);

// Which max_features keypoint locations to keep when the detector finds more.
// Measured on the first 3 Sceaux Castle images (RootSIFT, max_features 8192,
// verified inliers of pairs 1-2 / 1-3 / 2-3): kScaleSpread 1763 / 1084 /
// 2501, kScale 2369 / 1451 / 3150, kScaleLevels 2574 / 1467 / 3239 (about
// 11700 features per image), COLMAP 3.8 2693 / 1569 / 3540 (about 11200).
enum class FeatureSelection : uint8_t {
  // Largest scale first, taken round-robin over a grid of about
  // max_features / 4 cells so that every part of the image keeps some. Cells
  // with few keypoints give up their small, poorly matched ones early.
  kScaleSpread = 0,
  // Largest scale first, no spatial spread.
  kScale = 1,
  // Strongest detector response first, with the grid spread.
  kResponseSpread = 2,
  // The default. SIFT: COLMAP's rule, whole DoG levels from the coarsest
  // until more than max_features locations are kept (so usually more than
  // max_features); ORB, AKAZE: kScaleSpread.
  kScaleLevels = 3,
};
const char* FeatureSelectionName(FeatureSelection s);  // "scale_levels", "scale", "scale_spread", "response_spread"
StatusOr<FeatureSelection> FeatureSelectionFromName(const std::string& name);

struct FeatureOptions {
  FeatureType type = FeatureType::kSift;
  // How many keypoint locations to keep (see selection; the default,
  // kScaleLevels, rounds up to whole DoG levels). As in COLMAP, a location
  // with several dominant orientations (SIFT) gives one feature per
  // orientation, up to max_orientations: about 1.17 features per location on
  // photographs.
  int max_features = 8192;
  int max_orientations = 2;    // per SIFT location (COLMAP's max_num_orientations)
  int max_image_size = 3200;   // longest side for detection; larger images are downscaled
  FeatureSelection selection = FeatureSelection::kScaleLevels;
  // SIFT/RootSIFT: keep only the first N octaves of the pyramid, counted from
  // the upsampled one (COLMAP runs 4); 0 keeps all. Fewer octaves drop the
  // coarse, poorly localised keypoints: on Herz-Jesu with K, 4 octaves gave
  // a median centre error of 3.54 mm (all: 3.47), 3 gave 3.30 mm, at fewer
  // verified inliers per pair (Sceaux: 622 and 543 against 653).
  int sift_octaves = 0;
  Status Check() const;
};

struct Keypoint {
  float x = 0, y = 0;          // original-image pixels, COLMAP convention
  float scale = 0;             // in original-image pixels: half of OpenCV's
                               // KeyPoint::size (for SIFT the Gaussian sigma,
                               // as COLMAP reports it)
  float orientation = 0;       // radians (OpenCV's angle; 0 when it has none)
  float response = 0;          // the detector's score (larger is stronger)
};

// Descriptors are one row per keypoint, as bytes: SIFT and RootSIFT are
// quantised to uint8 (as COLMAP stores them) and compared by L2; ORB and
// AKAZE are bit strings compared by Hamming distance. SIFT and RootSIFT rows
// are unit L2-norm vectors v stored as min(255, round(512 v)), so L2 distances
// of rows are 512 times those of the unit vectors.
using DescriptorMatrix = Eigen::Matrix<uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct FeatureSet {
  FeatureType type = FeatureType::kSift;
  uint32_t image_width = 0, image_height = 0;
  std::vector<Keypoint> keypoints;
  DescriptorMatrix descriptors;  // keypoints.size() rows
  size_t size() const { return keypoints.size(); }
};

// Reads the image (any format OpenCV reads: 8/16-bit, grey, colour, alpha),
// converts to 8-bit grey, downscales to max_image_size, detects and describes.
// Errors name the file. A blank image gives an empty FeatureSet, not an error
// (so does an image under 16 pixels on a side at detection size). At most
// max_features keypoint locations are kept, by options.selection, in selection order. Deterministic, whatever the
// thread count. Uses OpenCV's global thread count (cv::setNumThreads) inside
// one image.
StatusOr<FeatureSet> ExtractFeatures(const std::string& image_path, const FeatureOptions& options);

// An upper bound of the peak memory (bytes) ExtractFeatures needs for a
// width x height image, used to bound parallelism.
size_t EstimateExtractionMemory(uint32_t width, uint32_t height, const FeatureOptions& options);

// The per-image artifact: a compact binary file with a versioned header
// ("PFEAT", version, type, sizes, counts, then keypoints and descriptors).
// Written atomically. Reading checks the header and sizes and names the file
// and byte offset on error.
Status WriteFeatures(const FeatureSet& features, const std::string& path);
StatusOr<FeatureSet> ReadFeatures(const std::string& path);

}  // namespace percept::features
