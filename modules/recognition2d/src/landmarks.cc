#include "percept/recognition2d/landmarks.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <mutex>
#include <numeric>
#include <random>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>
#include <spdlog/spdlog.h>

#include "ncc_search.h"
#include "opencv_image.h"
#include "regression.h"
#include "percept/core/parallel.h"
#include "percept/core/statistics.h"

namespace percept::recognition2d {

const char* LandmarkMethodName(LandmarkMethod m) {
  switch (m) {
    case LandmarkMethod::kCascade: return "ccsm";
    case LandmarkMethod::kPsm: return "psm";
    case LandmarkMethod::kAsm: return "asm";
    case LandmarkMethod::kRegression: return "sdm";
  }
  return "?";
}

StatusOr<LandmarkMethod> ParseLandmarkMethod(const std::string& name) {
  if (name == "ccsm") return LandmarkMethod::kCascade;
  if (name == "psm") return LandmarkMethod::kPsm;
  if (name == "asm") return LandmarkMethod::kAsm;
  if (name == "sdm") return LandmarkMethod::kRegression;
  return InvalidArgument("unknown landmark method '" + name + "', expected ccsm, psm, asm or sdm");
}

double NormalisedMeanError(const Shape& predicted, const Shape& truth) {
  const double iod = (truth.row(36) - truth.row(45)).norm();
  double sum = 0;
  for (Eigen::Index i = 0; i < truth.rows(); ++i) sum += (predicted.row(i) - truth.row(i)).norm();
  return sum / static_cast<double>(truth.rows()) / std::max(iod, 1e-9);
}

std::string DefaultFaceCascade() {
  for (const char* p : {"/usr/share/opencv4/haarcascades/haarcascade_frontalface_alt2.xml",
                        "/usr/share/opencv/haarcascades/haarcascade_frontalface_alt2.xml"}) {
    std::error_code ec;
    if (std::filesystem::is_regular_file(p, ec)) return p;
  }
  return "";
}

using internal::Canvas;
using internal::Candidate;
using internal::MakeCanvas;
using internal::Patch;
using internal::Search;

namespace {

cv::Mat Grey8(const Image& image) {
  cv::Mat f = internal::AsMat(image);
  cv::Mat grey;
  if (image.channels == 3) {
    cv::cvtColor(f, grey, cv::COLOR_BGR2GRAY);
  } else {
    grey = f;
  }
  cv::Mat g8;
  grey.convertTo(g8, CV_8U);
  return g8;
}

// One cascade per thread: CascadeClassifier is not safe to share.
StatusOr<std::vector<Box>> DetectFacesGrey(const cv::Mat& grey, const std::string& path) {
  thread_local std::string loaded;
  thread_local cv::CascadeClassifier cascade;
  if (loaded != path) {
    bool ok = false;
    try {
      ok = cascade.load(path);
    } catch (const cv::Exception& e) {
      return ParseError(path + ": not a readable OpenCV cascade: " + e.err);
    }
    if (!ok) return NotFound(path + ": cannot load the face cascade (install opencv-data?)");
    loaded = path;
  }
  cv::Mat eq;
  cv::equalizeHist(grey, eq);
  std::vector<cv::Rect> rects;
  // Faces from an eighth of the shorter side up, searched on an
  // area-averaged copy scaled so that such a face spans 18 pixels: faster,
  // and Haar finds more faces there than at full resolution (761 against
  // 743 of the 870 HELEN training crops; 751 at 12 px, 763 at 15, 757 at
  // 20, 755 at 24).
  const int min_side = std::max(24, std::min(grey.cols, grey.rows) / 8);
  const double scale = 18.0 / min_side;
  cv::Mat small = eq;
  if (scale < 1) cv::resize(eq, small, cv::Size(), scale, scale, cv::INTER_AREA);
  const int side = scale < 1 ? static_cast<int>(std::lround(min_side * scale)) : min_side;
  cascade.detectMultiScale(small, rects, 1.1, 3, 0, cv::Size(side, side));
  const double back = scale < 1 ? 1.0 / scale : 1.0;
  std::vector<Box> boxes;
  for (const cv::Rect& r : rects) boxes.push_back({r.x * back, r.y * back, (r.x + r.width) * back, (r.y + r.height) * back});
  std::sort(boxes.begin(), boxes.end(), [](const Box& a, const Box& b) { return a.area() > b.area(); });
  return boxes;
}

// Tree MRF by dynamic programming: one candidate per node.
std::vector<int> SolveTree(const LandmarkLevel& level, const std::vector<std::vector<Candidate>>& cand) {
  const size_t n = cand.size();
  std::vector<std::vector<double>> cost(n);
  for (size_t i = 0; i < n; ++i) {
    cost[i].resize(cand[i].size());
    for (size_t c = 0; c < cand[i].size(); ++c) cost[i][c] = -level.lambda * cand[i][c].ncc;
  }
  // Children before parents: edges are listed parents first, so walk back.
  std::vector<std::vector<int>> best_child(level.edges.size());
  for (size_t e = level.edges.size(); e-- > 0;) {
    const int p = level.edges[e][0], ch = level.edges[e][1];
    const auto& cp = cand[static_cast<size_t>(p)];
    const auto& cc = cand[static_cast<size_t>(ch)];
    best_child[e].resize(cp.size());
    for (size_t a = 0; a < cp.size(); ++a) {
      double best = std::numeric_limits<double>::infinity();
      int arg = 0;
      for (size_t b = 0; b < cc.size(); ++b) {
        const Eigen::Vector2d d = (cc[b].pos - cp[a].pos) / level.scale - level.offset_mean[e];
        const double v = cost[static_cast<size_t>(ch)][b] + 0.5 * d.dot(level.offset_inv_cov[e] * d);
        if (v < best) {
          best = v;
          arg = static_cast<int>(b);
        }
      }
      cost[static_cast<size_t>(p)][a] += best;
      best_child[e][a] = arg;
    }
  }
  std::vector<int> pick(n, 0);
  const int root = level.edges.empty() ? 0 : level.edges[0][0];
  pick[static_cast<size_t>(root)] = static_cast<int>(
      std::min_element(cost[static_cast<size_t>(root)].begin(), cost[static_cast<size_t>(root)].end()) -
      cost[static_cast<size_t>(root)].begin());
  for (size_t e = 0; e < level.edges.size(); ++e) {
    const int p = level.edges[e][0], ch = level.edges[e][1];
    pick[static_cast<size_t>(ch)] = best_child[e][static_cast<size_t>(pick[static_cast<size_t>(p)])];
  }
  return pick;
}

// The canvas of a level at `scale` canvas pixels per canonical pixel: canvas
// point q is canonical q / scale.
Similarity LevelPose(const Similarity& canonical_to_image, double scale) {
  Similarity s = canonical_to_image;
  s.a /= scale;
  s.b /= scale;
  return s;
}

int LevelCanvas(const LandmarkModel& model, const LandmarkLevel& level) {
  return static_cast<int>(std::lround(model.canvas * level.scale));
}

// One search of one level from `shape` (image coordinates).
Shape SearchLevel(const LandmarkModel& model, const LandmarkLevel& level, const cv::Mat& grey,
                  const Shape& shape, int iteration, double* confidence) {
  // Canvas pixels: canonical ones times the level's scale.
  const Similarity pose = LevelPose(AlignSimilarity(model.shape.mean, shape), level.scale);
  const Similarity inv = pose.Inverse();
  const Canvas canvas = MakeCanvas(grey, pose, LevelCanvas(model, level), model.smoothing);
  const size_t n = level.points.size();
  std::vector<std::vector<Candidate>> cand(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector2d x = inv.Apply(Eigen::Vector2d(shape.row(level.points[i]).transpose()));
    const int r = std::max(2, level.radius[i] / (iteration + 1));
    const int k = level.use_mrf ? level.candidates[i] : 1;
    cand[i] = Search(canvas, level.templates[i], level.patch, static_cast<int>(std::lround(x.x())),
                     static_cast<int>(std::lround(x.y())), r, k);
  }
  std::vector<int> pick(n, 0);
  if (level.use_mrf) pick = SolveTree(level, cand);
  Shape observed = shape;
  double sum = 0;
  // The shape fit trusts a point by its match: weight max(NCC, 0.05)^2.
  std::vector<double> weights(n);
  for (size_t i = 0; i < n; ++i) {
    const Candidate& c = cand[i][static_cast<size_t>(pick[i])];
    observed.row(level.points[i]) = pose.Apply(c.pos).transpose();
    sum += c.ncc;
    weights[i] = std::pow(std::max(c.ncc, 0.05), 2.0);
  }
  if (confidence) *confidence = n ? sum / static_cast<double>(n) : 0.0;
  if (!level.use_shape) return observed;
  return FitShape(model.shape, observed, level.points, weights).shape;
}

// The mean shape placed in a face box by the model's learned rule.
Shape ShapeFromBox(const LandmarkModel& model, const Box& box) {
  const Shape& mean = model.shape.mean;
  const Eigen::RowVector2d lo = mean.colwise().minCoeff(), hi = mean.colwise().maxCoeff();
  const double size = std::max(hi.x() - lo.x(), hi.y() - lo.y());
  const Eigen::RowVector2d c = mean.colwise().mean();
  const double bw = box.width();
  const double s = model.box_scale * bw / size;
  Shape out = (mean.rowwise() - c) * s;
  const Eigen::RowVector2d centre(0.5 * (box.x1 + box.x2) + model.box_offset.x() * bw,
                                  0.5 * (box.y1 + box.y2) + model.box_offset.y() * bw);
  out.rowwise() += centre;
  return out;
}

// `shape` (canonical) scaled and moved so that its bounding box's longer
// side and centre are the box's.
Shape PlaceInBox(const Shape& shape, const Box& box) {
  const Eigen::RowVector2d lo = shape.colwise().minCoeff(), hi = shape.colwise().maxCoeff();
  const double size = std::max(hi.x() - lo.x(), hi.y() - lo.y());
  Shape out = (shape.rowwise() - 0.5 * (lo + hi)) * (std::max(box.width(), box.height()) / size);
  out.rowwise() += Eigen::RowVector2d(0.5 * (box.x1 + box.x2), 0.5 * (box.y1 + box.y2));
  return out;
}

// The square box of a shape's bounding box (its longer side), as the crop
// protocol of the 300-W style benchmarks assumes a face.
Box SquareBox(const Shape& shape) {
  const Eigen::RowVector2d lo = shape.colwise().minCoeff(), hi = shape.colwise().maxCoeff();
  const double half = 0.5 * std::max(hi.x() - lo.x(), hi.y() - lo.y());
  const Eigen::RowVector2d c = 0.5 * (lo + hi);
  return {c.x() - half, c.y() - half, c.x() + half, c.y() + half};
}

// Mean normalised correlation of the scoring templates at the points (each
// within one canvas pixel).
double Score(const LandmarkModel& model, const cv::Mat& grey, const Shape& shape) {
  const LandmarkLevel& level = model.scoring;
  const Similarity pose = LevelPose(AlignSimilarity(model.shape.mean, shape), level.scale);
  const Similarity inv = pose.Inverse();
  const Canvas canvas = MakeCanvas(grey, pose, LevelCanvas(model, level), model.smoothing);
  double sum = 0;
  for (size_t i = 0; i < level.points.size(); ++i) {
    const Eigen::Vector2d x = inv.Apply(Eigen::Vector2d(shape.row(level.points[i]).transpose()));
    sum += Search(canvas, level.templates[i], level.patch, static_cast<int>(std::lround(x.x())),
                  static_cast<int>(std::lround(x.y())), 1, 1)
               .front()
               .ncc;
  }
  return level.points.empty() ? 0.0 : sum / static_cast<double>(level.points.size());
}

// Runs every level, then every regression stage, from an initial shape. The
// confidence is the scoring templates' when the model has them, else the
// last level's.
Shape RunCascade(const LandmarkModel& model, const cv::Mat& grey, Shape shape, double* confidence,
                 size_t levels = std::numeric_limits<size_t>::max()) {
  double conf = 0;
  for (size_t l = 0; l < model.levels.size() && l < levels; ++l) {
    const LandmarkLevel& level = model.levels[l];
    for (int it = 0; it < level.iterations; ++it) shape = SearchLevel(model, level, grey, shape, it, &conf);
  }
  for (const RegressionStage& stage : model.regression) shape = internal::ApplyRegressionStage(model, stage, grey, shape);
  if (confidence) *confidence = model.scoring.templates.empty() ? conf : Score(model, grey, shape);
  return shape;
}

// The box a face found in a training image should have: the detection that
// overlaps the true shape's box most, or none.
bool MatchDetection(const std::vector<Box>& boxes, const Shape& truth, Box* out) {
  const Eigen::RowVector2d lo = truth.colwise().minCoeff(), hi = truth.colwise().maxCoeff();
  const Box tb{lo.x(), lo.y(), hi.x(), hi.y()};
  double best = 0.3;
  bool found = false;
  for (const Box& b : boxes) {
    const double o = IoU(b, tb);
    if (o > best) {
      best = o;
      *out = b;
      found = true;
    }
  }
  return found;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// Tree over the level's points: edges chosen by Prim's algorithm on the
// log-determinant of the offsets' covariance (the most rigid pairs), a star
// from the first point, or a chain in order; parents before children.
void BuildTree(LandmarkLevel* level, const std::vector<Shape>& aligned, const std::string& kind) {
  const int n = static_cast<int>(level->points.size());
  auto stats = [&](int i, int j, Eigen::Vector2d* mean, Eigen::Matrix2d* cov) {
    Eigen::Vector2d m(0, 0);
    for (const Shape& s : aligned) m += (s.row(level->points[j]) - s.row(level->points[i])).transpose();
    m /= static_cast<double>(aligned.size());
    Eigen::Matrix2d c = Eigen::Matrix2d::Zero();
    for (const Shape& s : aligned) {
      const Eigen::Vector2d d = (s.row(level->points[j]) - s.row(level->points[i])).transpose() - m;
      c += d * d.transpose();
    }
    c /= static_cast<double>(aligned.size());
    // Quantisation of the search grid (half a canvas pixel).
    c += Eigen::Matrix2d::Identity() * (0.25 / (level->scale * level->scale));
    *mean = m;
    *cov = c;
  };
  std::vector<std::array<int, 2>> edges;
  if (kind == "star") {
    for (int j = 1; j < n; ++j) edges.push_back({0, j});
  } else if (kind == "chain") {
    for (int j = 1; j < n; ++j) edges.push_back({j - 1, j});
  } else {
    std::vector<bool> in(static_cast<size_t>(n), false);
    in[0] = true;
    for (int added = 1; added < n; ++added) {
      double best = std::numeric_limits<double>::infinity();
      std::array<int, 2> e{0, 0};
      for (int i = 0; i < n; ++i) {
        if (!in[static_cast<size_t>(i)]) continue;
        for (int j = 0; j < n; ++j) {
          if (in[static_cast<size_t>(j)]) continue;
          Eigen::Vector2d m;
          Eigen::Matrix2d c;
          stats(i, j, &m, &c);
          const double w = std::log(c.determinant());
          if (w < best) {
            best = w;
            e = {i, j};
          }
        }
      }
      in[static_cast<size_t>(e[1])] = true;
      edges.push_back(e);
    }
  }
  level->edges = edges;
  level->offset_mean.clear();
  level->offset_inv_cov.clear();
  for (const auto& e : edges) {
    Eigen::Vector2d m;
    Eigen::Matrix2d c;
    stats(e[0], e[1], &m, &c);
    level->offset_mean.push_back(m);
    level->offset_inv_cov.push_back(c.inverse());
  }
}

struct LoadedFace {
  cv::Mat grey;
  Shape truth;
  Box init_box;
  bool detected = false;
};

// Discriminative templates for normalised correlation, per level point: on
// canvases warped by each face's true pose, the patch at the true point
// (positive) against patches 3 to 10 canvas pixels away (negatives); the
// template is Sigma^-1 (mean positive - mean negative) with Sigma the pooled
// covariance of the negatives (linear discriminant analysis), then made zero
// mean and unit norm.
StatusOr<std::vector<std::vector<float>>> LearnTemplates(const LandmarkModel& model,
                                                         const LandmarkLevel& level,
                                                         const std::vector<LoadedFace>& train,
                                                         int threads) {
  const size_t n = level.points.size();
  const int side = level.patch;
  const Eigen::Index dim = 2 * side * side;
  constexpr int kNegatives = 6;
  std::vector<Eigen::VectorXd> pos(n, Eigen::VectorXd::Zero(dim)), neg(n, Eigen::VectorXd::Zero(dim));
  std::vector<int> npos(n, 0), nneg(n, 0);
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(dim, dim);
  Eigen::VectorXd neg_sum = Eigen::VectorXd::Zero(dim);
  long neg_total = 0;
  std::mutex mu;
  Status st = ParallelFor(train.size(), threads, [&](size_t t, int) {
    const LoadedFace& f = train[t];
    std::mt19937 rng(static_cast<unsigned>(t) * 7919u + 17u);
    // The true pose, jittered as an estimated one would be (rotation +-6
    // degrees, scale +-6%): templates that tolerate the search's pose errors.
    std::uniform_real_distribution<double> jitter(-1.0, 1.0);
    Similarity pose = AlignSimilarity(model.shape.mean, f.truth);
    {
      const double rot = 0.105 * jitter(rng), sc = 1.0 + 0.06 * jitter(rng);
      const double ca = sc * std::cos(rot), sa = sc * std::sin(rot);
      const Eigen::Vector2d c(model.canvas / 2.0, model.canvas / 2.0);
      Similarity j;  // about the canvas centre
      j.a = ca;
      j.b = sa;
      j.tx = c.x() - (ca * c.x() - sa * c.y());
      j.ty = c.y() - (sa * c.x() + ca * c.y());
      pose = Compose(pose, j);
    }
    pose = LevelPose(pose, level.scale);
    const Canvas c = MakeCanvas(f.grey, pose, LevelCanvas(model, level), model.smoothing);
    const Shape x = pose.Inverse().Apply(f.truth);
    std::uniform_real_distribution<double> ang(0, 2 * M_PI), rad(3.0, 10.0);
    std::vector<float> patch(static_cast<size_t>(dim));
    std::vector<Eigen::VectorXd> mp(n), mn;
    std::vector<int> mn_point;
    for (size_t i = 0; i < n; ++i) {
      const int p = level.points[i];
      const int u = static_cast<int>(std::lround(x(p, 0))), v = static_cast<int>(std::lround(x(p, 1)));
      if (Patch(c, u, v, side, patch.data()))
        mp[i] = Eigen::Map<Eigen::VectorXf>(patch.data(), dim).cast<double>();
      for (int k = 0; k < kNegatives; ++k) {
        const double a = ang(rng), r = rad(rng);
        const int du = static_cast<int>(std::lround(r * std::cos(a))), dv = static_cast<int>(std::lround(r * std::sin(a)));
        if (Patch(c, u + du, v + dv, side, patch.data())) {
          mn.push_back(Eigen::Map<Eigen::VectorXf>(patch.data(), dim).cast<double>());
          mn_point.push_back(static_cast<int>(i));
        }
      }
    }
    Eigen::MatrixXd local_cov = Eigen::MatrixXd::Zero(dim, dim);
    Eigen::VectorXd local_sum = Eigen::VectorXd::Zero(dim);
    for (const Eigen::VectorXd& v : mn) {
      local_cov.selfadjointView<Eigen::Lower>().rankUpdate(v);
      local_sum += v;
    }
    std::lock_guard<std::mutex> lock(mu);
    for (size_t i = 0; i < n; ++i) {
      if (mp[i].size() == 0) continue;
      pos[i] += mp[i];
      ++npos[i];
    }
    for (size_t k = 0; k < mn.size(); ++k) {
      neg[static_cast<size_t>(mn_point[k])] += mn[k];
      ++nneg[static_cast<size_t>(mn_point[k])];
    }
    cov += local_cov;
    neg_sum += local_sum;
    neg_total += static_cast<long>(mn.size());
    return Status::Ok();
  });
  if (!st.ok()) return st;
  if (neg_total < 2) return FailedPrecondition("too few training patches for the landmark templates");
  cov = cov.selfadjointView<Eigen::Lower>();
  const Eigen::VectorXd mean = neg_sum / static_cast<double>(neg_total);
  cov = cov / static_cast<double>(neg_total) - mean * mean.transpose();
  // Ridge: a share of the average variance keeps the solve well posed.
  const double ridge = 0.1 * cov.trace() / static_cast<double>(dim);
  cov.diagonal().array() += ridge;
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(cov);
  std::vector<std::vector<float>> out(n);
  for (size_t i = 0; i < n; ++i) {
    Eigen::VectorXd d = Eigen::VectorXd::Zero(dim);
    if (npos[i] > 0 && nneg[i] > 0) d = pos[i] / npos[i] - neg[i] / nneg[i];
    Eigen::VectorXd w = ldlt.solve(d);
    w.array() -= w.mean();
    const double norm = w.norm();
    if (norm > 0) w /= norm;
    out[i].resize(static_cast<size_t>(dim));
    for (Eigen::Index k = 0; k < dim; ++k) out[i][static_cast<size_t>(k)] = static_cast<float>(w(k));
  }
  return out;
}

// Start shapes for faces the detector misses (mostly turned heads): the mean
// aligned training shape (mirrored ones too with `mirror`) in each band of
// head turn, measured as the nose tip's offset from the outer eye corners'
// midpoint along the line of the eyes, over their distance. Bands with fewer
// than 10 faces are left out.
std::vector<Shape> HeadTurnStarts(const LandmarkModel& model, const std::vector<LoadedFace>& train, bool mirror) {
  if (model.shape.size() != 68) return {model.shape.mean};
  const double edges[] = {-std::numeric_limits<double>::infinity(), -0.3, -0.12, 0.12, 0.3,
                          std::numeric_limits<double>::infinity()};
  std::vector<Shape> sum(5, Shape::Zero(68, 2));
  std::vector<int> count(5, 0);
  auto add = [&](const Shape& truth) {
    const Shape a = AlignSimilarity(truth, model.shape.mean).Apply(truth);
    const Eigen::RowVector2d eyes = a.row(45) - a.row(36);
    const double turn = (a.row(30) - 0.5 * (a.row(36) + a.row(45))).dot(eyes) / std::max(1e-9, eyes.squaredNorm());
    for (int b = 0; b < 5; ++b) {
      if (turn >= edges[b] && turn < edges[b + 1]) {
        sum[static_cast<size_t>(b)] += a;
        ++count[static_cast<size_t>(b)];
      }
    }
  };
  for (const LoadedFace& f : train) {
    add(f.truth);
    if (mirror) add(MirrorIbug68(f.truth, f.grey.cols));
  }
  std::vector<Shape> starts;
  for (int b = 0; b < 5; ++b)
    if (count[static_cast<size_t>(b)] >= 10) starts.push_back(sum[static_cast<size_t>(b)] / count[static_cast<size_t>(b)]);
  spdlog::info("train-landmarks: {} head-turn starts (faces per band: {} {} {} {} {})", starts.size(), count[0],
               count[1], count[2], count[3], count[4]);
  if (starts.empty()) starts.push_back(model.shape.mean);
  return starts;
}

// The regression stages, from every face's current estimate and from
// (perturbations - 1) more starts per face: the face's true pose composed
// with the start error of another face (the start's similarity relative to
// the true one), so the starts spread as the detector's do. With `mirror`
// (68 points), every face also enters mirrored, with its mirrored start.
// Cells shrink from stage to stage, coarse to fine; the local stages follow
// the global ones.
Status TrainRegression(LandmarkModel* model, const std::vector<LoadedFace>& train,
                       const std::vector<Shape>& current, int stages, const LandmarkTrainOptions& options,
                       int threads) {
  struct Face {
    const cv::Mat* grey;
    const Shape* truth;
    Shape current;
    int id;
    bool detected;
  };
  const bool mirror = options.mirror && model->shape.size() == 68;
  std::vector<cv::Mat> mirrored_grey(mirror ? train.size() : 0);
  std::vector<Shape> mirrored_truth(mirrored_grey.size());
  std::vector<Face> faces;
  for (size_t t = 0; t < train.size(); ++t)
    faces.push_back({&train[t].grey, &train[t].truth, current[t], int(t), train[t].detected});
  for (size_t t = 0; t < mirrored_grey.size(); ++t) {
    cv::flip(train[t].grey, mirrored_grey[t], 1);
    mirrored_truth[t] = MirrorIbug68(train[t].truth, train[t].grey.cols);
    faces.push_back({&mirrored_grey[t], &mirrored_truth[t], MirrorIbug68(current[t], train[t].grey.cols), int(t),
                     train[t].detected});
  }
  std::vector<Similarity> truth_pose, start_error;
  for (const Face& f : faces) {
    truth_pose.push_back(AlignSimilarity(model->shape.mean, *f.truth));
    start_error.push_back(Compose(truth_pose.back().Inverse(), AlignSimilarity(model->shape.mean, f.current)));
  }
  std::mt19937 rng(12345u);
  std::uniform_int_distribution<size_t> other(0, faces.size() - 1);
  std::vector<internal::RegressionSample> samples;
  for (size_t t = 0; t < faces.size(); ++t) {
    const Similarity to_canonical = AlignSimilarity(model->shape.mean, faces[t].current).Inverse();
    for (int j = 0; j < std::max(1, options.perturbations); ++j) {
      internal::RegressionSample s;
      s.grey = faces[t].grey;
      s.truth = faces[t].truth;
      s.face = faces[t].id;
      s.current = j == 0 ? faces[t].current
                         : Compose(truth_pose[t], start_error[other(rng)]).Apply(to_canonical.Apply(faces[t].current));
      samples.push_back(std::move(s));
    }
    // A face the detector missed is searched from every head-turn start
    // placed in its square box: train on those starts too.
    if (!faces[t].detected) {
      for (const Shape& start : model->starts)
        samples.push_back({faces[t].grey, faces[t].truth, faces[t].id, PlaceInBox(start, SquareBox(*faces[t].truth))});
    }
  }
  internal::RegressionTraining training;
  training.ridges = options.ridges;
  training.first_validation_face = static_cast<int>(train.size()) -
                                   std::min<int>(options.validation_faces, static_cast<int>(train.size()) / 4);
  training.folds = options.regression_folds;
  const std::vector<int>& cells = options.regression_cells;
  const int total = stages + static_cast<int>(options.local_cells.size());
  for (int k = 0; k < total; ++k) {
    RegressionStage stage;
    stage.local = k >= stages;
    if (stage.local) {
      stage.cells = options.local_grid;
      stage.cell = options.local_cells[static_cast<size_t>(k - stages)];
    } else {
      stage.cells = options.regression_grid;
      stage.cell = cells.empty() ? 10 : cells[std::min(static_cast<size_t>(k), cells.size() - 1)];
    }
    PERCEPT_RETURN_IF_ERROR(internal::TrainRegressionStage(*model, &stage, &samples, training, threads));
    if (stage.local && options.shape_pull) {
      const auto [before, after] = internal::LearnShapePull(*model, &stage, &samples, threads);
      std::vector<double> pull(stage.pull.data(), stage.pull.data() + stage.pull.size());
      spdlog::info("train-landmarks: regression stage {}: pull to the shape model {:.2f} of the way (median over "
                   "points, {:.2f} to {:.2f}): mean training error {:.2f} -> {:.2f} canonical px",
                   k, Percentile(pull, 0.5), *std::min_element(pull.begin(), pull.end()),
                   *std::max_element(pull.begin(), pull.end()), before, after);
    }
    model->regression.push_back(std::move(stage));
    std::vector<double> me;
    for (const internal::RegressionSample& s : samples) me.push_back(NormalisedMeanError(s.current, *s.truth));
    spdlog::info("train-landmarks: regression stage {}: training median error {:.4f} over {} starts", k,
                 Median(me), samples.size());
  }
  return Status::Ok();
}

}  // namespace

StatusOr<std::vector<Box>> DetectFaces(const Image& image, const std::string& cascade_path) {
  return DetectFacesGrey(Grey8(image), cascade_path.empty() ? DefaultFaceCascade() : cascade_path);
}

namespace {

// The search in one face box: from the box by the model's rule, or, for an
// assumed box, from every head-turn start placed in it (the most confident
// result).
Shape SearchBox(const LandmarkModel& model, const cv::Mat& grey, const Box& face, bool assumed,
                double* confidence) {
  if (!assumed) return RunCascade(model, grey, ShapeFromBox(model, face), confidence);
  if (model.starts.empty()) return RunCascade(model, grey, PlaceInBox(model.shape.mean, face), confidence);
  Shape best;
  double best_conf = -std::numeric_limits<double>::infinity();
  for (const Shape& start : model.starts) {
    double conf = 0;
    Shape shape = RunCascade(model, grey, PlaceInBox(start, face), &conf);
    if (conf > best_conf) {
      best_conf = conf;
      best = std::move(shape);
    }
  }
  *confidence = best_conf;
  return best;
}

}  // namespace

LandmarkResult LocateLandmarksInBox(const LandmarkModel& model, const Image& image, const Box& face) {
  LandmarkResult r;
  r.face = face;
  r.face_found = true;
  r.shape = SearchBox(model, Grey8(image), face, false, &r.confidence);
  return r;
}

StatusOr<LandmarkResult> LocateLandmarks(const LandmarkModel& model, const Image& image,
                                         const LocateOptions& options) {
  const std::string cascade = options.face_cascade.empty() ? DefaultFaceCascade() : options.face_cascade;
  if (cascade.empty())
    return NotFound("no face cascade: install Debian's opencv-data or give one explicitly");
  const cv::Mat grey = Grey8(image);
  StatusOr<std::vector<Box>> faces = DetectFacesGrey(grey, cascade);
  if (!faces.ok()) return faces.status();
  LandmarkResult r;
  r.face_found = !faces->empty();
  if (r.face_found) {
    r.face = faces->front();
  } else {
    // No face found: assume the landmarks' bounding box is centred in the
    // image and spans 1/1.4 of its shorter side (the crop protocol of the
    // 300-W style benchmarks); flagged by face_found = false.
    const double side = std::min(image.width, image.height) / 1.4;
    const double cx = 0.5 * image.width, cy = 0.5 * image.height;
    r.face = {cx - 0.5 * side, cy - 0.5 * side, cx + 0.5 * side, cy + 0.5 * side};
  }
  r.shape = SearchBox(model, grey, r.face, !r.face_found, &r.confidence);
  return r;
}

StatusOr<LandmarkModel> TrainLandmarks(const std::vector<TrainingFace>& faces,
                                       const LandmarkTrainOptions& options) {
  const std::string cascade = options.face_cascade.empty() ? DefaultFaceCascade() : options.face_cascade;
  if (cascade.empty())
    return NotFound("no face cascade: install Debian's opencv-data or give one explicitly");
  const int threads = ResolveThreads(options.threads, faces.size());
  // Load every face, detect it, skip bad ones.
  std::vector<LoadedFace> loaded(faces.size());
  std::vector<std::string> skip_reason(faces.size());
  Status st = ParallelFor(faces.size(), threads, [&](size_t i, int) {
    StatusOr<Image> im = ReadImage(faces[i].image_path);
    if (!im.ok()) {
      skip_reason[i] = im.status().message();
      return Status::Ok();
    }
    const Shape& s = faces[i].shape;
    for (Eigen::Index k = 0; k < s.rows(); ++k) {
      if (!(s(k, 0) >= -0.5 && s(k, 1) >= -0.5 && s(k, 0) <= im->width - 0.5 && s(k, 1) <= im->height - 0.5)) {
        skip_reason[i] = faces[i].image_path + ": landmark " + std::to_string(k) + " lies outside the image";
        return Status::Ok();
      }
    }
    loaded[i].grey = Grey8(*im);
    loaded[i].truth = s;
    StatusOr<std::vector<Box>> boxes = DetectFacesGrey(loaded[i].grey, cascade);
    if (!boxes.ok()) return boxes.status();
    loaded[i].detected = MatchDetection(*boxes, s, &loaded[i].init_box);
    return Status::Ok();
  });
  if (!st.ok()) return st;
  std::vector<LoadedFace> train;
  int skipped = 0;
  for (size_t i = 0; i < faces.size(); ++i) {
    if (!skip_reason[i].empty()) {
      ++skipped;
      spdlog::warn("train-landmarks: skipped {}", skip_reason[i]);
      continue;
    }
    train.push_back(std::move(loaded[i]));
  }
  if (train.size() < 20) return InvalidArgument("too few usable training faces (" + std::to_string(train.size()) + "), need at least 20");

  LandmarkModel model;
  model.method = options.method;
  model.trained_faces = static_cast<int>(train.size());
  model.skipped_faces = skipped;
  ShapeModelOptions so;
  so.size = 140.0;
  model.canvas = 220;
  so.centre = Eigen::Vector2d(110.0, 110.0);
  std::vector<Shape> shapes;
  for (const LoadedFace& f : train) shapes.push_back(f.truth);
  StatusOr<ShapeModel> sm = BuildShapeModel(shapes, so);
  if (!sm.ok()) return sm.status();
  model.shape = std::move(*sm);
  const int npts = model.shape.size();

  // Box -> shape rule from the faces the detector found.
  {
    std::vector<double> scales, ox, oy;
    const Shape& mean = model.shape.mean;
    const Eigen::RowVector2d lo = mean.colwise().minCoeff(), hi = mean.colwise().maxCoeff();
    const double size = std::max(hi.x() - lo.x(), hi.y() - lo.y());
    const Eigen::RowVector2d mc = mean.colwise().mean();
    for (const LoadedFace& f : train) {
      if (!f.detected) continue;
      const Similarity s = AlignSimilarity(mean, f.truth);
      const double bw = f.init_box.width();
      scales.push_back(s.scale() * size / bw);
      const Eigen::Vector2d c = s.Apply(Eigen::Vector2d(mc.transpose()));
      ox.push_back((c.x() - 0.5 * (f.init_box.x1 + f.init_box.x2)) / bw);
      oy.push_back((c.y() - 0.5 * (f.init_box.y1 + f.init_box.y2)) / bw);
    }
    if (scales.size() < 10) return FailedPrecondition("the face detector found fewer than 10 training faces");
    model.box_scale = Median(scales);
    model.box_offset = Eigen::Vector2d(Median(ox), Median(oy));
    spdlog::info("train-landmarks: detector found {} of {} faces; box scale {:.3f}, offset ({:.3f}, {:.3f})",
                 scales.size(), train.size(), model.box_scale, ox.empty() ? 0.0 : model.box_offset.x(),
                 model.box_offset.y());
  }
  // Faces without a detection start from their own box by the learned rule
  // inverted (as a detector would have found them).
  for (LoadedFace& f : train) {
    if (f.detected) continue;
    const Eigen::RowVector2d lo = f.truth.colwise().minCoeff(), hi = f.truth.colwise().maxCoeff();
    const double side = std::max(hi.x() - lo.x(), hi.y() - lo.y()) / model.box_scale;
    const Eigen::RowVector2d c = f.truth.colwise().mean();
    const double cx = c.x() - model.box_offset.x() * side, cy = c.y() - model.box_offset.y() * side;
    f.init_box = {cx - side / 2, cy - side / 2, cx + side / 2, cy + side / 2};
  }

  // Aligned training shapes (canonical frame) for the springs.
  std::vector<Shape> aligned;
  for (const LoadedFace& f : train) aligned.push_back(AlignSimilarity(f.truth, model.shape.mean).Apply(f.truth));

  // The levels.
  std::vector<int> all(static_cast<size_t>(npts));
  std::iota(all.begin(), all.end(), 0);
  if (options.method == LandmarkMethod::kCascade) {
    LandmarkLevel salient;
    salient.points = options.salient_points;
    salient.iterations = 2;
    salient.scale = 0.5;  // coarse: twice the context per patch, half the search
    model.levels.push_back(salient);
    LandmarkLevel coarse;  // every point, coarse
    coarse.points = all;
    coarse.iterations = 2;
    coarse.scale = 0.5;
    model.levels.push_back(coarse);
    LandmarkLevel full;  // every point, fine
    full.points = all;
    full.iterations = options.final_iterations;
    model.levels.push_back(full);
  } else if (options.method != LandmarkMethod::kRegression) {
    LandmarkLevel one;
    one.points = all;
    one.iterations = options.final_iterations;
    one.use_mrf = options.method == LandmarkMethod::kPsm;
    one.use_shape = options.method == LandmarkMethod::kAsm;
    model.levels.push_back(one);
  }
  for (LandmarkLevel& level : model.levels) {
    for (int p : level.points) {
      if (p < 0 || p >= npts) return InvalidArgument("salient point index " + std::to_string(p) + " is out of range");
    }
    // Coarse levels see more of the face per patch: a third wider.
    level.patch = (level.scale < 1.0 ? options.patch + options.patch / 3 : options.patch) | 1;
  }

  // Level by level: the current estimates of every training face (the
  // previous level's output), their residuals set r_i and k_i, a subset of
  // them sets lambda, then the level runs on every face for the next.
  std::vector<Shape> current(train.size());
  for (size_t t = 0; t < train.size(); ++t) current[t] = ShapeFromBox(model, train[t].init_box);
  {
    std::vector<double> me;
    for (size_t t = 0; t < train.size(); ++t) me.push_back(NormalisedMeanError(current[t], train[t].truth));
    spdlog::info("train-landmarks: the detector's start: training median error {:.4f}", Median(me));
  }
  for (size_t l = 0; l < model.levels.size(); ++l) {
    LandmarkLevel& level = model.levels[l];
    const size_t n = level.points.size();
    PERCEPT_ASSIGN_OR_RETURN(level.templates, LearnTemplates(model, level, train, threads));
    BuildTree(&level, aligned, options.tree);
    // r_i: the 90th percentile of the canonical residual, plus a margin.
    level.radius.assign(n, 3);
    level.candidates.assign(n, 1);
    std::vector<std::vector<double>> resid(n);
    for (size_t t = 0; t < train.size(); ++t) {
      const Similarity inv = AlignSimilarity(model.shape.mean, current[t]).Inverse();
      for (size_t i = 0; i < n; ++i) {
        const int p = level.points[i];
        const Eigen::Vector2d e = inv.Apply(Eigen::Vector2d(current[t].row(p).transpose())) -
                                  inv.Apply(Eigen::Vector2d(train[t].truth.row(p).transpose()));
        resid[i].push_back(e.norm() * level.scale);
      }
    }
    for (size_t i = 0; i < n; ++i) level.radius[i] = std::clamp(static_cast<int>(std::ceil(Percentile(resid[i], 0.9))) + 2, 3, 40);
    // k_i: how many local maxima are needed for the truth to be among them
    // (within 2 px) on 85% of the faces, from 2 to 12.
    {
      std::vector<std::vector<int>> rank(n);
      std::mutex rank_mu;
      st = ParallelFor(train.size(), threads, [&](size_t t, int) {
        const Similarity pose = LevelPose(AlignSimilarity(model.shape.mean, current[t]), level.scale);
        const Similarity inv = pose.Inverse();
        const Canvas c = MakeCanvas(train[t].grey, pose, LevelCanvas(model, level), model.smoothing);
        std::vector<int> mine(n, 99);
        for (size_t i = 0; i < n; ++i) {
          const int p = level.points[i];
          const Eigen::Vector2d x = inv.Apply(Eigen::Vector2d(current[t].row(p).transpose()));
          const Eigen::Vector2d truth = inv.Apply(Eigen::Vector2d(train[t].truth.row(p).transpose()));
          const std::vector<Candidate> cand =
              Search(c, level.templates[i], level.patch, static_cast<int>(std::lround(x.x())),
                     static_cast<int>(std::lround(x.y())), level.radius[i], 12);
          for (size_t k = 0; k < cand.size(); ++k) {
            if ((cand[k].pos - truth).norm() <= 2.0) {
              mine[i] = static_cast<int>(k) + 1;
              break;
            }
          }
        }
        std::lock_guard<std::mutex> lock(rank_mu);
        for (size_t i = 0; i < n; ++i) rank[i].push_back(mine[i]);
        return Status::Ok();
      });
      if (!st.ok()) return st;
      for (size_t i = 0; i < n; ++i) {
        std::vector<double> r(rank[i].begin(), rank[i].end());
        level.candidates[i] = std::clamp(static_cast<int>(Percentile(r, 0.85)), 2, 12);
        if (i < 7 || i % 10 == 0)
          spdlog::debug("level {} point {}: radius {} rank median {} p85 {} found-within-12 {:.2f}", l,
                        level.points[i], level.radius[i], Median(r), Percentile(r, 0.85),
                        std::count_if(r.begin(), r.end(), [](double v) { return v < 99; }) / double(r.size()));
      }
    }
    // lambda on the last validation_faces training faces (they also train
    // the templates, so this is not a held-out estimate): the level's
    // mean error after its iterations.
    if (level.use_mrf && options.lambdas.size() > 1) {
      const size_t nv = std::min<size_t>(static_cast<size_t>(options.validation_faces), train.size());
      double best_err = std::numeric_limits<double>::infinity();
      double best_lambda = options.lambdas.front();
      for (double lambda : options.lambdas) {
        level.lambda = lambda;
        std::vector<double> err(nv);
        st = ParallelFor(nv, threads, [&](size_t v, int) {
          const size_t t = train.size() - 1 - v;
          Shape s = current[t];
          for (int it = 0; it < level.iterations; ++it) s = SearchLevel(model, level, train[t].grey, s, it, nullptr);
          double e = 0;
          for (int p : level.points) e += (s.row(p) - train[t].truth.row(p)).norm();
          err[v] = e / static_cast<double>(level.points.size()) /
                   std::max(1e-9, (train[t].truth.row(36) - train[t].truth.row(45)).norm());
          return Status::Ok();
        });
        if (!st.ok()) return st;
        const double m = std::accumulate(err.begin(), err.end(), 0.0) / static_cast<double>(nv);
        spdlog::debug("train-landmarks: level {} lambda {} error {:.4f}", l, lambda, m);
        if (m < best_err) {
          best_err = m;
          best_lambda = lambda;
        }
      }
      level.lambda = best_lambda;
    }
    // Run the level on every face: the next level's starting points.
    st = ParallelFor(train.size(), threads, [&](size_t t, int) {
      for (int it = 0; it < level.iterations; ++it)
        current[t] = SearchLevel(model, level, train[t].grey, current[t], it, nullptr);
      return Status::Ok();
    });
    if (!st.ok()) return st;
    std::vector<double> me;
    for (size_t t = 0; t < train.size(); ++t) me.push_back(NormalisedMeanError(current[t], train[t].truth));
    spdlog::info("train-landmarks: level {} ({} points): lambda {}, median radius {}, training median error {:.4f}",
                 l, n, level.lambda, level.radius[n / 2], Median(me));
  }
  const int stages = options.regression_stages >= 0 ? options.regression_stages
                                                    : (options.method == LandmarkMethod::kRegression ? 3 : 0);
  if (stages > 0) {
    model.starts = HeadTurnStarts(model, train, options.mirror);
    model.scoring.points = all;
    model.scoring.patch = options.patch | 1;
    model.scoring.use_mrf = false;
    model.scoring.use_shape = false;
    model.scoring.iterations = 0;
    model.scoring.radius.assign(all.size(), 1);
    model.scoring.candidates.assign(all.size(), 1);
    PERCEPT_ASSIGN_OR_RETURN(model.scoring.templates, LearnTemplates(model, model.scoring, train, threads));
    PERCEPT_RETURN_IF_ERROR(TrainRegression(&model, train, current, stages, options, threads));
  }
  return model;
}

}  // namespace percept::recognition2d
