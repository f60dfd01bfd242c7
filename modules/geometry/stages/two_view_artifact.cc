#include "percept/core/atomic_file.h"
#include "percept/core/binary_io.h"
#include "percept/stages/geometry.h"

namespace percept::stages {
namespace {

constexpr char kMagic[6] = {'P', 'T', 'V', 'G', '\0', '\0'};
constexpr uint32_t kVersion = 1;

void PutMatrix(BinaryWriter* w, const Eigen::Matrix3d& m) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) w->Put<double>(m(r, c));
}

Status GetMatrix(BinaryReader* r, Eigen::Matrix3d* m, const char* what) {
  for (int i = 0; i < 3; ++i)
    for (int c = 0; c < 3; ++c) PERCEPT_RETURN_IF_ERROR(r->Get(&(*m)(i, c), what));
  return Status::Ok();
}

}  // namespace

Status WriteTwoViewGeometries(const std::vector<VerifiedPair>& pairs, const std::string& path) {
  BinaryWriter w;
  w.PutBytes(kMagic, sizeof(kMagic));
  w.Put<uint32_t>(kVersion);
  w.Put<uint64_t>(pairs.size());
  for (const VerifiedPair& p : pairs) {
    const geometry::TwoViewGeometry& g = p.geometry;
    w.Put<uint32_t>(p.image1);
    w.Put<uint32_t>(p.image2);
    w.Put<uint32_t>(p.num_matches);
    w.Put<uint8_t>(static_cast<uint8_t>(g.config));
    PutMatrix(&w, g.E);
    PutMatrix(&w, g.F);
    PutMatrix(&w, g.H);
    const Eigen::Quaterniond& q = g.cam2_from_cam1.rotation;
    for (double v : {q.w(), q.x(), q.y(), q.z()}) w.Put<double>(v);
    for (int k = 0; k < 3; ++k) w.Put<double>(g.cam2_from_cam1.translation[k]);
    w.Put<double>(g.h_f_inlier_ratio);
    w.Put<double>(g.median_tri_angle_deg);
    w.Put<uint64_t>(g.inliers.size());
    for (uint32_t i : g.inliers) w.Put<uint32_t>(i);
    w.PutString(g.reason);
  }
  return WriteFileAtomic(path, w.data());
}

StatusOr<std::vector<VerifiedPair>> ReadTwoViewGeometries(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(std::string data, ReadFile(path));
  BinaryReader r(path, data);
  char magic[6];
  PERCEPT_RETURN_IF_ERROR(r.GetBytes(magic, sizeof(magic), "the file signature"));
  if (std::memcmp(magic, kMagic, sizeof(kMagic)) != 0) {
    return r.Error(0, "expected the signature PTVG of a two-view geometries file");
  }
  uint32_t version = 0;
  PERCEPT_RETURN_IF_ERROR(r.Get(&version, "the format version"));
  if (version != kVersion) {
    return r.Error(6, "expected format version " + std::to_string(kVersion) + ", got " +
                          std::to_string(version));
  }
  uint64_t count = 0;
  PERCEPT_RETURN_IF_ERROR(r.Get(&count, "the pair count"));
  constexpr size_t kMinPair = 3 * 4 + 1 + 27 * 8 + 7 * 8 + 2 * 8 + 8 + 4;
  PERCEPT_RETURN_IF_ERROR(r.CheckCount(count, kMinPair, "pairs"));
  std::vector<VerifiedPair> pairs(count);
  for (VerifiedPair& p : pairs) {
    geometry::TwoViewGeometry& g = p.geometry;
    PERCEPT_RETURN_IF_ERROR(r.Get(&p.image1, "image1"));
    PERCEPT_RETURN_IF_ERROR(r.Get(&p.image2, "image2"));
    PERCEPT_RETURN_IF_ERROR(r.Get(&p.num_matches, "the match count"));
    uint8_t config = 0;
    const size_t config_at = r.offset();
    PERCEPT_RETURN_IF_ERROR(r.Get(&config, "the configuration"));
    if (config > static_cast<uint8_t>(geometry::TwoViewConfig::kPlanarOrPanoramic)) {
      return r.Error(config_at, "expected a two-view configuration 0-6, got " + std::to_string(config));
    }
    g.config = static_cast<geometry::TwoViewConfig>(config);
    PERCEPT_RETURN_IF_ERROR(GetMatrix(&r, &g.E, "E"));
    PERCEPT_RETURN_IF_ERROR(GetMatrix(&r, &g.F, "F"));
    PERCEPT_RETURN_IF_ERROR(GetMatrix(&r, &g.H, "H"));
    double q[4];
    for (double& v : q) PERCEPT_RETURN_IF_ERROR(r.Get(&v, "the relative rotation"));
    g.cam2_from_cam1.rotation = Eigen::Quaterniond(q[0], q[1], q[2], q[3]);
    for (int k = 0; k < 3; ++k) {
      PERCEPT_RETURN_IF_ERROR(r.Get(&g.cam2_from_cam1.translation[k], "the relative translation"));
    }
    PERCEPT_RETURN_IF_ERROR(r.Get(&g.h_f_inlier_ratio, "the H/F inlier ratio"));
    PERCEPT_RETURN_IF_ERROR(r.Get(&g.median_tri_angle_deg, "the median triangulation angle"));
    uint64_t n = 0;
    PERCEPT_RETURN_IF_ERROR(r.Get(&n, "the inlier count"));
    PERCEPT_RETURN_IF_ERROR(r.CheckCount(n, 4, "inliers"));
    g.inliers.resize(n);
    for (uint32_t& i : g.inliers) {
      const size_t at = r.offset();
      PERCEPT_RETURN_IF_ERROR(r.Get(&i, "an inlier index"));
      if (i >= p.num_matches) {
        return r.Error(at, "expected an inlier index below the pair's " +
                               std::to_string(p.num_matches) + " matches, got " + std::to_string(i));
      }
    }
    PERCEPT_RETURN_IF_ERROR(r.GetString(&g.reason, "the reason"));
  }
  PERCEPT_RETURN_IF_ERROR(r.ExpectEnd());
  return pairs;
}

}  // namespace percept::stages
