// Multi-level surface maps: the bridge over a road (MLS vs plain and
// extended elevation maps), the Kalman update of a horizontal patch, a wall
// as a vertical patch, the binary format (round trip, corrupt files), PLY
// and PNG output, insertion speed (printed, not asserted) and MLS map
// matching on a synthetic scene with structure in every direction.
#include "percept/maps/mls_map.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "percept/core/point_set.h"
#include "percept/maps/elevation_map.h"

namespace percept::maps {
namespace {

PointSet FromPoints(const std::vector<Eigen::Vector3d>& pts) {
  PointSet s;
  s.Resize(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) s.positions.col(static_cast<Eigen::Index>(i)) = pts[i];
  return s;
}

std::string TempDir(const std::string& name) {
  const std::string dir = (std::filesystem::temp_directory_path() /
                           ("percept_mls_test_" + name + "_" + std::to_string(::getpid())))
                              .string();
  std::filesystem::create_directories(dir);
  return dir;
}

// Random points on the parallelogram corner + u a + v b (u, v in [0, 1]) with
// `density` points per m^2 and isotropic Gaussian noise.
void SampleRect(const Eigen::Vector3d& corner, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                double density, double noise, std::mt19937* rng,
                std::vector<Eigen::Vector3d>* out) {
  const double area = a.cross(b).norm();
  const int n = static_cast<int>(std::lround(area * density));
  std::uniform_real_distribution<double> u01(0, 1);
  std::normal_distribution<double> g(0, noise);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p = corner + u01(*rng) * a + u01(*rng) * b;
    out->push_back(noise > 0 ? Eigen::Vector3d(p + Eigen::Vector3d(g(*rng), g(*rng), g(*rng))) : p);
  }
}

// A closed box (4 sides and the top) with its footprint centred at (cx, cy),
// size sx x sy, height h, rotated by `yaw_deg` about z, standing on z = 0.
void SampleBox(double cx, double cy, double sx, double sy, double h, double yaw_deg,
               double density, double noise, std::mt19937* rng,
               std::vector<Eigen::Vector3d>* out) {
  const double c = std::cos(yaw_deg * M_PI / 180), s = std::sin(yaw_deg * M_PI / 180);
  const Eigen::Vector3d ex(c * sx, s * sx, 0), ey(-s * sy, c * sy, 0), ez(0, 0, h);
  const Eigen::Vector3d o = Eigen::Vector3d(cx, cy, 0) - 0.5 * ex - 0.5 * ey;
  SampleRect(o + ez, ex, ey, density, noise, rng, out);  // top
  SampleRect(o, ex, ez, density, noise, rng, out);
  SampleRect(o + ey, ex, ez, density, noise, rng, out);
  SampleRect(o, ey, ez, density, noise, rng, out);
  SampleRect(o + ex, ey, ez, density, noise, rng, out);
}

// ---------------------------------------------------------------------------
// The bridge: a road along x (z = 0, |y| <= 4), a deck 0.5 m thick at
// z = 5..5.5 for |x| <= 2 crossing it along y, carried by two walls at
// y = +-4.5 (z = 0..5).
// ---------------------------------------------------------------------------
std::vector<Eigen::Vector3d> BridgeScene(std::mt19937* rng) {
  std::vector<Eigen::Vector3d> pts;
  const double density = 400, noise = 0.01;
  SampleRect({-10, -4, 0}, {20, 0, 0}, {0, 8, 0}, density, noise, rng, &pts);  // road
  // Deck: top, bottom and the two faces across the road.
  SampleRect({-2, -6, 5.5}, {4, 0, 0}, {0, 12, 0}, density, noise, rng, &pts);
  SampleRect({-2, -6, 5.0}, {4, 0, 0}, {0, 12, 0}, density, noise, rng, &pts);
  SampleRect({-2, -6, 5.0}, {0, 12, 0}, {0, 0, 0.5}, density, noise, rng, &pts);
  SampleRect({2, -6, 5.0}, {0, 12, 0}, {0, 0, 0.5}, density, noise, rng, &pts);
  // Abutment walls (both faces).
  for (double y : {-4.6, -4.4, 4.4, 4.6}) {
    SampleRect({-2, y, 0}, {4, 0, 0}, {0, 0, 5}, density, noise, rng, &pts);
  }
  return pts;
}

TEST(MlsMap, BridgeOverRoad) {
  std::mt19937 rng(1);
  const std::vector<Eigen::Vector3d> pts = BridgeScene(&rng);
  const PointSet cloud = FromPoints(pts);

  MlsMapOptions mo;
  mo.cell_size = 0.25;
  mo.gap = 2.0;
  mo.noise.sigma = 0.01;
  MlsMap mls(mo);
  ASSERT_TRUE(mls.Insert(cloud).ok());
  mls.Classify();
  ASSERT_TRUE(mls.classified());

  ElevationMapOptions eo;
  eo.cell_size = mo.cell_size;
  eo.gap = mo.gap;
  eo.max_step = mo.max_step;
  eo.noise.sigma = 0.01;
  ElevationMap elevation(eo);
  ASSERT_TRUE(elevation.Insert(cloud).ok());

  const double s = mo.cell_size;
  int under = 0, rows_blocked = 0, rows = 0;
  for (int iy = static_cast<int>(std::floor(-3.5 / s)); iy < static_cast<int>(3.5 / s); ++iy) {
    ++rows;
    bool blocked = false;
    for (int ix = static_cast<int>(-10 / s); ix < static_cast<int>(10 / s); ++ix) {
      const CellIndex c{ix, iy};
      const Eigen::Vector2d centre = mls.CellCenter(c);
      const bool below_deck = std::abs(centre.x()) < 2 - s;  // wholly under the deck
      const bool near_deck = std::abs(centre.x()) < 2 + 2 * s;
      const std::vector<MlsPatch>* patches = mls.Patches(c);
      ASSERT_NE(patches, nullptr);
      // The road patch: the lowest, horizontal, at z = 0, traversable.
      const MlsPatch& road = patches->front();
      EXPECT_FALSE(road.IsVertical());
      EXPECT_NEAR(road.mean, 0.0, 0.01);
      EXPECT_EQ(road.cls, PatchClass::kTraversable) << "cell " << ix << "," << iy;
      // Extended elevation map: never an obstacle on the road.
      EXPECT_FALSE(elevation.IsObstacle(c, /*extended=*/true)) << ix << "," << iy;
      if (below_deck) {
        ++under;
        ASSERT_EQ(patches->size(), 2u) << "cell " << ix << "," << iy;
        EXPECT_NEAR(patches->back().mean, 5.5, 0.05);  // the deck's top
        EXPECT_TRUE(elevation.HasGap(c));
        // Plain elevation map: the road and the deck as one height, metres
        // above the road: no vehicle drives there.
        EXPECT_GT(elevation.Cell(c)->mean, 2.0);
      } else if (!near_deck) {
        EXPECT_EQ(patches->size(), 1u);
        EXPECT_FALSE(elevation.HasGap(c));
        EXPECT_FALSE(elevation.IsObstacle(c, /*extended=*/false));
      }
      if (near_deck && elevation.IsObstacle(c, /*extended=*/false)) blocked = true;
    }
    rows_blocked += blocked ? 1 : 0;
  }
  // Plain elevation map: every lane of the road is blocked at the bridge.
  EXPECT_EQ(rows_blocked, rows);
  EXPECT_GT(under, 100);
  // The walls are vertical patches reaching the deck.
  const std::vector<MlsPatch>* wall = mls.Patches(mls.CellOf(0.1, 4.55));
  ASSERT_NE(wall, nullptr);
  EXPECT_EQ(wall->back().cls, PatchClass::kVertical);
  EXPECT_NEAR(wall->back().mean, 5.5, 0.05);
  EXPECT_NEAR(wall->back().depth, 5.5, 0.05);
  std::printf("bridge: %zu points, %zu cells, %zu patches (%zu traversable, %zu "
              "non-traversable, %zu vertical), %d cells under the deck\n",
              pts.size(), mls.num_cells(), mls.num_patches(),
              mls.CountByClass(PatchClass::kTraversable),
              mls.CountByClass(PatchClass::kNonTraversable),
              mls.CountByClass(PatchClass::kVertical), under);

  const std::string dir = TempDir("bridge");
  ASSERT_TRUE(mls.WritePly(dir + "/bridge.ply").ok());
  ASSERT_TRUE(mls.WritePng(dir + "/bridge.png").ok());
  MlsPngOptions hp;
  hp.colour = MlsPngOptions::Colour::kHeight;
  ASSERT_TRUE(mls.WritePng(dir + "/bridge_height.png", hp).ok());
  ElevationPngOptions ep;
  ep.extended = true;
  ASSERT_TRUE(elevation.WritePng(dir + "/bridge_extended.png", ep).ok());
  // The PLY: header counts and the binary body size.
  std::ifstream ply(dir + "/bridge.ply", std::ios::binary);
  const std::string body((std::istreambuf_iterator<char>(ply)), std::istreambuf_iterator<char>());
  const size_t n = mls.num_patches();
  EXPECT_NE(body.find("element vertex " + std::to_string(8 * n) + "\n"), std::string::npos);
  EXPECT_NE(body.find("element face " + std::to_string(12 * n) + "\n"), std::string::npos);
  const size_t header_end = body.find("end_header\n") + std::strlen("end_header\n");
  EXPECT_EQ(body.size() - header_end, n * (8 * (3 * 8 + 3) + 12 * (1 + 3 * 4)));
  std::filesystem::remove_all(dir);
}

// N noisy measurements of one floor: one horizontal patch, mean within
// 3 sigma / sqrt(N), variance sigma^2 / N, in one batch or one at a time.
TEST(MlsMap, KalmanUpdateOfHorizontalPatch) {
  const double sigma = 0.05, truth = -0.75;
  const int n = 300;
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, sigma);
  std::uniform_real_distribution<double> xy(0.01, 0.24);
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < n; ++i) pts.emplace_back(xy(rng), xy(rng), truth + noise(rng));
  MlsMapOptions o;
  o.cell_size = 0.25;
  o.noise.sigma = sigma;
  o.vertical_depth_threshold = 1.0;  // > the noise spread (about 6 sigma = 0.3 m)
  MlsMap batch(o), sequential(o);
  ASSERT_TRUE(batch.Insert(FromPoints(pts)).ok());
  for (const Eigen::Vector3d& p : pts) ASSERT_TRUE(sequential.Insert(FromPoints({p})).ok());
  for (const MlsMap* map : {&batch, &sequential}) {
    const std::vector<MlsPatch>* ps = map->Patches({0, 0});
    ASSERT_NE(ps, nullptr);
    ASSERT_EQ(ps->size(), 1u);
    const MlsPatch& p = ps->front();
    EXPECT_EQ(p.depth, 0.0);
    EXPECT_EQ(p.count, static_cast<uint32_t>(n));
    EXPECT_NEAR(p.mean, truth, 3 * sigma / std::sqrt(n));
    EXPECT_NEAR(p.variance, sigma * sigma / n, 1e-9 * sigma * sigma / n);
  }
  std::printf("mls kalman: N=%d mean %.5f (truth %.5f, bound %.5f) var %.3e (sigma^2/N %.3e)\n",
              n, batch.Patches({0, 0})->front().mean, truth, 3 * sigma / std::sqrt(n),
              batch.Patches({0, 0})->front().variance, sigma * sigma / n);
}

