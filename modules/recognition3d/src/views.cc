// Partial views of a model from a tessellated sphere: our own z-buffer over
// the model's surface points (no renderer, no display).
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <utility>

#include "percept/core/strings.h"
#include "percept/recognition3d/global.h"

namespace percept::recognition3d {
namespace {

// Unit vertices of an icosahedron subdivided `levels` times (each triangle
// into four, the new vertices pushed onto the sphere).
std::vector<Eigen::Vector3d> Icosphere(int levels) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                    {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                    {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  for (Eigen::Vector3d& p : v) p.normalize();
  std::vector<std::array<int, 3>> faces = {
      {0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
      {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
      {3, 8, 9},  {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int level = 0; level < levels; ++level) {
    std::map<std::pair<int, int>, int> midpoint;
    auto mid = [&](int a, int b) {
      const std::pair<int, int> key(std::min(a, b), std::max(a, b));
      const auto it = midpoint.find(key);
      if (it != midpoint.end()) return it->second;
      v.push_back((v[static_cast<size_t>(a)] + v[static_cast<size_t>(b)]).normalized());
      const int id = static_cast<int>(v.size()) - 1;
      midpoint.emplace(key, id);
      return id;
    };
    std::vector<std::array<int, 3>> next;
    for (const auto& f : faces) {
      const int ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
      next.push_back({f[0], ab, ca});
      next.push_back({f[1], bc, ab});
      next.push_back({f[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    faces = std::move(next);
  }
  return v;
}

}  // namespace

Status ViewOptions::Check() const {
  if (subdivisions < 0 || subdivisions > 3) {
    return InvalidArgument("views: subdivisions must be in [0, 3] (12 to 642 views), got " +
                           std::to_string(subdivisions));
  }
  if (!(distance > 0.6 && distance <= 100)) {
    return InvalidArgument("views: distance must be in (0.6, 100] diameters, got " +
                           FormatNumber(distance));
  }
  if (!(pixel > 1e-4 && pixel <= 0.2)) {
    return InvalidArgument("views: pixel must be in (1e-4, 0.2] diameters, got " + FormatNumber(pixel));
  }
  return Status::Ok();
}

StatusOr<std::vector<ModelView>> RenderViews(const PointSet& surface, const Eigen::Vector3d& centroid,
                                             double diameter, const ViewOptions& options) {
  PERCEPT_RETURN_IF_ERROR(options.Check());
  if (!surface.HasNormals()) return InvalidArgument("views: the surface needs normals");
  if (surface.size() < 10 || !(diameter > 0)) {
    return InvalidArgument("views: need at least 10 surface points and a diameter > 0");
  }
  const double range = options.distance * diameter;
  const double step = options.pixel / options.distance;  // radians per pixel
  // The model subtends at most asin(0.5 / distance) from any camera.
  const int half = static_cast<int>(std::ceil(std::tan(std::asin(std::min(0.99, 0.5 / options.distance)) * 1.05) / step)) + 1;
  const int w = 2 * half;
  std::vector<double> zbuf(static_cast<size_t>(w) * static_cast<size_t>(w));
  std::vector<int> nearest(zbuf.size());
  std::vector<ModelView> views;
  for (const Eigen::Vector3d& d : Icosphere(options.subdivisions)) {
    ModelView view;
    view.camera = centroid + range * d;
    const Eigen::Vector3d z = -d;
    const Eigen::Vector3d ref =
        std::abs(z.z()) < 0.9 ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitX();
    const Eigen::Vector3d x = z.cross(ref).normalized();
    const Eigen::Vector3d y = z.cross(x);
    Eigen::Matrix3d r;
    r.row(0) = x.transpose();
    r.row(1) = y.transpose();
    r.row(2) = z.transpose();
    view.cam_from_model.topLeftCorner<3, 3>() = r;
    view.cam_from_model.topRightCorner<3, 1>() = -r * view.camera;
    std::fill(zbuf.begin(), zbuf.end(), std::numeric_limits<double>::infinity());
    std::fill(nearest.begin(), nearest.end(), -1);
    for (size_t i = 0; i < surface.size(); ++i) {
      const Eigen::Vector3d q =
          r * (surface.positions.col(static_cast<Eigen::Index>(i)) - view.camera);
      if (!(q.z() > 0)) continue;
      const int u = static_cast<int>(std::floor(q.x() / q.z() / step)) + half;
      const int v = static_cast<int>(std::floor(q.y() / q.z() / step)) + half;
      if (u < 0 || v < 0 || u >= w || v >= w) continue;
      const size_t px = static_cast<size_t>(v) * static_cast<size_t>(w) + static_cast<size_t>(u);
      if (q.z() < zbuf[px]) {
        zbuf[px] = q.z();
        nearest[px] = static_cast<int>(i);
      }
    }
    // One point per pixel, the nearest, when it faces the camera (a pixel
    // whose nearest point faces away sees the silhouette's back: nothing).
    for (const int i : nearest) {
      if (i < 0) continue;
      const Eigen::Vector3d p = surface.positions.col(i);
      if (surface.normals.col(i).cast<double>().dot(view.camera - p) > 0) view.visible.push_back(i);
    }
    std::sort(view.visible.begin(), view.visible.end());
    views.push_back(std::move(view));
  }
  return views;
}

PointSet ViewCloud(const PointSet& surface, const ModelView& view) {
  std::vector<bool> seen(surface.size(), false);
  for (int i : view.visible) seen[static_cast<size_t>(i)] = true;
  return surface.Select(seen);  // view.visible is ascending: the same order
}

}  // namespace percept::recognition3d
