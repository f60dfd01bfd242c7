#include "percept/recognition2d/detect.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>

#include "percept/core/parallel.h"
#include "percept/recognition2d/distance_transform.h"
#include "cascade.h"
#include "planar.h"

namespace percept::recognition2d {
namespace {

constexpr float kNegInf = -std::numeric_limits<float>::infinity();


// One part's result at one placement of its component: the best score of the
// part's subtree for each anchored position, and where the part went.
struct PartMessage {
  Grid value;  // max over q of S(q) - def(t)
  IndexGrid arg_x, arg_y;
  int level = 0;
};

// The score map of one component at one root level, with what back-tracking
// needs.
struct ComponentLevel {
  Grid root;                       // total score per root placement
  std::vector<PartMessage> parts;  // in Component::parts order
};

// Adds to `score` (the grid of the parent, at its level) each child's message
// read at the anchored position; -inf where the anchor leaves the message.
void AddChildMessage(const Part& part, const PartMessage& msg, int pad_x, int pad_y,
                     Grid* score) {
  const int mh = static_cast<int>(msg.value.rows());
  const int mw = static_cast<int>(msg.value.cols());
  for (int y = 0; y < score->rows(); ++y) {
    for (int x = 0; x < score->cols(); ++x) {
      const Eigen::Vector2i a = PartAnchor(part, x, y, pad_x, pad_y);
      float m = kNegInf;
      if (a.x() >= 0 && a.y() >= 0 && a.x() < mw && a.y() < mh) m = msg.value(a.y(), a.x());
      (*score)(y, x) += m;
    }
  }
}

// Scores one component with its root at pyramid level `level`. Returns false
// when a part's level or filter does not fit.
bool ScoreComponent(const Component& comp, const FeaturePyramid& pyramid,
                    const std::vector<internal::PlanarFeatures>& planar, int level,
                    ComponentLevel* out) {
  const size_t np = comp.parts.size();
  out->parts.assign(np, PartMessage{});
  // Levels top-down (parents precede children).
  std::vector<int> levels(np);
  for (size_t i = 0; i < np; ++i) {
    const Part& p = comp.parts[i];
    const int parent_level = p.parent < 0 ? level : levels[static_cast<size_t>(p.parent)];
    levels[i] = parent_level - p.level_offset;
    if (levels[i] < 0) return false;
  }
  // Filter responses, then messages bottom-up.
  internal::Correlate(planar[static_cast<size_t>(level)], comp.root, &out->root);
  if (out->root.size() == 0) return false;
  std::vector<Grid> scores(np);
  for (size_t i = 0; i < np; ++i) {
    internal::Correlate(planar[static_cast<size_t>(levels[i])], comp.parts[i].filter, &scores[i]);
    if (scores[i].size() == 0) return false;
  }
  for (size_t k = np; k-- > 0;) {
    const Part& p = comp.parts[k];
    PartMessage& msg = out->parts[k];
    msg.level = levels[k];
    // Children of k have already been folded into scores[k].
    DistanceTransformResult dt =
        DistanceTransform2D(-scores[k], QuadraticCost{p.deformation[0], p.deformation[1]},
                            QuadraticCost{p.deformation[2], p.deformation[3]});
    msg.value = -dt.value;
    msg.arg_x = std::move(dt.arg_x);
    msg.arg_y = std::move(dt.arg_y);
    Grid* parent_score = p.parent >= 0 ? &scores[static_cast<size_t>(p.parent)] : &out->root;
    AddChildMessage(p, msg, pyramid.pad_x, pyramid.pad_y, parent_score);
  }
  const int octave = level / std::max(1, pyramid.interval);
  const double octave_bias =
      octave < static_cast<int>(comp.octave_bias.size()) ? comp.octave_bias[static_cast<size_t>(octave)] : 0.0;
  out->root += static_cast<float>(comp.bias + octave_bias);
  return true;
}


void ClipBox(Box* b, int width, int height) {
  b->x1 = std::clamp(b->x1, 0.0, static_cast<double>(width));
  b->x2 = std::clamp(b->x2, 0.0, static_cast<double>(width));
  b->y1 = std::clamp(b->y1, 0.0, static_cast<double>(height));
  b->y2 = std::clamp(b->y2, 0.0, static_cast<double>(height));
}

// Part placements of a detection at root cell (x, y), top-down.
void BackTrack(const Component& comp, const ComponentLevel& cl, const FeaturePyramid& pyramid,
               int x, int y, Detection* det) {
  const size_t np = comp.parts.size();
  std::vector<Eigen::Vector2i> placed(np);
  det->parts.resize(np);
  for (size_t i = 0; i < np; ++i) {
    const Part& p = comp.parts[i];
    const PartMessage& msg = cl.parts[i];
    const Eigen::Vector2i parent =
        p.parent < 0 ? Eigen::Vector2i(x, y) : placed[static_cast<size_t>(p.parent)];
    const Eigen::Vector2i a =
        PartAnchor(p, parent.x(), parent.y(), pyramid.pad_x, pyramid.pad_y);
    // The detection's score is finite, so every anchor lies inside its message.
    const Eigen::Vector2i q(msg.arg_x(a.y(), a.x()), msg.arg_y(a.y(), a.x()));
    placed[i] = q;
    det->parts[i].score = msg.value(a.y(), a.x());
    det->parts[i].box = PyramidCellBox(pyramid, msg.level, q.x(), q.y(), p.filter.width, p.filter.height);
  }
}

std::vector<Detection> Finish(const PartModel& model, std::vector<Detection> all, const FeaturePyramid& pyramid,
                              const DetectOptions& options);

}  // namespace

Box PredictedBox(const Component& component, const Detection& det) {
  if (!component.HasBoxRegression() || det.parts.size() + 1 != (component.box_regression[0].size() - 1) / 2)
    return det.box;
  const double w = det.box.x2 - det.box.x1, h = det.box.y2 - det.box.y1;
  if (!(w > 0 && h > 0)) return det.box;
  const double rx = 0.5 * (det.box.x1 + det.box.x2), ry = 0.5 * (det.box.y1 + det.box.y2);
  // The features: each filter's centre relative to the root box's, then 1.
  std::vector<double> a;
  a.reserve(2 * det.parts.size() + 3);
  auto add = [&](const Box& b) {
    a.push_back((0.5 * (b.x1 + b.x2) - rx) / w);
    a.push_back((0.5 * (b.y1 + b.y2) - ry) / h);
  };
  add(det.box);
  for (const PartPlacement& p : det.parts) add(p.box);
  a.push_back(1.0);
  double shift[4];
  for (size_t k = 0; k < 4; ++k) {
    shift[k] = 0;
    for (size_t i = 0; i < a.size(); ++i) shift[k] += a[i] * component.box_regression[k][i];
  }
  Box b;
  b.x1 = det.box.x1 + w * shift[0];
  b.y1 = det.box.y1 + h * shift[1];
  b.x2 = det.box.x2 + w * shift[2];
  b.y2 = det.box.y2 + h * shift[3];
  return b;
}

Box PyramidCellBox(const FeaturePyramid& pyramid, int level, int x, int y, int w, int h) {
  const size_t l = static_cast<size_t>(level);
  Box b;
  b.x1 = pyramid.ToImageX(l, x);
  b.y1 = pyramid.ToImageY(l, y);
  b.x2 = b.x1 + w * pyramid.levels[l].cell_pixels;
  b.y2 = b.y1 + h * pyramid.levels[l].cell_pixels;
  return b;
}

Eigen::Vector2i PartAnchor(const Part& part, int px, int py, int pad_x, int pad_y) {
  if (part.level_offset == 0) return {px + part.anchor.x(), py + part.anchor.y()};
  return {2 * px - pad_x + 1 + part.anchor.x(), 2 * py - pad_y + 1 + part.anchor.y()};
}

double IoU(const Box& a, const Box& b) {
  const double iw = std::min(a.x2, b.x2) - std::max(a.x1, b.x1);
  const double ih = std::min(a.y2, b.y2) - std::max(a.y1, b.y1);
  if (iw <= 0 || ih <= 0) return 0.0;
  const double inter = iw * ih;
  return inter / (a.area() + b.area() - inter);
}

double OverlapOverFirst(const Box& a, const Box& b) {
  const double iw = std::min(a.x2, b.x2) - std::max(a.x1, b.x1);
  const double ih = std::min(a.y2, b.y2) - std::max(a.y1, b.y1);
  if (iw <= 0 || ih <= 0 || a.area() <= 0) return 0.0;
  return iw * ih / a.area();
}

std::vector<Detection> NonMaximumSuppression(std::vector<Detection> detections, double overlap,
                                             bool over_union) {
  std::stable_sort(detections.begin(), detections.end(),
                   [](const Detection& a, const Detection& b) { return a.score > b.score; });
  if (overlap >= 1.0) return detections;
  std::vector<Detection> kept;
  for (Detection& d : detections) {
    bool suppressed = false;
    for (const Detection& k : kept) {
      const double o = over_union ? IoU(d.box, k.box) : OverlapOverFirst(d.box, k.box);
      if (o > overlap) {
        suppressed = true;
        break;
      }
    }
    if (!suppressed) kept.push_back(std::move(d));
  }
  return kept;
}

namespace {

PyramidOptions PyramidOptionsFor(const PartModel& model, int threads) {
  PyramidOptions opt;
  opt.sbin = model.sbin;
  opt.interval = model.interval;
  opt.part_octave = model.MaxLevelOffset() > 0;
  opt.extra_octave = model.extra_octave;
  const Eigen::Vector2i max_root = model.MaxRootSize();
  // As voc-release and OpenCV: the largest root size plus the dropped border.
  opt.pad_x = max_root.x() + 1;
  opt.pad_y = max_root.y() + 1;
  opt.threads = threads;
  return opt;
}

}  // namespace

FeaturePyramid BuildPyramidFor(const PartModel& model, const Image& image, int threads) {
  return BuildPyramid(image, PyramidOptionsFor(model, threads));
}

std::vector<Detection> DetectParts(const PartModel& model, const Image& image,
                                   const DetectOptions& options) {
  // A pooled pyramid: repeated detections reuse its memory.
  std::unique_ptr<FeaturePyramid> pyramid = internal::PyramidPool().Acquire();
  internal::BuildPyramidInto(image, PyramidOptionsFor(model, options.threads), pyramid.get());
  std::vector<Detection> dets = DetectParts(model, *pyramid, options);
  internal::PyramidPool().Release(std::move(pyramid));
  return dets;
}

std::vector<Detection> DetectParts(const PartModel& model, const FeaturePyramid& pyramid,
                                   const DetectOptions& options) {
  const int nlevels = static_cast<int>(pyramid.levels.size());
  if (nlevels == 0) return {};
  const double threshold = options.use_model_threshold ? model.threshold : options.threshold;
  if (options.inference != Inference::kExact && model.HasCascade()) {
    return Finish(model, internal::DetectCascade(model, pyramid, options, threshold), pyramid, options);
  }
  const int threads = ResolveThreads(options.threads, static_cast<size_t>(nlevels));
  std::vector<internal::PlanarFeatures> planar(static_cast<size_t>(nlevels));
  Status ignored = ParallelFor(planar.size(), threads, [&](size_t l, int) {
    planar[l] = internal::ToPlanar(pyramid.levels[l].features);
    return Status::Ok();
  });
  // Root levels: those whose part levels exist.
  const int first = model.MaxLevelOffset() > 0 ? pyramid.interval : 0;
  struct Job {
    int comp;
    int level;
  };
  std::vector<Job> jobs;
  for (int l = first; l < nlevels; ++l) {
    for (int c = 0; c < static_cast<int>(model.components.size()); ++c) jobs.push_back({c, l});
  }
  std::mutex mu;
  std::vector<Detection> all;
  ignored = ParallelFor(jobs.size(), ResolveThreads(options.threads, jobs.size()),
                        [&](size_t j, int) {
    const Component& comp = model.components[static_cast<size_t>(jobs[j].comp)];
    const int level = jobs[j].level;
    ComponentLevel cl;
    if (!ScoreComponent(comp, pyramid, planar, level, &cl)) return Status::Ok();
    std::vector<Detection> found;
    for (int y = 0; y < cl.root.rows(); ++y) {
      for (int x = 0; x < cl.root.cols(); ++x) {
        const float s = cl.root(y, x);
        if (!(s > threshold)) continue;
        Detection d;
        d.score = s;
        d.component = jobs[j].comp;
        d.level = level;
        d.box = PyramidCellBox(pyramid, level, x, y, comp.root.width, comp.root.height);
        BackTrack(comp, cl, pyramid, x, y, &d);
        found.push_back(std::move(d));
      }
    }
    std::lock_guard<std::mutex> lock(mu);
    for (Detection& d : found) all.push_back(std::move(d));
    return Status::Ok();
  });
  (void)ignored;
  return Finish(model, std::move(all), pyramid, options);
}

namespace {

// Predicts boxes, sorts, suppresses non-maxima, clips and truncates.
std::vector<Detection> Finish(const PartModel& model, std::vector<Detection> all, const FeaturePyramid& pyramid,
                              const DetectOptions& options) {
  if (options.box_prediction) {
    for (Detection& d : all) d.box = PredictedBox(model.components[static_cast<size_t>(d.component)], d);
  }
  // A deterministic order whatever the thread schedule.
  std::sort(all.begin(), all.end(), [](const Detection& a, const Detection& b) {
    if (a.score != b.score) return a.score > b.score;
    if (a.level != b.level) return a.level < b.level;
    if (a.component != b.component) return a.component < b.component;
    if (a.box.y1 != b.box.y1) return a.box.y1 < b.box.y1;
    return a.box.x1 < b.box.x1;
  });
  std::vector<Detection> kept = NonMaximumSuppression(std::move(all), options.nms_overlap,
                                                      options.nms_over_union);
  if (options.clip_to_image) {
    for (Detection& d : kept) {
      ClipBox(&d.box, pyramid.image_width, pyramid.image_height);
      for (PartPlacement& p : d.parts) ClipBox(&p.box, pyramid.image_width, pyramid.image_height);
    }
  }
  if (options.max_detections > 0 && static_cast<int>(kept.size()) > options.max_detections) {
    kept.resize(static_cast<size_t>(options.max_detections));
  }
  return kept;
}

}  // namespace

}  // namespace percept::recognition2d