// A 3 m wall on flat ground: the wall's cells hold one vertical patch whose
// mean is the cell's highest measurement and whose depth is the wall height;
// the ground next to it is non-traversable, the ground away from it
// traversable.
TEST(MlsMap, WallIsVertical) {
  std::mt19937 rng(5);
  std::vector<Eigen::Vector3d> pts;
  SampleRect({-3, -3, 0}, {6, 0, 0}, {0, 6, 0}, 400, 0.005, &rng, &pts);
  SampleRect({0.1, -2, 0}, {0, 4, 0}, {0, 0, 3}, 400, 0.005, &rng, &pts);  // plane x = 0.1
  MlsMapOptions o;
  o.cell_size = 0.2;
  o.noise.sigma = 0.005;
  MlsMap map(o);
  ASSERT_TRUE(map.Insert(FromPoints(pts)).ok());
  map.Classify();
  int checked = 0;
  for (double y = -1.9; y < 1.9; y += 0.2) {
    const CellIndex c = map.CellOf(0.1, y);
    double zmax = -1e9, zmin = 1e9;
    for (const Eigen::Vector3d& p : pts) {
      if (map.CellOf(p.x(), p.y()) == c) {
        zmax = std::max(zmax, p.z());
        zmin = std::min(zmin, p.z());
      }
    }
    const std::vector<MlsPatch>* ps = map.Patches(c);
    ASSERT_NE(ps, nullptr);
    ASSERT_EQ(ps->size(), 1u);
    const MlsPatch& w = ps->front();
    EXPECT_EQ(w.cls, PatchClass::kVertical);
    EXPECT_EQ(w.mean, zmax);               // the highest measurement
    EXPECT_DOUBLE_EQ(w.depth, zmax - zmin);
    // The wall's height, to the sampling: the highest of about 250 random
    // samples over the cell's 3 m is within a few cm of the top (0.1 m seen).
    EXPECT_NEAR(w.depth, 3.0, 0.15);
    EXPECT_NEAR(w.x, 0.1, 0.01);           // the wall's plane, not the cell centre
    EXPECT_EQ(map.Patches(map.CellOf(-0.1, y))->front().cls, PatchClass::kNonTraversable);
    EXPECT_EQ(map.Patches(map.CellOf(-1.5, y))->front().cls, PatchClass::kTraversable);
    ++checked;
  }
  EXPECT_GE(checked, 18);
}

