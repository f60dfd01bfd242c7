#include "percept/recognition2d/train_parts.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <numeric>
#include <optional>
#include <random>
#include <sstream>

#include <spdlog/spdlog.h>

#include "percept/core/parallel.h"
#include "percept/core/statistics.h"
#include "percept/recognition2d/image.h"

namespace percept::recognition2d {

namespace {

using Features = std::vector<float>;

// w x h cells of a (padded) level map with their top-left at (x, y), in
// FeatureMap order; false when the window leaves the map.
bool Window(const FeatureMap& m, int x, int y, int w, int h, Features* out) {
  if (x < 0 || y < 0 || x + w > m.width || y + h > m.height) return false;
  out->resize(static_cast<size_t>(w) * h * kHogDims);
  for (int j = 0; j < h; ++j)
    std::copy(m.cell(x, y + j), m.cell(x, y + j) + static_cast<size_t>(w) * kHogDims,
              out->data() + static_cast<size_t>(j) * w * kHogDims);
  return true;
}

// The padded cell whose image position (FeaturePyramid::ToImageX) is nearest `pixel`.
int CellAt(const FeaturePyramid& p, size_t level, double pixel, bool y) {
  return static_cast<int>(std::lround(pixel / p.levels[level].cell_pixels - 1.0 + (y ? p.pad_y : p.pad_x)));
}

// Where a root filter `rw` cells wide sits on an object's box: the root
// level (one with an octave of part levels below) whose cells make the
// filter's width nearest the box's, within 20%, and the cell nearest the
// box's top-left corner there.
struct RootPlace {
  size_t level = 0;
  int x = 0, y = 0;
};
std::optional<RootPlace> PlaceRoot(const FeaturePyramid& p, int interval, int rw, const Box& box) {
  RootPlace r;
  double best_err = 1e9;
  for (size_t l = static_cast<size_t>(interval); l < p.levels.size(); ++l) {
    const double e = std::abs(std::log(p.levels[l].cell_pixels * rw / box.width()));
    if (e < best_err) {
      best_err = e;
      r.level = l;
    }
  }
  if (best_err > 0.2) return std::nullopt;
  r.x = CellAt(p, r.level, box.x1, false);
  r.y = CellAt(p, r.level, box.y1, true);
  return r;
}

// The top-left cell (padded, at part level `level`) of a part window
// `2 half` cells wide centred nearest `centre` (image pixels), and back.
Eigen::Vector2i PartCell(const FeaturePyramid& p, size_t level, const Eigen::Vector2d& centre, double half) {
  const double cp = p.levels[level].cell_pixels;
  return {static_cast<int>(std::lround(centre.x() / cp - 1.0 + p.pad_x - half)),
          static_cast<int>(std::lround(centre.y() / cp - 1.0 + p.pad_y - half))};
}
Eigen::Vector2d PartCentre(const FeaturePyramid& p, size_t level, const Eigen::Vector2i& cell, double half) {
  const double cp = p.levels[level].cell_pixels;
  return {(cell.x() + half + 1.0 - p.pad_x) * cp, (cell.y() + half + 1.0 - p.pad_y) * cp};
}

constexpr double kBiasFeature = 10.0;  // the SVM's bias as a feature: less regularised

struct Svm {
  std::vector<double> w;
  double b = 0;
  double Score(const Features& x) const {
    double s = b;
    for (size_t k = 0; k < x.size(); ++k) s += w[k] * x[k];
    return s;
  }
};

// The L1-loss (hinge) linear SVM by dual coordinate descent (Hsieh et al.
// 2008, liblinear's solver), the bias a feature of value kBiasFeature.
Svm TrainSvm(const std::vector<Features>& pos, const std::vector<Features>& neg, double c, std::mt19937* rng) {
  const size_t n = pos.size() + neg.size();
  const size_t d = pos.empty() ? 0 : pos[0].size();
  std::vector<const Features*> x(n);
  std::vector<double> y(n), alpha(n, 0.0), q(n);
  for (size_t i = 0; i < n; ++i) {
    x[i] = i < pos.size() ? &pos[i] : &neg[i - pos.size()];
    y[i] = i < pos.size() ? 1.0 : -1.0;
    double qq = kBiasFeature * kBiasFeature;
    for (float v : *x[i]) qq += double(v) * v;
    q[i] = qq;
  }
  std::vector<double> w(d + 1, 0.0);  // last: bias weight
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  for (int epoch = 0; epoch < 60; ++epoch) {
    std::shuffle(order.begin(), order.end(), *rng);
    double max_pg = 0;
    for (size_t i : order) {
      const Features& xi = *x[i];
      double s = w[d] * kBiasFeature;
      for (size_t k = 0; k < d; ++k) s += w[k] * xi[k];
      const double g = y[i] * s - 1.0;
      double pg = g;
      if (alpha[i] <= 0) pg = std::min(g, 0.0);
      if (alpha[i] >= c) pg = std::max(g, 0.0);
      max_pg = std::max(max_pg, std::abs(pg));
      if (std::abs(pg) < 1e-12) continue;
      const double old = alpha[i];
      alpha[i] = std::clamp(old - g / q[i], 0.0, c);
      const double step = (alpha[i] - old) * y[i];
      for (size_t k = 0; k < d; ++k) w[k] += step * xi[k];
      w[d] += step * kBiasFeature;
    }
    if (max_pg < 1e-3) break;
  }
  Svm svm;
  svm.b = w[d] * kBiasFeature;
  w.pop_back();
  svm.w = std::move(w);
  return svm;
}

// Platt scaling: p(object | s) = 1 / (1 + exp(-(a s + b))), fitted by Newton
// steps on the log loss with Platt's smoothed targets.
std::array<double, 2> Platt(const std::vector<double>& pos, const std::vector<double>& neg) {
  const double tp = (pos.size() + 1.0) / (pos.size() + 2.0), tn = 1.0 / (neg.size() + 2.0);
  double a = 1.0, b = 0.0;
  for (int it = 0; it < 50; ++it) {
    double g0 = 0, g1 = 0, h00 = 1e-9, h01 = 0, h11 = 1e-9;
    auto add = [&](double s, double t) {
      const double p = 1.0 / (1.0 + std::exp(-(a * s + b)));
      const double r = p - t, w = p * (1 - p);
      g0 += r * s;
      g1 += r;
      h00 += w * s * s;
      h01 += w * s;
      h11 += w;
    };
    for (double s : pos) add(s, tp);
    for (double s : neg) add(s, tn);
    const double det = h00 * h11 - h01 * h01;
    if (!(std::abs(det) > 0)) break;
    const double da = (h11 * g0 - h01 * g1) / det, db = (h00 * g1 - h01 * g0) / det;
    a -= da;
    b -= db;
    if (std::abs(da) + std::abs(db) < 1e-9) break;
  }
  return {a, b};
}

// An SVM's scores on its training positives and negatives made a
// log-likelihood ratio: Platt's log-odds a s + b less the training prior,
// that is a s + offset. `error` is the share of training windows on the
// wrong side of 0.
struct Calibration {
  double scale = 1, offset = 0, error = 0;
};
Calibration Calibrate(const std::vector<double>& sp, const std::vector<double>& sn) {
  const std::array<double, 2> ab = Platt(sp, sn);
  const double prior = std::log(static_cast<double>(sp.size()) / static_cast<double>(sn.size()));
  const double wrong = static_cast<double>(std::count_if(sp.begin(), sp.end(), [](double v) { return v < 0; }) +
                                           std::count_if(sn.begin(), sn.end(), [](double v) { return v >= 0; }));
  return {ab[0], ab[1] - prior, wrong / static_cast<double>(sp.size() + sn.size())};
}

// A filter's response to a window of its size (FeatureMap order).
double Response(const FeatureMap& filter, const Features& window) {
  double v = 0;
  for (size_t k = 0; k < window.size(); ++k) v += double(filter.data[k]) * window[k];
  return v;
}

struct FilterData {
  int w = 0, h = 0;
  bool root = false;
  std::vector<Features> pos, neg;
};

// The levels [first, last) a filter is placed on: a root on the levels with
// an octave of part levels below, a part on those part levels.
std::pair<size_t, size_t> FilterLevels(const FilterData& f, const FeaturePyramid& p, int interval) {
  const size_t n = p.levels.size(), octave = static_cast<size_t>(interval);
  if (f.root) return {octave, n};
  return {0, n - std::min(n, octave)};
}

// Up to `k` windows of one filter with the highest scores above -1 (margin
// violators) on the levels [first, last) of a negative pyramid.
void HardNegatives(const FeaturePyramid& p, size_t first, size_t last, const Svm& svm, const FilterData& f,
                   int k, std::vector<Features>* out) {
  FeatureMap filter(f.w, f.h);
  for (size_t i = 0; i < filter.data.size(); ++i) filter.data[i] = static_cast<float>(svm.w[i]);
  struct Hit {
    double score;
    size_t level;
    int x, y;
  };
  std::vector<Hit> hits;
  for (size_t l = first; l < last && l < p.levels.size(); ++l) {
    const Grid r = FilterResponse(p.levels[l].features, filter);
    for (Eigen::Index y = 0; y < r.rows(); ++y)
      for (Eigen::Index x = 0; x < r.cols(); ++x) {
        const double s = r(y, x) + svm.b;
        if (s > -1.0) hits.push_back({s, l, static_cast<int>(x), static_cast<int>(y)});
      }
  }
  std::sort(hits.begin(), hits.end(), [](const Hit& a, const Hit& b) { return a.score > b.score; });
  int taken = 0;
  Features win;
  for (const Hit& h : hits) {
    if (taken >= k) break;
    if (Window(p.levels[h.level].features, h.x, h.y, f.w, f.h, &win)) {
      out->push_back(win);
      ++taken;
    }
  }
}

}  // namespace

LandmarkGroups FaceLandmarkGroups() {
  LandmarkGroups g;
  auto range = [](int a, int b) {
    std::vector<int> v;
    for (int i = a; i <= b; ++i) v.push_back(i);
    return v;
  };
  g.names = {"jaw_right", "chin", "jaw_left", "brow_right", "brow_left", "eye_right", "eye_left", "nose", "mouth"};
  g.points = {range(0, 5), range(6, 10), range(11, 16), range(17, 21), range(22, 26),
              range(36, 41), range(42, 47), range(27, 35), range(48, 67)};
  return g;
}

AnnotatedObject FaceObject(const std::string& image_path, const Eigen::Matrix<double, Eigen::Dynamic, 2>& points,
                           const LandmarkGroups& groups) {
  AnnotatedObject o;
  o.image_path = image_path;
  const Eigen::RowVector2d lo = points.colwise().minCoeff(), hi = points.colwise().maxCoeff();
  // Pixel centres at integers: the box spans their edges.
  o.box = {lo.x() - 0.5, lo.y() - 0.5, hi.x() + 0.5, hi.y() + 0.5};
  for (const std::vector<int>& g : groups.points) {
    Eigen::Vector2d m(0, 0);
    for (int i : g) m += points.row(i).transpose();
    o.parts.push_back(m / static_cast<double>(g.size()));
  }
  return o;
}

StatusOr<AnnotatedObject> ReadPartAnnotation(const std::string& path, const std::string& image_path,
                                             std::vector<std::string>* names, bool box_only) {
  std::ifstream in(path);
  if (!in) return NotFound(path + ": cannot open the part annotation");
  AnnotatedObject o;
  o.image_path = image_path;
  bool has_box = false;
  std::vector<std::string> found;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    const std::string at = path + ":" + std::to_string(line_no) + ":" + std::to_string(first + 1) + ": ";
    std::istringstream ss(line.substr(first));
    std::string word;
    ss >> word;
    if (!has_box) {
      double x1, y1, x2, y2;
      if (word != "box" || !(ss >> x1 >> y1 >> x2 >> y2))
        return ParseError(at + "expected \"box X1 Y1 X2 Y2\" first");
      if (!(x2 > x1 && y2 > y1) || !std::isfinite(x1 + y1 + x2 + y2))
        return ParseError(at + "the box needs X2 > X1 and Y2 > Y1");
      o.box = {x1, y1, x2, y2};
      has_box = true;
      continue;
    }
    double x, y;
    if (word == "box") return ParseError(at + "a second box: one object per file");
    if (!(ss >> x >> y) || !std::isfinite(x) || !std::isfinite(y))
      return ParseError(at + "expected \"NAME X Y\" (a part and its centre)");
    const size_t k = found.size();
    if (!names->empty() && (k >= names->size() || (*names)[k] != word))
      return ParseError(at + "part '" + word + "': expected " +
                        (k < names->size() ? "'" + (*names)[k] + "'" : std::string("no more parts")) +
                        ", as in the first annotation");
    found.push_back(word);
    o.parts.emplace_back(x, y);
  }
  if (!has_box) return ParseError(path + ": no \"box X1 Y1 X2 Y2\" line");
  if (found.empty()) {
    if (box_only) return o;
    return ParseError(path + ": no part lines after the box");
  }
  if (!names->empty() && found.size() != names->size())
    return ParseError(path + ": " + std::to_string(found.size()) + " parts, the first annotation has " +
                      std::to_string(names->size()));
  if (names->empty()) *names = found;
  return o;
}

