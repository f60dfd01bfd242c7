#include "percept/cloud/kdtree.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "percept/core/parallel.h"

namespace percept::cloud {

// Bounds computed by add/subtract of squares (the incremental cell distance)
// may round a hair above the true distance; pruning allows this much slack
// so that a point at exactly the bound is never missed.
constexpr double kPruneSlack = 1 + 1e-12;

// Layout: points in tree order, xyz interleaved (coords_), leaves of at
// most leaf_size contiguous points; nodes depth first (left child = next
// node); each node keeps its cell (the region its splits bound) and the
// tight box of its points.
//
// The searches. Top down, each descends into the child on the query's side
// first and visits the far child only when the (incrementally updated)
// squared distance from the query to the far cell is within the current
// bound (Arya & Mount: `off[d]` is the query's offset from the current cell
// along dimension d, 0 inside, `rd` the sum of their squares) and, for inner
// nodes, so is the distance to the far child's point box. The hinted
// searches (NearestFrom, KnnFrom) go bottom up instead: the hint's leaf
// first, then each ancestor's other child, stopping as soon as the ball of
// the current bound lies inside the cell reached.
class KdTreeSearch {
 public:
  using Node = KdTree::Node;

  struct NearestState {
    const double* q;
    double bound;  // best squared distance so far (starts at max_dist_sq)
    int32_t best = -1;
  };

  // Iterative: descend to the query's leaf, stacking the far children that
  // are within the bound, then resume from the stack (deepest first).
  static void Nearest(const KdTree& t, int32_t start, double rd, const double* root_off,
                      NearestState* s) {
    struct Pending {
      int32_t node;
      double rd;
      double off[3];
    };
    Pending stack[64];  // the depth is at most ~log2(n) + 1 < 64
    int top = 0;
    int32_t ni = start;
    double off[3] = {root_off[0], root_off[1], root_off[2]};
    const Node* nodes = t.nodes_.data();
    const double* q = s->q;
    for (;;) {
      const Node* n = nodes + ni;
      while (n->dim >= 0) {
        const int d = n->dim;
        const double diff = q[d] - n->split;
        const int32_t near_child = diff < 0 ? ni + 1 : n->a;
        const int32_t far_child = diff < 0 ? n->a : ni + 1;
        const double far_rd = rd - off[d] * off[d] + diff * diff;
        if (far_rd <= s->bound * kPruneSlack) {
          Pending& p = stack[top++];
          p.node = far_child;
          p.rd = far_rd;
          p.off[0] = off[0];
          p.off[1] = off[1];
          p.off[2] = off[2];
          p.off[d] = diff;
        }
        ni = near_child;
        n = nodes + ni;
      }
      ScanNearest(t, *n, s);
      for (;;) {
        if (top == 0) return;
        const Pending& p = stack[--top];
        const double bound = s->bound * kPruneSlack;
        if (p.rd <= bound && (nodes[p.node].dim < 0 || BoxDistance(t, p.node, q) <= bound)) {
          ni = p.node;
          rd = p.rd;
          off[0] = p.off[0];
          off[1] = p.off[1];
          off[2] = p.off[2];
          break;
        }
      }
    }
  }

  static void ScanNearest(const KdTree& t, const Node& n, NearestState* s) {
    const double* c = t.coords_.data() + 3 * static_cast<size_t>(n.a);
    const double qx = s->q[0], qy = s->q[1], qz = s->q[2];
    double bound = s->bound;
    int32_t best = s->best;
    for (int32_t i = n.a; i < n.b; ++i, c += 3) {
      const double dx = c[0] - qx, dy = c[1] - qy, dz = c[2] - qz;
      const double d2 = dx * dx + dy * dy + dz * dz;
      if (d2 <= bound) {
        bound = d2;
        best = i;
      }
    }
    s->bound = bound;
    s->best = best;
  }

