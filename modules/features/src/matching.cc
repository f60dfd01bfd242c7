// Descriptor matching: FLANN randomized kd-trees (OpenCV's cv::flann) for
// SIFT/RootSIFT, brute-force Hamming with hardware popcount for ORB/AKAZE;
// Lowe's ratio test, optional mutual-nearest-neighbour check; pair selection.
//
// Thread safety: an index is read-only after Build. cv::flann::Index's
// kd-tree search keeps its state per call (a local result set and visited
// bitset, and a branch heap that OpenCV pools per thread id under a mutex),
// so concurrent MatchFeatures calls may share indexes; the matching tests run
// pairs concurrently and compare with a serial run.
//
// Determinism: the kd-trees are randomized (std::random_shuffle, i.e.
// std::rand, and cv::theRNG()). Build seeds both with a fixed seed under a
// process-wide mutex and restores cv::theRNG() afterwards, so an index, and
// hence the matches, are the same on every run. This reseeds std::rand, which
// nothing in percept relies on.
#include "percept/features/matching.h"

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <opencv2/flann.hpp>
#include <stdexcept>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "percept/core/atomic_file.h"
#include "percept/core/strings.h"

namespace percept::features {

struct DescriptorIndex::Impl {
  FeatureType type = FeatureType::kSift;
  size_t rows = 0;
  // L2: the descriptors as floats (queries for the other image's index and
  // the data the kd-trees point into) and the trees (null when rows == 0).
  cv::Mat float_descriptors;
  std::unique_ptr<cv::flann::Index> kdtree;
  // Hamming: each descriptor as `words` 64-bit words, zero padded.
  int words = 0;
  std::vector<uint64_t> bits;
};

namespace {

constexpr unsigned kFlannSeed = 0x5eed;

std::mutex& FlannBuildMutex() {
  static std::mutex mutex;
  return mutex;
}

// The nearest and second-nearest neighbour of one query.
struct Nearest2 {
  int idx = -1;
  int d1 = std::numeric_limits<int>::max();
  int d2 = std::numeric_limits<int>::max();
  // Keeps the two smallest distances seen; ties keep the earlier index.
  void Offer(int d, size_t j) {
    if (d >= d2) return;
    if (d < d1) {
      d2 = d1;
      d1 = d;
      idx = static_cast<int>(j);
    } else {
      d2 = d;
    }
  }
};

template <int kWords>
inline __attribute__((always_inline)) int HammingFixed(const uint64_t* a,
                                                       const uint64_t* b) {
  int d = 0;
  for (int w = 0; w < kWords; ++w) d += __builtin_popcountll(a[w] ^ b[w]);
  return d;
}

inline __attribute__((always_inline)) int HammingAny(const uint64_t* a,
                                                     const uint64_t* b,
                                                     int words) {
  int d = 0;
  for (int w = 0; w < words; ++w) d += __builtin_popcountll(a[w] ^ b[w]);
  return d;
}

template <int kWords>
inline __attribute__((always_inline)) void Knn2Fixed(const uint64_t* q,
                                                     const uint64_t* train,
                                                     size_t n, Nearest2* out) {
  Nearest2 best;
  for (size_t j = 0; j < n; ++j) {
    best.Offer(HammingFixed<kWords>(q, train + j * kWords), j);
  }
  *out = best;
}

// The two nearest rows of `train` (n rows of `words` words) for each of the
// `nq` queries, by brute force; ties keep the lower index. Compiled for
// hardware popcount and for generic x86-64, picked at load time.
__attribute__((target_clones("popcnt", "default"))) void HammingKnn2(
    const uint64_t* queries, size_t nq, const uint64_t* train, size_t n,
    int words, Nearest2* out) {
  for (size_t i = 0; i < nq; ++i) {
    const uint64_t* q = queries + i * static_cast<size_t>(words);
    if (words == 4) {
      Knn2Fixed<4>(q, train, n, out + i);
    } else if (words == 8) {
      Knn2Fixed<8>(q, train, n, out + i);
    } else {
      Nearest2 best;
      for (size_t j = 0; j < n; ++j) {
        best.Offer(HammingAny(q, train + j * static_cast<size_t>(words), words), j);
      }
      out[i] = best;
    }
  }
}

void CheckIndex(const FeatureSet& f, const DescriptorIndex::Impl* impl,
                const char* which) {
  if (impl == nullptr || impl->rows != f.size() || impl->type != f.type) {
    throw std::invalid_argument(std::string("MatchFeatures: index ") + which +
                                " was not built from feature set " + which);
  }
}

bool PassesRatio(float d1, float d2, double ratio) {
  // d1 < ratio * d2 with d2 > 0; equal or zero second distances are ambiguous.
  return d2 > 0 && d1 < ratio * d2;
}

// Image 1 -> image 2 nearest neighbours with the ratio test: (i, j) pairs.
std::vector<Match> ForwardL2(const DescriptorIndex::Impl& a,
                             const DescriptorIndex::Impl& b,
                             const MatchOptions& options) {
  std::vector<Match> out;
  if (b.rows < 2) return out;  // the ratio test needs two neighbours
  cv::Mat indices, dists;      // dists: squared L2
  b.kdtree->knnSearch(a.float_descriptors, indices, dists, 2,
                      cv::flann::SearchParams(options.flann_checks, 0, true));
  const double ratio2 = options.ratio * options.ratio;
  out.reserve(a.rows / 2);
  for (int i = 0; i < indices.rows; ++i) {
    const int* idx = indices.ptr<int>(i);
    const float* d = dists.ptr<float>(i);
    if (idx[0] < 0 || idx[1] < 0) continue;
    if (PassesRatio(d[0], d[1], ratio2)) {
      out.push_back({static_cast<uint32_t>(i), static_cast<uint32_t>(idx[0])});
    }
  }
  return out;
}

// Keeps the matches (i, j) for which i is also the nearest neighbour of j.
std::vector<Match> MutualL2(std::vector<Match> matches,
                            const DescriptorIndex::Impl& a,
                            const DescriptorIndex::Impl& b,
                            const MatchOptions& options) {
  if (matches.empty()) return matches;
  // Query each distinct j once.
  std::vector<uint32_t> js;
  js.reserve(matches.size());
  for (const Match& m : matches) js.push_back(m.idx2);
  std::sort(js.begin(), js.end());
  js.erase(std::unique(js.begin(), js.end()), js.end());
  cv::Mat queries(static_cast<int>(js.size()), b.float_descriptors.cols,
                  CV_32F);
  for (size_t k = 0; k < js.size(); ++k) {
    b.float_descriptors.row(static_cast<int>(js[k]))
        .copyTo(queries.row(static_cast<int>(k)));
  }
  cv::Mat indices, dists;
  a.kdtree->knnSearch(queries, indices, dists, 1,
                      cv::flann::SearchParams(options.flann_checks, 0, true));
  std::vector<Match> kept;
  kept.reserve(matches.size());
  for (const Match& m : matches) {
    const auto k = static_cast<int>(
        std::lower_bound(js.begin(), js.end(), m.idx2) - js.begin());
    if (indices.at<int>(k, 0) == static_cast<int>(m.idx1)) kept.push_back(m);
  }
  return kept;
}

std::vector<Match> MatchHamming(const DescriptorIndex::Impl& a,
                                const DescriptorIndex::Impl& b,
                                const MatchOptions& options) {
  std::vector<Match> out;
  if (b.rows < 2) return out;
  std::vector<Nearest2> nn(a.rows);
  HammingKnn2(a.bits.data(), a.rows, b.bits.data(), b.rows, a.words, nn.data());
  for (size_t i = 0; i < a.rows; ++i) {
    const Nearest2& n = nn[i];
    if (n.idx >= 0 && PassesRatio(static_cast<float>(n.d1),
                                  static_cast<float>(n.d2), options.ratio)) {
      out.push_back({static_cast<uint32_t>(i), static_cast<uint32_t>(n.idx)});
    }
  }
  if (!options.cross_check || out.empty()) return out;
  std::vector<uint32_t> js;
  for (const Match& m : out) js.push_back(m.idx2);
  std::sort(js.begin(), js.end());
  js.erase(std::unique(js.begin(), js.end()), js.end());
  const auto words = static_cast<size_t>(b.words);
  std::vector<uint64_t> queries(js.size() * words);
  for (size_t k = 0; k < js.size(); ++k) {
    std::copy_n(b.bits.data() + js[k] * words, words,
                queries.data() + k * words);
  }
  std::vector<Nearest2> back(js.size());
  HammingKnn2(queries.data(), js.size(), a.bits.data(), a.rows, a.words,
              back.data());
  std::vector<Match> kept;
  for (const Match& m : out) {
    const auto k = static_cast<size_t>(
        std::lower_bound(js.begin(), js.end(), m.idx2) - js.begin());
    if (back[k].idx == static_cast<int>(m.idx1)) kept.push_back(m);
  }
  return kept;
}

std::string ShowToken(std::string_view token) {
  std::string out;
  for (char c : token) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f) {
      static const char kHex[] = "0123456789abcdef";
      out += "\\x";
      out.push_back(kHex[u >> 4]);
      out.push_back(kHex[u & 15]);
    } else {
      out.push_back(c);
    }
  }
  return out;
}

}  // namespace

