#include "percept/core/ply.h"

#include <cstring>
#include <sstream>

#include "percept/core/strings.h"

namespace percept {
namespace {

template <typename T>
void Put(std::string* out, T v) {
  char buf[sizeof(T)];
  std::memcpy(buf, &v, sizeof(T));  // x86-64 and aarch64 are little endian
  out->append(buf, sizeof(T));
}

}  // namespace

std::string PointSetToPly(const PointSet& points, bool binary,
                          const std::vector<std::string>& comments,
                          const std::vector<PlyScalarField>& extra) {
  std::ostringstream header;
  header << "ply\nformat " << (binary ? "binary_little_endian" : "ascii") << " 1.0\n";
  header << "comment written by percept\n";
  for (const std::string& c : comments) header << "comment " << c << "\n";
  header << "element vertex " << points.size() << "\n"
         << "property double x\nproperty double y\nproperty double z\n";
  if (points.HasNormals()) header << "property float nx\nproperty float ny\nproperty float nz\n";
  if (points.HasColors()) header << "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (points.HasIntensities()) header << "property float intensity\n";
  if (points.HasLabels()) header << "property int label\n";
  for (const PlyScalarField& f : extra) header << "property float " << f.name << "\n";
  header << "end_header\n";
  std::string out = header.str();
  for (size_t k = 0; k < points.size(); ++k) {
    const auto i = static_cast<Eigen::Index>(k);
    const Eigen::Vector3d p = points.World(k);
    if (binary) {
      for (int d = 0; d < 3; ++d) Put(&out, p[d]);
      if (points.HasNormals()) for (int d = 0; d < 3; ++d) Put(&out, points.normals(d, i));
      if (points.HasColors()) for (int d = 0; d < 3; ++d) Put(&out, points.colors(d, i));
      if (points.HasIntensities()) Put(&out, points.intensities(i));
      if (points.HasLabels()) Put(&out, static_cast<int32_t>(points.labels(i)));
      for (const PlyScalarField& f : extra) Put(&out, f.values(i));
    } else {
      out += FormatDouble17(p[0]) + " " + FormatDouble17(p[1]) + " " + FormatDouble17(p[2]);
      if (points.HasNormals()) {
        for (int d = 0; d < 3; ++d) out += " " + FormatDouble17(points.normals(d, i));
      }
      if (points.HasColors()) {
        for (int d = 0; d < 3; ++d) out += " " + std::to_string(points.colors(d, i));
      }
      if (points.HasIntensities()) out += " " + FormatDouble17(points.intensities(i));
      if (points.HasLabels()) out += " " + std::to_string(points.labels(i));
      for (const PlyScalarField& f : extra) out += " " + FormatDouble17(f.values(i));
      out += "\n";
    }
  }
  return out;
}

}  // namespace percept