  // The k best (dist_sq, tree position) so far: a sorted array for small k
  // (insertion shifts a few entries), a bounded max-heap for large k.
  struct KnnState {
    static constexpr size_t kSortedUpTo = 64;
    const double* q;
    size_t k;
    double max_dist_sq;
    std::vector<std::pair<double, int32_t>>* best;
    bool sorted = true;
    double worst = 0;  // the k-th distance once k are known

    KnnState(const double* query, size_t count, double limit,
             std::vector<std::pair<double, int32_t>>* storage)
        : q(query), k(count), max_dist_sq(limit), best(storage), sorted(count <= kSortedUpTo) {
      best->clear();
      best->reserve(k);
    }
    double Bound() const { return best->size() < k ? max_dist_sq : worst; }
    void Offer(double d2, int32_t i) {
      std::vector<std::pair<double, int32_t>>& b = *best;
      if (b.size() < k) {
        if (!(d2 <= max_dist_sq)) return;
        if (sorted) {
          size_t pos = b.size();
          b.emplace_back();
          while (pos > 0 && b[pos - 1].first > d2) {
            b[pos] = b[pos - 1];
            --pos;
          }
          b[pos] = {d2, i};
        } else {
          b.emplace_back(d2, i);
          std::push_heap(b.begin(), b.end());
        }
        if (b.size() == k) worst = sorted ? b.back().first : b.front().first;
      } else if (d2 < worst) {
        if (sorted) {
          size_t pos = k - 1;
          while (pos > 0 && b[pos - 1].first > d2) {
            b[pos] = b[pos - 1];
            --pos;
          }
          b[pos] = {d2, i};
          worst = b.back().first;
        } else {
          std::pop_heap(b.begin(), b.end());
          b.back() = {d2, i};
          std::push_heap(b.begin(), b.end());
          worst = b.front().first;
        }
      }
    }
    // Closest first.
    void Finish() {
      if (!sorted) std::sort_heap(best->begin(), best->end());
    }
  };

  // Depth-first search below node ni for KnnState and RadiusState: every
  // point within s->Bound() (inclusive) of s->q is offered as
  // s->Offer(d2, tree position); Bound() may shrink as points are offered.
  // rd is the squared distance from q to node ni's cell, off its offsets.
  template <typename State>
  static void Descend(const KdTree& t, int32_t ni, double rd, double* off, State* s) {
    const Node& n = t.nodes_[ni];
    if (n.dim < 0) {
      const double* c = t.coords_.data() + 3 * static_cast<size_t>(n.a);
      for (int32_t i = n.a; i < n.b; ++i, c += 3) {
        const double dx = c[0] - s->q[0], dy = c[1] - s->q[1], dz = c[2] - s->q[2];
        const double d2 = dx * dx + dy * dy + dz * dz;
        if (d2 <= s->Bound()) s->Offer(d2, i);
      }
      return;
    }
    const int d = n.dim;
    const double diff = s->q[d] - n.split;
    const int32_t near_child = diff < 0 ? ni + 1 : n.a;
    const int32_t far_child = diff < 0 ? n.a : ni + 1;
    Descend(t, near_child, rd, off, s);
    const double old = off[d];
    const double far_rd = rd - old * old + diff * diff;
    const double bound = s->Bound() * kPruneSlack;
    if (far_rd > bound) return;
    if (t.nodes_[far_child].dim >= 0 && BoxDistance(t, far_child, s->q) > bound) return;
    off[d] = diff;
    Descend(t, far_child, far_rd, off, s);
    off[d] = old;
  }

  // Every point within sqrt(r2): original indices and squared distances.
  struct RadiusState {
    const double* q;
    double r2;
    const int32_t* order;  // tree position -> original index
    std::vector<int>* indices;
    std::vector<double>* dist_sq;
    double Bound() const { return r2; }
    void Offer(double d2, int32_t i) {
      indices->push_back(order[i]);
      dist_sq->push_back(d2);
    }
  };

