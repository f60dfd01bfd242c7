#include "percept/core/camera.h"

#include <stdexcept>

namespace percept {

const std::vector<CameraModelInfo>& CameraModels() {
  static const std::vector<CameraModelInfo> kModels = {
      {CameraModelId::kSimplePinhole, "SIMPLE_PINHOLE", 3, "f, cx, cy"},
      {CameraModelId::kPinhole, "PINHOLE", 4, "fx, fy, cx, cy"},
      {CameraModelId::kSimpleRadial, "SIMPLE_RADIAL", 4, "f, cx, cy, k"},
      {CameraModelId::kRadial, "RADIAL", 5, "f, cx, cy, k1, k2"},
      {CameraModelId::kOpenCV, "OPENCV", 8, "fx, fy, cx, cy, k1, k2, p1, p2"},
  };
  return kModels;
}

std::optional<CameraModelId> CameraModelFromName(const std::string& name) {
  for (const auto& m : CameraModels()) {
    if (name == m.name) return m.id;
  }
  return std::nullopt;
}

std::optional<CameraModelId> CameraModelFromColmapId(int32_t id) {
  for (const auto& m : CameraModels()) {
    if (static_cast<int32_t>(m.id) == id) return m.id;
  }
  return std::nullopt;
}

const CameraModelInfo& GetCameraModelInfo(CameraModelId id) {
  for (const auto& m : CameraModels()) {
    if (m.id == id) return m;
  }
  throw std::logic_error("unknown camera model id " + std::to_string(static_cast<int>(id)));
}

Status Camera::Check() const {
  const CameraModelInfo& info = GetCameraModelInfo(model);
  if (static_cast<int>(params.size()) != info.num_params) {
    return InvalidArgument(std::string("camera model ") + info.name + " takes " +
                           std::to_string(info.num_params) + " parameters (" +
                           info.param_names + "), got " + std::to_string(params.size()));
  }
  return Status::Ok();
}

std::vector<double> CameraParamsFromPinhole(CameraModelId model, double fx, double fy,
                                            double cx, double cy) {
  const double f = 0.5 * (fx + fy);
  switch (model) {
    case CameraModelId::kSimplePinhole: return {f, cx, cy};
    case CameraModelId::kPinhole: return {fx, fy, cx, cy};
    case CameraModelId::kSimpleRadial: return {f, cx, cy, 0};
    case CameraModelId::kRadial: return {f, cx, cy, 0, 0};
    case CameraModelId::kOpenCV: return {fx, fy, cx, cy, 0, 0, 0, 0};
  }
  return {};
}

double Camera::MeanFocal() const {
  switch (model) {
    case CameraModelId::kPinhole:
    case CameraModelId::kOpenCV:
      return 0.5 * (params.at(0) + params.at(1));
    default:
      return params.at(0);
  }
}

}  // namespace percept