// Slopes: 12 degrees is traversable, 40 degrees is not (max_slope_deg 25),
// though at 40 degrees the step between neighbouring 0.2 m cells (0.17 m,
// diagonal 0.24 m) stays below max_step: the slope test decides.
TEST(MlsMap, SlopeDecidesTraversability) {
  for (double deg : {12.0, 40.0}) {
    std::mt19937 rng(13);
    std::vector<Eigen::Vector3d> pts;
    SampleRect({0, 0, 0}, {4, 0, 4 * std::tan(deg * M_PI / 180)}, {0, 4, 0}, 400, 0.003, &rng,
               &pts);
    MlsMapOptions o;
    o.cell_size = 0.2;
    o.noise.sigma = 0.003;
    MlsMap map(o);
    ASSERT_TRUE(map.Insert(FromPoints(pts)).ok());
    map.Classify();
    const PatchClass expected = deg < 25 ? PatchClass::kTraversable : PatchClass::kNonTraversable;
    int inner = 0;
    for (const CellIndex& c : map.Cells()) {
      if (c.x < 2 || c.x > 17 || c.y < 2 || c.y > 17) continue;  // away from the border
      ASSERT_EQ(map.Patches(c)->size(), 1u);
      const MlsPatch& p = map.Patches(c)->front();
      EXPECT_FALSE(p.IsVertical()) << deg;
      EXPECT_EQ(p.cls, expected) << deg << " deg, cell " << c.x << "," << c.y;
      ++inner;
    }
    EXPECT_EQ(inner, 16 * 16);
    EXPECT_LT(map.CountByClass(PatchClass::kVertical), 1u);
  }
}