  // Squared distance from q to the tight box of node ni's points: a second,
  // sharper test for subtrees the cell test lets through (cells of surface
  // scans are mostly empty space).
  static double BoxDistance(const KdTree& t, int32_t ni, const double* q) {
    const double* lo = t.boxes_.data() + 6 * static_cast<size_t>(ni);
    const double* hi = lo + 3;
    double rd = 0;
    for (int d = 0; d < 3; ++d) {
      const double v = std::max(std::max(lo[d] - q[d], q[d] - hi[d]), 0.0);
      rd += v * v;
    }
    return rd;
  }

  // Offsets of q from node ni's cell and their squared sum.
  static double CellDistance(const KdTree& t, int32_t ni, const double* q, double* off) {
    const double* lo = t.cells_.data() + 6 * static_cast<size_t>(ni);
    const double* hi = lo + 3;
    double rd = 0;
    for (int d = 0; d < 3; ++d) {
      off[d] = q[d] < lo[d] ? q[d] - lo[d] : (q[d] > hi[d] ? q[d] - hi[d] : 0.0);
      rd += off[d] * off[d];
    }
    return rd;
  }

  // Whether the ball about q of squared radius r2 lies strictly inside node
  // ni's cell: then no point outside the cell can beat r2.
  static bool BallInCell(const KdTree& t, int32_t ni, const double* q, double r2) {
    const double* lo = t.cells_.data() + 6 * static_cast<size_t>(ni);
    const double* hi = lo + 3;
    const double r2s = r2 * kPruneSlack;
    for (int d = 0; d < 3; ++d) {
      const double a = q[d] - lo[d], b = hi[d] - q[d];
      if (!(a > 0 && b > 0 && a * a > r2s && b * b > r2s)) return false;
    }
    return true;
  }

  // Offsets of q from the root's bounding box and their squared sum.
  static double RootDistance(const KdTree& t, const double* q, double* off) {
    double rd = 0;
    for (int d = 0; d < 3; ++d) {
      off[d] = q[d] < t.lo_[d] ? q[d] - t.lo_[d] : (q[d] > t.hi_[d] ? q[d] - t.hi_[d] : 0.0);
      rd += off[d] * off[d];
    }
    return rd;
  }
};

struct KdTree::BuildPoint {
  double p[3];
  int32_t index;
};

struct KdTree::BuildOutput {
  std::vector<Node> nodes;
  std::vector<double> cells, boxes;