Status MatchOptions::Check() const {
  if (!(ratio > 0 && ratio <= 1)) {
    return InvalidArgument("ratio: expected a value in (0, 1], got " +
                           std::to_string(ratio));
  }
  if (flann_trees < 1 || flann_trees > 64) {
    return InvalidArgument("flann_trees: expected 1 to 64, got " +
                           std::to_string(flann_trees));
  }
  if (flann_checks < 1) {
    return InvalidArgument("flann_checks: expected at least 1, got " +
                           std::to_string(flann_checks));
  }
  return Status::Ok();
}

DescriptorIndex::DescriptorIndex() = default;
DescriptorIndex::~DescriptorIndex() { delete impl_; }
DescriptorIndex::DescriptorIndex(DescriptorIndex&& other) noexcept
    : impl_(other.impl_) {
  other.impl_ = nullptr;
}
DescriptorIndex& DescriptorIndex::operator=(DescriptorIndex&& other) noexcept {
  if (this != &other) {
    delete impl_;
    impl_ = other.impl_;
    other.impl_ = nullptr;
  }
  return *this;
}

DescriptorIndex DescriptorIndex::Build(const FeatureSet& features,
                                       const MatchOptions& options) {
  const Status check = options.Check();
  if (!check.ok())
    throw std::invalid_argument("DescriptorIndex::Build: " + check.message());
  const auto cols = static_cast<size_t>(DescriptorBytes(features.type));
  if (features.descriptors.rows() !=
          static_cast<Eigen::Index>(features.size()) ||
      (features.size() > 0 &&
       static_cast<size_t>(features.descriptors.cols()) != cols)) {
    throw std::invalid_argument(
        "DescriptorIndex::Build: the descriptor matrix does not match " +
        std::to_string(features.size()) + " " + FeatureTypeName(features.type) +
        " keypoints");
  }
  auto impl = std::make_unique<Impl>();
  impl->type = features.type;
  impl->rows = features.size();
  if (impl->rows > static_cast<size_t>(std::numeric_limits<int>::max())) {
    throw std::invalid_argument("DescriptorIndex::Build: too many descriptors");
  }
  const int rows = static_cast<int>(impl->rows);
  if (IsBinaryDescriptor(features.type)) {
    impl->words = static_cast<int>((cols + 7) / 8);
    impl->bits.assign(impl->rows * static_cast<size_t>(impl->words), 0);
    for (size_t i = 0; i < impl->rows; ++i) {
      std::memcpy(impl->bits.data() + i * static_cast<size_t>(impl->words),
                  features.descriptors.data() + i * cols, cols);
    }
  } else if (rows > 0) {
    const cv::Mat bytes(rows, static_cast<int>(cols), CV_8U,
                        const_cast<uint8_t*>(features.descriptors.data()));
    bytes.convertTo(impl->float_descriptors, CV_32F);
    std::lock_guard<std::mutex> lock(FlannBuildMutex());
    const cv::RNG saved = cv::theRNG();
    cv::theRNG() = cv::RNG(kFlannSeed);
    std::srand(kFlannSeed);
    try {
      impl->kdtree = std::make_unique<cv::flann::Index>(
          impl->float_descriptors,
          cv::flann::KDTreeIndexParams(options.flann_trees),
          cvflann::FLANN_DIST_L2);
    } catch (...) {
      cv::theRNG() = saved;
      throw;
    }
    cv::theRNG() = saved;
  }
  DescriptorIndex index;
  index.impl_ = impl.release();
  return index;
}

