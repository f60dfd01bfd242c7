// The features and matches artifacts: compact little-endian binary files with
// a magic, a version and counts that are checked against the file size before
// anything is allocated. Every error names the file, the byte offset, what was
// expected there and the file size.
//
// features (.pfeat), version 1:
//   "PFEAT\0"  uint32 version  uint8 type  uint32 width  uint32 height
//   uint64 count  uint32 descriptor_bytes                      (31 bytes)
//   count x {float32 x, y, scale, orientation, response}       (20 bytes each)
//   count x descriptor_bytes descriptor bytes (row-major)
// matches, version 1:
//   "PMTCH\0"  uint32 version  uint64 pair_count               (18 bytes)
//   pair_count x {uint32 image1, uint32 image2, uint64 n, n x {uint32 idx1,
//   uint32 idx2}}
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "percept/core/atomic_file.h"
#include "percept/core/status.h"
#include "percept/features/features.h"
#include "percept/features/matching.h"

namespace percept::features {
namespace {

constexpr char kFeaturesMagic[6] = {'P', 'F', 'E', 'A', 'T', '\0'};
constexpr char kMatchesMagic[6] = {'P', 'M', 'T', 'C', 'H', '\0'};
constexpr uint32_t kFeaturesVersion = 1;
constexpr uint32_t kMatchesVersion = 1;
constexpr size_t kKeypointBytes = 5 * sizeof(float);
constexpr size_t kPairHeaderBytes = 4 + 4 + 8;
constexpr size_t kMatchBytes = 4 + 4;

class Writer {
 public:
  explicit Writer(size_t reserve) { data_.reserve(reserve); }
  void Bytes(const void* p, size_t n) {
    data_.append(static_cast<const char*>(p), n);
  }
  void U8(uint8_t v) { data_.push_back(static_cast<char>(v)); }
  void U32(uint32_t v) { LE(v, 4); }
  void U64(uint64_t v) { LE(v, 8); }
  void F32(float v) {
    uint32_t bits;
    std::memcpy(&bits, &v, sizeof(bits));
    LE(bits, 4);
  }
  const std::string& data() const { return data_; }

 private:
  void LE(uint64_t v, int n) {
    for (int i = 0; i < n; ++i)
      data_.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
  }
  std::string data_;
};

// Bytes as shown in a message: printable ASCII as is, others as \xNN.
std::string Printable(std::string_view bytes) {
  static const char kHex[] = "0123456789abcdef";
  std::string out;
  for (char c : bytes) {
    const auto u = static_cast<unsigned char>(c);
    if (u >= 0x20 && u < 0x7f && u != '\\' && u != '"') {
      out.push_back(c);
    } else {
      out += "\\x";
      out.push_back(kHex[u >> 4]);
      out.push_back(kHex[u & 15]);
    }
  }
  return out;
}

class Reader {
 public:
  Reader(const std::string& path, const std::string& data)
      : path_(path), data_(data) {}

  size_t offset() const { return offset_; }
  size_t remaining() const { return data_.size() - offset_; }

  Status ErrorAt(size_t at, const std::string& message) const {
    return ParseError(path_ + ": byte " + std::to_string(at) + ": " + message +
                      " (file has " + std::to_string(data_.size()) + " bytes)");
  }

  Status Need(size_t n, const std::string& what) const {
    if (remaining() >= n) return Status::Ok();
    return ErrorAt(
        offset_, "expected " + std::to_string(n) + " bytes for " + what +
                     ", got " +
                     (remaining() == 0 ? std::string("the end of the file")
                                       : "only " + std::to_string(remaining()) +
                                             " before the end of the file"));
  }

  Status Magic(const char (&magic)[6], const char* kind) {
    const std::string_view expected(magic, 6);
    const std::string_view got(data_.data(), std::min<size_t>(6, data_.size()));
    if (got != expected) {
      return ErrorAt(0, "expected the magic \"" + Printable(expected) +
                            "\" of a " + kind + " file, got \"" +
                            Printable(got) + "\"" +
                            (got.size() < 6 ? " and the end of the file" : ""));
    }
    offset_ = 6;
    return Status::Ok();
  }