// Levels merge across inserts: the road seen after the deck, and a second
// pass over the wall, keep one patch per level.
TEST(MlsMap, IncrementalInsertKeepsLevels) {
  MlsMapOptions o;
  o.cell_size = 0.5;
  o.noise.sigma = 0.01;
  MlsMap map(o);
  ASSERT_TRUE(map.Insert(FromPoints({{0.2, 0.2, 3.5}, {0.3, 0.3, 3.52}})).ok());  // deck
  ASSERT_TRUE(map.Insert(FromPoints({{0.2, 0.2, 0.0}, {0.3, 0.1, 0.01}})).ok());  // road
  ASSERT_EQ(map.Patches({0, 0})->size(), 2u);
  const double road = map.Patches({0, 0})->front().mean;
  const double deck = map.Patches({0, 0})->back().mean;
  EXPECT_NEAR(road, 0.005, 1e-12);
  EXPECT_NEAR(deck, 3.51, 1e-12);
  ASSERT_TRUE(map.Insert(FromPoints({{0.2, 0.2, 1.0}})).ok());  // 1 m above the road
  const std::vector<MlsPatch>& ps = *map.Patches({0, 0});
  ASSERT_EQ(ps.size(), 2u);
  EXPECT_TRUE(ps[0].IsVertical());  // the road and the 1 m point: road..1 m
  EXPECT_EQ(ps[0].mean, 1.0);
  EXPECT_NEAR(ps[0].depth, 1.0 - road, 1e-12);
  EXPECT_EQ(ps[0].count, 3u);
  EXPECT_FALSE(ps[1].IsVertical());
  EXPECT_EQ(ps[0].cls, PatchClass::kUnknown);
  EXPECT_FALSE(map.classified());
  // A point within the gap of both levels (1.5 m above one, 1.01 m below
  // the other) merges them into one vertical patch.
  ASSERT_TRUE(map.Insert(FromPoints({{0.2, 0.2, 2.5}})).ok());
  ASSERT_EQ(map.Patches({0, 0})->size(), 1u);
  EXPECT_EQ(map.Patches({0, 0})->front().mean, deck);
  EXPECT_NEAR(map.Patches({0, 0})->front().depth, deck - road, 1e-12);
  EXPECT_EQ(map.Patches({0, 0})->front().count, 6u);
}

MlsMap SmallClassifiedMap() {
  std::mt19937 rng(11);
  std::vector<Eigen::Vector3d> pts = BridgeScene(&rng);
  MlsMapOptions o;
  o.cell_size = 0.5;
  o.noise.sigma = 0.01;
  o.noise.sigma_per_metre = 0.001;
  MlsMap map(o);
  EXPECT_TRUE(map.Insert(FromPoints(pts), Eigen::Vector3d(0, 0, 1.5)).ok());
  map.Classify();
  return map;
}

void ExpectSameMap(const MlsMap& a, const MlsMap& b) {
  EXPECT_EQ(a.options().cell_size, b.options().cell_size);
  EXPECT_EQ(a.options().gap, b.options().gap);
  EXPECT_EQ(a.options().vertical_depth_threshold, b.options().vertical_depth_threshold);
  EXPECT_EQ(a.options().max_step, b.options().max_step);
  EXPECT_EQ(a.options().max_slope_deg, b.options().max_slope_deg);
  EXPECT_EQ(a.options().noise.sigma, b.options().noise.sigma);
  EXPECT_EQ(a.options().noise.sigma_per_metre, b.options().noise.sigma_per_metre);
  ASSERT_EQ(a.num_cells(), b.num_cells());
  for (const CellIndex& c : a.Cells()) {
    const std::vector<MlsPatch>* pb = b.Patches(c);
    ASSERT_NE(pb, nullptr);
    ASSERT_TRUE(*a.Patches(c) == *pb) << c.x << "," << c.y;
  }
}