double AveragePrecision(std::vector<ScoredBox> detections, const std::vector<std::vector<Box>>& truth,
                        double min_iou, int* true_positives) {
  std::sort(detections.begin(), detections.end(),
            [](const ScoredBox& a, const ScoredBox& b) { return a.score > b.score; });
  size_t total = 0;
  for (const auto& t : truth) total += t.size();
  std::vector<std::vector<bool>> used(truth.size());
  for (size_t i = 0; i < truth.size(); ++i) used[i].assign(truth[i].size(), false);
  std::vector<double> precision, recall;
  int tp = 0, fp = 0;
  for (const ScoredBox& d : detections) {
    double best = min_iou;
    int arg = -1;
    if (d.image >= 0 && static_cast<size_t>(d.image) < truth.size()) {
      const auto& t = truth[static_cast<size_t>(d.image)];
      for (size_t k = 0; k < t.size(); ++k) {
        const double o = IoU(d.box, t[k]);
        if (o >= best && !used[static_cast<size_t>(d.image)][k]) {
          best = o;
          arg = static_cast<int>(k);
        }
      }
    }
    if (arg >= 0) {
      used[static_cast<size_t>(d.image)][static_cast<size_t>(arg)] = true;
      ++tp;
    } else {
      ++fp;
    }
    precision.push_back(static_cast<double>(tp) / (tp + fp));
    recall.push_back(total ? static_cast<double>(tp) / static_cast<double>(total) : 0.0);
  }
  if (true_positives) *true_positives = tp;
  // Area under the precision envelope (VOC 2010 onwards).
  double ap = 0, prev_recall = 0;
  for (size_t i = 0; i < precision.size(); ++i) {
    double envelope = 0;
    for (size_t j = i; j < precision.size(); ++j) envelope = std::max(envelope, precision[j]);
    ap += (recall[i] - prev_recall) * envelope;
    prev_recall = recall[i];
  }
  return ap;
}

