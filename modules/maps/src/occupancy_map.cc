#include "percept/maps/occupancy_map.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <cstring>
#include <fstream>
#include <future>
#include <limits>
#include <mutex>
#include <optional>
#include <sstream>
#include <streambuf>
#include <thread>

#include <octomap/OcTree.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "octree_access.h"
#include "percept/cloud/io.h"
#include "percept/core/atomic_file.h"
#include "percept/core/parallel.h"

namespace percept::maps {
namespace {

using Key = uint64_t;  // k0 | k1 << 16 | k2 << 32
constexpr Key kEmpty = ~Key{0};

Key Pack(const octomap::OcTreeKey& k) {
  return Key{k[0]} | (Key{k[1]} << 16) | (Key{k[2]} << 32);
}
// Spreads the 16 bits of v to every third bit.
uint64_t Spread3(uint64_t v) {
  v &= 0xffff;
  v = (v | (v << 32)) & 0x1f00000000ffffull;
  v = (v | (v << 16)) & 0x1f0000ff0000ffull;
  v = (v | (v << 8)) & 0x100f00f00f00f00full;
  v = (v | (v << 4)) & 0x10c30c30c30c30c3ull;
  v = (v | (v << 2)) & 0x1249249249249249ull;
  return v;
}
uint64_t Morton(Key k) {
  return Spread3(k) | (Spread3(k >> 16) << 1) | (Spread3(k >> 32) << 2);
}

// Open-addressing set of packed keys (linear probing, load <= 1/2).
class KeySet {
 public:
  KeySet() { Rehash(1 << 12); }
  void Insert(Key k) {
    size_t i = Hash(k) & mask_;
    while (true) {
      const Key cur = slots_[i];
      if (cur == k) return;
      if (cur == kEmpty) break;
      i = (i + 1) & mask_;
    }
    slots_[i] = k;
    if (++size_ * 2 > slots_.size()) Rehash(slots_.size() * 2);
  }
  bool Contains(Key k) const {
    size_t i = Hash(k) & mask_;
    while (true) {
      const Key cur = slots_[i];
      if (cur == k) return true;
      if (cur == kEmpty) return false;
      i = (i + 1) & mask_;
    }
  }
  template <class F>
  void ForEach(F&& f) const {
    for (Key k : slots_) {
      if (k != kEmpty) f(k);
    }
  }
  size_t size() const { return size_; }

 private:
  static size_t Hash(Key k) {
    k ^= k >> 29;
    k *= 0xbf58476d1ce4e5b9ull;
    k ^= k >> 32;
    return static_cast<size_t>(k);
  }
  void Rehash(size_t n) {
    std::vector<Key> old = std::move(slots_);
    slots_.assign(n, kEmpty);
    mask_ = n - 1;
    size_ = 0;
    for (Key k : old) {
      if (k != kEmpty) {
        size_t i = Hash(k) & mask_;
        while (slots_[i] != kEmpty) i = (i + 1) & mask_;
        slots_[i] = k;
        ++size_;
      }
    }
  }
  std::vector<Key> slots_;
  size_t mask_ = 0;
  size_t size_ = 0;
};


// The per-scan update: free and occupied voxels (disjoint), one list in
// Morton order, which is the octree's depth-first child order. Each entry is
// (Morton code, key | kOccupiedBit for a hit).
constexpr Key kOccupiedBit = Key{1} << 63;
struct ScanUpdate {
  std::vector<std::pair<uint64_t, Key>> updates;
  size_t free = 0, occupied = 0;
  size_t points = 0;
};

// An OcTree that applies a whole scan's updates in one descent: each inner
// node is visited once per scan instead of once per voxel below it. The
// result is the tree OctoMap's updateNode gives key by key (lazy_eval
// false): leaf values depend only on each leaf's own updates, a node is
// created, or a pruned node expanded, by the same rule as updateNodeRecurs,
// and every node on a changed path is pruned or given the maximum of its
// children afterwards, as updateNodeRecurs does after each key.
class BatchOcTree : public octomap::OcTree {
 public:
  using octomap::OcTree::OcTree;

  void Apply(const std::vector<std::pair<uint64_t, Key>>& updates) {
    if (updates.empty()) return;
    bool created_root = false;
    if (root == nullptr) {
      root = new octomap::OcTreeNode();
      ++tree_size;
      created_root = true;
    }
    size_changed = true;
    Descend(root, created_root, updates.data(), updates.data() + updates.size(), 0);
  }

 private:
  using Update = std::pair<uint64_t, Key>;