TEST(MlsMap, BinaryRoundTripIsExact) {
  const MlsMap map = SmallClassifiedMap();
  ASSERT_GT(map.num_patches(), 100u);
  const std::string dir = TempDir("io");
  const std::string path = dir + "/map.mls";
  ASSERT_TRUE(map.Write(path).ok());
  StatusOr<MlsMap> read = MlsMap::Read(path);
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  ExpectSameMap(map, *read);
  EXPECT_EQ(read->Serialize(), map.Serialize());  // byte-identical rewrite
  // The empty map.
  MlsMap empty;
  ASSERT_TRUE(empty.Insert(PointSet()).ok());
  ASSERT_TRUE(empty.Write(dir + "/empty.mls").ok());
  StatusOr<MlsMap> e = MlsMap::Read(dir + "/empty.mls");
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_TRUE(e->empty());
  EXPECT_TRUE(empty.WritePly(dir + "/empty.ply").ok());
  EXPECT_TRUE(empty.WritePng(dir + "/empty.png").ok());
  std::filesystem::remove_all(dir);
}

TEST(MlsMap, CorruptFilesGiveErrorsWithFileAndOffset) {
  const MlsMap map = SmallClassifiedMap();
  const std::string data = map.Serialize();
  const std::string dir = TempDir("corrupt");
  auto read = [&](const std::string& bytes) {
    const std::string path = dir + "/bad.mls";
    std::ofstream(path, std::ios::binary) << bytes;
    return MlsMap::Read(path);
  };
  const std::string path = dir + "/bad.mls";
  // Truncated: at every length of the header and the first cells, and a
  // spread of lengths across the file.
  std::vector<size_t> lengths;
  for (size_t n = 0; n < 400; ++n) lengths.push_back(n);
  for (size_t n = 400; n < data.size(); n += data.size() / 37 + 1) lengths.push_back(n);
  lengths.push_back(data.size() - 1);
  for (size_t n : lengths) {
    StatusOr<MlsMap> r = read(data.substr(0, n));
    ASSERT_FALSE(r.ok()) << n;
    EXPECT_EQ(r.status().code(), StatusCode::kParseError) << n;
    EXPECT_NE(r.status().message().find(path), std::string::npos) << r.status().message();
    EXPECT_NE(r.status().message().find(": byte "), std::string::npos) << r.status().message();
  }
  // Extra bytes at the end.
  StatusOr<MlsMap> extra = read(data + "x");
  ASSERT_FALSE(extra.ok());
  EXPECT_NE(extra.status().message().find("byte " + std::to_string(data.size())),
            std::string::npos)
      << extra.status().message();
  // Wrong magic.
  std::string bad = data;
  bad[0] = 'X';
  StatusOr<MlsMap> m = read(bad);
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find(path + ": byte 0: "), std::string::npos)
      << m.status().message();
  EXPECT_NE(m.status().message().find("magic"), std::string::npos);
  // A future version.
  bad = data;
  const uint32_t v2 = 2;
  std::memcpy(&bad[8], &v2, 4);
  StatusOr<MlsMap> v = read(bad);
  ASSERT_FALSE(v.ok());
  EXPECT_NE(v.status().message().find(path + ": byte 8: "), std::string::npos)
      << v.status().message();
  EXPECT_NE(v.status().message().find("version 2"), std::string::npos) << v.status().message();
  // A bad class byte in the first patch (offset 76 + 12 + 44).
  bad = data;
  bad[76 + 12 + 44] = 9;
  StatusOr<MlsMap> c = read(bad);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("byte 132"), std::string::npos) << c.status().message();
  // A huge cell count.
  bad = data;
  const uint64_t huge = uint64_t{1} << 60;
  std::memcpy(&bad[68], &huge, 8);
  StatusOr<MlsMap> h = read(bad);
  ASSERT_FALSE(h.ok());
  EXPECT_NE(h.status().message().find("byte 76"), std::string::npos) << h.status().message();
  // A missing file.
  EXPECT_FALSE(MlsMap::Read(dir + "/missing.mls").ok());
  std::filesystem::remove_all(dir);
}

