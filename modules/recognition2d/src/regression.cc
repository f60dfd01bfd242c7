#include "regression.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Cholesky>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "ncc_search.h"
#include "percept/core/parallel.h"
#include "percept/core/statistics.h"

namespace percept::recognition2d::internal {

OrientationCanvas MakeOrientationCanvas(const cv::Mat& grey, const Similarity& pose, int size,
                                        double sigma, int bins) {
  cv::Mat gx, gy;
  WarpedGradients(grey, pose, size, sigma, &gx, &gy);
  OrientationCanvas c;
  cv::cartToPolar(gx, gy, c.magnitude, c.orientation);  // radians in [0, 2 pi)
  c.orientation *= bins / (2 * M_PI);
  return c;
}

int PointFeatureSize(const RegressionStage& stage) { return stage.cells * stage.cells * stage.bins; }

namespace {

// One point's histogram: trilinear votes (two spatial axes and orientation)
// of the gradient magnitudes under a Gaussian window of half the patch side.
// The window and the spatial interpolation are separable, so each column's
// and each row's cell, fractions and window factor are tabulated once; the
// votes go into a histogram with a border cell on each side and a repeated
// first orientation bin, so that no vote needs a bounds test, and the
// border is dropped at the end.
void PointFeatures(const OrientationCanvas& c, const RegressionStage& s, double u, double v, float* out) {
  const int dim = PointFeatureSize(s);
  std::fill(out, out + dim, 0.0f);
  const double half = 0.5 * s.cells * s.cell;
  const int x0 = std::max(0, static_cast<int>(std::floor(u - half))),
            x1 = std::min(c.magnitude.cols - 1, static_cast<int>(std::ceil(u + half)));
  const int y0 = std::max(0, static_cast<int>(std::floor(v - half))),
            y1 = std::min(c.magnitude.rows - 1, static_cast<int>(std::ceil(v + half)));
  if (x1 < x0 || y1 < y0) return;
  const double inv2s2 = 1.0 / (2.0 * half * half);
  const double inv_cell = 1.0 / s.cell;
  // Per column (and per row): the padded cell index of the lower
  // neighbour (0 = the border before cell 0), its interpolation fraction
  // and the window factor; outside the cells' span, no vote (index -1).
  struct Axis {
    int cell;
    float frac, window;
  };
  auto tabulate = [&](int lo, int hi, double centre, std::vector<Axis>* axis) {
    axis->resize(static_cast<size_t>(hi - lo + 1));
    for (int k = lo; k <= hi; ++k) {
      const double d = k - centre;
      const double ck = (d + half) * inv_cell - 0.5;  // cell centres at 0 .. cells-1
      Axis& a = (*axis)[static_cast<size_t>(k - lo)];
      if (ck <= -1.0 || ck >= s.cells) {
        a = {-1, 0.0f, 0.0f};
        continue;
      }
      const int i = static_cast<int>(std::floor(ck));
      a = {i + 1, static_cast<float>(ck - i), static_cast<float>(std::exp(-d * d * inv2s2))};
    }
  };
  thread_local std::vector<Axis> ax, ay;
  tabulate(x0, x1, u, &ax);
  tabulate(y0, y1, v, &ay);
  const int side = s.cells + 2, bins = s.bins, stride = bins + 1;
  thread_local std::vector<float> hist;
  hist.assign(static_cast<size_t>(side * side * stride), 0.0f);
  const float fbins = static_cast<float>(bins);
  for (int y = y0; y <= y1; ++y) {
    const Axis& ry = ay[static_cast<size_t>(y - y0)];
    if (ry.cell < 0) continue;
    const float* mag = c.magnitude.ptr<float>(y);
    const float* ori = c.orientation.ptr<float>(y);
    float* row0 = hist.data() + static_cast<size_t>(ry.cell * side * stride);
    float* row1 = row0 + side * stride;
    const float wy1 = ry.frac, wy0 = 1.0f - ry.frac;
    for (int x = x0; x <= x1; ++x) {
      const Axis& rx = ax[static_cast<size_t>(x - x0)];
      if (rx.cell < 0) continue;
      const float w = mag[x] * ry.window * rx.window;
      float o = ori[x];
      if (o >= fbins) o -= fbins;
      const int io = static_cast<int>(o);
      const float fo = o - static_cast<float>(io);
      const float w1 = w * fo, w0 = w - w1;  // orientation bins io and io + 1
      const float wx1 = rx.frac, wx0 = 1.0f - rx.frac;
      float* h00 = row0 + rx.cell * stride + io;
      float* h10 = row1 + rx.cell * stride + io;
      h00[0] += w0 * wy0 * wx0;
      h00[1] += w1 * wy0 * wx0;
      h00[stride] += w0 * wy0 * wx1;
      h00[stride + 1] += w1 * wy0 * wx1;
      h10[0] += w0 * wy1 * wx0;
      h10[1] += w1 * wy1 * wx0;
      h10[stride] += w0 * wy1 * wx1;
      h10[stride + 1] += w1 * wy1 * wx1;
    }
  }
  for (int cy = 0; cy < s.cells; ++cy)
    for (int cx = 0; cx < s.cells; ++cx) {
      const float* h = hist.data() + static_cast<size_t>(((cy + 1) * side + cx + 1) * stride);
      float* o = out + (cy * s.cells + cx) * bins;
      for (int b = 0; b < bins; ++b) o[b] = h[b];
      o[0] += h[bins];  // the vote past the last bin wraps to the first
    }
  // SIFT's normalisation: unit length, clipped at 0.2, unit length again.
  for (int pass = 0; pass < 2; ++pass) {
    double norm = 0;
    for (int k = 0; k < dim; ++k) norm += double(out[k]) * out[k];
    norm = std::sqrt(norm);
    if (norm < 1e-9) return;
    for (int k = 0; k < dim; ++k) out[k] = static_cast<float>(pass == 0 ? std::min(out[k] / norm, 0.2) : out[k] / norm);
  }
}

// The canonical pose of a shape and its features.
struct Described {
  Similarity pose;  // canonical -> image
  Shape canonical;
};

Described Describe(const LandmarkModel& model, const RegressionStage& stage, const cv::Mat& grey,
                   const Shape& shape, float* features) {
  Described d;
  d.pose = AlignSimilarity(model.shape.mean, shape);
  d.canonical = d.pose.Inverse().Apply(shape);
  const OrientationCanvas c = MakeOrientationCanvas(grey, d.pose, model.canvas, model.smoothing, stage.bins);
  RegressionFeatures(c, stage, d.canonical, features);
  return d;
}

Shape Moved(const Described& d, const Eigen::RowVectorXf& delta) {
  Shape c = d.canonical;
  for (Eigen::Index i = 0; i < c.rows(); ++i) {
    c(i, 0) += delta(2 * i);
    c(i, 1) += delta(2 * i + 1);
  }
  return d.pose.Apply(c);
}

using RowMatrixXf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// X^T X of the rows in [begin, end), column blocks in parallel.
Eigen::MatrixXd Gram(const RowMatrixXf& x, Eigen::Index begin, Eigen::Index end, int threads) {
  const Eigen::Index d = x.cols(), n = end - begin;
  Eigen::MatrixXd g(d, d);
  constexpr Eigen::Index kBlock = 256;
  const size_t blocks = static_cast<size_t>((d + kBlock - 1) / kBlock);
  const auto rows = x.middleRows(begin, n);
  (void)ParallelFor(blocks, threads, [&](size_t b, int) {
    const Eigen::Index c0 = static_cast<Eigen::Index>(b) * kBlock, nc = std::min(kBlock, d - c0);
    const Eigen::MatrixXf part = rows.transpose() * rows.middleCols(c0, nc);
    g.middleCols(c0, nc) = part.cast<double>();
    return Status::Ok();
  });
  return g;
}

}  // namespace

void RegressionFeatures(const OrientationCanvas& canvas, const RegressionStage& stage, const Shape& canonical,
                        float* out) {
  const int dim = PointFeatureSize(stage);
  for (Eigen::Index i = 0; i < canonical.rows(); ++i)
    PointFeatures(canvas, stage, canonical(i, 0), canonical(i, 1), out + i * dim);
}

Shape ApplyRegressionStage(const LandmarkModel& model, const RegressionStage& stage, const cv::Mat& grey,
                           const Shape& shape) {
  const int npts = model.shape.size(), dim = PointFeatureSize(stage);
  Eigen::RowVectorXf phi(static_cast<Eigen::Index>(npts) * dim);
  const Described d = Describe(model, stage, grey, shape, phi.data());
  phi -= stage.feature_mean;
  if (!stage.local) return Moved(d, phi * stage.weights + stage.bias);
  Eigen::RowVectorXf delta = stage.bias;
  for (int k = 0; k < npts; ++k)
    delta.segment<2>(2 * k) += phi.segment(static_cast<Eigen::Index>(k) * dim, dim) * stage.weights.middleCols<2>(2 * k);
  return PullToShapeModel(model, stage, Moved(d, delta));
}

namespace {

// `shape` with each point moved stage.pull[i] of the way to `fit`.
Shape PulledTowards(const RegressionStage& stage, const Shape& shape, const Shape& fit) {
  Shape out = shape;
  for (Eigen::Index i = 0; i < out.rows(); ++i) out.row(i) += stage.pull(i) * (fit.row(i) - shape.row(i));
  return out;
}

}  // namespace

Shape PullToShapeModel(const LandmarkModel& model, const RegressionStage& stage, const Shape& shape) {
  if (stage.pull.size() == 0) return shape;
  return PulledTowards(stage, shape, FitShape(model.shape, shape).shape);
}

std::pair<double, double> LearnShapePull(const LandmarkModel& model, RegressionStage* stage,
                                         std::vector<RegressionSample>* samples, int threads) {
  const Eigen::Index n = model.shape.size();
  // Per sample its shape model fit (image frame), and in its truth's
  // canonical frame the offset to the fit (d) and the error (e = truth -
  // current) of every point.
  std::vector<Shape> fit(samples->size()), d(samples->size()), e(samples->size());
  (void)ParallelFor(samples->size(), threads, [&](size_t k, int) {
    const RegressionSample& s = (*samples)[k];
    const Similarity to_canonical = AlignSimilarity(model.shape.mean, *s.truth).Inverse();
    const Shape x = to_canonical.Apply(s.current);
    fit[k] = FitShape(model.shape, s.current).shape;
    d[k] = to_canonical.Apply(fit[k]) - x;
    e[k] = to_canonical.Apply(*s.truth) - x;
    return Status::Ok();
  });
  // Least squares per point: the share b minimising sum |e - b d|^2.
  Eigen::VectorXd num = Eigen::VectorXd::Zero(n), den = Eigen::VectorXd::Zero(n);
  for (size_t k = 0; k < samples->size(); ++k)
    for (Eigen::Index i = 0; i < n; ++i) {
      num(i) += d[k].row(i).dot(e[k].row(i));
      den(i) += d[k].row(i).squaredNorm();
    }
  stage->pull.resize(n);
  for (Eigen::Index i = 0; i < n; ++i)
    stage->pull(i) = static_cast<float>(den(i) > 0 ? std::clamp(num(i) / den(i), 0.0, 1.0) : 0.0);
  double before = 0, after = 0;
  for (size_t k = 0; k < samples->size(); ++k) {
    for (Eigen::Index i = 0; i < n; ++i) {
      before += e[k].row(i).norm();
      after += (e[k].row(i) - stage->pull(i) * d[k].row(i)).norm();
    }
    RegressionSample& s = (*samples)[k];
    s.current = PulledTowards(*stage, s.current, fit[k]);
  }
  const double count = std::max<double>(1.0, static_cast<double>(samples->size() * static_cast<size_t>(n)));
  return {before / count, after / count};
}

namespace {

// One linear map from the rows of `phi` to those of `target` by ridge
// regression on centred rows: W = (X^T X + lambda I)^-1 X^T Y, or in its
// dual form X^T (X X^T + lambda I)^-1 Y when there are fewer rows than
// features; lambda is a share of the mean feature energy, trace / d. The
// first `nt` rows train; the ridge is the one among `ridges` with the least
// point error on the others, and the map is then fitted on all rows.
// `deltas` gets every row's update: by the map, or, with folds > 1, by the
// map fitted without the row's fold (face % folds).
Status FitMap(const RowMatrixXf& phi, const RowMatrixXf& target, const std::vector<int>& face, Eigen::Index nt,
              const std::vector<double>& ridges, int folds, int threads, RegressionStage* fit, RowMatrixXf* deltas) {
  const Eigen::Index n = phi.rows(), d = phi.cols(), out = target.cols();
  const Eigen::Index npts = out / 2;
  if (nt < 2) return FailedPrecondition("too few training samples for a regression stage");
  // `gram` (primal form) is X^T X of the first `rows` rows, `xty` their X^T Y
  // when already known.
  auto solve = [&](Eigen::Index rows, const Eigen::MatrixXd* gram, const Eigen::MatrixXd* xty, double ridge_share,
                   RegressionStage* m) {
    const auto x = phi.topRows(rows);
    const auto y = target.topRows(rows);
    const Eigen::RowVectorXd mx = x.cast<double>().colwise().mean();
    const Eigen::RowVectorXd my = y.cast<double>().colwise().mean();
    if (gram) {
      Eigen::MatrixXd a = *gram - static_cast<double>(rows) * mx.transpose() * mx;
      a.diagonal().array() += ridge_share * a.trace() / static_cast<double>(d);
      const Eigen::MatrixXd b = (xty ? *xty : Eigen::MatrixXd((x.transpose() * y).cast<double>())) -
                                static_cast<double>(rows) * mx.transpose() * my;
      m->weights = Eigen::LLT<Eigen::MatrixXd>(a).solve(b).cast<float>();
    } else {
      const RowMatrixXf xc = x.rowwise() - mx.cast<float>();
      Eigen::MatrixXd k = (xc * xc.transpose()).cast<double>();
      k.diagonal().array() += ridge_share * k.trace() / static_cast<double>(d);
      const Eigen::MatrixXd yc = y.cast<double>().rowwise() - my;
      const Eigen::MatrixXf alpha = Eigen::LLT<Eigen::MatrixXd>(k).solve(yc).cast<float>();
      m->weights = xc.transpose() * alpha;
    }
    m->feature_mean = mx.cast<float>();
    m->bias = my.cast<float>();
    m->ridge = ridge_share;
  };
  const bool primal = nt >= d;
  Eigen::MatrixXd gram_train;
  if (primal) gram_train = Gram(phi, 0, nt, threads);
  double ridge = ridges.empty() ? 0.01 : ridges.front();
  if (ridges.size() > 1 && n > nt) {
    double best = std::numeric_limits<double>::infinity();
    for (double r : ridges) {
      RegressionStage m;
      solve(nt, primal ? &gram_train : nullptr, nullptr, r, &m);
      const RowMatrixXf pred = ((phi.bottomRows(n - nt).rowwise() - m.feature_mean) * m.weights).rowwise() + m.bias;
      const RowMatrixXf diff = pred - target.bottomRows(n - nt);
      double err = 0;
      for (Eigen::Index i = 0; i < diff.rows(); ++i)
        for (Eigen::Index k = 0; k < npts; ++k) err += std::hypot(diff(i, 2 * k), diff(i, 2 * k + 1));
      err /= static_cast<double>(diff.rows()) * static_cast<double>(npts);
      spdlog::debug("train-landmarks: regression ridge {} held-out error {:.3f} px", r, err);
      if (err < best) {
        best = err;
        ridge = r;
      }
    }
  }
  // The whole set's X^T X and X^T Y (primal form), for its fit and the folds'.
  const bool primal_folds = n >= d;
  Eigen::MatrixXd gram, sxy;
  if (primal_folds) {
    gram = n > nt ? Eigen::MatrixXd((primal ? gram_train : Gram(phi, 0, nt, threads)) + Gram(phi, nt, n, threads))
                  : std::move(gram_train);
    sxy = (phi.transpose() * target).cast<double>();
    solve(n, &gram, &sxy, ridge, fit);
  } else {
    solve(n, nullptr, nullptr, ridge, fit);
  }
  *deltas = ((phi.rowwise() - fit->feature_mean) * fit->weights).rowwise() + fit->bias;
  if (folds <= 1) return Status::Ok();
  Eigen::RowVectorXd sx, sy;
  if (primal_folds) {
    sx = phi.cast<double>().colwise().sum();
    sy = target.cast<double>().colwise().sum();
  }
  for (int f = 0; f < folds; ++f) {
    std::vector<Eigen::Index> in, rest;
    for (Eigen::Index i = 0; i < n; ++i) (face[static_cast<size_t>(i)] % folds == f ? in : rest).push_back(i);
    const Eigen::Index nf = static_cast<Eigen::Index>(in.size()), nc = n - nf;
    if (nf == 0 || nc < 2) continue;
    auto gather = [](const RowMatrixXf& m, const std::vector<Eigen::Index>& rows) {
      RowMatrixXf g(static_cast<Eigen::Index>(rows.size()), m.cols());
      for (size_t r = 0; r < rows.size(); ++r) g.row(static_cast<Eigen::Index>(r)) = m.row(rows[r]);
      return g;
    };
    const RowMatrixXf xf = gather(phi, in);
    RowMatrixXf pred;
    if (primal_folds && nc >= d) {
      // The complement's normal equations: the whole set's less the fold's.
      const RowMatrixXf yf = gather(target, in);
      const Eigen::RowVectorXd mx = (sx - xf.cast<double>().colwise().sum()) / static_cast<double>(nc);
      const Eigen::RowVectorXd my = (sy - yf.cast<double>().colwise().sum()) / static_cast<double>(nc);
      Eigen::MatrixXd a = gram - Gram(xf, 0, nf, threads) - static_cast<double>(nc) * mx.transpose() * mx;
      a.diagonal().array() += ridge * a.trace() / static_cast<double>(d);
      const Eigen::MatrixXd b =
          sxy - (xf.transpose() * yf).cast<double>() - static_cast<double>(nc) * mx.transpose() * my;
      const Eigen::MatrixXf w = Eigen::LLT<Eigen::MatrixXd>(a).solve(b).cast<float>();
      pred = ((xf.rowwise() - mx.cast<float>()) * w).rowwise() + my.cast<float>();
    } else {
      // Fewer rows than features: the dual form on the complement's rows.
      const RowMatrixXf xc = gather(phi, rest);
      const Eigen::MatrixXd yc0 = gather(target, rest).cast<double>();
      const Eigen::RowVectorXd mx = xc.cast<double>().colwise().mean();
      const Eigen::RowVectorXd my = yc0.colwise().mean();
      const RowMatrixXf xcc = xc.rowwise() - mx.cast<float>();
      Eigen::MatrixXd k = (xcc * xcc.transpose()).cast<double>();
      k.diagonal().array() += ridge * k.trace() / static_cast<double>(d);
      const Eigen::MatrixXd yc = yc0.rowwise() - my;
      const Eigen::MatrixXf alpha = Eigen::LLT<Eigen::MatrixXd>(k).solve(yc).cast<float>();
      pred = (((xf.rowwise() - mx.cast<float>()) * xcc.transpose()) * alpha).rowwise() + my.cast<float>();
    }
    for (Eigen::Index r = 0; r < nf; ++r) deltas->row(in[static_cast<size_t>(r)]) = pred.row(r);
  }
  return Status::Ok();
}

// One map per point from its `dim` features (its block of phi's columns) to
// its two target columns, each by FitMap with its own ridge; the points in
// parallel.
Status FitLocalMaps(const RowMatrixXf& phi, const RowMatrixXf& target, const std::vector<int>& face, Eigen::Index nt,
                    const RegressionTraining& training, int dim, int threads, RegressionStage* fit,
                    RowMatrixXf* deltas) {
  const Eigen::Index n = phi.rows(), npts = target.cols() / 2;
  fit->weights.resize(dim, target.cols());
  fit->feature_mean.resize(phi.cols());
  fit->bias.resize(target.cols());
  deltas->resize(n, target.cols());
  std::vector<double> ridges(static_cast<size_t>(npts));
  PERCEPT_RETURN_IF_ERROR(ParallelFor(static_cast<size_t>(npts), threads, [&](size_t i, int) {
    const Eigen::Index k = static_cast<Eigen::Index>(i);
    RegressionStage point;
    RowMatrixXf point_deltas;
    PERCEPT_RETURN_IF_ERROR(FitMap(phi.middleCols(k * dim, dim), target.middleCols(2 * k, 2), face, nt,
                                   training.ridges, training.folds, 1, &point, &point_deltas));
    fit->weights.middleCols<2>(2 * k) = point.weights;
    fit->feature_mean.segment(k * dim, dim) = point.feature_mean;
    fit->bias.segment<2>(2 * k) = point.bias;
    deltas->middleCols<2>(2 * k) = point_deltas;
    ridges[i] = point.ridge;
    return Status::Ok();
  }));
  fit->ridge = Percentile(ridges, 0.5);
  return Status::Ok();
}

}  // namespace

Status TrainRegressionStage(const LandmarkModel& model, RegressionStage* stage,
                            std::vector<RegressionSample>* samples, const RegressionTraining& training,
                            int threads) {
  const auto t0 = std::chrono::steady_clock::now();
  const int npts = model.shape.size();
  const Eigen::Index d = static_cast<Eigen::Index>(npts) * PointFeatureSize(*stage);
  const Eigen::Index out = 2 * npts;
  // Training rows first, held-out faces last.
  std::stable_partition(samples->begin(), samples->end(),
                        [&](const RegressionSample& s) { return s.face < training.first_validation_face; });
  const Eigen::Index n = static_cast<Eigen::Index>(samples->size());
  RowMatrixXf phi(n, d);
  RowMatrixXf target(n, out);
  std::vector<Described> described(static_cast<size_t>(n));
  PERCEPT_RETURN_IF_ERROR(ParallelFor(static_cast<size_t>(n), threads, [&](size_t i, int) {
    const RegressionSample& s = (*samples)[i];
    const Eigen::Index r = static_cast<Eigen::Index>(i);
    described[i] = Describe(model, *stage, *s.grey, s.current, phi.row(r).data());
    const Shape truth = described[i].pose.Inverse().Apply(*s.truth);
    for (int k = 0; k < npts; ++k) {
      target(r, 2 * k) = static_cast<float>(truth(k, 0) - described[i].canonical(k, 0));
      target(r, 2 * k + 1) = static_cast<float>(truth(k, 1) - described[i].canonical(k, 1));
    }
    return Status::Ok();
  }));
  std::vector<int> face(static_cast<size_t>(n));
  for (size_t i = 0; i < face.size(); ++i) face[i] = (*samples)[i].face;
  const Eigen::Index nt =
      std::count_if(face.begin(), face.end(), [&](int f) { return f < training.first_validation_face; });
  RowMatrixXf deltas;
  if (stage->local) {
    PERCEPT_RETURN_IF_ERROR(FitLocalMaps(phi, target, face, nt, training, PointFeatureSize(*stage), threads, stage, &deltas));
  } else {
    PERCEPT_RETURN_IF_ERROR(FitMap(phi, target, face, nt, training.ridges, training.folds, threads, stage, &deltas));
  }
  // Move every sample by its update.
  double before = 0, after = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::RowVectorXf delta = deltas.row(i);
    const size_t s = static_cast<size_t>(i);
    (*samples)[s].current = Moved(described[s], delta);
    for (int k = 0; k < npts; ++k) {
      before += std::hypot(target(i, 2 * k), target(i, 2 * k + 1));
      after += std::hypot(target(i, 2 * k) - delta(2 * k), target(i, 2 * k + 1) - delta(2 * k + 1));
    }
  }
  spdlog::info("train-landmarks: {}regression stage (cell {} px, ridge {}): mean training error {:.2f} -> "
               "{:.2f} canonical px over {} starts{}, {:.1f} s",
               stage->local ? "local " : "", stage->cell, stage->ridge, before / (n * npts), after / (n * npts), n,
               training.folds > 1 ? fmt::format(" (moved out of {} folds)", training.folds) : std::string(),
               std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return Status::Ok();
}

}  // namespace percept::recognition2d::internal
