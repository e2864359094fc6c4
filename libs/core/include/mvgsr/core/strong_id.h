#pragma once
/// Strong integer types so a view index cannot be passed where a Gaussian index is expected.
/// `*Idx` = contiguous 0-based index into an array; `*Id` = an identifier from a file (COLMAP ids).

#include <compare>
#include <cstdint>
#include <functional>
#include <ostream>

namespace mvgsr {

template <typename Tag, typename Rep = std::uint32_t>
class StrongId {
 public:
  using rep_type = Rep;
  constexpr StrongId() = default;
  constexpr explicit StrongId(Rep v) : value_(v) {}
  [[nodiscard]] constexpr Rep value() const { return value_; }
  constexpr auto operator<=>(const StrongId&) const = default;
  friend std::ostream& operator<<(std::ostream& os, StrongId id) { return os << id.value_; }

 private:
  Rep value_{};
};

using ViewIdx = StrongId<struct ViewIdxTag>;                     ///< index into Scene::views
using CameraId = StrongId<struct CameraIdTag>;                   ///< COLMAP camera_id
using ImageId = StrongId<struct ImageIdTag>;                     ///< COLMAP image_id
using Point3DId = StrongId<struct Point3DIdTag, std::uint64_t>;  ///< COLMAP point3D_id
using GaussianIdx = StrongId<struct GaussianIdxTag>;             ///< index into a Gaussian model

}  // namespace mvgsr

template <typename Tag, typename Rep>
struct std::hash<mvgsr::StrongId<Tag, Rep>> {
  std::size_t operator()(mvgsr::StrongId<Tag, Rep> id) const noexcept {
    return std::hash<Rep>{}(id.value());
  }
};
