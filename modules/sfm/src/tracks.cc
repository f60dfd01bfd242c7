#include "percept/sfm/tracks.h"

#include <algorithm>
#include <numeric>

namespace percept::sfm {
namespace {

// Union-find whose sets also know their images (sorted), so that a union of
// two sets sharing an image can be refused.
class TrackUnionFind {
 public:
  TrackUnionFind(size_t n, std::vector<uint32_t> image_of)
      : parent_(n), images_(n), image_of_(std::move(image_of)) {
    std::iota(parent_.begin(), parent_.end(), 0);
  }
  uint32_t Find(uint32_t x) {
    while (parent_[x] != x) {
      parent_[x] = parent_[parent_[x]];  // path halving
      x = parent_[x];
    }
    return x;
  }
  // False when the sets of a and b hold a keypoint of the same image.
  bool Union(uint32_t a, uint32_t b) {
    a = Find(a);
    b = Find(b);
    if (a == b) return true;
    std::vector<uint32_t>& ia = Images(a);
    std::vector<uint32_t>& ib = Images(b);
    std::vector<uint32_t> merged;
    merged.reserve(ia.size() + ib.size());
    size_t i = 0, j = 0;
    while (i < ia.size() && j < ib.size()) {
      if (ia[i] == ib[j]) return false;
      merged.push_back(ia[i] < ib[j] ? ia[i++] : ib[j++]);
    }
    merged.insert(merged.end(), ia.begin() + static_cast<std::ptrdiff_t>(i), ia.end());
    merged.insert(merged.end(), ib.begin() + static_cast<std::ptrdiff_t>(j), ib.end());
    if (a > b) std::swap(a, b);  // the smaller node is the root: deterministic
    parent_[b] = a;
    images_[a] = std::move(merged);
    std::vector<uint32_t>().swap(images_[b]);
    return true;
  }

 private:
  std::vector<uint32_t>& Images(uint32_t root) {
    if (images_[root].empty()) images_[root].push_back(image_of_[root]);
    return images_[root];
  }
  std::vector<uint32_t> parent_;
  std::vector<std::vector<uint32_t>> images_;  // per root; empty = just its own image
  std::vector<uint32_t> image_of_;
};

}  // namespace

TrackSet BuildTracks(const std::vector<uint32_t>& num_keypoints,
                     const std::vector<PairCorrespondences>& pairs) {
  const size_t num_images = num_keypoints.size();
  std::vector<uint32_t> offset(num_images + 1, 0);
  for (size_t i = 0; i < num_images; ++i) offset[i + 1] = offset[i] + num_keypoints[i];
  const uint32_t num_nodes = offset[num_images];

  std::vector<uint32_t> image_of(num_nodes);
  for (uint32_t i = 0; i < num_images; ++i) {
    for (uint32_t n = offset[i]; n < offset[i + 1]; ++n) image_of[n] = i;
  }
  TrackUnionFind uf(num_nodes, std::move(image_of));
  std::vector<uint8_t> matched(num_nodes, 0);
  // The pairs with the most matches first; ties in input order.
  std::vector<size_t> order(pairs.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&pairs](size_t x, size_t y) {
    return pairs[x].matches.size() > pairs[y].matches.size();
  });
  TrackSet out;
  for (size_t pi : order) {
    const PairCorrespondences& p = pairs[pi];
    if (p.image1 >= num_images || p.image2 >= num_images || p.image1 == p.image2) continue;
    for (const auto& [k1, k2] : p.matches) {
      if (k1 >= num_keypoints[p.image1] || k2 >= num_keypoints[p.image2]) continue;
      const uint32_t a = offset[p.image1] + k1, b = offset[p.image2] + k2;
      if (!uf.Union(a, b)) {
        ++out.skipped_matches;
        continue;
      }
      matched[a] = matched[b] = 1;
    }
  }

  // Group the matched nodes by root; nodes are visited in (image, keypoint)
  // order, so every component lists its elements sorted by image.
  out.track_of.resize(num_images);
  for (size_t i = 0; i < num_images; ++i) out.track_of[i].assign(num_keypoints[i], -1);
  std::vector<int32_t> component_of_root(num_nodes, -1);
  std::vector<std::vector<TrackElement>> components;
  for (uint32_t image = 0; image < num_images; ++image) {
    for (uint32_t k = 0; k < num_keypoints[image]; ++k) {
      const uint32_t node = offset[image] + k;
      if (!matched[node]) continue;
      const uint32_t root = uf.Find(node);
      int32_t& c = component_of_root[root];
      if (c < 0) {
        c = static_cast<int32_t>(components.size());
        components.emplace_back();
      }
      components[static_cast<size_t>(c)].push_back({image, k});
    }
  }

  for (std::vector<TrackElement>& comp : components) {
    if (comp.size() < 2) continue;  // cannot happen: a matched node has a partner
    const int32_t t = static_cast<int32_t>(out.tracks.size());
    for (const TrackElement& e : comp) out.track_of[e.image][e.keypoint] = t;
    out.tracks.push_back(std::move(comp));
  }
  return out;
}

}  // namespace percept::sfm