  // Checks that `count` records of `record_bytes` each fit in what follows;
  // `count_at` is where the count was read.
  Status FitCount(uint64_t count, size_t record_bytes, size_t count_at,
                  const std::string& what) const {
    if (count <= remaining() / record_bytes) return Status::Ok();
    return ErrorAt(count_at,
                   "expected a count of " + what + " that fits in the " +
                       std::to_string(remaining()) + " bytes that follow (" +
                       std::to_string(record_bytes) + " bytes each), got " +
                       std::to_string(count) +
                       ": the file is truncated or the count is corrupt");
  }

  Status End(const std::string& after) const {
    if (remaining() == 0) return Status::Ok();
    return ErrorAt(offset_, "expected the end of the file after " + after +
                                ", got " + std::to_string(remaining()) +
                                " more bytes");
  }

  // Unchecked reads: call Need() or FitCount() first.
  uint64_t LE(int n) {
    uint64_t v = 0;
    for (int i = n - 1; i >= 0; --i) {
      v = (v << 8) |
          static_cast<unsigned char>(data_[offset_ + static_cast<size_t>(i)]);
    }
    offset_ += static_cast<size_t>(n);
    return v;
  }
  uint8_t U8() { return static_cast<uint8_t>(LE(1)); }
  uint32_t U32() { return static_cast<uint32_t>(LE(4)); }
  uint64_t U64() { return LE(8); }
  float F32() {
    const auto bits = static_cast<uint32_t>(LE(4));
    float v;
    std::memcpy(&v, &bits, sizeof(v));
    return v;
  }
  void Bytes(void* out, size_t n) {
    if (n > 0) std::memcpy(out, data_.data() + offset_, n);
    offset_ += n;
  }

