#include "percept/recognition3d/synthetic.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "percept/core/strings.h"

namespace percept::recognition3d {

Status SyntheticSceneOptions::Check() const {
  if (min_objects < 1 || max_objects < min_objects || max_objects > 9) {
    return InvalidArgument("synthetic scene: need 1 <= min_objects <= max_objects <= 9, got " +
                           std::to_string(min_objects) + " and " + std::to_string(max_objects));
  }
  if (!(occlusion >= 0 && occlusion <= 0.9)) {
    return InvalidArgument("synthetic scene: occlusion must be in [0, 0.9], got " +
                           FormatNumber(occlusion));
  }
  if (!(noise >= 0 && noise < 0.1)) {
    return InvalidArgument("synthetic scene: noise must be in [0, 0.1) diameters, got " +
                           FormatNumber(noise));
  }
  if (!(spacing > 1e-4 && spacing <= 0.1)) {
    return InvalidArgument("synthetic scene: spacing must be in (1e-4, 0.1] diameters, got " +
                           FormatNumber(spacing));
  }
  if (!(distance >= 2 && distance <= 100)) {
    return InvalidArgument("synthetic scene: distance must be in [2, 100] diameters, got " +
                           FormatNumber(distance));
  }
  return Status::Ok();
}

StatusOr<SyntheticScene> MakeSyntheticScene(const std::vector<PointSet>& models,
                                            const std::vector<double>& diameters,
                                            const SyntheticSceneOptions& o) {
  PERCEPT_RETURN_IF_ERROR(o.Check());
  if (models.empty() || models.size() != diameters.size()) {
    return InvalidArgument("synthetic scene: give one diameter per model (and at least one model)");
  }
  double d_max = 0;
  for (size_t m = 0; m < models.size(); ++m) {
    if (models[m].size() < 100 || !(diameters[m] > 0)) {
      return InvalidArgument("synthetic scene: model " + std::to_string(m) +
                             " needs at least 100 points and a diameter > 0");
    }
    d_max = std::max(d_max, diameters[m]);
  }
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const int count = o.min_objects + static_cast<int>(unit(rng) * (o.max_objects - o.min_objects + 1));
  const int n_objects = std::min(count, o.max_objects);

  // The table: y = table_y (y points down), its centre `distance` ahead.
  const double depth = o.distance * d_max;
  const double table_y = 0.5 * depth;
  const double cell = 1.3 * d_max;
  std::vector<int> cells(9);
  for (int i = 0; i < 9; ++i) cells[static_cast<size_t>(i)] = i;
  std::shuffle(cells.begin(), cells.end(), rng);

  SyntheticScene scene;
  std::vector<Eigen::Matrix3Xd> posed;
  for (int k = 0; k < n_objects; ++k) {
    SyntheticObject obj;
    obj.model = static_cast<int>(unit(rng) * static_cast<double>(models.size()));
    obj.model = std::min(obj.model, static_cast<int>(models.size()) - 1);
    const PointSet& m = models[static_cast<size_t>(obj.model)];
    const Eigen::Quaterniond q =
        Eigen::Quaterniond(gauss(rng), gauss(rng), gauss(rng), gauss(rng)).normalized();
    const Eigen::Matrix3d r = q.toRotationMatrix();
    Eigen::Matrix3Xd p(3, m.positions.cols());
    for (Eigen::Index i = 0; i < m.positions.cols(); ++i) p.col(i) = r * m.World(static_cast<size_t>(i));
    const int c = cells[static_cast<size_t>(k)];
    const Eigen::Vector3d spot((c % 3 - 1) * cell + (unit(rng) - 0.5) * 0.2 * d_max, table_y,
                               depth + (c / 3 - 1) * cell + (unit(rng) - 0.5) * 0.2 * d_max);
    const Eigen::Vector3d centroid = p.rowwise().mean();
    const double lowest = p.row(1).maxCoeff();  // y down: the largest y touches the table
    const Eigen::Vector3d t(spot.x() - centroid.x(), table_y - lowest, spot.z() - centroid.z());
    p.colwise() += t;
    obj.pose.topLeftCorner<3, 3>() = r;
    obj.pose.topRightCorner<3, 1>() = t;
    scene.objects.push_back(obj);
    posed.push_back(std::move(p));
  }

  // The ray grid over the objects' image extent (tangent coordinates x/z,
  // y/z), 20% wider, with the angular step that gives `spacing` at `depth`.
  const double step = o.spacing * d_max / depth;
  double u0 = std::numeric_limits<double>::infinity(), u1 = -u0, v0 = u0, v1 = -u0;
  for (const auto& p : posed) {
    for (Eigen::Index i = 0; i < p.cols(); ++i) {
      const double u = p(0, i) / p(2, i), v = p(1, i) / p(2, i);
      u0 = std::min(u0, u), u1 = std::max(u1, u), v0 = std::min(v0, v), v1 = std::max(v1, v);
    }
  }
  const double mu = 0.2 * (u1 - u0), mv = 0.2 * (v1 - v0);
  u0 -= mu, u1 += mu, v0 -= mv, v1 += mv;
  const int w = static_cast<int>(std::ceil((u1 - u0) / step));
  const int h = static_cast<int>(std::ceil((v1 - v0) / step));
  if (static_cast<int64_t>(w) * h > 20'000'000) {
    return InvalidArgument("synthetic scene: " + std::to_string(w) + " x " + std::to_string(h) +
                           " rays; use a larger spacing");
  }
  const size_t pixels = static_cast<size_t>(w) * static_cast<size_t>(h);
  std::vector<double> range(pixels, std::numeric_limits<double>::infinity());
  std::vector<int> label(pixels, std::numeric_limits<int>::min());  // min: nothing seen
  auto ray = [&](int i, int j) {
    return Eigen::Vector3d(u0 + (i + 0.5) * step, v0 + (j + 0.5) * step, 1.0).normalized();
  };
  for (size_t k = 0; k < posed.size(); ++k) {
    const auto& p = posed[k];
    for (Eigen::Index c = 0; c < p.cols(); ++c) {
      const int i = static_cast<int>(std::floor((p(0, c) / p(2, c) - u0) / step));
      const int j = static_cast<int>(std::floor((p(1, c) / p(2, c) - v0) / step));
      if (i < 0 || j < 0 || i >= w || j >= h) continue;
      const size_t px = static_cast<size_t>(j) * static_cast<size_t>(w) + static_cast<size_t>(i);
      const double r = p.col(c).norm();
      if (r < range[px]) {
        range[px] = r;
        label[px] = static_cast<int>(k) + 1;
      }
    }
  }
  // The table, 2.5 D around its centre.
  const double half = 2.5 * d_max;
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const Eigen::Vector3d d = ray(i, j);
      if (!(d.y() > 0)) continue;
      const double t = table_y / d.y();
      const Eigen::Vector3d q = t * d;
      if (std::abs(q.x()) > half || std::abs(q.z() - depth) > half) continue;
      const size_t px = static_cast<size_t>(j) * static_cast<size_t>(w) + static_cast<size_t>(i);
      if (t < range[px]) {
        range[px] = t;
        label[px] = 0;
      }
    }
  }
  // Occluders: per object, the rays on one side of a random image direction.
  for (size_t k = 0; k < posed.size(); ++k) {
    std::vector<std::pair<double, size_t>> own;
    double nearest = std::numeric_limits<double>::infinity();
    const double angle = unit(rng) * 2 * M_PI;
    for (size_t px = 0; px < pixels; ++px) {
      if (label[px] != static_cast<int>(k) + 1) continue;
      const double i = static_cast<double>(px % static_cast<size_t>(w));
      const double j = static_cast<double>(px / static_cast<size_t>(w));
      own.emplace_back(std::cos(angle) * i + std::sin(angle) * j, px);
      nearest = std::min(nearest, range[px]);
    }
    std::sort(own.begin(), own.end());
    const size_t covered = static_cast<size_t>(std::round(o.occlusion * static_cast<double>(own.size())));
    for (size_t c = 0; c < covered; ++c) {
      range[own[c].second] = nearest - 0.25 * d_max;
      label[own[c].second] = -1;
    }
    scene.objects[k].visible_points = own.size() - covered;
    scene.objects[k].occlusion =
        own.empty() ? 0.0 : static_cast<double>(covered) / static_cast<double>(own.size());
  }
  size_t n = 0;
  for (size_t px = 0; px < pixels; ++px) n += label[px] != std::numeric_limits<int>::min();
  scene.cloud.positions.resize(3, static_cast<Eigen::Index>(n));
  scene.cloud.labels.resize(static_cast<Eigen::Index>(n));
  Eigen::Index c = 0;
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const size_t px = static_cast<size_t>(j) * static_cast<size_t>(w) + static_cast<size_t>(i);
      if (label[px] == std::numeric_limits<int>::min()) continue;
      const double r = range[px] + o.noise * d_max * gauss(rng);
      scene.cloud.positions.col(c) = r * ray(i, j);
      scene.cloud.labels(c) = label[px];
      ++c;
    }
  }
  return scene;
}

}  // namespace percept::recognition3d