  void Descend(octomap::OcTreeNode* node, bool just_created, const Update* begin, const Update* end,
               unsigned depth) {
    if (depth == tree_depth) {
      updateNodeLogOdds(node, (begin->second & kOccupiedBit) ? prob_hit_log : prob_miss_log);
      return;
    }
    const unsigned shift = 3 * (tree_depth - 1 - depth);
    for (const Update* it = begin; it != end;) {
      const unsigned pos = static_cast<unsigned>((it->first >> shift) & 7);
      const Update* stop = it + 1;
      while (stop != end && static_cast<unsigned>((stop->first >> shift) & 7) == pos) ++stop;
      bool created = false;
      if (!nodeChildExists(node, pos)) {
        if (!nodeHasChildren(node) && !just_created) {
          expandNode(node);  // a pruned node: its children take its value
        } else {
          createNodeChild(node, pos);
          created = true;
        }
      }
      Descend(getNodeChild(node, pos), created, it, stop, depth + 1);
      it = stop;
    }
    if (!pruneNode(node)) node->updateOccupancyChildren();
  }
};

// What OctoMap's computeUpdate / computeDiscreteUpdate compute, on `threads`
// threads.
ScanUpdate ComputeUpdate(const octomap::OcTree& tree, const Scan& scan, double max_range,
                         bool discretize, int threads) {
  // Move the end points to the world exactly as graph2tree does (single
  // precision, OctoMap's own transform), sensor origin included.
  octomap::Pointcloud cloud;
  cloud.reserve(scan.points.size());
  for (Eigen::Index i = 0; i < scan.points.positions.cols(); ++i) {
    const Eigen::Vector3d p = scan.points.positions.col(i) + scan.points.origin;
    cloud.push_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
  }
  const octomath::Pose6D frame = ToOctomapPose(scan.world_from_sensor);
  const octomap::point3d sensor_local = frame.inv().transform(frame.trans());
  cloud.transform(frame);
  const octomap::point3d origin = frame.transform(sensor_local);
  if (discretize) {
    octomap::Pointcloud unique;
    unique.reserve(cloud.size());
    KeySet seen;
    for (size_t i = 0; i < cloud.size(); ++i) {
      const octomap::OcTreeKey k = tree.coordToKey(cloud[i]);
      const size_t before = seen.size();
      seen.Insert(Pack(k));
      if (seen.size() != before) unique.push_back(tree.keyToCoord(k));
    }
    cloud = std::move(unique);
  }

  const size_t n = cloud.size();
  const int t = std::max(1, std::min<int>(threads, static_cast<int>(n / 256) + 1));
  std::vector<KeySet> free_sets(t), occupied_sets(t);
  auto work = [&](int w) {
    octomap::KeyRay ray;
    const size_t begin = n * w / t, end = n * (w + 1) / t;
    KeySet& free = free_sets[w];
    KeySet& occupied = occupied_sets[w];
    for (size_t i = begin; i < end; ++i) {
      const octomap::point3d& p = cloud[i];
      if (max_range < 0.0 || (p - origin).norm() <= max_range) {
        if (tree.computeRayKeys(origin, p, ray)) {
          for (const octomap::OcTreeKey& k : ray) free.Insert(Pack(k));
        }
        octomap::OcTreeKey key;
        if (tree.coordToKeyChecked(p, key)) occupied.Insert(Pack(key));
      } else {
        const octomap::point3d direction = (p - origin).normalized();
        const octomap::point3d new_end = origin + direction * static_cast<float>(max_range);
        if (tree.computeRayKeys(origin, new_end, ray)) {
          for (const octomap::OcTreeKey& k : ray) free.Insert(Pack(k));
        }
      }
    }
  };
  if (t == 1) {
    work(0);
  } else {
    std::vector<std::thread> pool;
    for (int w = 1; w < t; ++w) pool.emplace_back(work, w);
    work(0);
    for (std::thread& th : pool) th.join();
  }
  // Merge: occupied wins over free.
  KeySet& occupied = occupied_sets[0];
  for (int w = 1; w < t; ++w) occupied_sets[w].ForEach([&](Key k) { occupied.Insert(k); });
  KeySet& free = free_sets[0];
  for (int w = 1; w < t; ++w) free_sets[w].ForEach([&](Key k) { free.Insert(k); });
  ScanUpdate update;
  update.points = scan.points.size();
  update.updates.reserve(occupied.size() + free.size());
  occupied.ForEach([&](Key k) { update.updates.emplace_back(Morton(k), k | kOccupiedBit); });
  update.occupied = update.updates.size();
  free.ForEach([&](Key k) {
    if (!occupied.Contains(k)) update.updates.emplace_back(Morton(k), k);
  });
  update.free = update.updates.size() - update.occupied;
  std::sort(update.updates.begin(), update.updates.end());
  return update;
}

uint64_t AvailableMemory() {
  std::ifstream in("/proc/meminfo");
  std::string name;
  uint64_t kb = 0;
  std::string unit;
  while (in >> name >> kb >> unit) {
    if (name == "MemAvailable:") return kb * 1024;
  }
  return 8ull << 30;
}

std::string Gigabytes(uint64_t bytes) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.2f GB", bytes / 1e9);
  return buf;
}

// ---------------------------------------------------------------------------
// File checks before OctoMap parses the data: its recursive node readers
// trust their input, so a damaged file could recurse without bound or read
// past the end of the data.

constexpr int kTreeDepth = 16;

Status FileError(const std::string& path, size_t offset, const std::string& what) {
  return ParseError(path + ": byte " + std::to_string(offset) + ": " + what);
}

struct TreeHeader {
  bool binary = false;  // .bt
  std::string id;
  size_t id_offset = 0;  // of the `id` line
  bool has_size = false;
  size_t size = 0;         // nodes, from the `size` line
  size_t size_offset = 0;  // of the `size` line
  double resolution = 0.0;
  size_t data_offset = 0;  // first byte after the `data` line
};

StatusOr<TreeHeader> ParseHeader(const std::string& path, const std::string& bytes) {
  if (bytes.empty()) return FileError(path, 0, "empty file (expected an OctoMap .bt or .ot)");
  TreeHeader header;
  size_t pos = 0;
  auto next_line = [&](std::string* line) {
    const size_t end = bytes.find('\n', pos);
    if (end == std::string::npos) return false;
    *line = bytes.substr(pos, end - pos);
    if (!line->empty() && line->back() == '\r') line->pop_back();
    pos = end + 1;
    return true;
  };
  const std::string first = bytes.substr(0, bytes.find('\n'));
  if (first.rfind("# Octomap OcTree binary file", 0) == 0) {
    header.binary = true;
  } else if (first.rfind("# Octomap OcTree file", 0) != 0) {
    return FileError(path, 0,
                     "expected '# Octomap OcTree binary file' (.bt) or '# Octomap OcTree file' "
                     "(.ot), found '" + first.substr(0, 40) + "'");
  }
  std::string line;
  next_line(&line);  // the first line
  while (true) {
    const size_t line_start = pos;
    if (!next_line(&line)) return FileError(path, line_start, "header ends before the 'data' line");
    if (line.empty() || line[0] == '#') continue;
    std::istringstream in(line);
    std::string key;
    in >> key;
    if (key == "data") break;
    if (key == "id") {
      in >> header.id;
      header.id_offset = line_start;
    } else if (key == "size") {
      long long size = -1;
      if (!(in >> size) || size < 0) {
        return FileError(path, line_start, "expected 'size <number of nodes>', found '" + line + "'");
      }
      header.size = static_cast<size_t>(size);
      header.has_size = true;
      header.size_offset = line_start;
    } else if (key == "res") {
      if (!(in >> header.resolution) || !std::isfinite(header.resolution) ||
          header.resolution <= 0.0) {
        return FileError(path, line_start, "expected 'res <leaf size > 0>', found '" + line + "'");
      }
    } else {
      return FileError(path, line_start,
                       "unknown header key '" + key + "' (expected id, size, res or data)");
    }
  }
  header.data_offset = pos;
  if (header.resolution <= 0.0) return FileError(path, pos, "header has no 'res' line");
  if (header.binary) {
    if (!header.id.empty() && header.id != "OcTree") {
      return FileError(path, header.id_offset,
                       "binary tree id '" + header.id + "' is not supported (expected OcTree)");
    }
  } else if (header.id != "OcTree") {
    return FileError(path, header.id_offset,
                     "tree id '" + header.id +
                         "' is not supported (expected OcTree; ColorOcTree and others carry "
                         "other node data)");
  }
  return header;
}

// Walks the node records from `offset` without building anything: .bt (2
// bytes per inner node, 2 bits per child: 1 free leaf, 2 occupied leaf,
// 3 inner) or .ot (per node a float log-odds and a byte of child bits).
class DataWalker {
 public:
  DataWalker(const std::string& bytes, size_t offset, bool binary)
      : bytes_(bytes), pos_(offset), binary_(binary) {}