std::vector<Match> MatchFeatures(const FeatureSet& f1,
                                 const DescriptorIndex& index1,
                                 const FeatureSet& f2,
                                 const DescriptorIndex& index2,
                                 const MatchOptions& options) {
  const Status check = options.Check();
  if (!check.ok())
    throw std::invalid_argument("MatchFeatures: " + check.message());
  CheckIndex(f1, index1.impl_, "1");
  CheckIndex(f2, index2.impl_, "2");
  if (f1.type != f2.type) {
    throw std::invalid_argument(std::string("MatchFeatures: cannot match ") +
                                FeatureTypeName(f1.type) + " against " +
                                FeatureTypeName(f2.type) + " features");
  }
  if (f1.size() == 0 || f2.size() == 0) return {};
  const DescriptorIndex::Impl& a = *index1.impl_;
  const DescriptorIndex::Impl& b = *index2.impl_;
  // Both loops visit image 1's keypoints in order: matches sorted by idx1.
  if (IsBinaryDescriptor(f1.type)) return MatchHamming(a, b, options);
  std::vector<Match> matches = ForwardL2(a, b, options);
  if (options.cross_check)
    matches = MutualL2(std::move(matches), a, b, options);
  return matches;
}

std::vector<Match> MatchFeatures(const FeatureSet& f1, const FeatureSet& f2,
                                 const MatchOptions& options) {
  const DescriptorIndex i1 = DescriptorIndex::Build(f1, options);
  const DescriptorIndex i2 = DescriptorIndex::Build(f2, options);
  return MatchFeatures(f1, i1, f2, i2, options);
}