namespace {

// One component's root and parts (filters still zero): the root's size from
// the median aspect of its objects' boxes.
StatusOr<Component> ComponentSkeleton(const std::vector<const AnnotatedObject*>& objects, size_t nparts,
                                      const PartTrainOptions& options, int interval) {
  std::vector<double> aspects;
  for (const AnnotatedObject* o : objects) aspects.push_back(o->box.height() / o->box.width());
  const double aspect = Percentile(aspects, 0.5);
  Component comp;
  const int long_side = std::max(2, options.root_cells);
  const int rw = aspect <= 1 ? long_side : std::max(2, static_cast<int>(std::lround(long_side / aspect)));
  const int rh = aspect <= 1 ? std::max(2, static_cast<int>(std::lround(long_side * aspect))) : long_side;
  comp.root = FeatureMap(rw, rh);
  for (size_t i = 0; i < nparts; ++i) {
    Part p;
    p.name = i < options.part_names.size() ? options.part_names[i] : "part" + std::to_string(i);
    p.parent = options.parents.empty() ? -1 : options.parents[i];
    if (p.parent >= static_cast<int>(i)) return InvalidArgument("train-parts: parents: part " + std::to_string(i) + " must come after its parent");
    p.level_offset = p.parent < 0 ? interval : 0;
    p.filter = FeatureMap(options.part_cells, options.part_cells);
    comp.parts.push_back(p);
  }
  return comp;
}

// What training one component leaves for the report.
struct ComponentReport {
  int objects = 0;
  std::vector<int> negatives;
  std::vector<double> training_error;
  std::vector<double> positive_scores;  // its training objects' scores at their annotation
};

// Trains component `ci` of `model` (its skeleton in place) on its objects:
// positives at the pyramid level fitting each box, random and hard negatives
// from the negative pyramids, one linear SVM per filter calibrated to a
// log-likelihood ratio, and the springs by maximum likelihood. With
// `root_only` the parts are left as they are and the objects' part centres
// are not read: the root filter and the component's bias alone are trained.
Status TrainComponent(const std::vector<const AnnotatedObject*>& objects,
                      const std::vector<FeaturePyramid>& negatives, const PartTrainOptions& options, int threads,
                      size_t ci, bool root_only, std::mt19937* rng, PartModel* model, ComponentReport* rep) {
  const int interval = model->interval;
  const size_t nparts = root_only ? 0 : model->components[ci].parts.size();
  const int rw = model->components[ci].root.width, rh = model->components[ci].root.height;
  const std::string what = model->components.size() > 1 ? "component " + std::to_string(ci) + ": " : "";

  // Positives: root and part windows at the pyramid level fitting each box.
  std::vector<FilterData> filters(1 + nparts);
  filters[0] = {rw, rh, true, {}, {}};
  for (size_t i = 0; i < nparts; ++i) filters[1 + i] = {options.part_cells, options.part_cells, false, {}, {}};
  // Per object, filled in parallel and gathered in object order (the
  // training does not depend on thread timing).
  struct Positive {
    bool used = false;
    Features root;
    std::vector<Features> parts;
    std::vector<std::vector<Features>> near_misses;  // per part
    std::vector<Eigen::Vector2d> offsets;            // per part: part cell - base cell
  };
  std::vector<Positive> positives(objects.size());
  PERCEPT_RETURN_IF_ERROR(ParallelFor(objects.size(), threads, [&](size_t oi, int) {
    const AnnotatedObject& o = *objects[oi];
    StatusOr<Image> im = ReadImage(o.image_path);
    if (!im.ok()) {
      spdlog::warn("train-parts: skipped {}", im.status().message());
      return Status::Ok();
    }
    const FeaturePyramid p = BuildPyramidFor(*model, *im, 1);
    const std::optional<RootPlace> place = PlaceRoot(p, interval, rw, o.box);
    if (!place) return Status::Ok();
    const size_t best = place->level;
    const int rx = place->x, ry = place->y;
    Features root;
    if (!Window(p.levels[best].features, rx, ry, rw, rh, &root)) return Status::Ok();
    const size_t pl = best - static_cast<size_t>(interval);
    Positive q;
    q.parts.resize(nparts);
    q.near_misses.resize(nparts);
    q.offsets.resize(nparts);
    std::vector<Eigen::Vector2i> cells(nparts);
    const double half = 0.5 * options.part_cells;
    std::mt19937 local(static_cast<unsigned>(oi) * 2654435761u + 1u);
    std::uniform_int_distribution<int> shift(-options.part_cells, options.part_cells);
    for (size_t i = 0; i < nparts; ++i) {
      const Part& part = model->components[ci].parts[i];
      cells[i] = PartCell(p, pl, o.parts[i], half);
      if (!Window(p.levels[pl].features, cells[i].x(), cells[i].y(), options.part_cells, options.part_cells, &q.parts[i]))
        return Status::Ok();
      Part rest = part;
      rest.anchor.setZero();
      const Eigen::Vector2i base = part.parent < 0 ? PartAnchor(rest, rx, ry, p.pad_x, p.pad_y)
                                                   : PartAnchor(rest, cells[static_cast<size_t>(part.parent)].x(),
                                                                cells[static_cast<size_t>(part.parent)].y(), p.pad_x, p.pad_y);
      q.offsets[i] = (cells[i] - base).cast<double>();
    }
    q.used = true;
    q.root = std::move(root);
    for (size_t i = 0; i < nparts; ++i) {
      // Near misses: the part's window moved by at least half its side.
      for (int k = 0; k < 3; ++k) {
        const int dx = shift(local), dy = shift(local);
        if (std::max(std::abs(dx), std::abs(dy)) * 2 < options.part_cells) continue;
        Features f;
        if (Window(p.levels[pl].features, cells[i].x() + dx, cells[i].y() + dy, options.part_cells, options.part_cells, &f))
          q.near_misses[i].push_back(std::move(f));
      }
    }
    positives[oi] = std::move(q);
    return Status::Ok();
  }));
  std::vector<std::vector<Eigen::Vector2d>> offsets(nparts);  // per part, per used object
  for (Positive& q : positives) {
    if (!q.used) continue;
    ++rep->objects;
    filters[0].pos.push_back(std::move(q.root));
    for (size_t i = 0; i < nparts; ++i) {
      filters[1 + i].pos.push_back(std::move(q.parts[i]));
      offsets[i].push_back(q.offsets[i]);
      for (Features& f : q.near_misses[i]) filters[1 + i].neg.push_back(std::move(f));
    }
  }
  if (rep->objects < 10)
    return FailedPrecondition("train-parts: " + what + "fewer than 10 objects fit a pyramid level");

  // Random negative windows.
  for (const FeaturePyramid& p : negatives) {
    for (FilterData& f : filters) {
      const auto [first, last] = FilterLevels(f, p, interval);
      if (first >= last) continue;
      std::uniform_int_distribution<size_t> lev(first, last - 1);
      for (int k = 0; k < options.random_negatives; ++k) {
        const FeatureMap& m = p.levels[lev(*rng)].features;
        if (m.width < f.w || m.height < f.h) continue;
        std::uniform_int_distribution<int> ux(0, m.width - f.w), uy(0, m.height - f.h);
        Features win;
        if (Window(m, ux(*rng), uy(*rng), f.w, f.h, &win)) f.neg.push_back(std::move(win));
      }
    }
  }

  // SVMs with hard-negative rounds, then Platt calibration to log-likelihood ratios.
  std::vector<Svm> svms(filters.size());
  for (int round = 0; round <= options.mining_rounds; ++round) {
    PERCEPT_RETURN_IF_ERROR(ParallelFor(filters.size(), threads, [&](size_t fi, int) {
      std::mt19937 local(static_cast<unsigned>(fi) * 31u + static_cast<unsigned>(round) + 7919u * static_cast<unsigned>(ci));
      svms[fi] = TrainSvm(filters[fi].pos, filters[fi].neg, options.svm_c, &local);
      return Status::Ok();
    }));
    if (round == options.mining_rounds) break;
    for (const FeaturePyramid& p : negatives) {
      PERCEPT_RETURN_IF_ERROR(ParallelFor(filters.size(), threads, [&](size_t fi, int) {
        FilterData& f = filters[fi];
        const auto [first, last] = FilterLevels(f, p, interval);
        HardNegatives(p, first, last, svms[fi], f, options.hard_negatives, &f.neg);
        return Status::Ok();
      }));
    }
  }
  Component& c = model->components[ci];
  double bias = 0;
  for (size_t fi = 0; fi < filters.size(); ++fi) {
    const FilterData& f = filters[fi];
    std::vector<double> sp, sn;
    for (const Features& x : f.pos) sp.push_back(svms[fi].Score(x));
    for (const Features& x : f.neg) sn.push_back(svms[fi].Score(x));
    const Calibration cal = Calibrate(sp, sn);
    rep->training_error.push_back(cal.error);
    rep->negatives.push_back(static_cast<int>(sn.size()));
    FeatureMap& filter = fi == 0 ? c.root : c.parts[fi - 1].filter;
    for (size_t k = 0; k < filter.data.size(); ++k) filter.data[k] = static_cast<float>(cal.scale * svms[fi].w[k]);
    bias += cal.scale * svms[fi].b + cal.offset;
    spdlog::info("train-parts: {}filter {} ({}x{} cells): {} positives, {} negatives, training error {:.3f}", what,
                 fi == 0 ? std::string("root") : c.parts[fi - 1].name, f.w, f.h, sp.size(), sn.size(),
                 rep->training_error.back());
  }
  c.bias = bias;
  // Springs by maximum likelihood: a Gaussian per axis of the part's offset.
  for (size_t i = 0; i < nparts; ++i) {
    Eigen::Vector2d mean(0, 0), var(0, 0);
    for (const Eigen::Vector2d& o : offsets[i]) mean += o;
    mean /= static_cast<double>(offsets[i].size());
    for (const Eigen::Vector2d& o : offsets[i]) var += (o - mean).cwiseAbs2();
    var = var / static_cast<double>(offsets[i].size()) + Eigen::Vector2d::Constant(1.0 / 12.0);  // + cell quantisation
    Part& part = c.parts[i];
    part.anchor = {static_cast<int>(std::lround(mean.x())), static_cast<int>(std::lround(mean.y()))};
    // t = anchored position - part position = anchor - offset; cost (t - delta)^2 / (2 var), delta = anchor - mean.
    const Eigen::Vector2d delta = part.anchor.cast<double>() - mean;
    part.deformation = {1.0 / (2 * var.x()), -delta.x() / var.x(), 1.0 / (2 * var.y()), -delta.y() / var.y()};
  }
  // The training objects' scores at their annotation (reported).
  for (size_t k = 0; k < filters[0].pos.size(); ++k) {
    double s = c.bias + Response(c.root, filters[0].pos[k]);
    for (size_t i = 0; i < nparts; ++i) {
      const Part& part = c.parts[i];
      const Eigen::Vector2d t = part.anchor.cast<double>() - offsets[i][k];
      s += Response(part.filter, filters[1 + i].pos[k]) - part.DeformationCost(t.x(), t.y());
    }
    rep->positive_scores.push_back(s);
  }
  return Status::Ok();
}

// voc-release's part initialisation: the root filter read at twice its
// resolution (bilinearly), and `count` part windows (part_cells square) put
// greedily where its positive weights have the most energy, each window's
// energy cleared once taken. Each part gets its window's weights as its
// filter, the window as its anchor, and voc-release's first springs (0.1 per
// squared cell, here in the calibrated filters' log-likelihood units).
// The part windows must fit in the root at twice its resolution (checked by
// TrainPartModel).
void InitialParts(Component* c, int count, const PartTrainOptions& options, int interval) {
  const FeatureMap& root = c->root;
  const int w2 = 2 * root.width, h2 = 2 * root.height, pc = options.part_cells;
  FeatureMap up(w2, h2);
  Eigen::ArrayXXd energy(h2, w2);
  for (int y = 0; y < h2; ++y) {
    const double sy = std::clamp((y + 0.5) / 2.0 - 0.5, 0.0, root.height - 1.0);
    const int y0 = static_cast<int>(sy), y1 = std::min(y0 + 1, root.height - 1);
    const double fy = sy - y0;
    for (int x = 0; x < w2; ++x) {
      const double sx = std::clamp((x + 0.5) / 2.0 - 0.5, 0.0, root.width - 1.0);
      const int x0 = static_cast<int>(sx), x1 = std::min(x0 + 1, root.width - 1);
      const double fx = sx - x0;
      float* out = up.cell(x, y);
      double e = 0;
      for (int d = 0; d < kHogDims; ++d) {
        const double v = (1 - fy) * ((1 - fx) * root.cell(x0, y0)[d] + fx * root.cell(x1, y0)[d]) +
                         fy * ((1 - fx) * root.cell(x0, y1)[d] + fx * root.cell(x1, y1)[d]);
        out[d] = static_cast<float>(v);
        e += v > 0 ? v * v : 0.0;
      }
      energy(y, x) = e;
    }
  }
  c->parts.clear();
  for (int k = 0; k < count; ++k) {
    Eigen::Vector2i best(0, 0);
    double best_e = -1;
    for (int y = 0; y + pc <= h2; ++y)
      for (int x = 0; x + pc <= w2; ++x) {
        const double e = energy.block(y, x, pc, pc).sum();
        if (e > best_e) {
          best_e = e;
          best = {x, y};
        }
      }
    Part part;
    part.name = "part" + std::to_string(k);  // not any annotated part's: the data place it
    part.parent = -1;
    part.level_offset = interval;
    part.anchor = best;
    part.deformation = {0.1, 0.0, 0.1, 0.0};
    part.filter = FeatureMap(pc, pc);
    for (int y = 0; y < pc; ++y)
      std::copy(up.cell(best.x(), best.y() + y), up.cell(best.x(), best.y() + y) + static_cast<size_t>(pc) * kHogDims,
                part.filter.cell(0, y));
    energy.block(best.y(), best.x(), pc, pc) = 0.0;
    c->parts.push_back(std::move(part));
  }
}

// The features of a whole placement of component `c` (root at cell (rx, ry)
// of root level `level`, part i's top-left at cells[i] of the part level), in
// the order of the joint weights: the root's window, then per part its
// window and its deformation features -(tx^2, tx, ty^2, ty), t = anchored
// position - part position, so that weights . features = root response +
// sum of part responses - spring costs. False when a window leaves the map.
bool PlacementFeatures(const FeaturePyramid& p, const Component& c, int interval, size_t level, int rx, int ry,
                       const std::vector<Eigen::Vector2i>& cells, Features* out) {
  Features win;
  if (!Window(p.levels[level].features, rx, ry, c.root.width, c.root.height, &win)) return false;
  *out = win;
  const FeatureMap& m = p.levels[level - static_cast<size_t>(interval)].features;
  for (size_t i = 0; i < c.parts.size(); ++i) {
    const Part& part = c.parts[i];
    if (!Window(m, cells[i].x(), cells[i].y(), part.filter.width, part.filter.height, &win)) return false;
    out->insert(out->end(), win.begin(), win.end());
    const Eigen::Vector2i t = PartAnchor(part, rx, ry, p.pad_x, p.pad_y) - cells[i];
    out->insert(out->end(), {-static_cast<float>(t.x() * t.x()), -static_cast<float>(t.x()),
                             -static_cast<float>(t.y() * t.y()), -static_cast<float>(t.y())});
  }
  return true;
}

// The latent step: each object's part centres (image pixels, written into
// its `parts`) where component `c` scores them best with its root held at
// the object's box: the part filter's response minus its spring cost, over
// `search` cells either side of the anchor. Objects that no pyramid level
// fits are left as they are (TrainComponent skips them). With `features`,
// each object's PlacementFeatures there too (empty when a window leaves the
// map or the object is left as it is). Returns the median distance the parts
// moved from their anchors, in part cells.
StatusOr<double> PlaceLatentParts(const PartModel& model, const Component& c, int search, int threads,
                                  std::vector<AnnotatedObject>* objects, std::vector<Features>* features = nullptr) {
  const int interval = model.interval;
  std::vector<std::vector<double>> moved(objects->size());
  if (features) features->assign(objects->size(), Features());
  PERCEPT_RETURN_IF_ERROR(ParallelFor(objects->size(), threads, [&](size_t oi, int) {
    AnnotatedObject& o = (*objects)[oi];
    StatusOr<Image> im = ReadImage(o.image_path);
    if (!im.ok()) return Status::Ok();  // TrainComponent warns
    const FeaturePyramid p = BuildPyramidFor(model, *im, 1);
    const std::optional<RootPlace> root = PlaceRoot(p, interval, c.root.width, o.box);
    if (!root) return Status::Ok();
    const size_t pl = root->level - static_cast<size_t>(interval);
    const FeatureMap& m = p.levels[pl].features;
    std::vector<Eigen::Vector2d> centres;
    std::vector<Eigen::Vector2i> cells;
    Features win;
    for (const Part& part : c.parts) {
      const int w = part.filter.width, h = part.filter.height;
      const Eigen::Vector2i a = PartAnchor(part, root->x, root->y, p.pad_x, p.pad_y);
      Eigen::Vector2i best = a;
      double best_score = -std::numeric_limits<double>::infinity();
      for (int dy = -search; dy <= search; ++dy)
        for (int dx = -search; dx <= search; ++dx) {
          if (!Window(m, a.x() + dx, a.y() + dy, w, h, &win)) continue;
          // t = anchored position - part position
          const double s = Response(part.filter, win) - part.DeformationCost(-dx, -dy);
          if (s > best_score) {
            best_score = s;
            best = {a.x() + dx, a.y() + dy};
          }
        }
      moved[oi].push_back((best - a).cast<double>().norm());
      centres.push_back(PartCentre(p, pl, best, 0.5 * w));
      cells.push_back(best);
    }
    o.parts = std::move(centres);
    if (features && !PlacementFeatures(p, c, interval, root->level, root->x, root->y, cells, &(*features)[oi]))
      (*features)[oi].clear();
    return Status::Ok();
  }));
  std::vector<double> all;
  for (const auto& v : moved) all.insert(all.end(), v.begin(), v.end());
  return all.empty() ? 0.0 : Percentile(all, 0.5);
}

// voc-release's latent SVM over component `ci` as a whole, from the model
// trained filter by filter: latent_joint_rounds times, the positives are the
// objects' best placements under the current model (root at its box), the
// negatives are added to from the component's best detections on the
// negative images, one SVM is trained over every filter and spring at once
// (springs kept convex: quadratic weights at least 0.01) and its score is
// calibrated to a log-likelihood ratio.
Status TrainJointComponent(std::vector<AnnotatedObject>* placed,
                           const std::vector<FeaturePyramid>& negatives, const PartTrainOptions& options,
                           int threads, size_t ci, std::mt19937* rng, PartModel* model, ComponentReport* rep) {
  const int interval = model->interval;
  std::vector<Features> neg;
  for (int round = 0; round < options.latent_joint_rounds; ++round) {
    Component& c = model->components[ci];
    std::vector<Features> placements;
    PERCEPT_ASSIGN_OR_RETURN(const double moved,
                             PlaceLatentParts(*model, c, options.latent_search, threads, placed, &placements));
    std::vector<Features> positives;
    for (Features& f : placements)
      if (!f.empty()) positives.push_back(std::move(f));
    if (positives.size() < 10) return FailedPrecondition("train-parts: fewer than 10 objects for the joint SVM");
    // Hard negatives: the component's best detections on every negative image.
    DetectOptions dop;
    dop.use_model_threshold = false;
    dop.threshold = -std::numeric_limits<double>::infinity();
    dop.clip_to_image = false;
    dop.inference = Inference::kExact;
    dop.max_detections = options.hard_negatives * static_cast<int>(model->components.size());
    const size_t before = neg.size();
    for (const FeaturePyramid& p : negatives) {
      int taken = 0;
      for (const Detection& d : DetectParts(*model, p, dop)) {
        if (static_cast<size_t>(d.component) != ci) continue;
        if (taken >= options.hard_negatives) break;
        const size_t level = static_cast<size_t>(d.level);
        const int rx = CellAt(p, level, d.box.x1, false), ry = CellAt(p, level, d.box.y1, true);
        std::vector<Eigen::Vector2i> cells;
        for (size_t i = 0; i < c.parts.size(); ++i) {
          const Box& b = d.parts[i].box;
          cells.push_back(PartCell(p, level - static_cast<size_t>(interval),
                                   Eigen::Vector2d(0.5 * (b.x1 + b.x2), 0.5 * (b.y1 + b.y2)),
                                   0.5 * c.parts[i].filter.width));
        }
        Features f;
        if (PlacementFeatures(p, c, interval, level, rx, ry, cells, &f)) {
          neg.push_back(std::move(f));
          ++taken;
        }
      }
    }
    const Svm svm = TrainSvm(positives, neg, options.svm_c, rng);
    std::vector<double> sp, sn;
    for (const Features& x : positives) sp.push_back(svm.Score(x));
    for (const Features& x : neg) sn.push_back(svm.Score(x));
    const Calibration cal = Calibrate(sp, sn);
    if (!(cal.scale > 0)) {  // the SVM does not rank the positives higher: keep the model as it is
      spdlog::warn("train-parts: joint round {}: the SVM does not separate the objects; the model is kept", round + 1);
      break;
    }
    // Back into the component, calibrated.
    size_t k = 0;
    for (float& v : c.root.data) v = static_cast<float>(cal.scale * svm.w[k++]);
    for (Part& part : c.parts) {
      for (float& v : part.filter.data) v = static_cast<float>(cal.scale * svm.w[k++]);
      for (int j = 0; j < 4; ++j) {
        double wj = svm.w[k++];
        if (j % 2 == 0) wj = std::max(wj, 0.01);
        part.deformation[static_cast<size_t>(j)] = cal.scale * wj;
      }
    }
    c.bias = cal.scale * svm.b + cal.offset;
    spdlog::info("train-parts: joint round {}: parts a median {:.2f} cells from their anchors; {} positives, {} "
                 "negatives ({} new), training error {:.3f}",
                 round + 1, moved, sp.size(), sn.size(), neg.size() - before, cal.error);
    rep->positive_scores.clear();
    for (double v : sp) rep->positive_scores.push_back(cal.scale * v + cal.offset);
  }
  return Status::Ok();
}

// Component `ci` from its objects' boxes alone (PartTrainOptions::latent_parts).
Status TrainLatentComponent(const std::vector<const AnnotatedObject*>& objects,
                            const std::vector<FeaturePyramid>& negatives, const PartTrainOptions& options,
                            int threads, size_t ci, std::mt19937* rng, PartModel* model, ComponentReport* rep) {
  const std::string what = model->components.size() > 1 ? "component " + std::to_string(ci) + ": " : "";
  {
    ComponentReport root_rep;
    PERCEPT_RETURN_IF_ERROR(TrainComponent(objects, negatives, options, threads, ci, true, rng, model, &root_rep));
  }
  InitialParts(&model->components[ci], options.latent_parts, options, model->interval);
  std::vector<AnnotatedObject> placed;
  for (const AnnotatedObject* o : objects) placed.push_back({o->image_path, o->box, {}});
  for (int round = 0; round < std::max(1, options.latent_rounds); ++round) {
    PERCEPT_ASSIGN_OR_RETURN(const double moved, PlaceLatentParts(*model, model->components[ci],
                                                                  options.latent_search, threads, &placed));
    spdlog::info("train-parts: {}latent round {}: parts placed a median {:.2f} cells from their anchors", what,
                 round + 1, moved);
    // Objects whose parts could not be placed (no level fits) are skipped,
    // as TrainComponent skips them.
    std::vector<const AnnotatedObject*> usable;
    for (const AnnotatedObject& o : placed)
      if (o.parts.size() == model->components[ci].parts.size()) usable.push_back(&o);
    *rep = ComponentReport();
    PERCEPT_RETURN_IF_ERROR(TrainComponent(usable, negatives, options, threads, ci, false, rng, model, rep));
  }
  if (options.latent_joint_rounds > 0)
    PERCEPT_RETURN_IF_ERROR(TrainJointComponent(&placed, negatives, options, threads, ci, rng, model, rep));
  return Status::Ok();
}

}  // namespace