// Insertion speed on a large cloud (printed, not asserted).
TEST(MlsMap, InsertSpeed) {
  std::mt19937 rng(9);
  std::vector<Eigen::Vector3d> pts;
  SampleRect({-50, -50, 0}, {100, 0, 0}, {0, 100, 0}, 200, 0.02, &rng, &pts);  // 2M points
  const PointSet cloud = FromPoints(pts);
  MlsMapOptions o;
  o.cell_size = 0.2;
  MlsMap map(o);
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(map.Insert(cloud, Eigen::Vector3d(0, 0, 2)).ok());
  const double t_insert =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto t1 = std::chrono::steady_clock::now();
  map.Classify();
  const double t_classify =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  ElevationMapOptions eo;
  eo.cell_size = 0.2;
  ElevationMap em(eo);
  const auto t2 = std::chrono::steady_clock::now();
  ASSERT_TRUE(em.Insert(cloud).ok());
  const double t_elev =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t2).count();
  // 500 x 500 cells, plus the border cells the x/y noise reaches.
  EXPECT_GE(map.num_cells(), 250000u);
  EXPECT_LE(map.num_cells(), 250000u + 4 * 502);
  EXPECT_EQ(em.num_cells(), map.num_cells());
  std::printf("insert speed: %zu points: MLS insert %.3f s (%.2f M points/s), classify %.3f s, "
              "elevation insert %.3f s (%.2f M points/s)\n",
              pts.size(), t_insert, pts.size() / t_insert / 1e6, t_classify, t_elev,
              pts.size() / t_elev / 1e6);
}

// ---------------------------------------------------------------------------
// Matching.
// ---------------------------------------------------------------------------

struct Box {
  double cx, cy, sx, sy, h, yaw_deg;
  // (x, y) inside the footprint: a scanner never sees the ground there.
  bool Covers(double x, double y) const {
    const double c = std::cos(yaw_deg * M_PI / 180), s = std::sin(yaw_deg * M_PI / 180);
    const double u = c * (x - cx) + s * (y - cy), v = -s * (x - cx) + c * (y - cy);
    return std::abs(u) < 0.5 * sx && std::abs(v) < 0.5 * sy;
  }
};

// Ground 24 m x 24 m with a ramp, boxes and walls of several orientations.
std::vector<Eigen::Vector3d> MatchScene(std::mt19937* rng) {
  std::vector<Eigen::Vector3d> pts;
  const double density = 300, noise = 0.01;
  const std::vector<Box> boxes = {
      {-6, 5, 3, 2, 1.5, 0},    {4, 5, 2.5, 2.5, 2.0, 30}, {-4, -6, 4, 1.5, 1.2, 65},
      {0, 0, 1.2, 1.2, 2.5, 15},
      {0, 10, 16, 0.3, 3.0, 0}, {-10, 0, 0.3, 12, 2.5, 0}, {8, -1, 0.3, 6, 2.0, 40}};  // walls
  // Ground, except under the ramp (x in [2, 7], y in [-10, -6]) and the boxes.
  std::vector<Eigen::Vector3d> ground;
  SampleRect({-12, -12, 0}, {24, 0, 0}, {0, 24, 0}, density, noise, rng, &ground);
  for (const Eigen::Vector3d& p : ground) {
    if (p.x() > 2 && p.x() < 7 && p.y() > -10 && p.y() < -6) continue;
    bool covered = false;
    for (const Box& b : boxes) covered = covered || b.Covers(p.x(), p.y());
    if (!covered) pts.push_back(p);
  }
  // Ramp rising 12 degrees along x, ending in a vertical face at x = 7.
  const double rise = 5 * std::tan(12 * M_PI / 180);
  SampleRect({2, -10, 0}, {5, 0, rise}, {0, 4, 0}, density, noise, rng, &pts);
  SampleRect({7, -10, 0}, {0, 4, 0}, {0, 0, rise}, density, noise, rng, &pts);
  for (const Box& b : boxes) {
    SampleBox(b.cx, b.cy, b.sx, b.sy, b.h, b.yaw_deg, density, noise, rng, &pts);
  }
  return pts;
}

MlsMapOptions MatchMapOptions() {
  MlsMapOptions o;
  o.cell_size = 0.2;
  o.noise.sigma = 0.01;
  return o;
}

// 10 degrees about a mostly vertical axis (yaw with some roll and pitch) and
// 1 m of translation, in two directions.
Rigid3 TruthSourceToTarget(int which) {
  const Eigen::Vector3d axis = which == 0 ? Eigen::Vector3d(0.1, -0.15, 1.0).normalized()
                                          : Eigen::Vector3d(-0.12, 0.1, -1.0).normalized();
  const Eigen::Vector3d t = which == 0 ? Eigen::Vector3d(0.8, -0.57, 0.2)
                                       : Eigen::Vector3d(-0.55, 0.8, -0.25);
  return Rigid3(Eigen::Quaterniond(Eigen::AngleAxisd(10 * M_PI / 180, axis)), t);
}

double RotErrDeg(const Rigid3& a, const Rigid3& b) {
  return Eigen::AngleAxisd(a.rotation * b.rotation.conjugate()).angle() * 180 / M_PI;
}

class MlsMatchingPose : public ::testing::TestWithParam<int> {};