std::vector<std::pair<uint32_t, uint32_t>> ExhaustivePairs(uint32_t n) {
  std::vector<std::pair<uint32_t, uint32_t>> pairs;
  if (n < 2) return pairs;
  pairs.reserve(static_cast<size_t>(n) * (n - 1) / 2);
  for (uint32_t i = 0; i < n; ++i) {
    for (uint32_t j = i + 1; j < n; ++j) pairs.emplace_back(i, j);
  }
  return pairs;
}

std::vector<std::pair<uint32_t, uint32_t>> SequentialPairs(uint32_t n,
                                                           uint32_t window) {
  std::vector<std::pair<uint32_t, uint32_t>> pairs;
  for (uint32_t i = 0; i < n; ++i) {
    const uint64_t last =
        std::min<uint64_t>(n - 1, static_cast<uint64_t>(i) + window);
    for (uint64_t j = static_cast<uint64_t>(i) + 1; j <= last; ++j) {
      pairs.emplace_back(i, static_cast<uint32_t>(j));
    }
  }
  return pairs;
}

StatusOr<std::vector<std::pair<uint32_t, uint32_t>>> ReadPairList(
    const std::string& path, const std::vector<std::string>& names) {
  std::unordered_map<std::string, uint32_t> by_name;
  by_name.reserve(names.size());
  for (size_t i = 0; i < names.size(); ++i) {
    if (!by_name.emplace(names[i], static_cast<uint32_t>(i)).second) {
      return InvalidArgument(path + ": the image names are not unique: '" +
                             names[i] + "' is given twice");
    }
  }
  PERCEPT_ASSIGN_OR_RETURN(const std::string text, ReadFile(path));
  std::vector<std::pair<uint32_t, uint32_t>> pairs;
  size_t line_start = 0;
  for (size_t line_no = 1; line_start < text.size(); ++line_no) {
    size_t line_end = text.find('\n', line_start);
    if (line_end == std::string::npos) line_end = text.size();
    std::string_view line(text.data() + line_start, line_end - line_start);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    line_start = line_end + 1;

    // Tokens separated by spaces or tabs; a token starting with '#' starts a
    // comment. Columns are 1-based byte positions.
    struct Token {
      std::string_view text;
      size_t col;
    };
    std::vector<Token> tokens;
    for (size_t p = 0; p < line.size();) {
      if (line[p] == ' ' || line[p] == '\t') {
        ++p;
        continue;
      }
      if (line[p] == '#') break;
      size_t e = p;
      while (e < line.size() && line[e] != ' ' && line[e] != '\t') ++e;
      tokens.push_back({line.substr(p, e - p), p + 1});
      p = e;
    }
    if (tokens.empty()) continue;
    const std::string where = path + ":" + std::to_string(line_no) + ":";
    if (tokens.size() == 1) {
      return ParseError(where + std::to_string(line.size() + 1) +
                        ": expected two image names 'NAME1 NAME2', got only '" +
                        ShowToken(tokens[0].text) + "'");
    }
    if (tokens.size() > 2) {
      return ParseError(
          where + std::to_string(tokens[2].col) +
          ": expected the end of the line after two image names, got '" +
          ShowToken(tokens[2].text) + "'");
    }
    uint32_t ids[2];
    for (int k = 0; k < 2; ++k) {
      const std::string name(tokens[static_cast<size_t>(k)].text);
      auto it = by_name.find(name);
      if (it == by_name.end()) {
        std::string message =
            where + std::to_string(tokens[static_cast<size_t>(k)].col) +
            ": unknown image name '" + ShowToken(name) + "'";
        const std::string near = ClosestMatch(name, names);
        if (!near.empty()) message += " (did you mean '" + near + "'?)";
        return ParseError(message);
      }
      ids[k] = it->second;
    }
    if (ids[0] == ids[1]) {
      return ParseError(where + std::to_string(tokens[1].col) +
                        ": a pair of the image '" + ShowToken(tokens[0].text) +
                        "' with itself");
    }
    pairs.emplace_back(std::min(ids[0], ids[1]), std::max(ids[0], ids[1]));
  }
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  return pairs;
}

}  // namespace percept::features