StatusOr<PartModel> TrainPartModel(const std::vector<AnnotatedObject>& objects,
                                   const std::vector<std::string>& negative_images,
                                   const PartTrainOptions& options, PartTrainReport* report) {
  PartTrainReport rep;
  if (objects.size() < 10) return InvalidArgument("train-parts: need at least 10 annotated objects, got " + std::to_string(objects.size()));
  if (options.latent_parts < 0 || options.latent_rounds < 1 || options.latent_search < 1 ||
      options.latent_joint_rounds < 0)
    return InvalidArgument(
        "train-parts: latent_parts and latent_joint_rounds must be >= 0, latent_rounds and latent_search >= 1");
  const bool latent = options.latent_parts > 0;
  if (latent && !options.parents.empty())
    return InvalidArgument("train-parts: parents: latent parts form a star around the root");
  // Latent parts: the objects' part centres, if any, are not used.
  const size_t nparts = latent ? static_cast<size_t>(options.latent_parts) : objects[0].parts.size();
  for (const AnnotatedObject& o : objects) {
    if (!latent && o.parts.size() != nparts)
      return InvalidArgument("train-parts: " + o.image_path + ": " + std::to_string(o.parts.size()) +
                             " parts, the first object has " + std::to_string(nparts));
    if (!(o.box.width() > 0 && o.box.height() > 0)) return InvalidArgument("train-parts: " + o.image_path + ": empty box");
  }
  if (!options.parents.empty() && options.parents.size() != nparts)
    return InvalidArgument("train-parts: parents: expected one per part (" + std::to_string(nparts) + ")");
  if (options.components < 1 || options.components * 10 > static_cast<int>(objects.size()))
    return InvalidArgument("train-parts: components: " + std::to_string(options.components) +
                           " needs at least 10 annotated objects each, there are " + std::to_string(objects.size()));
  const int threads = ResolveThreads(options.threads, objects.size());
  std::mt19937 rng(7u);

  // The mixture, as voc-release starts it: the objects sorted by the aspect
  // of their boxes and cut into equal groups, one component each.
  std::vector<size_t> by_aspect(objects.size());
  std::iota(by_aspect.begin(), by_aspect.end(), size_t{0});
  auto aspect = [&](size_t i) { return objects[i].box.height() / objects[i].box.width(); };
  std::stable_sort(by_aspect.begin(), by_aspect.end(), [&](size_t x, size_t y) { return aspect(x) < aspect(y); });
  const size_t k = static_cast<size_t>(options.components);
  std::vector<size_t> group_of(objects.size());
  for (size_t r = 0; r < by_aspect.size(); ++r) group_of[by_aspect[r]] = r * k / by_aspect.size();
  std::vector<std::vector<const AnnotatedObject*>> groups(k);  // each in the objects' order
  for (size_t i = 0; i < objects.size(); ++i) groups[group_of[i]].push_back(&objects[i]);
  PartModel model;
  model.name = options.name;
  for (const auto& g : groups) {
    PERCEPT_ASSIGN_OR_RETURN(Component comp, ComponentSkeleton(g, nparts, options, model.interval));
    if (latent && (options.part_cells > 2 * comp.root.width || options.part_cells > 2 * comp.root.height))
      return InvalidArgument("train-parts: part_cells " + std::to_string(options.part_cells) +
                             " exceeds the root filter (" + std::to_string(comp.root.width) + "x" +
                             std::to_string(comp.root.height) + " cells) at twice its resolution");
    model.components.push_back(std::move(comp));
  }

  // Negative pyramids (shrunk), shared by the components.
  std::vector<FeaturePyramid> negatives;
  for (const std::string& path : negative_images) {
    StatusOr<Image> im = ReadImage(path);
    if (!im.ok()) {
      spdlog::warn("train-parts: skipped negative {}", im.status().message());
      continue;
    }
    const double s = std::min(1.0, static_cast<double>(options.max_negative_side) / std::max(im->width, im->height));
    const Image small = s < 1 ? ResizeImage(*im, std::max(1, static_cast<int>(im->width * s)),
                                            std::max(1, static_cast<int>(im->height * s)))
                              : *im;
    negatives.push_back(BuildPyramidFor(model, small, threads));
  }
  rep.negative_images = static_cast<int>(negatives.size());
  if (negatives.empty()) return InvalidArgument("train-parts: no readable negative image");

  std::vector<double> scores;
  for (size_t ci = 0; ci < k; ++ci) {
    ComponentReport cr;
    PERCEPT_RETURN_IF_ERROR(options.latent_parts > 0
                                ? TrainLatentComponent(groups[ci], negatives, options, threads, ci, &rng, &model, &cr)
                                : TrainComponent(groups[ci], negatives, options, threads, ci, false, &rng, &model, &cr));
    rep.objects += cr.objects;
    rep.negatives.insert(rep.negatives.end(), cr.negatives.begin(), cr.negatives.end());
    rep.training_error.insert(rep.training_error.end(), cr.training_error.begin(), cr.training_error.end());
    scores.insert(scores.end(), cr.positive_scores.begin(), cr.positive_scores.end());
  }
  rep.skipped = static_cast<int>(objects.size()) - rep.objects;
  rep.positive_threshold = Percentile(scores, 1.0 - options.threshold_recall);
  rep.positive_median = Percentile(scores, 0.5);
  // False detections on the negative images, best first.
  {
    DetectOptions dop;
    dop.use_model_threshold = false;
    dop.threshold = rep.positive_threshold - 5.0;
    std::vector<double> neg;
    for (const FeaturePyramid& p : negatives)
      for (const Detection& d : DetectParts(model, p, dop)) neg.push_back(d.score);
    std::sort(neg.rbegin(), neg.rend());
    const size_t allowed = static_cast<size_t>(std::ceil(options.false_detections_per_image * negatives.size()));
    rep.negative_threshold = allowed < neg.size() ? neg[allowed] : rep.positive_threshold - 5.0;
    model.threshold = std::max(options.min_threshold, rep.negative_threshold);
    spdlog::info("train-parts: scores of the training objects: median {:.2f}, {:.0f}% above {:.2f}; "
                 "false detections on the negative images: {:.2f} per image at {:.2f}; threshold {:.2f}",
                 rep.positive_median, 100 * options.threshold_recall, rep.positive_threshold,
                 options.false_detections_per_image, rep.negative_threshold, model.threshold);
  }
  PERCEPT_RETURN_IF_ERROR(model.Check());
  if (report) *report = rep;
  return model;
}

}  // namespace percept::recognition2d