  // False with error_offset() / error() set when the data is malformed.
  bool Walk() {
    nodes_ = 1;  // the root
    return binary_ ? WalkBinary(0) : WalkFull(0);
  }
  size_t nodes() const { return nodes_; }
  size_t position() const { return pos_; }  // one past the last record
  size_t error_offset() const { return error_offset_; }
  const std::string& error() const { return error_; }

 private:
  bool Fail(size_t offset, std::string what) {
    error_offset_ = offset;
    error_ = std::move(what);
    return false;
  }
  bool Need(size_t n) {
    if (pos_ + n > bytes_.size()) {
      return Fail(pos_, "data ends inside a node record (file truncated?)");
    }
    return true;
  }
  bool TooDeep(size_t record, int depth) {
    return Fail(record, "node at depth " + std::to_string(depth) +
                            " has children (the tree depth is at most 16)");
  }

  bool WalkBinary(int depth) {
    if (!Need(2)) return false;
    const uint16_t bits = static_cast<uint16_t>(static_cast<unsigned char>(bytes_[pos_]) |
                                                (static_cast<unsigned char>(bytes_[pos_ + 1]) << 8));
    const size_t record = pos_;
    pos_ += 2;
    bool inner[8];
    for (int i = 0; i < 8; ++i) {
      const int code = (bits >> (2 * i)) & 3;
      inner[i] = code == 3;
      if (code != 0) ++nodes_;
    }
    for (int i = 0; i < 8; ++i) {
      if (!inner[i]) continue;
      if (depth + 1 >= kTreeDepth) return TooDeep(record, depth + 1);
      if (!WalkBinary(depth + 1)) return false;
    }
    return true;
  }