  void Reserve(size_t n) {
    nodes.reserve(n);
    cells.reserve(6 * n);
    boxes.reserve(6 * n);
  }
  // Appends `sub` (built with local indices, its root's parent -1) below
  // node `parent`; returns the index of sub's root.
  int32_t Append(const BuildOutput& sub, int32_t parent) {
    const int32_t offset = static_cast<int32_t>(nodes.size());
    for (Node node : sub.nodes) {
      if (node.dim >= 0) node.a += offset;  // the right child
      node.parent = node.parent < 0 ? parent : node.parent + offset;
      nodes.push_back(node);
    }
    cells.insert(cells.end(), sub.cells.begin(), sub.cells.end());
    boxes.insert(boxes.end(), sub.boxes.begin(), sub.boxes.end());
    return offset;
  }
};

// Subtrees at least this large are built on their own thread.
constexpr int32_t kParallelBuildMin = 8192;

KdTree::KdTree(const Eigen::Matrix3Xd& points, int leaf_size, int threads) {
  leaf_size = std::max(1, leaf_size);
  const double* data = points.data();
  const int32_t n_all = static_cast<int32_t>(points.cols());
  // The points are sorted as contiguous records (coordinates and column),
  // which keeps nth_element's accesses local.
  std::vector<BuildPoint> build;
  build.reserve(static_cast<size_t>(n_all));
  for (int32_t i = 0; i < n_all; ++i) {
    const double* p = data + 3 * static_cast<size_t>(i);
    if (std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2])) {
      build.push_back({{p[0], p[1], p[2]}, i});
    }
  }
  num_points_ = build.size();
  if (num_points_ == 0) return;
  BuildOutput out;
  out.Reserve(4 * num_points_ / static_cast<size_t>(leaf_size) + 1);
  const double inf = std::numeric_limits<double>::infinity();
  const double root_cell[6] = {-inf, -inf, -inf, inf, inf, inf};
  Build(build.data(), 0, static_cast<int32_t>(num_points_), leaf_size, -1, root_cell,
        ResolveThreads(threads, num_points_ / kParallelBuildMin), &out);
  nodes_ = std::move(out.nodes);
  cells_ = std::move(out.cells);
  boxes_ = std::move(out.boxes);
  leaf_of_.assign(static_cast<size_t>(n_all), -1);
  for (size_t ni = 0; ni < nodes_.size(); ++ni) {
    const Node& node = nodes_[ni];
    if (node.dim >= 0) continue;
    for (int32_t i = node.a; i < node.b; ++i) leaf_of_[build[i].index] = static_cast<int32_t>(ni);
  }

  order_.reserve(num_points_);
  coords_.reserve(3 * num_points_);
  for (int d = 0; d < 3; ++d) {
    lo_[d] = std::numeric_limits<double>::infinity();
    hi_[d] = -std::numeric_limits<double>::infinity();
  }
  for (size_t i = 0; i < num_points_; ++i) {
    order_.push_back(build[i].index);
    for (int d = 0; d < 3; ++d) {
      const double v = build[i].p[d];
      coords_.push_back(v);
      lo_[d] = std::min(lo_[d], v);
      hi_[d] = std::max(hi_[d], v);
    }
  }
}

int32_t KdTree::Build(BuildPoint* points, int32_t begin, int32_t end, int leaf_size,
                      int32_t parent, const double* cell, int threads, BuildOutput* out) {
  const int32_t index = static_cast<int32_t>(out->nodes.size());
  out->nodes.emplace_back();
  out->nodes.back().parent = parent;
  out->cells.insert(out->cells.end(), cell, cell + 6);
  double lo[3], hi[3];
  for (int d = 0; d < 3; ++d) {
    lo[d] = std::numeric_limits<double>::infinity();
    hi[d] = -std::numeric_limits<double>::infinity();
  }
  for (int32_t i = begin; i < end; ++i) {
    const double* p = points[i].p;
    for (int d = 0; d < 3; ++d) {
      lo[d] = std::min(lo[d], p[d]);
      hi[d] = std::max(hi[d], p[d]);
    }
  }
  out->boxes.insert(out->boxes.end(), lo, lo + 3);
  out->boxes.insert(out->boxes.end(), hi, hi + 3);
  int dim = 0;
  for (int d = 1; d < 3; ++d) {
    if (hi[d] - lo[d] > hi[dim] - lo[dim]) dim = d;
  }
  // A leaf when small enough, or when every point is the same (duplicates).
  if (end - begin <= leaf_size || !(hi[dim] > lo[dim])) {
    Node& node = out->nodes[index];
    node.dim = -1;
    node.a = begin;
    node.b = end;
    return index;
  }
  const int32_t mid = begin + (end - begin) / 2;
  std::nth_element(points + begin, points + mid, points + end,
                   [dim](const BuildPoint& x, const BuildPoint& y) { return x.p[dim] < y.p[dim]; });
  const double split = points[mid].p[dim];
  double left_cell[6], right_cell[6];
  std::copy(cell, cell + 6, left_cell);
  std::copy(cell, cell + 6, right_cell);
  left_cell[3 + dim] = split;  // left: coordinate <= split
  right_cell[dim] = split;     // right: coordinate >= split
  int32_t right = -1;
  if (threads >= 2 && end - begin >= 2 * kParallelBuildMin) {
    // The two halves on two threads, into their own outputs, then appended
    // in depth-first order: the same tree as the sequential build.
    BuildOutput halves[2];
    const int split_threads[2] = {threads / 2, threads - threads / 2};
    const Status status = ParallelFor(2, 2, [&](size_t k, int) {
      halves[k].Reserve(static_cast<size_t>(4 * (end - begin) / (2 * leaf_size) + 1));
      if (k == 0) {
        Build(points, begin, mid, leaf_size, -1, left_cell, split_threads[0], &halves[0]);
      } else {
        Build(points, mid, end, leaf_size, -1, right_cell, split_threads[1], &halves[1]);
      }
      return Status::Ok();
    });
    (void)status;  // the builds never fail
    out->Append(halves[0], index);  // at index + 1
    right = out->Append(halves[1], index);
  } else {
    Build(points, begin, mid, leaf_size, index, left_cell, 1, out);  // at index + 1
    right = Build(points, mid, end, leaf_size, index, right_cell, 1, out);
  }
  Node& node = out->nodes[index];  // not held across the recursion (reallocation)
  node.dim = dim;
  node.split = split;
  node.a = right;
  return index;
}

