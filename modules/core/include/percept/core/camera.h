// Camera models with COLMAP's names, ids and parameter order:
//   SIMPLE_PINHOLE f cx cy          PINHOLE fx fy cx cy
//   SIMPLE_RADIAL  f cx cy k        RADIAL  f cx cy k1 k2
//   OPENCV         fx fy cx cy k1 k2 p1 p2
// Pixel convention as COLMAP: the centre of the top-left pixel is (0.5, 0.5).
//
// Project/Unproject are templates over the scalar so that Ceres autodiff uses
// the same code as everything else. They take a point in camera coordinates
// (x right, y down, z forward).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "percept/core/ids.h"
#include "percept/core/status.h"

namespace percept {

enum class CameraModelId : int32_t {
  kSimplePinhole = 0,
  kPinhole = 1,
  kSimpleRadial = 2,
  kRadial = 3,
  kOpenCV = 4,
};

struct CameraModelInfo {
  CameraModelId id;
  const char* name;          // COLMAP's name, e.g. "PINHOLE"
  int num_params;
  const char* param_names;   // e.g. "fx, fy, cx, cy"
};

// All supported models, in id order.
const std::vector<CameraModelInfo>& CameraModels();
std::optional<CameraModelId> CameraModelFromName(const std::string& name);
std::optional<CameraModelId> CameraModelFromColmapId(int32_t id);
const CameraModelInfo& GetCameraModelInfo(CameraModelId id);
inline int CameraModelNumParams(CameraModelId id) { return GetCameraModelInfo(id).num_params; }

namespace camera_internal {

// Distortion of normalized coordinates (u, v) -> (du, dv), added to (u, v).
template <typename T>
void Distortion(CameraModelId model, const T* extra, T u, T v, T* du, T* dv) {
  const T u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2;
  switch (model) {
    case CameraModelId::kSimplePinhole:
    case CameraModelId::kPinhole:
      *du = T(0);
      *dv = T(0);
      return;
    case CameraModelId::kSimpleRadial: {
      const T radial = extra[0] * r2;
      *du = u * radial;
      *dv = v * radial;
      return;
    }
    case CameraModelId::kRadial: {
      const T radial = extra[0] * r2 + extra[1] * r2 * r2;
      *du = u * radial;
      *dv = v * radial;
      return;
    }
    case CameraModelId::kOpenCV: {
      const T k1 = extra[0], k2 = extra[1], p1 = extra[2], p2 = extra[3];
      const T radial = k1 * r2 + k2 * r2 * r2;
      *du = u * radial + T(2) * p1 * uv + p2 * (r2 + T(2) * u2);
      *dv = v * radial + T(2) * p2 * uv + p1 * (r2 + T(2) * v2);
      return;
    }
  }
  *du = T(0);
  *dv = T(0);
}

// Jacobian of (u + du, v + dv) with respect to (u, v).
template <typename T>
void DistortionJacobian(CameraModelId model, const T* extra, T u, T v, T* j00,
                        T* j01, T* j10, T* j11) {
  const T u2 = u * u, v2 = v * v, uv = u * v, r2 = u2 + v2;
  *j00 = T(1);
  *j01 = T(0);
  *j10 = T(0);
  *j11 = T(1);
  switch (model) {
    case CameraModelId::kSimplePinhole:
    case CameraModelId::kPinhole:
      return;
    case CameraModelId::kSimpleRadial: {
      const T k = extra[0];
      *j00 += k * r2 + T(2) * k * u2;
      *j01 += T(2) * k * uv;
      *j10 += T(2) * k * uv;
      *j11 += k * r2 + T(2) * k * v2;
      return;
    }
    case CameraModelId::kRadial: {
      const T k1 = extra[0], k2 = extra[1];
      const T radial = k1 * r2 + k2 * r2 * r2;
      const T dradial = T(2) * k1 + T(4) * k2 * r2;  // d radial / d(u) = dradial*u
      *j00 += radial + u2 * dradial;
      *j01 += uv * dradial;
      *j10 += uv * dradial;
      *j11 += radial + v2 * dradial;
      return;
    }
    case CameraModelId::kOpenCV: {
      const T k1 = extra[0], k2 = extra[1], p1 = extra[2], p2 = extra[3];
      const T radial = k1 * r2 + k2 * r2 * r2;
      const T dradial = T(2) * k1 + T(4) * k2 * r2;
      *j00 += radial + u2 * dradial + T(2) * p1 * v + T(6) * p2 * u;
      *j01 += uv * dradial + T(2) * p1 * u + T(2) * p2 * v;
      *j10 += uv * dradial + T(2) * p2 * v + T(2) * p1 * u;
      *j11 += radial + v2 * dradial + T(2) * p2 * u + T(6) * p1 * v;
      return;
    }
  }
}

// Focal lengths, principal point and the first extra parameter.
template <typename T>
void Intrinsics(CameraModelId model, const T* params, T* fx, T* fy, T* cx, T* cy,
                const T** extra) {
  switch (model) {
    case CameraModelId::kSimplePinhole:
    case CameraModelId::kSimpleRadial:
    case CameraModelId::kRadial:
      *fx = params[0];
      *fy = params[0];
      *cx = params[1];
      *cy = params[2];
      *extra = params + 3;
      return;
    case CameraModelId::kPinhole:
    case CameraModelId::kOpenCV:
      *fx = params[0];
      *fy = params[1];
      *cx = params[2];
      *cy = params[3];
      *extra = params + 4;
      return;
  }
  *fx = *fy = T(1);
  *cx = *cy = T(0);
  *extra = params;
}

}  // namespace camera_internal

// Normalized image coordinates (u, v) = (x/z, y/z) -> pixels.
template <typename T>
void ImageFromNormalized(CameraModelId model, const T* params, T u, T v, T* px,
                         T* py) {
  T fx, fy, cx, cy;
  const T* extra;
  camera_internal::Intrinsics(model, params, &fx, &fy, &cx, &cy, &extra);
  T du, dv;
  camera_internal::Distortion(model, extra, u, v, &du, &dv);
  *px = fx * (u + du) + cx;
  *py = fy * (v + dv) + cy;
}

// Pixels -> normalized image coordinates, inverting the distortion by Newton's
// method (converges in a few steps for physically plausible distortion).
template <typename T>
void NormalizedFromImage(CameraModelId model, const T* params, T px, T py, T* u,
                         T* v) {
  T fx, fy, cx, cy;
  const T* extra;
  camera_internal::Intrinsics(model, params, &fx, &fy, &cx, &cy, &extra);
  const T ud = (px - cx) / fx;
  const T vd = (py - cy) / fy;
  T uu = ud, vv = vd;
  if (model == CameraModelId::kSimplePinhole || model == CameraModelId::kPinhole) {
    *u = uu;
    *v = vv;
    return;
  }
  for (int iter = 0; iter < 100; ++iter) {
    T du, dv, j00, j01, j10, j11;
    camera_internal::Distortion(model, extra, uu, vv, &du, &dv);
    camera_internal::DistortionJacobian(model, extra, uu, vv, &j00, &j01, &j10, &j11);
    const T ru = uu + du - ud;
    const T rv = vv + dv - vd;
    const T det = j00 * j11 - j01 * j10;
    const T step_u = (j11 * ru - j01 * rv) / det;
    const T step_v = (-j10 * ru + j00 * rv) / det;
    uu -= step_u;
    vv -= step_v;
    if (step_u * step_u + step_v * step_v < T(1e-24)) break;
  }
  *u = uu;
  *v = vv;
}

// Camera-frame point -> pixel. Returns false for points at or behind z = 0.
template <typename T>
bool Project(CameraModelId model, const T* params, const T* point_cam, T* pixel) {
  if (!(point_cam[2] > T(0))) return false;
  ImageFromNormalized(model, params, point_cam[0] / point_cam[2],
                      point_cam[1] / point_cam[2], &pixel[0], &pixel[1]);
  return true;
}

// Pixel -> ray in camera coordinates with z = 1.
template <typename T>
void Unproject(CameraModelId model, const T* params, const T* pixel, T* ray) {
  NormalizedFromImage(model, params, pixel[0], pixel[1], &ray[0], &ray[1]);
  ray[2] = T(1);
}

// The parameters of `model` for a pinhole with focal lengths fx, fy and
// principal point cx, cy, without distortion. Single-focal models take the
// mean of fx and fy.
std::vector<double> CameraParamsFromPinhole(CameraModelId model, double fx, double fy,
                                            double cx, double cy);

struct Camera {
  CameraId id;
  CameraModelId model = CameraModelId::kPinhole;
  uint64_t width = 0;
  uint64_t height = 0;
  std::vector<double> params;

  // Checks the parameter count for the model.
  Status Check() const;
  double MeanFocal() const;
  std::string ModelName() const { return GetCameraModelInfo(model).name; }
};

}  // namespace percept