  bool WalkFull(int depth) {
    if (!Need(5)) return false;
    float value;
    std::memcpy(&value, bytes_.data() + pos_, sizeof(value));
    if (!std::isfinite(value)) return Fail(pos_, "non-finite log-odds value");
    const unsigned char children = static_cast<unsigned char>(bytes_[pos_ + 4]);
    const size_t record = pos_;
    pos_ += 5;
    if (children != 0 && depth >= kTreeDepth) return TooDeep(record, depth);
    for (int i = 0; i < 8; ++i) {
      if (!(children & (1u << i))) continue;
      ++nodes_;
      if (!WalkFull(depth + 1)) return false;
    }
    return true;
  }

  const std::string& bytes_;
  size_t pos_;
  bool binary_;
  size_t nodes_ = 0;
  size_t error_offset_ = 0;
  std::string error_;
};

// An input stream over bytes held elsewhere (no copy).
class MemoryBuffer : public std::streambuf {
 public:
  MemoryBuffer(const char* data, size_t size) {
    char* p = const_cast<char*>(data);  // only read
    setg(p, p, p + size);
  }
};

// The node at `p`, or nullptr when unknown, outside the key range or not
// finite (quietly: OcTree::search(x, y, z) logs points out of range).
const octomap::OcTreeNode* Find(const octomap::OcTree& tree, const Eigen::Vector3d& p) {
  octomap::OcTreeKey key;
  if (!p.allFinite() || !tree.coordToKeyChecked(p.x(), p.y(), p.z(), key)) return nullptr;
  return tree.search(key);
}

// Sets the leaf at `key` (lazily: the caller updates the inner nodes).
void SetLeaf(octomap::OcTree* tree, const octomap::OcTreeKey& key, Occupancy state) {
  switch (state) {
    case Occupancy::kOccupied:
      tree->setNodeValue(key, tree->getClampingThresMaxLog(), /*lazy_eval=*/true);
      break;
    case Occupancy::kFree:
      tree->setNodeValue(key, tree->getClampingThresMinLog(), /*lazy_eval=*/true);
      break;
    case Occupancy::kUnknown:
      tree->deleteNode(key);
      break;
  }
}

Eigen::Vector3d KeyCentre(const octomap::OcTree& tree, const octomap::OcTreeKey& key) {
  return Eigen::Vector3d(tree.keyToCoord(key[0]), tree.keyToCoord(key[1]),
                         tree.keyToCoord(key[2]));
}

}  // namespace

struct OccupancyMap::Impl {
  explicit Impl(double resolution) : tree(resolution) {}
  BatchOcTree tree;
  // Bounds(), computed on first use after a change of the tree (reset by
  // every non-const method); the mutex because const queries may run on
  // several threads at once.
  std::mutex bounds_mutex;
  std::optional<Eigen::AlignedBox3d> bounds;
};

const octomap::OcTree& OccupancyMapAccess::Octree(const OccupancyMap& map) {
  return map.impl_->tree;
}

Status OccupancyOptions::Check() const {
  if (!(resolution > 0) || !std::isfinite(resolution)) {
    return InvalidArgument("occupancy: resolution must be > 0 metres");
  }
  if (!(prob_miss >= 0 && prob_miss < prob_hit && prob_hit <= 1)) {
    return InvalidArgument("occupancy: expected 0 <= prob_miss < prob_hit <= 1");
  }
  if (!(clamping_min >= 0 && clamping_min < clamping_max && clamping_max <= 1)) {
    return InvalidArgument("occupancy: expected 0 <= clamping_min < clamping_max <= 1");
  }
  // 16-bit keys: the map spans 2^16 leaves per axis.
  return Status::Ok();
}

OccupancyMap::OccupancyMap(const OccupancyOptions& options)
    : options_(options), impl_(std::make_unique<Impl>(options.resolution)) {
  impl_->tree.setProbHit(options.prob_hit);
  impl_->tree.setProbMiss(options.prob_miss);
  impl_->tree.setClampingThresMin(options.clamping_min);
  impl_->tree.setClampingThresMax(options.clamping_max);
}
OccupancyMap::~OccupancyMap() = default;
OccupancyMap::OccupancyMap(OccupancyMap&&) noexcept = default;
OccupancyMap& OccupancyMap::operator=(OccupancyMap&&) noexcept = default;

double OccupancyMap::resolution() const { return impl_->tree.getResolution(); }