TEST_P(MlsMatchingPose, RecoversPerturbedPose) {
  const Rigid3 truth = TruthSourceToTarget(GetParam());  // p_target = truth * p_source
  std::mt19937 rng_t(21), rng_s(22);
  // Two independent samplings of the scene; the target keeps x <= 7, the
  // source x >= -7 (overlap 14 of 24 m) and is expressed in its own frame.
  std::vector<Eigen::Vector3d> target_pts, source_pts;
  for (const Eigen::Vector3d& p : MatchScene(&rng_t)) {
    if (p.x() <= 7) target_pts.push_back(p);
  }
  const Rigid3 inv = truth.Inverse();
  for (const Eigen::Vector3d& p : MatchScene(&rng_s)) {
    if (p.x() >= -7) source_pts.push_back(inv * p);
  }
  MlsMap target(MatchMapOptions()), source(MatchMapOptions());
  ASSERT_TRUE(target.Insert(FromPoints(target_pts)).ok());
  ASSERT_TRUE(source.Insert(FromPoints(source_pts)).ok());
  target.Classify();
  source.Classify();
  std::printf("match maps: target %zu patches (%zu/%zu/%zu), source %zu patches (%zu/%zu/%zu) "
              "(traversable/non-traversable/vertical)\n",
              target.num_patches(), target.CountByClass(PatchClass::kTraversable),
              target.CountByClass(PatchClass::kNonTraversable),
              target.CountByClass(PatchClass::kVertical), source.num_patches(),
              source.CountByClass(PatchClass::kTraversable),
              source.CountByClass(PatchClass::kNonTraversable),
              source.CountByClass(PatchClass::kVertical));
  const Rigid3 init;  // identity: 1 m and 10 degrees from the truth
  std::printf("initial error: %.3f m, %.2f deg\n", (init.translation - truth.translation).norm(),
              RotErrDeg(init, truth));
  StatusOr<MlsMatchResult> r = MatchMlsMaps(source, target, init);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const double et = (r->transform.translation - truth.translation).norm();
  const double er = RotErrDeg(r->transform, truth);
  std::printf("match: %d iterations, %.3f s, converged %d, fitness %.3f, rmse %.4f m "
              "(trav %.4f / non-trav %.4f / vertical %.4f; correspondences %zu/%zu/%zu), "
              "error %.4f m, %.4f deg\n",
              r->iterations, r->time_s, r->converged ? 1 : 0, r->fitness, r->rmse,
              r->class_rmse[0], r->class_rmse[1], r->class_rmse[2],
              r->class_correspondences[0], r->class_correspondences[1],
              r->class_correspondences[2], et, er);
  EXPECT_TRUE(r->success) << r->failure;
  EXPECT_LT(et, 0.05);
  EXPECT_LT(er, 1.0);
  // Overlap is 14 / 24 of each map: the fitness reflects it.
  EXPECT_GT(r->fitness, 0.4);
  // Information: symmetric positive definite (every direction observed).
  const Eigen::Matrix<double, 6, 6> info = r->information;
  EXPECT_LT((info - info.transpose()).norm(), 1e-9 * info.norm());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(info);
  std::printf("information eigenvalues: %.3g %.3g %.3g %.3g %.3g %.3g\n", es.eigenvalues()(0),
              es.eigenvalues()(1), es.eigenvalues()(2), es.eigenvalues()(3),
              es.eigenvalues()(4), es.eigenvalues()(5));
  EXPECT_GT(es.eigenvalues()(0), 0);
  // Sub-sampled harder (at most 1500 points per class): still within the
  // margins.
  MlsMatchOptions sparse;
  sparse.max_points_per_class = 1500;
  StatusOr<MlsMatchResult> rs = MatchMlsMaps(source, target, init, sparse);
  ASSERT_TRUE(rs.ok()) << rs.status().ToString();
  const double ets = (rs->transform.translation - truth.translation).norm();
  const double ers = RotErrDeg(rs->transform, truth);
  std::printf("match, <= 1500 points per class (%zu/%zu/%zu): %d iterations, %.3f s, "
              "error %.4f m, %.4f deg\n",
              rs->class_source_points[0], rs->class_source_points[1],
              rs->class_source_points[2], rs->iterations, rs->time_s, ets, ers);
  for (size_t n : rs->class_source_points) EXPECT_LE(n, 1500u);
  EXPECT_LT(ets, 0.05);
  EXPECT_LT(ers, 1.0);
  // A map matched onto itself: the identity, every point matched.
  StatusOr<MlsMatchResult> self = MatchMlsMaps(target, target, Rigid3());
  ASSERT_TRUE(self.ok());
  EXPECT_LT(self->transform.translation.norm(), 1e-6);
  EXPECT_LT(RotErrDeg(self->transform, Rigid3()), 1e-5);
  EXPECT_NEAR(self->fitness, 1.0, 1e-12);
}

INSTANTIATE_TEST_SUITE_P(TwoPerturbations, MlsMatchingPose, ::testing::Values(0, 1));

