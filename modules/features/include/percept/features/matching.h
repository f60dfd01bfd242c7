// Descriptor matching between two FeatureSets, and pair selection.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "percept/core/status.h"
#include "percept/features/features.h"

namespace percept::features {

struct MatchOptions {
  double ratio = 0.8;        // Lowe's ratio test on the two nearest neighbours
  bool cross_check = false;  // keep only mutual nearest neighbours
  int flann_trees = 4;       // randomized kd-trees (float descriptors)
  int flann_checks = 64;     // leaves visited per query
  Status Check() const;
};

struct Match {
  uint32_t idx1 = 0, idx2 = 0;  // keypoint indices in image 1 and image 2
};

// A search index over one image's descriptors, built once and queried for
// every pair the image is in (kd-trees for float, LSH or brute force for
// binary descriptors).
class DescriptorIndex {
 public:
  DescriptorIndex();
  ~DescriptorIndex();
  DescriptorIndex(DescriptorIndex&&) noexcept;
  DescriptorIndex& operator=(DescriptorIndex&&) noexcept;
  static DescriptorIndex Build(const FeatureSet& features, const MatchOptions& options);
  struct Impl;

 private:
  friend std::vector<Match> MatchFeatures(const FeatureSet&, const DescriptorIndex&,
                                          const FeatureSet&, const DescriptorIndex&,
                                          const MatchOptions&);
  Impl* impl_ = nullptr;
};

// Matches image 1 against image 2 (ratio test; with cross_check also 2 -> 1).
// The indexes must have been built from the same FeatureSets. Thread safe for
// concurrent calls on different pairs sharing indexes.
// A match (i, j) has j the nearest neighbour of i with d1 < ratio * d2 (L2
// distances, not squared, or Hamming distances; a tie or a single candidate
// never passes); cross_check also requires i to be j's nearest neighbour in
// image 1. Sorted by idx1. Deterministic: kd-trees are built from a fixed
// seed. Misuse (an index of another set, mixed types, invalid options)
// throws std::invalid_argument.
std::vector<Match> MatchFeatures(const FeatureSet& f1, const DescriptorIndex& index1,
                                 const FeatureSet& f2, const DescriptorIndex& index2,
                                 const MatchOptions& options);
// Convenience: builds both indexes.
std::vector<Match> MatchFeatures(const FeatureSet& f1, const FeatureSet& f2,
                                 const MatchOptions& options);

// Pair selection over images 0..n-1, each pair (i, j) with i < j.
std::vector<std::pair<uint32_t, uint32_t>> ExhaustivePairs(uint32_t n);
std::vector<std::pair<uint32_t, uint32_t>> SequentialPairs(uint32_t n, uint32_t window);
// A text file of "NAME1 NAME2" lines ('#' comments, blank lines ignored),
// names as in `names`. Errors name the file, line:col and the unknown name.
StatusOr<std::vector<std::pair<uint32_t, uint32_t>>> ReadPairList(
    const std::string& path, const std::vector<std::string>& names);

// The matches artifact: all pairs in one compact binary file with a versioned
// header, written atomically; reading names the file and byte offset on error.
struct PairMatches {
  uint32_t image1 = 0, image2 = 0;  // image ids
  std::vector<Match> matches;
};
Status WriteMatches(const std::vector<PairMatches>& pairs, const std::string& path);
StatusOr<std::vector<PairMatches>> ReadMatches(const std::string& path);

}  // namespace percept::features