StatusOr<OccupancyMap> OccupancyMap::Create(double resolution) {
  OccupancyOptions options;
  options.resolution = resolution;
  PERCEPT_RETURN_IF_ERROR(options.Check());
  return OccupancyMap(options);
}

StatusOr<OccupancyMap> OccupancyMap::Read(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(const std::string bytes, ReadFile(path));
  PERCEPT_ASSIGN_OR_RETURN(const TreeHeader header, ParseHeader(path, bytes));
  // OctoMap's readers read no data for a header size of 0 (an empty tree).
  const bool empty = header.has_size && header.size == 0;
  DataWalker walker(bytes, header.data_offset, header.binary);
  if (!empty) {
    if (!walker.Walk()) return FileError(path, walker.error_offset(), walker.error());
    if (header.has_size && header.size != walker.nodes()) {
      return FileError(path, header.size_offset,
                       "header says size " + std::to_string(header.size) +
                           " nodes but the data holds " + std::to_string(walker.nodes()));
    }
  }
  // The tree as OctoMap's readBinary / AbstractOcTree::read build it: a new
  // tree of the header's resolution (default probabilities and clamping),
  // then OctoMap's node reader on the checked records.
  OccupancyOptions options;
  options.resolution = header.resolution;
  OccupancyMap map(options);
  octomap::OcTree& tree = map.impl_->tree;
  if (!empty) {
    MemoryBuffer buffer(bytes.data() + header.data_offset,
                        walker.position() - header.data_offset);
    std::istream data(&buffer);
    if (header.binary) {
      tree.readBinaryData(data);
    } else {
      tree.readData(data);
    }
    if (!data || tree.size() != walker.nodes()) {
      return FileError(path, header.data_offset, "OctoMap could not read the tree data");
    }
  }
  map.options_.resolution = tree.getResolution();
  map.options_.prob_hit = tree.getProbHit();
  map.options_.prob_miss = tree.getProbMiss();
  map.options_.clamping_min = tree.getClampingThresMin();
  map.options_.clamping_max = tree.getClampingThresMax();
  return map;
}

uint64_t OccupancyMap::EstimateBytes(const std::vector<Scan>& scans,
                                     const OccupancyOptions& options) {
  const double res = options.resolution;
  double total = 0;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
  for (const Scan& s : scans) {
    const Eigen::Vector3d o = s.world_from_sensor.translation;
    Eigen::Vector3d slo = o, shi = o;
    double cells = 0;
    const Eigen::Matrix3d r = s.world_from_sensor.rotation.toRotationMatrix();
    for (Eigen::Index i = 0; i < s.points.positions.cols(); ++i) {
      const Eigen::Vector3d local = s.points.positions.col(i) + s.points.origin;
      double range = local.norm();
      if (options.max_range >= 0) range = std::min(range, options.max_range);
      cells += range / res + 1;
      const Eigen::Vector3d w = r * local + o;
      slo = slo.cwiseMin(w);
      shi = shi.cwiseMax(w);
    }
    const Eigen::Vector3d extent = (shi - slo) / res + Eigen::Vector3d::Ones();
    total += std::min(cells, extent.prod());
    lo = lo.cwiseMin(slo);
    hi = hi.cwiseMax(shi);
  }
  if (scans.empty()) return 0;
  const double union_cells = ((hi - lo) / res + Eigen::Vector3d::Ones()).prod();
  const double voxels = std::min(total, union_cells);
  // A leaf (16 bytes) plus its share of the inner nodes above it (each 16
  // bytes and an 8-pointer child array), counted as if a quarter of the
  // leaves had a parent of their own: an upper bound for scanned geometry.
  return static_cast<uint64_t>(voxels * (16.0 + 0.25 * (16.0 + 64.0)));
}

StatusOr<uint64_t> OccupancyMap::CheckMemory(const std::vector<Scan>& scans,
                                              const OccupancyOptions& options) {
  const uint64_t estimate = EstimateBytes(scans, options);
  const uint64_t limit =
      options.max_memory_bytes > 0 ? options.max_memory_bytes : AvailableMemory() / 10 * 8;
  if (estimate > limit) {
    return FailedPrecondition(
        "occupancy: the map would need about " + Gigabytes(estimate) + " at " +
        std::to_string(options.resolution) + " m resolution, more than the " + Gigabytes(limit) +
        " allowed (80% of the memory available): choose a coarser resolution or a max_range");
  }
  return estimate;
}