// A flat floor constrains z, roll and pitch only: x, y and yaw get almost no
// information, unlike the structured scene.
TEST(MlsMatching, FlatFloorIsDegenerateInTheInformation) {
  std::mt19937 rng(31);
  std::vector<Eigen::Vector3d> pts;
  SampleRect({-5, -5, 0}, {10, 0, 0}, {0, 10, 0}, 300, 0.01, &rng, &pts);
  MlsMap a(MatchMapOptions()), b(MatchMapOptions());
  ASSERT_TRUE(a.Insert(FromPoints(pts)).ok());
  std::vector<Eigen::Vector3d> moved;
  for (const Eigen::Vector3d& p : pts) moved.push_back(p + Eigen::Vector3d(0, 0, 0.1));
  ASSERT_TRUE(b.Insert(FromPoints(moved)).ok());
  StatusOr<MlsMatchResult> r = MatchMlsMaps(b, a, Rigid3());
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_NEAR(r->transform.translation.z(), -0.1, 0.005);
  const Eigen::Matrix<double, 6, 6>& info = r->information;
  std::printf("flat floor information diagonal: %.3g %.3g %.3g %.3g %.3g %.3g\n", info(0, 0),
              info(1, 1), info(2, 2), info(3, 3), info(4, 4), info(5, 5));
  // x, y (translation) and yaw: below 1e-3 of z's information.
  EXPECT_LT(info(0, 0), 1e-3 * info(2, 2));
  EXPECT_LT(info(1, 1), 1e-3 * info(2, 2));
  EXPECT_LT(info(5, 5), 1e-3 * info(3, 3));
}

// The information is expressed in the source's frame: floor and one long
// wall (normal along target x) constrain target x and z; with the source
// yawed by 90 degrees, target x is source -y, so the source-frame
// information is large for y and z and small for x.
TEST(MlsMatching, InformationIsInTheSourceFrame) {
  std::mt19937 rng(41);
  std::vector<Eigen::Vector3d> pts;
  SampleRect({-5, -5, 0}, {10, 0, 0}, {0, 10, 0}, 300, 0.005, &rng, &pts);
  // No ground under the wall.
  pts.erase(std::remove_if(pts.begin(), pts.end(),
                           [](const Eigen::Vector3d& p) { return p.x() > 1.85 && p.x() < 2.15; }),
            pts.end());
  for (double x : {1.85, 2.15}) {  // both faces and the top of a 0.3 m wall, no ends
    SampleRect({x, -5, 0}, {0, 10, 0}, {0, 0, 2}, 300, 0.005, &rng, &pts);
  }
  SampleRect({1.85, -5, 2}, {0.3, 0, 0}, {0, 10, 0}, 300, 0.005, &rng, &pts);
  const Rigid3 truth(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ())),
                     Eigen::Vector3d(0.3, -0.2, 0.1));
  std::vector<Eigen::Vector3d> src;
  for (const Eigen::Vector3d& p : pts) src.push_back(truth.Inverse() * p);
  MlsMap target(MatchMapOptions()), source(MatchMapOptions());
  ASSERT_TRUE(target.Insert(FromPoints(pts)).ok());
  ASSERT_TRUE(source.Insert(FromPoints(src)).ok());
  StatusOr<MlsMatchResult> r = MatchMlsMaps(source, target, truth);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const Eigen::Matrix<double, 6, 6>& info = r->information;
  std::printf("wall + floor information diagonal (source frame): %.3g %.3g %.3g | %.3g %.3g "
              "%.3g\n",
              info(0, 0), info(1, 1), info(2, 2), info(3, 3), info(4, 4), info(5, 5));
  // Source y (target x, the wall's normal) and z are observed, source x
  // (along the wall) is not: 1e-3 is far below what the wall gives.
  EXPECT_GT(info(1, 1), 1e3 * info(0, 0));
  EXPECT_GT(info(2, 2), 1e3 * info(0, 0));
  // The estimate moves along the wall freely but not across it.
  const Eigen::Vector3d err_source = truth.rotation.conjugate() *
                                     (r->transform.translation - truth.translation);
  EXPECT_LT(std::abs(err_source.y()), 0.01);
  EXPECT_LT(std::abs(err_source.z()), 0.01);
}

TEST(MlsMatching, BadInputIsAnError) {
  MlsMap empty;
  StatusOr<MlsMatchResult> r = MatchMlsMaps(empty, empty, Rigid3());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  MlsMatchOptions bad;
  bad.distance_decay = 0;
  const MlsMap map = SmallClassifiedMap();
  StatusOr<MlsMatchResult> b = MatchMlsMaps(map, map, Rigid3(), bad);
  ASSERT_FALSE(b.ok());
  EXPECT_EQ(b.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(b.status().message().find("distance_decay"), std::string::npos);
}

}  // namespace
}  // namespace percept::maps