 private:
  const std::string& path_;
  const std::string& data_;
  size_t offset_ = 0;
};

}  // namespace

Status WriteFeatures(const FeatureSet& features, const std::string& path) {
  const size_t bytes = DescriptorBytes(features.type);
  if (bytes == 0) {
    return InvalidArgument(path + ": cannot write features of unknown type " +
                           std::to_string(static_cast<int>(features.type)));
  }
  const size_t n = features.keypoints.size();
  const bool consistent =
      static_cast<size_t>(features.descriptors.rows()) == n &&
      (static_cast<size_t>(features.descriptors.cols()) == bytes || n == 0);
  if (!consistent) {
    return InvalidArgument(path + ": cannot write " + std::to_string(n) + " " +
                           FeatureTypeName(features.type) +
                           " keypoints with a " +
                           std::to_string(features.descriptors.rows()) + "x" +
                           std::to_string(features.descriptors.cols()) +
                           " descriptor matrix, expected " + std::to_string(n) +
                           "x" + std::to_string(bytes));
  }
  Writer w(31 + n * (kKeypointBytes + bytes));
  w.Bytes(kFeaturesMagic, sizeof(kFeaturesMagic));
  w.U32(kFeaturesVersion);
  w.U8(static_cast<uint8_t>(features.type));
  w.U32(features.image_width);
  w.U32(features.image_height);
  w.U64(n);
  w.U32(static_cast<uint32_t>(bytes));
  for (const Keypoint& k : features.keypoints) {
    w.F32(k.x);
    w.F32(k.y);
    w.F32(k.scale);
    w.F32(k.orientation);
    w.F32(k.response);
  }
  if (n > 0) w.Bytes(features.descriptors.data(), n * bytes);
  return WriteFileAtomic(path, w.data());
}

StatusOr<FeatureSet> ReadFeatures(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(const std::string data, ReadFile(path));
  Reader r(path, data);
  PERCEPT_RETURN_IF_ERROR(r.Magic(kFeaturesMagic, "percept features"));
  PERCEPT_RETURN_IF_ERROR(r.Need(4, "the format version"));
  const size_t version_at = r.offset();
  const uint32_t version = r.U32();
  if (version != kFeaturesVersion) {
    return r.ErrorAt(version_at, "expected format version " +
                                     std::to_string(kFeaturesVersion) +
                                     ", got " + std::to_string(version));
  }
  PERCEPT_RETURN_IF_ERROR(r.Need(1, "the feature type"));
  const size_t type_at = r.offset();
  const uint8_t type_code = r.U8();
  if (type_code > static_cast<uint8_t>(FeatureType::kAkaze)) {
    return r.ErrorAt(
        type_at,
        "expected a feature type 0-3 (sift, rootsift, orb, akaze), got " +
            std::to_string(type_code));
  }
  FeatureSet set;
  set.type = static_cast<FeatureType>(type_code);
  PERCEPT_RETURN_IF_ERROR(
      r.Need(4 + 4 + 8 + 4, "the image size, count and descriptor size"));
  set.image_width = r.U32();
  set.image_height = r.U32();
  const size_t count_at = r.offset();
  const uint64_t count = r.U64();
  const size_t bytes_at = r.offset();
  const uint32_t bytes = r.U32();
  if (bytes != DescriptorBytes(set.type)) {
    return r.ErrorAt(bytes_at,
                     "expected " + std::to_string(DescriptorBytes(set.type)) +
                         " descriptor bytes for " + FeatureTypeName(set.type) +
                         " features, got " + std::to_string(bytes));
  }
  // The count is checked against the file size before any allocation.
  PERCEPT_RETURN_IF_ERROR(r.FitCount(count, kKeypointBytes + bytes, count_at,
                                     "keypoints and descriptors"));
  const auto n = static_cast<size_t>(count);
  set.keypoints.resize(n);
  static const char* const kFields[] = {"x", "y", "scale", "orientation",
                                        "response"};
  for (size_t i = 0; i < n; ++i) {
    float v[5];
    for (int f = 0; f < 5; ++f) {
      const size_t at = r.offset();
      v[f] = r.F32();
      if (!std::isfinite(v[f])) {
        return r.ErrorAt(at, std::string("expected a finite ") + kFields[f] +
                                 " of keypoint " + std::to_string(i) +
                                 ", got " + std::to_string(v[f]));
      }
    }
    set.keypoints[i] = Keypoint{v[0], v[1], v[2], v[3], v[4]};
  }
  set.descriptors.resize(static_cast<Eigen::Index>(n),
                         static_cast<Eigen::Index>(bytes));
  r.Bytes(set.descriptors.data(), n * bytes);
  PERCEPT_RETURN_IF_ERROR(
      r.End(std::to_string(n) + " keypoints and descriptors"));
  return set;
}

Status WriteMatches(const std::vector<PairMatches>& pairs,
                    const std::string& path) {
  size_t total = 18;
  for (const PairMatches& p : pairs)
    total += kPairHeaderBytes + kMatchBytes * p.matches.size();
  Writer w(total);
  w.Bytes(kMatchesMagic, sizeof(kMatchesMagic));
  w.U32(kMatchesVersion);
  w.U64(pairs.size());
  for (const PairMatches& p : pairs) {
    w.U32(p.image1);
    w.U32(p.image2);
    w.U64(p.matches.size());
    for (const Match& m : p.matches) {
      w.U32(m.idx1);
      w.U32(m.idx2);
    }
  }
  return WriteFileAtomic(path, w.data());
}

StatusOr<std::vector<PairMatches>> ReadMatches(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(const std::string data, ReadFile(path));
  Reader r(path, data);
  PERCEPT_RETURN_IF_ERROR(r.Magic(kMatchesMagic, "percept matches"));
  PERCEPT_RETURN_IF_ERROR(r.Need(4, "the format version"));
  const size_t version_at = r.offset();
  const uint32_t version = r.U32();
  if (version != kMatchesVersion) {
    return r.ErrorAt(version_at, "expected format version " +
                                     std::to_string(kMatchesVersion) +
                                     ", got " + std::to_string(version));
  }
  PERCEPT_RETURN_IF_ERROR(r.Need(8, "the pair count"));
  const size_t count_at = r.offset();
  const uint64_t count = r.U64();
  PERCEPT_RETURN_IF_ERROR(
      r.FitCount(count, kPairHeaderBytes, count_at, "image pairs"));
  std::vector<PairMatches> pairs(static_cast<size_t>(count));
  for (size_t k = 0; k < pairs.size(); ++k) {
    const std::string which = "pair " + std::to_string(k);
    PERCEPT_RETURN_IF_ERROR(r.Need(kPairHeaderBytes, "the header of " + which));
    PairMatches& p = pairs[k];
    p.image1 = r.U32();
    p.image2 = r.U32();
    const size_t n_at = r.offset();
    const uint64_t n = r.U64();
    PERCEPT_RETURN_IF_ERROR(
        r.FitCount(n, kMatchBytes, n_at, "matches of " + which));
    p.matches.resize(static_cast<size_t>(n));
    for (Match& m : p.matches) {
      m.idx1 = r.U32();
      m.idx2 = r.U32();
    }
  }
  PERCEPT_RETURN_IF_ERROR(r.End(std::to_string(pairs.size()) + " image pairs"));
  return pairs;
}

}  // namespace percept::features