StatusOr<InsertStats> OccupancyMap::Insert(const std::vector<Scan>& scans) {
  PERCEPT_RETURN_IF_ERROR(options_.Check());
  for (const Scan& s : scans) {
    if (!s.has_pose) return InvalidArgument("occupancy: scan '" + s.name + "' has no pose");
  }
  InsertStats stats;
  PERCEPT_ASSIGN_OR_RETURN(stats.estimated_bytes, CheckMemory(scans, options_));
  const auto start = std::chrono::steady_clock::now();
  const int threads = ResolveThreads(options_.threads, 1u << 20);
  BatchOcTree& tree = impl_->tree;
  impl_->bounds.reset();
  auto apply = [&](const ScanUpdate& u) {
    tree.Apply(u.updates);
    stats.free_updates += u.free;
    stats.occupied_updates += u.occupied;
    stats.points += u.points;
    ++stats.scans;
  };
  // Cast the rays of the next scans while the updates of scan i are applied:
  // `threads` scans ahead, each on one thread (a scan's few thousand rays
  // split over threads cost more in merging than they gain). The key
  // computation only reads the tree's key geometry (resolution), never its
  // nodes, so it runs beside the updates.
  std::deque<std::future<ScanUpdate>> ahead;
  size_t launched = 0;
  auto launch_more = [&] {
    while (launched < scans.size() && ahead.size() < static_cast<size_t>(threads)) {
      const size_t i = launched++;
      ahead.push_back(std::async(std::launch::async, [&, i] {
        return ComputeUpdate(tree, scans[i], options_.max_range, options_.discretize, 1);
      }));
    }
  };
  launch_more();
  for (size_t i = 0; i < scans.size(); ++i) {
    ScanUpdate current = ahead.front().get();
    ahead.pop_front();
    if (options_.cancelled && options_.cancelled()) {
      for (auto& f : ahead) f.wait();
      return Cancelled("occupancy: interrupted after " + std::to_string(i) + " scans");
    }
    launch_more();
    apply(current);
    if (options_.progress) options_.progress(i + 1, scans.size());
  }
  stats.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return stats;
}

void OccupancyMap::SetBox(const Eigen::Vector3d& min, const Eigen::Vector3d& max,
                          Occupancy state) {
  octomap::OcTree& tree = impl_->tree;
  octomap::OcTreeKey lo, hi;
  if (!min.allFinite() || !max.allFinite() ||
      !tree.coordToKeyChecked(min.x(), min.y(), min.z(), lo) ||
      !tree.coordToKeyChecked(max.x(), max.y(), max.z(), hi)) {
    return;
  }
  impl_->bounds.reset();
  // A centre given by the caller may carry rounding: compare with a margin.
  const double eps = 1e-3 * tree.getResolution();
  for (unsigned x = lo[0]; x <= hi[0]; ++x) {
    for (unsigned y = lo[1]; y <= hi[1]; ++y) {
      for (unsigned z = lo[2]; z <= hi[2]; ++z) {
        const octomap::OcTreeKey key(x, y, z);
        const Eigen::Vector3d c = KeyCentre(tree, key);
        if ((c.array() < min.array() - eps).any() || (c.array() > max.array() + eps).any()) {
          continue;
        }
        SetLeaf(&tree, key, state);
      }
    }
  }
  tree.updateInnerOccupancy();
}

void OccupancyMap::SetVoxel(const Eigen::Vector3d& point, Occupancy state) {
  octomap::OcTree& tree = impl_->tree;
  octomap::OcTreeKey key;
  if (!point.allFinite() || !tree.coordToKeyChecked(point.x(), point.y(), point.z(), key)) return;
  impl_->bounds.reset();
  SetLeaf(&tree, key, state);
  tree.updateInnerOccupancy();
}

void OccupancyMap::Prune() {
  impl_->bounds.reset();
  impl_->tree.prune();
}

void OccupancyMap::ToMaxLikelihood() {
  impl_->bounds.reset();
  impl_->tree.toMaxLikelihood();
  impl_->tree.prune();
}

Status OccupancyMap::WriteOt(const std::string& path) const {
  std::ostringstream out(std::ios::binary);
  if (!impl_->tree.write(out)) return IoError(path + ": OctoMap could not serialise the tree");
  return WriteFileAtomic(path, out.str());
}

Status OccupancyMap::WriteBt(const std::string& path) {
  ToMaxLikelihood();
  std::ostringstream out(std::ios::binary);
  if (!impl_->tree.writeBinaryConst(out)) {
    return IoError(path + ": OctoMap could not serialise the tree");
  }
  return WriteFileAtomic(path, out.str());
}

OccupancyStats OccupancyMap::Stats() const {
  const octomap::OcTree& tree = impl_->tree;
  OccupancyStats s;
  s.resolution = tree.getResolution();
  s.nodes = tree.size();
  s.memory_bytes = tree.memoryUsage();
  s.full_grid_bytes = tree.size() > 0 ? tree.memoryFullGrid() : 0;
  for (auto it = tree.begin_tree(), end = tree.end_tree(); it != end; ++it) {
    if (tree.isNodeAtThreshold(*it)) ++s.thresholded_nodes;
    if (it.isLeaf()) {
      ++s.leaves;
      if (tree.isNodeOccupied(*it)) {
        ++s.occupied_leaves;
      } else {
        ++s.free_leaves;
      }
    }
  }
  if (tree.size() > 0) {
    tree.getMetricMin(s.min.x(), s.min.y(), s.min.z());
    tree.getMetricMax(s.max.x(), s.max.y(), s.max.z());
  }
  return s;
}

