// Tracks: the keypoints that see one scene point, found by union-find over
// the verified inlier matches of every image pair.
//
// A track may hold at most one keypoint per image. Matches are joined pair
// by pair, the pairs with the most matches first (the most reliable), and a
// match that would join two tracks sharing an image is skipped: a component
// that would be inconsistent is split where its weakest evidence is. The
// rule is deterministic: the same matches give the same tracks.
#pragma once

#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

namespace percept::sfm {

// Images are dense indices 0..n-1 here (the mapper maps ids to indices).
struct TrackElement {
  uint32_t image = 0;     // image index
  uint32_t keypoint = 0;  // keypoint index in that image
  bool operator==(const TrackElement& o) const {
    return image == o.image && keypoint == o.keypoint;
  }
};

struct PairCorrespondences {
  uint32_t image1 = 0, image2 = 0;  // image indices
  std::vector<std::pair<uint32_t, uint32_t>> matches;  // keypoint indices
};

struct TrackSet {
  std::vector<std::vector<TrackElement>> tracks;  // elements sorted by image
  // track_of[image][keypoint]: the track index, or -1.
  std::vector<std::vector<int32_t>> track_of;
  size_t skipped_matches = 0;  // matches that would repeat an image in a track
};

// num_keypoints[i]: keypoints of image i. Matches naming a keypoint or image
// out of range are ignored (the caller validates its input).
TrackSet BuildTracks(const std::vector<uint32_t>& num_keypoints,
                     const std::vector<PairCorrespondences>& pairs);

}  // namespace percept::sfm
