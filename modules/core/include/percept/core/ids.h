// Typed identifiers: distinct types per entity, so that an ImageId cannot be
// passed where a CameraId is expected.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <ostream>

namespace percept {

template <typename Tag, typename Int>
class TypedId {
 public:
  using ValueType = Int;
  static constexpr Int kInvalidValue = std::numeric_limits<Int>::max();

  constexpr TypedId() = default;
  constexpr explicit TypedId(Int value) : value_(value) {}

  static constexpr TypedId Invalid() { return TypedId(); }
  constexpr Int value() const { return value_; }
  constexpr bool IsValid() const { return value_ != kInvalidValue; }

  friend constexpr bool operator==(TypedId a, TypedId b) { return a.value_ == b.value_; }
  friend constexpr bool operator!=(TypedId a, TypedId b) { return a.value_ != b.value_; }
  friend constexpr bool operator<(TypedId a, TypedId b) { return a.value_ < b.value_; }
  friend constexpr bool operator>(TypedId a, TypedId b) { return a.value_ > b.value_; }
  friend constexpr bool operator<=(TypedId a, TypedId b) { return a.value_ <= b.value_; }
  friend constexpr bool operator>=(TypedId a, TypedId b) { return a.value_ >= b.value_; }
  friend std::ostream& operator<<(std::ostream& os, TypedId id) { return os << id.value_; }

 private:
  Int value_ = kInvalidValue;
};

struct ImageIdTag {};
struct CameraIdTag {};
struct Point3DIdTag {};
struct FrameIdTag {};
struct PartIdTag {};

// Widths follow COLMAP: image_t and camera_t are 32 bit, point3D_t is 64 bit.
using ImageId = TypedId<ImageIdTag, uint32_t>;
using CameraId = TypedId<CameraIdTag, uint32_t>;
using Point3DId = TypedId<Point3DIdTag, uint64_t>;
using FrameId = TypedId<FrameIdTag, uint32_t>;
using PartId = TypedId<PartIdTag, uint32_t>;

}  // namespace percept

template <typename Tag, typename Int>
struct std::hash<percept::TypedId<Tag, Int>> {
  size_t operator()(percept::TypedId<Tag, Int> id) const noexcept {
    return std::hash<Int>()(id.value());
  }
};