Occupancy OccupancyMap::At(const Eigen::Vector3d& p) const {
  const octomap::OcTreeNode* node = Find(impl_->tree, p);
  if (node == nullptr) return Occupancy::kUnknown;
  return impl_->tree.isNodeOccupied(node) ? Occupancy::kOccupied : Occupancy::kFree;
}

double OccupancyMap::Probability(const Eigen::Vector3d& p) const {
  const octomap::OcTreeNode* node = Find(impl_->tree, p);
  return node == nullptr ? -1.0 : node->getOccupancy();
}

Eigen::AlignedBox3d OccupancyMap::Bounds() const {
  std::lock_guard<std::mutex> lock(impl_->bounds_mutex);
  if (!impl_->bounds) {
    const octomap::OcTree& tree = impl_->tree;
    Eigen::AlignedBox3d box;  // empty
    for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
      const Eigen::Vector3d c(it.getX(), it.getY(), it.getZ());
      const Eigen::Vector3d half = Eigen::Vector3d::Constant(0.5 * it.getSize());
      box.extend(c - half);
      box.extend(c + half);
    }
    impl_->bounds = box;
  }
  return *impl_->bounds;
}

bool OccupancyMap::IsFree(const Eigen::Vector3d& point, bool unknown_is_free) const {
  if (!point.allFinite() || !Bounds().contains(point)) return false;
  const Occupancy state = At(point);
  return state == Occupancy::kFree || (unknown_is_free && state == Occupancy::kUnknown);
}

double OccupancyMap::DistanceToOccupied(const Eigen::Vector3d& point, double max_distance) const {
  const double inf = std::numeric_limits<double>::infinity();
  const octomap::OcTree& tree = impl_->tree;
  octomap::OcTreeKey centre;
  if (!point.allFinite() || !(max_distance >= 0.0) || !std::isfinite(max_distance) ||
      !tree.coordToKeyChecked(point.x(), point.y(), point.z(), centre)) {
    return inf;
  }
  // Every leaf centre within max_distance lies in this cube of keys around
  // the point's own: (2 n + 1)^3 look-ups.
  const int n =
      static_cast<int>(std::ceil(std::min(max_distance / tree.getResolution(), 65536.0))) + 1;
  double best = inf;
  for (int dx = -n; dx <= n; ++dx) {
    for (int dy = -n; dy <= n; ++dy) {
      for (int dz = -n; dz <= n; ++dz) {
        const int kx = centre[0] + dx, ky = centre[1] + dy, kz = centre[2] + dz;
        if (kx < 0 || ky < 0 || kz < 0 || kx > 65535 || ky > 65535 || kz > 65535) continue;
        const octomap::OcTreeKey key(kx, ky, kz);
        const double d = (KeyCentre(tree, key) - point).norm();
        if (d > max_distance || d >= best) continue;
        const octomap::OcTreeNode* node = tree.search(key);
        if (node != nullptr && tree.isNodeOccupied(node)) best = d;
      }
    }
  }
  return best;
}

bool OccupancyMap::CastRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                           double max_range, bool ignore_unknown, Eigen::Vector3d* hit) const {
  octomap::point3d end;
  const bool found = impl_->tree.castRay(
      octomap::point3d(origin.x(), origin.y(), origin.z()),
      octomap::point3d(direction.x(), direction.y(), direction.z()), end, ignore_unknown,
      max_range);
  if (found && hit != nullptr) *hit = Eigen::Vector3d(end.x(), end.y(), end.z());
  return found;
}

namespace {
std::vector<Voxel> Leaves(const octomap::OcTree& tree, bool occupied) {
  std::vector<Voxel> out;
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    if (tree.isNodeOccupied(*it) != occupied) continue;
    out.push_back({Eigen::Vector3d(it.getX(), it.getY(), it.getZ()), it.getSize(),
                   it->getOccupancy()});
  }
  return out;
}

bool SameNode(const octomap::OcTree& a, const octomap::OcTreeNode* na, const octomap::OcTree& b,
              const octomap::OcTreeNode* nb, bool compare_log_odds, float eps) {
  if (a.isNodeOccupied(na) != b.isNodeOccupied(nb)) return false;
  if (compare_log_odds && std::abs(na->getLogOdds() - nb->getLogOdds()) > eps) return false;
  for (unsigned i = 0; i < 8; ++i) {
    const bool ea = a.nodeChildExists(na, i), eb = b.nodeChildExists(nb, i);
    if (ea != eb) return false;
    if (ea && !SameNode(a, a.getNodeChild(na, i), b, b.getNodeChild(nb, i), compare_log_odds, eps)) {
      return false;
    }
  }
  return true;
}
}  // namespace