int KdTree::Nearest(const Eigen::Vector3d& query, double max_dist_sq, double* dist_sq) const {
  if (num_points_ == 0 || !query.allFinite() || !(max_dist_sq >= 0)) return -1;
  const double* q = query.data();
  double off[3];
  const double rd = KdTreeSearch::RootDistance(*this, q, off);
  if (rd > max_dist_sq * kPruneSlack) return -1;
  KdTreeSearch::NearestState s{q, max_dist_sq};
  KdTreeSearch::Nearest(*this, 0, rd, off, &s);
  if (s.best < 0) return -1;
  if (dist_sq != nullptr) *dist_sq = s.bound;
  return order_[s.best];
}

int KdTree::NearestFrom(const Eigen::Vector3d& query, int hint, double max_dist_sq,
                        double* dist_sq) const {
  if (hint < 0 || static_cast<size_t>(hint) >= leaf_of_.size() || leaf_of_[hint] < 0) {
    return Nearest(query, max_dist_sq, dist_sq);
  }
  if (num_points_ == 0 || !query.allFinite() || !(max_dist_sq >= 0)) return -1;
  const double* q = query.data();
  KdTreeSearch::NearestState s{q, max_dist_sq};
  // Bottom up: the hint's leaf, then each ancestor's other child, until the
  // ball of the best distance so far lies inside the current cell.
  int32_t ni = leaf_of_[hint];
  KdTreeSearch::ScanNearest(*this, nodes_[ni], &s);
  while (nodes_[ni].parent >= 0 && !KdTreeSearch::BallInCell(*this, ni, q, s.bound)) {
    const int32_t parent = nodes_[ni].parent;
    const int32_t sibling = ni == parent + 1 ? nodes_[parent].a : parent + 1;
    double off[3];
    const double rd = KdTreeSearch::CellDistance(*this, sibling, q, off);
    if (rd <= s.bound * kPruneSlack) KdTreeSearch::Nearest(*this, sibling, rd, off, &s);
    ni = parent;
  }
  if (s.best < 0) return -1;
  if (dist_sq != nullptr) *dist_sq = s.bound;
  return order_[s.best];
}

