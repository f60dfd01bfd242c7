// Feature extraction through OpenCV: decoding to 8-bit grey, downscaling,
// detection, spread-out selection, COLMAP pixel convention and descriptor
// quantisation. OpenCV types stay in this file.
#include "percept/features/features.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <new>
#include <numeric>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <utility>
#include <vector>

#include "percept/core/atomic_file.h"
#include "percept/core/strings.h"

namespace percept::features {
namespace {

// Images whose detection size is below this on either side give no features
// (OpenCV's detectors need a few pixels of border; ORB and AKAZE throw on
// 1-pixel images).
constexpr int kMinDetectionSide = 16;

// OpenCV's contrastThreshold is divided by the number of layers per octave
// (3) and applies to intensities in [0, 1]; 0.02 is COLMAP's (VLFeat's) peak
// threshold of 0.02 / 3. OpenCV's default of 0.04 finds about half as many
// keypoints (6243 instead of 21761 on Herz-Jesu-P8 0000.jpg at 3072x2048).
constexpr double kSiftContrastThreshold = 0.02;
constexpr int kSiftOctaveLayers = 3;
constexpr double kSiftEdgeThreshold = 10;
constexpr double kSiftSigma = 1.6;

// ORB: the least number of keypoints asked of cv::ORB, and the most (it
// reserves memory in proportion).
constexpr int kOrbPool = 1 << 17;
constexpr int kMaxOrbRequest = 1 << 24;

// SIFT and RootSIFT descriptors are unit L2-norm vectors quantised as
// min(255, round(512 * v)), COLMAP's FeatureDescriptorsToUnsignedByte; the L2
// distance of two quantised descriptors is 512 times the distance of the
// unit vectors (up to rounding and the rarely reached clamp).
constexpr float kDescriptorQuantisation = 512.0f;

constexpr double kPi = 3.14159265358979323846;

struct NamedType {
  const char* name;
  FeatureType type;
};
constexpr NamedType kTypeNames[] = {{"sift", FeatureType::kSift},
                                    {"rootsift", FeatureType::kRootSift},
                                    {"orb", FeatureType::kOrb},
                                    {"akaze", FeatureType::kAkaze}};

bool IsKnownType(FeatureType type) {
  for (const NamedType& t : kTypeNames) {
    if (t.type == type) return true;
  }
  return false;
}

std::string SizeString(int w, int h) {
  return std::to_string(w) + "x" + std::to_string(h);
}

// The short reason of an OpenCV exception (e.err), not the multi-line what().
std::string CvReason(const cv::Exception& e) {
  return e.err.empty() ? std::string(e.what()) : e.err;
}

// Decodes `bytes` (the contents of `path`) to 8-bit grey: colour is converted
// with OpenCV's luminance weights, alpha is dropped, 16-bit samples are scaled
// by 1/256 and floating-point samples (taken to be in [0, 1]) by 255. The EXIF
// orientation is ignored, as COLMAP does: the result has the size in the
// file's header.
StatusOr<cv::Mat> DecodeToGrey8(const std::string& path,
                                const std::string& bytes) {
  if (bytes.empty())
    return ParseError(path + ": the file is empty, expected an image");
  if (bytes.size() > static_cast<size_t>(std::numeric_limits<int>::max())) {
    return ParseError(path + ": the file has " + std::to_string(bytes.size()) +
                      " bytes, more than the 2 GiB OpenCV decodes");
  }
  cv::Mat decoded;
  try {
    const cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8U,
                         const_cast<char*>(bytes.data()));
    decoded = cv::imdecode(buffer, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return ParseError(path + ": cannot decode the image: " + CvReason(e));
  }
  if (decoded.empty()) {
    return ParseError(path + ": cannot decode the image (" +
                      std::to_string(bytes.size()) +
                      " bytes): not an image format OpenCV reads, or corrupt");
  }
  try {
    const int depth = decoded.depth();
    if (depth != CV_8U && depth != CV_16U && depth != CV_32F &&
        depth != CV_64F) {
      return ParseError(
          path + ": unsupported pixel type (OpenCV depth " +
          std::to_string(depth) +
          "), expected 8- or 16-bit unsigned or floating-point samples");
    }
    cv::Mat image = decoded;
    if (depth == CV_64F) image.convertTo(image, CV_32F);
    cv::Mat grey;
    switch (image.channels()) {
      case 1:
        grey = image;
        break;
      case 2:  // grey + alpha
        cv::extractChannel(image, grey, 0);
        break;
      case 3:
        cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
        break;
      case 4:
        cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
        break;
      default:
        return ParseError(path + ": unsupported image with " +
                          std::to_string(image.channels()) +
                          " channels, expected 1 to 4");
    }
    if (grey.depth() == CV_8U) return grey;
    const double scale = grey.depth() == CV_16U ? 1.0 / 256.0 : 255.0;
    cv::Mat grey8;
    grey.convertTo(grey8, CV_8U, scale);
    return grey8;
  } catch (const cv::Exception& e) {
    return ParseError(
        path + ": cannot convert the image to 8-bit grey: " + CvReason(e));
  }
}

struct Detection {
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;  // one row per keypoint
  double orb_scale_factor = 1.2;
};

// Detects and describes every keypoint; the selection happens afterwards
// (describing all of them is cheaper than OpenCV's detect + compute, which
// builds the scale space twice).
Detection Detect(const cv::Mat& image, const FeatureOptions& options) {
  Detection d;
  switch (options.type) {
    case FeatureType::kSift:
    case FeatureType::kRootSift: {
      // nfeatures 0: OpenCV keeps everything, we select below.
      cv::Ptr<cv::SIFT> sift =
          cv::SIFT::create(0, kSiftOctaveLayers, kSiftContrastThreshold,
                           kSiftEdgeThreshold, kSiftSigma);
      sift->detectAndCompute(image, cv::noArray(), d.keypoints, d.descriptors);
      break;
    }
    case FeatureType::kOrb: {
      // ORB caps its keypoints per pyramid level by Harris score, which
      // concentrates them on the highest-contrast region; with a pool of at
      // least kOrbPool (FAST finds about 15 k corners on a 3072x2048 photo,
      // so the cap rarely binds) our grid selection can spread them.
      const int n = std::max(kOrbPool, options.max_features > kMaxOrbRequest / 2
                                           ? kMaxOrbRequest
                                           : options.max_features * 2);
      cv::Ptr<cv::ORB> orb = cv::ORB::create(n);
      d.orb_scale_factor = orb->getScaleFactor();
      orb->detectAndCompute(image, cv::noArray(), d.keypoints, d.descriptors);
      break;
    }
    case FeatureType::kAkaze: {
      cv::Ptr<cv::AKAZE> akaze =
          cv::AKAZE::create();  // MLDB, 486 bits (61 bytes)
      akaze->detectAndCompute(image, cv::noArray(), d.keypoints, d.descriptors);
      break;
    }
  }
  return d;
}

// OpenCV packs a SIFT keypoint's octave and layer as octave | layer << 8,
// the octave as a signed byte (-1 is the upsampled one).
int SiftOctave(const cv::KeyPoint& kp) {
  const int octave = kp.octave & 255;
  return octave >= 128 ? octave - 256 : octave;
}

// The DoG level of an OpenCV SIFT keypoint, larger for coarser: its octave
// and layer (1-3).
int SiftLevel(const cv::KeyPoint& kp) {
  return SiftOctave(kp) * 256 + ((kp.octave >> 8) & 255);
}

// Keeps the keypoints of the first `octaves` octaves of OpenCV's SIFT
// pyramid, counted from its upsampled octave -1 (VLFeat's num_octaves with
// first_octave -1, as COLMAP runs it).
void KeepSiftOctaves(int octaves, Detection* d) {
  std::vector<cv::KeyPoint> kept;
  cv::Mat descriptors;
  for (size_t i = 0; i < d->keypoints.size(); ++i) {
    if (SiftOctave(d->keypoints[i]) > octaves - 2) continue;
    kept.push_back(d->keypoints[i]);
    descriptors.push_back(d->descriptors.row(static_cast<int>(i)));
  }
  d->keypoints = std::move(kept);
  d->descriptors = descriptors;
}

// The offset to add to an OpenCV keypoint coordinate to get the position of
// the feature in OpenCV's pixel-centre convention of the detection image:
// - SIFT (OpenCV 4.6) doubles the image with a centre-aligned bilinear resize
//   and halves the coordinates back without the matching half-pixel shift, so
//   every keypoint is reported 0.25 px too far right and down;
// - ORB detects on a pyramid of centre-aligned resizes by 1.2^level and
//   multiplies the coordinates by 1.2^level, which misses 0.5 * (s - 1);
// - AKAZE maps its octaves back correctly.
// Measured on synthetic Gaussian blobs (see tests/features/extraction_test.cc).
float ConventionOffset(FeatureType type, const cv::KeyPoint& kp,
                       double orb_scale_factor) {
  switch (type) {
    case FeatureType::kSift:
    case FeatureType::kRootSift:
      return -0.25f;
    case FeatureType::kOrb: {
      const int level = std::max(0, kp.octave);
      return static_cast<float>(0.5 *
                                (std::pow(orb_scale_factor, level) - 1.0));
    }
    case FeatureType::kAkaze:
      return 0.0f;
  }
  return 0.0f;
}

// Keypoint selection: rank by scale or response (ties broken by the other,
// then position and angle and index so that the order is total). OpenCV's
// SIFT repeats a keypoint once per dominant orientation; those repeats are
// one location (they are adjacent in the ranking), and max_features counts
// locations, each keeping at most max_orientations of its orientations (the
// first by angle), as COLMAP's max_num_features and max_num_orientations do.
// Without the spread, the first max_features locations are kept. With it,
// the locations are bucketed into a grid of about max_features / 4 square
// cells, then the best of every cell is taken, the second best of every
// cell, ... (round-robin, best first inside a round) until max_features.
// kScaleLevels (SIFT) ranks by DoG level first, coarsest first, and keeps
// whole levels: COLMAP keeps levels from the coarsest until max_num_features
// is exceeded, so its sets hold more than max_num_features locations
// (10223 on Sceaux Castle's 100_7100.JPG at 8192); SIFT only. Returns
// indices in selection order.
std::vector<int> SelectKeypoints(const std::vector<cv::KeyPoint>& kps, int width,
                                 int height, int max_features, int max_orientations,
                                 FeatureSelection selection) {
  const int n = static_cast<int>(kps.size());
  std::vector<int> rank_order(static_cast<size_t>(n));
  std::iota(rank_order.begin(), rank_order.end(), 0);
  const bool by_scale = selection != FeatureSelection::kResponseSpread;
  const bool by_level = selection == FeatureSelection::kScaleLevels;
  std::sort(rank_order.begin(), rank_order.end(), [&kps, by_scale, by_level](int a, int b) {
    const cv::KeyPoint& ka = kps[static_cast<size_t>(a)];
    const cv::KeyPoint& kb = kps[static_cast<size_t>(b)];
    if (by_level && SiftLevel(ka) != SiftLevel(kb)) return SiftLevel(ka) > SiftLevel(kb);
    if (by_scale && ka.size != kb.size) return ka.size > kb.size;
    if (ka.response != kb.response) return ka.response > kb.response;
    if (ka.size != kb.size) return ka.size > kb.size;
    if (ka.pt.y != kb.pt.y) return ka.pt.y < kb.pt.y;
    if (ka.pt.x != kb.pt.x) return ka.pt.x < kb.pt.x;
    if (ka.angle != kb.angle) return ka.angle < kb.angle;
    return a < b;
  });

  // Locations: [start, start + count) ranges of rank_order.
  struct Location {
    int start;
    int count;
  };
  std::vector<Location> locations;
  for (int i = 0; i < n; ++i) {
    const cv::KeyPoint& kp = kps[static_cast<size_t>(rank_order[static_cast<size_t>(i)])];
    if (!locations.empty()) {
      Location& last = locations.back();
      const cv::KeyPoint& prev =
          kps[static_cast<size_t>(rank_order[static_cast<size_t>(last.start)])];
      if (kp.pt == prev.pt && kp.size == prev.size && kp.response == prev.response &&
          kp.octave == prev.octave) {
        ++last.count;
        continue;
      }
    }
    locations.push_back({i, 1});
  }
  const int m = static_cast<int>(locations.size());
  int keep = std::min(m, max_features);
  if (by_level) {
    // Whole levels: the level of the last location kept is kept entirely.
    const auto level_of = [&](int l) {
      return SiftLevel(kps[static_cast<size_t>(
          rank_order[static_cast<size_t>(locations[static_cast<size_t>(l)].start)])]);
    };
    while (keep > 0 && keep < m && level_of(keep) == level_of(keep - 1)) ++keep;
  }

  // order: indices into `locations`, in selection order.
  std::vector<int> order(static_cast<size_t>(m));
  std::iota(order.begin(), order.end(), 0);
  if (selection == FeatureSelection::kScaleSpread ||
      selection == FeatureSelection::kResponseSpread) {
    const double cells = std::max(1.0, std::floor(max_features / 4.0));
    const double cell = std::sqrt(static_cast<double>(width) * height / cells);
    const int nx = std::max(1, static_cast<int>(std::ceil(width / cell)));
    const int ny = std::max(1, static_cast<int>(std::ceil(height / cell)));
    std::vector<int> taken(static_cast<size_t>(nx) * static_cast<size_t>(ny), 0);
    // round[l]: how many better locations share the cell of location l.
    std::vector<int> round(static_cast<size_t>(m));
    for (int l = 0; l < m; ++l) {
      const cv::KeyPoint& kp = kps[static_cast<size_t>(
          rank_order[static_cast<size_t>(locations[static_cast<size_t>(l)].start)])];
      const int cx = std::clamp(static_cast<int>(std::floor(kp.pt.x / cell)), 0, nx - 1);
      const int cy = std::clamp(static_cast<int>(std::floor(kp.pt.y / cell)), 0, ny - 1);
      round[static_cast<size_t>(l)] = taken[static_cast<size_t>(cy) * nx + cx]++;
    }
    std::stable_sort(order.begin(), order.end(), [&round](int a, int b) {
      return round[static_cast<size_t>(a)] < round[static_cast<size_t>(b)];
    });
  }
  std::vector<int> selected;
  selected.reserve(static_cast<size_t>(keep));
  for (int k = 0; k < keep; ++k) {
    const Location& loc = locations[static_cast<size_t>(order[static_cast<size_t>(k)])];
    const int take = std::min(loc.count, max_orientations);
    for (int j = 0; j < take; ++j) {
      selected.push_back(rank_order[static_cast<size_t>(loc.start + j)]);
    }
  }
  return selected;
}

// Row `src_row` of OpenCV's descriptors as our bytes.
void QuantiseDescriptor(FeatureType type, const cv::Mat& desc, int src_row,
                        uint8_t* out) {
  const int cols = desc.cols;
  switch (type) {
    case FeatureType::kSift: {
      // OpenCV's float SIFT descriptors already hold min(255, round(512 * v))
      // of the unit vector; round and clamp defensively.
      const float* v = desc.ptr<float>(src_row);
      for (int k = 0; k < cols; ++k) out[k] = cv::saturate_cast<uint8_t>(v[k]);
      break;
    }
    case FeatureType::kRootSift: {
      // RootSIFT (Arandjelovic & Zisserman 2012): L1-normalise, square root;
      // the result has unit L2 norm and is quantised like SIFT.
      const float* v = desc.ptr<float>(src_row);
      double l1 = 0;
      for (int k = 0; k < cols; ++k) l1 += std::max(0.0f, v[k]);
      if (l1 <= 0) {
        std::fill(out, out + cols, uint8_t{0});
        break;
      }
      const double inv = 1.0 / l1;
      for (int k = 0; k < cols; ++k) {
        const double r = std::sqrt(std::max(0.0f, v[k]) * inv);
        out[k] = cv::saturate_cast<uint8_t>(kDescriptorQuantisation * r);
      }
      break;
    }
    case FeatureType::kOrb:
    case FeatureType::kAkaze: {
      const uint8_t* v = desc.ptr<uint8_t>(src_row);
      std::copy(v, v + cols, out);
      break;
    }
  }
}

StatusOr<FeatureSet> ExtractFromGrey(const std::string& path,
                                     const cv::Mat& grey,
                                     const FeatureOptions& options) {
  FeatureSet set;
  set.type = options.type;
  set.image_width = static_cast<uint32_t>(grey.cols);
  set.image_height = static_cast<uint32_t>(grey.rows);
  const int bytes = static_cast<int>(DescriptorBytes(options.type));
  set.descriptors.resize(0, bytes);

  // Detection size: the longest side at most max_image_size.
  cv::Mat detect = grey;
  const int longest = std::max(grey.cols, grey.rows);
  if (longest > options.max_image_size) {
    const double s = static_cast<double>(options.max_image_size) / longest;
    const int dw = std::max(1, static_cast<int>(std::lround(grey.cols * s)));
    const int dh = std::max(1, static_cast<int>(std::lround(grey.rows * s)));
    cv::resize(grey, detect, cv::Size(dw, dh), 0, 0, cv::INTER_AREA);
  }
  if (detect.cols < kMinDetectionSide || detect.rows < kMinDetectionSide)
    return set;
  // Original pixels per detection pixel, per axis (exact for the rounded size).
  const double sx = static_cast<double>(grey.cols) / detect.cols;
  const double sy = static_cast<double>(grey.rows) / detect.rows;

  Detection d = Detect(detect, options);
  if (options.sift_octaves > 0 && !IsBinaryDescriptor(options.type)) {
    KeepSiftOctaves(options.sift_octaves, &d);
  }
  if (d.keypoints.empty()) return set;
  if (d.descriptors.rows != static_cast<int>(d.keypoints.size()) ||
      d.descriptors.cols != bytes ||
      d.descriptors.depth() !=
          (IsBinaryDescriptor(options.type) ? CV_8U : CV_32F)) {
    return Internal(path + ": OpenCV returned " +
                    std::to_string(d.keypoints.size()) + " keypoints with " +
                    SizeString(d.descriptors.cols, d.descriptors.rows) +
                    " descriptors of depth " +
                    std::to_string(d.descriptors.depth()) + ", expected " +
                    std::to_string(bytes) + " columns per keypoint");
  }

  const std::vector<int> selected =
      SelectKeypoints(d.keypoints, detect.cols, detect.rows, options.max_features,
                      options.max_orientations,
                      // ORB and AKAZE have no DoG levels: they keep the
                      // scale-spread rule.
                      options.selection == FeatureSelection::kScaleLevels &&
                              IsBinaryDescriptor(options.type)
                          ? FeatureSelection::kScaleSpread
                          : options.selection);
  set.keypoints.resize(selected.size());
  set.descriptors.resize(static_cast<Eigen::Index>(selected.size()), bytes);
  const double scale_factor = std::sqrt(sx * sy);
  for (size_t i = 0; i < selected.size(); ++i) {
    const cv::KeyPoint& kp = d.keypoints[static_cast<size_t>(selected[i])];
    const float offset = ConventionOffset(options.type, kp, d.orb_scale_factor);
    Keypoint& out = set.keypoints[i];
    // Pixel-centre convention (OpenCV: top-left centre at 0) to COLMAP's
    // (0.5), then detection pixels to original pixels.
    out.x = static_cast<float>((kp.pt.x + offset + 0.5) * sx);
    out.y = static_cast<float>((kp.pt.y + offset + 0.5) * sy);
    out.scale = static_cast<float>(0.5 * kp.size * scale_factor);
    out.orientation =
        kp.angle >= 0 ? static_cast<float>(kp.angle * (kPi / 180.0)) : 0.0f;
    out.response = kp.response;
    QuantiseDescriptor(
        options.type, d.descriptors, selected[i],
        set.descriptors.data() + static_cast<Eigen::Index>(i) * bytes);
  }
  return set;
}

}  // namespace

const char* FeatureTypeName(FeatureType type) {
  for (const NamedType& t : kTypeNames) {
    if (t.type == type) return t.name;
  }
  return "unknown";
}

namespace {
struct NamedSelection {
  const char* name;
  FeatureSelection selection;
};
constexpr NamedSelection kSelectionNames[] = {
    {"scale_spread", FeatureSelection::kScaleSpread},
    {"scale", FeatureSelection::kScale},
    {"response_spread", FeatureSelection::kResponseSpread},
    {"scale_levels", FeatureSelection::kScaleLevels}};
}  // namespace

const char* FeatureSelectionName(FeatureSelection s) {
  for (const NamedSelection& n : kSelectionNames) {
    if (n.selection == s) return n.name;
  }
  return "unknown";
}

StatusOr<FeatureSelection> FeatureSelectionFromName(const std::string& name) {
  std::vector<std::string> names;
  for (const NamedSelection& n : kSelectionNames) {
    if (name == n.name) return n.selection;
    names.push_back(n.name);
  }
  return InvalidArgument("unknown keypoint selection '" + name + "', expected one of " +
                         Join(names, ", "));
}

StatusOr<FeatureType> FeatureTypeFromName(const std::string& name) {
  const std::string lower = ToLower(name);
  std::vector<std::string> names;
  for (const NamedType& t : kTypeNames) {
    if (lower == t.name) return t.type;
    names.push_back(t.name);
  }
  std::string message = "unknown feature type '" + name +
                        "', expected one of " + Join(names, ", ");
  const std::string near = ClosestMatch(lower, names);
  if (!near.empty()) message += " (did you mean '" + near + "'?)";
  return InvalidArgument(message);
}

bool IsBinaryDescriptor(FeatureType type) {
  return type == FeatureType::kOrb || type == FeatureType::kAkaze;
}

size_t DescriptorBytes(FeatureType type) {
  switch (type) {
    case FeatureType::kSift:
    case FeatureType::kRootSift:
      return 128;
    case FeatureType::kOrb:
      return 32;
    case FeatureType::kAkaze:
      return 61;
  }
  return 0;
}

Status FeatureOptions::Check() const {
  if (!IsKnownType(type)) {
    return InvalidArgument("feature type: unknown value " +
                           std::to_string(static_cast<int>(type)));
  }
  if (max_features < 1) {
    return InvalidArgument("max_features: expected at least 1, got " +
                           std::to_string(max_features));
  }
  if (max_orientations < 1) {
    return InvalidArgument("max_orientations: expected at least 1, got " +
                           std::to_string(max_orientations));
  }
  if (sift_octaves < 0) {
    return InvalidArgument("sift_octaves: expected 0 (all) or more, got " +
                           std::to_string(sift_octaves));
  }
  if (max_image_size < kMinDetectionSide) {
    return InvalidArgument("max_image_size: expected at least " +
                           std::to_string(kMinDetectionSide) + ", got " +
                           std::to_string(max_image_size));
  }
  return Status::Ok();
}

StatusOr<FeatureSet> ExtractFeatures(const std::string& image_path,
                                     const FeatureOptions& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  cv::Mat grey;
  {
    // The encoded bytes and the decoded colour image are released before
    // detection, which needs far more memory.
    PERCEPT_ASSIGN_OR_RETURN(const std::string bytes, ReadFile(image_path));
    PERCEPT_ASSIGN_OR_RETURN(grey, DecodeToGrey8(image_path, bytes));
  }
  try {
    return ExtractFromGrey(image_path, grey, options);
  } catch (const cv::Exception& e) {
    return Internal(image_path + ": " + FeatureTypeName(options.type) +
                    " extraction failed on the " +
                    SizeString(grey.cols, grey.rows) +
                    " image: " + CvReason(e));
  } catch (const std::bad_alloc&) {
    return FailedPrecondition(
        image_path + ": out of memory extracting " +
        FeatureTypeName(options.type) + " features from the " +
        SizeString(grey.cols, grey.rows) + " image (needs about " +
        std::to_string(EstimateExtractionMemory(
                           static_cast<uint32_t>(grey.cols),
                           static_cast<uint32_t>(grey.rows), options) >>
                       20) +
        " MiB)");
  }
}

// The bound, in bytes, as a sum of the phases' peaks (N original pixels, P
// detection pixels after downscaling to max_image_size):
// - decoding: the encoded file (at most 8 bytes/pixel: 16-bit RGBA stored
//   raw), the decoded image (at most 8 bytes/pixel) and its grey conversion
//   (2 bytes/pixel): 18 N;
// - detection, on the 8-bit grey image (N) and its downscaled copy (P):
//   * SIFT/RootSIFT: OpenCV doubles the image (4P pixels) and keeps per octave
//     6 Gaussian and 5 DoG float images, 44 bytes per pixel of the octave,
//     summed over octaves (factor 4/3): 4P * 44 * 4/3 = 235P; keypoints with
//     their float descriptors (OpenCV describes all of them before we
//     select), at most one per 16 detection pixels at 640 bytes each: 40P;
//     and a margin for OpenCV's temporaries: 300P in all. Measured peak RSS
//     above an idle process (tests/features/memory_test.cc): 1428 MiB for
//     Herz-Jesu 0000.jpg at 3072x2048 (bound 1838 MiB), 371 MiB for blurred
//     noise at 1536x1024, about 67 k keypoints (bound 477 MiB).
//   * ORB: 8-level 8-bit pyramid with borders and its blurred copy, FAST
//     candidates and Harris scores: 48P (measured 32 MiB, about 20P, on
//     blurred noise at 1536x1024).
//   * AKAZE: the nonlinear scale space (4 octaves x 4 sublevels of several
//     float images) and keypoints: 170P (measured 153 MiB, about 100P, on
//     blurred noise at 1536x1024).
// - the result: up to max_features x max_orientations keypoints and
//   descriptors, twice (OpenCV's and ours); twice that again for
//   kScaleLevels, whose whole-level rounding kept 1.0-1.6 x max_features
//   locations on Herz-Jesu and Sceaux Castle at 8192 (measured, not a bound:
//   a level can be larger on other images).
size_t EstimateExtractionMemory(uint32_t width, uint32_t height,
                                const FeatureOptions& options) {
  const double n = static_cast<double>(width) * height;
  double p = n;
  const uint32_t longest = std::max(width, height);
  if (options.max_image_size > 0 &&
      longest > static_cast<uint32_t>(options.max_image_size)) {
    const double s = static_cast<double>(options.max_image_size) / longest;
    p = std::ceil(width * s + 0.5) * std::ceil(height * s + 0.5);
  }
  double per_detection_pixel = 0;
  switch (options.type) {
    case FeatureType::kSift:
    case FeatureType::kRootSift:
      per_detection_pixel = 300;
      break;
    case FeatureType::kOrb:
      per_detection_pixel = 48;
      break;
    case FeatureType::kAkaze:
      per_detection_pixel = 170;
      break;
  }
  const double decode = 18 * n;
  const double detect = n + p + per_detection_pixel * p;
  const double level_rounding =
      options.selection == FeatureSelection::kScaleLevels ? 2.0 : 1.0;
  const double result = 2.0 * level_rounding * std::max(0, options.max_features) *
                        std::max(1, options.max_orientations) *
                        (sizeof(cv::KeyPoint) + sizeof(Keypoint) + 4.0 * 128);
  // Fixed overhead: OpenCV's per-thread buffers and small allocations.
  const double fixed = 16.0 * (1 << 20);
  return static_cast<size_t>(std::max(decode, detect) + result + fixed);
}

}  // namespace percept::features