std::vector<Voxel> OccupancyMap::OccupiedVoxels() const { return Leaves(impl_->tree, true); }
std::vector<Voxel> OccupancyMap::FreeVoxels() const { return Leaves(impl_->tree, false); }

bool OccupancyMap::SameTree(const OccupancyMap& other, bool compare_log_odds, float eps) const {
  const octomap::OcTree& a = impl_->tree;
  const octomap::OcTree& b = other.impl_->tree;
  if (a.getResolution() != b.getResolution() || a.size() != b.size()) return false;
  if (a.getRoot() == nullptr || b.getRoot() == nullptr) return a.getRoot() == b.getRoot();
  return SameNode(a, a.getRoot(), b, b.getRoot(), compare_log_odds, eps);
}

Status OccupancyMap::WriteOccupiedPly(const std::string& path) const {
  const std::vector<Voxel> voxels = OccupiedVoxels();
  PointSet points;
  points.Resize(voxels.size());
  points.colors.resize(3, static_cast<Eigen::Index>(voxels.size()));
  double zlo = INFINITY, zhi = -INFINITY;
  for (const Voxel& v : voxels) {
    zlo = std::min(zlo, v.center.z());
    zhi = std::max(zhi, v.center.z());
  }
  cv::Mat ramp(1, 256, CV_8UC1);
  for (int i = 0; i < 256; ++i) ramp.at<uint8_t>(0, i) = static_cast<uint8_t>(i);
  cv::Mat jet;
  cv::applyColorMap(ramp, jet, cv::COLORMAP_JET);
  for (size_t i = 0; i < voxels.size(); ++i) {
    const Eigen::Index c = static_cast<Eigen::Index>(i);
    points.positions.col(c) = voxels[i].center;
    const int level = zhi > zlo ? static_cast<int>(255 * (voxels[i].center.z() - zlo) / (zhi - zlo)) : 0;
    const cv::Vec3b bgr = jet.at<cv::Vec3b>(0, level);
    points.colors.col(c) << bgr[2], bgr[1], bgr[0];
  }
  return cloud::WriteCloud(path, points);
}

Status OccupancyMap::WriteTopViewPng(const std::string& path) const {
  const octomap::OcTree& tree = impl_->tree;
  if (tree.size() == 0) return FailedPrecondition(path + ": the map is empty, no top view");
  const OccupancyStats s = Stats();
  double res = tree.getResolution();
  // At most 4096 pixels on a side.
  const double span = std::max(s.max.x() - s.min.x(), s.max.y() - s.min.y());
  while (span / res > 4096) res *= 2;
  const int w = std::max(1, static_cast<int>(std::ceil((s.max.x() - s.min.x()) / res)));
  const int h = std::max(1, static_cast<int>(std::ceil((s.max.y() - s.min.y()) / res)));
  cv::Mat top(h, w, CV_32F, cv::Scalar(-INFINITY));
  cv::Mat seen(h, w, CV_8U, cv::Scalar(0));
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    const double half = it.getSize() / 2;
    const int x0 = std::clamp(static_cast<int>((it.getX() - half - s.min.x()) / res), 0, w - 1);
    const int x1 = std::clamp(static_cast<int>((it.getX() + half - s.min.x()) / res - 1e-9), 0, w - 1);
    const int y0 = std::clamp(static_cast<int>((it.getY() - half - s.min.y()) / res), 0, h - 1);
    const int y1 = std::clamp(static_cast<int>((it.getY() + half - s.min.y()) / res - 1e-9), 0, h - 1);
    const bool occ = tree.isNodeOccupied(*it);
    const float top_z = static_cast<float>(it.getZ() + half);
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        seen.at<uint8_t>(h - 1 - y, x) = 1;
        if (occ) top.at<float>(h - 1 - y, x) = std::max(top.at<float>(h - 1 - y, x), top_z);
      }
    }
  }
  cv::Mat level(h, w, CV_8U, cv::Scalar(0));
  const double zr = std::max(1e-9, s.max.z() - s.min.z());
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const float z = top.at<float>(y, x);
      if (std::isfinite(z)) {
        level.at<uint8_t>(y, x) =
            static_cast<uint8_t>(std::clamp(255.0 * (z - s.min.z()) / zr, 0.0, 255.0));
      }
    }
  }
  cv::Mat image;
  cv::applyColorMap(level, image, cv::COLORMAP_JET);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (std::isfinite(top.at<float>(y, x))) continue;
      image.at<cv::Vec3b>(y, x) =
          seen.at<uint8_t>(y, x) ? cv::Vec3b(210, 210, 210) : cv::Vec3b(255, 255, 255);
    }
  }
  std::vector<uchar> png;
  if (!cv::imencode(".png", image, png)) return IoError(path + ": could not encode the PNG");
  return WriteFileAtomic(path, std::string(png.begin(), png.end()));
}

}  // namespace percept::maps