void KdTree::Knn(const Eigen::Vector3d& query, int k, std::vector<int>* indices,
                 std::vector<double>* dist_sq, double max_dist_sq) const {
  indices->clear();
  dist_sq->clear();
  if (num_points_ == 0 || k <= 0 || !query.allFinite() || !(max_dist_sq >= 0)) return;
  const double* q = query.data();
  double off[3];
  const double rd = KdTreeSearch::RootDistance(*this, q, off);
  if (rd > max_dist_sq * kPruneSlack) return;
  thread_local std::vector<std::pair<double, int32_t>> best;
  const size_t kk = std::min(static_cast<size_t>(k), num_points_);
  KdTreeSearch::KnnState s(q, kk, max_dist_sq, &best);
  KdTreeSearch::Descend(*this, 0, rd, off, &s);
  s.Finish();
  indices->reserve(best.size());
  dist_sq->reserve(best.size());
  for (const auto& [d2, i] : best) {
    indices->push_back(order_[i]);
    dist_sq->push_back(d2);
  }
}

void KdTree::KnnFrom(const Eigen::Vector3d& query, int hint, int k, std::vector<int>* indices,
                     std::vector<double>* dist_sq, double max_dist_sq) const {
  if (hint < 0 || static_cast<size_t>(hint) >= leaf_of_.size() || leaf_of_[hint] < 0) {
    Knn(query, k, indices, dist_sq, max_dist_sq);
    return;
  }
  indices->clear();
  dist_sq->clear();
  if (num_points_ == 0 || k <= 0 || !query.allFinite() || !(max_dist_sq >= 0)) return;
  const double* q = query.data();
  thread_local std::vector<std::pair<double, int32_t>> best;
  const size_t kk = std::min(static_cast<size_t>(k), num_points_);
  KdTreeSearch::KnnState s(q, kk, max_dist_sq, &best);
  // Bottom up from the hint's leaf, as in NearestFrom, with the k-th best
  // distance (or the limit, while fewer are known) as the ball.
  int32_t ni = leaf_of_[hint];
  double off[3] = {0, 0, 0};
  KdTreeSearch::Descend(*this, ni, 0, off, &s);  // a leaf: scanned
  while (nodes_[ni].parent >= 0 && !KdTreeSearch::BallInCell(*this, ni, q, s.Bound())) {
    const int32_t parent = nodes_[ni].parent;
    const int32_t sibling = ni == parent + 1 ? nodes_[parent].a : parent + 1;
    const double rd = KdTreeSearch::CellDistance(*this, sibling, q, off);
    const double bound = s.Bound() * kPruneSlack;
    if (rd <= bound && KdTreeSearch::BoxDistance(*this, sibling, q) <= bound) {
      KdTreeSearch::Descend(*this, sibling, rd, off, &s);
    }
    ni = parent;
  }
  s.Finish();
  indices->reserve(best.size());
  dist_sq->reserve(best.size());
  for (const auto& [d2, i] : best) {
    indices->push_back(order_[i]);
    dist_sq->push_back(d2);
  }
}

void KdTree::Radius(const Eigen::Vector3d& query, double radius, std::vector<int>* indices,
                    std::vector<double>* dist_sq, bool sorted, int max_results) const {
  indices->clear();
  dist_sq->clear();
  if (num_points_ == 0 || !query.allFinite() || !(radius >= 0)) return;
  const double r2 = radius * radius;
  if (max_results > 0) {
    Knn(query, max_results, indices, dist_sq, r2);
    return;
  }
  const double* q = query.data();
  double off[3];
  const double rd = KdTreeSearch::RootDistance(*this, q, off);
  if (rd > r2 * kPruneSlack) return;
  KdTreeSearch::RadiusState s{q, r2, order_.data(), indices, dist_sq};
  KdTreeSearch::Descend(*this, 0, rd, off, &s);
  if (!sorted) return;
  thread_local std::vector<std::pair<double, int>> pairs;
  pairs.clear();
  pairs.reserve(indices->size());
  for (size_t i = 0; i < indices->size(); ++i) pairs.emplace_back((*dist_sq)[i], (*indices)[i]);
  std::sort(pairs.begin(), pairs.end());
  for (size_t i = 0; i < pairs.size(); ++i) {
    (*dist_sq)[i] = pairs[i].first;
    (*indices)[i] = pairs[i].second;
  }
}

}  // namespace percept::cloud
