#include "percept/optim/bal.h"

#include <bzlib.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <random>

#include "test_util.h"

namespace percept::optim {
namespace {

namespace fs = std::filesystem;

const std::string kBalDir = std::string(PERCEPT_SHARED_DATASETS) + "/sfm/bal";

// A BAL problem with exact observations: 6 cameras on an arc looking down
// their -z axis at 80 points around (0, 0, -10) in front of camera 0.
BalProblem MakeBal(uint64_t seed = 1) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  BalProblem p;
  for (int i = 0; i < 6; ++i) {
    const double a = 0.15 * (i - 2.5);
    // Rotation about y by a; the scene centre sits 10 units in front (-z).
    std::array<double, 9> c{0.0,   a,   0.0, 0.0, 0.0, 0.0, 800.0 + 10 * i,
                            -1e-2, 2e-3};
    const Eigen::Vector3d centre(10.0 * std::sin(a), 0.0,
                                 10.0 - 10.0 * std::cos(a));
    const Eigen::Matrix3d r =
        Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix();
    const Eigen::Vector3d t =
        -(r * (centre + Eigen::Vector3d(0.3 * u(rng), 0.2 * u(rng), 0.0)));
    c[3] = t.x();
    c[4] = t.y();
    c[5] = t.z();
    p.cameras.push_back(c);
  }
  for (int j = 0; j < 80; ++j)
    p.points.emplace_back(2 * u(rng), 2 * u(rng), -10 + 2 * u(rng));
  for (int j = 0; j < 80; ++j) {
    for (int i = 0; i < 6; ++i) {
      if ((i + j) % 5 == 0) continue;  // not every camera sees every point
      BalObservation o;
      o.camera = i;
      o.point = j;
      EXPECT_TRUE(BalProject(p.cameras[i], p.points[j], &o.xy));
      p.observations.push_back(o);
    }
  }
  return p;
}

bool SameProblem(const BalProblem& a, const BalProblem& b) {
  if (a.cameras.size() != b.cameras.size() ||
      a.points.size() != b.points.size() ||
      a.observations.size() != b.observations.size()) {
    return false;
  }
  for (size_t i = 0; i < a.cameras.size(); ++i) {
    if (std::memcmp(a.cameras[i].data(), b.cameras[i].data(),
                    sizeof(double) * 9) != 0)
      return false;
  }
  for (size_t i = 0; i < a.points.size(); ++i) {
    if (std::memcmp(a.points[i].data(), b.points[i].data(),
                    sizeof(double) * 3) != 0)
      return false;
  }
  for (size_t i = 0; i < a.observations.size(); ++i) {
    const auto &x = a.observations[i], &y = b.observations[i];
    if (x.camera != y.camera || x.point != y.point || x.xy != y.xy)
      return false;
  }
  return true;
}

std::string Bzip2(const std::string& text) {
  std::string out(text.size() + text.size() / 100 + 700, '\0');
  unsigned len = static_cast<unsigned>(out.size());
  const int ret =
      BZ2_bzBuffToBuffCompress(out.data(), &len, const_cast<char*>(text.data()),
                               static_cast<unsigned>(text.size()), 9, 0, 0);
  EXPECT_EQ(ret, BZ_OK);
  out.resize(len);
  return out;
}

std::string Message(const StatusOr<BalProblem>& r) {
  return r.ok() ? "(ok)" : r.status().message();
}

TEST(BalTest, ProjectionFollowsTheDocumentedModel) {
  // Identity rotation, t = 0: P = X; p = -X.xy / X.z; pixel = f (1 + k1 r2 + k2
  // r2^2) p.
  const std::array<double, 9> cam{0, 0, 0, 0, 0, 0, 100.0, 0.1, 0.01};
  Eigen::Vector2d px;
  ASSERT_TRUE(BalProject(cam, Eigen::Vector3d(1.0, 2.0, -4.0), &px));
  const double x = 0.25, y = 0.5, r2 = x * x + y * y;
  const double s = 100.0 * (1 + 0.1 * r2 + 0.01 * r2 * r2);
  EXPECT_NEAR(px.x(), s * x, 1e-12);
  EXPECT_NEAR(px.y(), s * y, 1e-12);
  EXPECT_FALSE(BalProject(cam, Eigen::Vector3d(1.0, 2.0, 0.0), &px));
}

TEST(BalTest, TextRoundTripsBitForBit) {
  const BalProblem p = MakeBal();
  const std::string text = BalProblemText(p);
  auto back = ParseBalProblem(text, "mem");
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_TRUE(SameProblem(p, *back));
  EXPECT_EQ(BalProblemText(*back), text);
  EXPECT_LT(BalRmsPx(p), 1e-12);

  test::TempDir dir("bal");
  ASSERT_TRUE(WriteBalProblem(p, dir.Sub("out/p.txt")).ok());
  auto read = ReadBalProblem(dir.Sub("out/p.txt"));
  ASSERT_TRUE(read.ok()) << read.status().message();
  EXPECT_TRUE(SameProblem(p, *read));
  // Atomic: no temporary file is left behind.
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.Sub("out")),
                          fs::directory_iterator()),
            1);
}

TEST(BalTest, Bzip2FilesAreReadAndBadStreamsNamed) {
  const BalProblem p = MakeBal();
  const std::string text = BalProblemText(p);
  const std::string bz = Bzip2(text);
  test::TempDir dir("balbz");
  test::Spit(dir.Sub("p.txt.bz2"), bz);
  auto r = ReadBalProblem(dir.Sub("p.txt.bz2"));
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(SameProblem(p, *r));
  // Two concatenated streams are one file (as pbzip2 writes them).
  const size_t half = text.find('\n', text.size() / 2) + 1;
  test::Spit(dir.Sub("two.bz2"),
             Bzip2(text.substr(0, half)) + Bzip2(text.substr(half)));
  r = ReadBalProblem(dir.Sub("two.bz2"));
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(SameProblem(p, *r));

  test::Spit(dir.Sub("cut.bz2"), bz.substr(0, bz.size() / 2));
  r = ReadBalProblem(dir.Sub("cut.bz2"));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kParseError);
  EXPECT_NE(Message(r).find(dir.Sub("cut.bz2") + ": truncated bzip2 stream"),
            std::string::npos)
      << Message(r);

  std::string flipped = bz;
  for (size_t i = 100; i < 140; ++i)
    flipped[i] = static_cast<char>(flipped[i] ^ 0x5a);
  test::Spit(dir.Sub("flip.bz2"), flipped);
  r = ReadBalProblem(dir.Sub("flip.bz2"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(Message(r).find(dir.Sub("flip.bz2") + ": corrupt bzip2 data"),
            std::string::npos)
      << Message(r);

  test::Spit(dir.Sub("garbage.bz2"), bz + "xyz");
  r = ReadBalProblem(dir.Sub("garbage.bz2"));
  EXPECT_NE(Message(r).find("after the end of the bzip2 stream"),
            std::string::npos)
      << Message(r);

  test::Spit(dir.Sub("plain.bz2"), text);
  r = ReadBalProblem(dir.Sub("plain.bz2"));
  EXPECT_NE(Message(r).find("not bzip2 data"), std::string::npos) << Message(r);
}

TEST(BalTest, MalformedTextNamesFileAndLine) {
  const std::string header = "2 3 4\n";
  const std::string obs = "0 0 1.5 -2.5\n0 1 3 4\n1 1 5 6\n1 2 7 8\n";
  std::string cams;
  for (int i = 0; i < 18; ++i) cams += (i % 9 == 6 ? "500\n" : "0.001\n");
  std::string pts;
  for (int i = 0; i < 9; ++i) pts += "-3.5\n";
  const std::string good =
      header + obs + cams + pts;  // 1 + 4 + 18 + 9 = 32 lines
  ASSERT_TRUE(ParseBalProblem(good, "g.txt").ok())
      << Message(ParseBalProblem(good, "g.txt"));

  struct Case {
    std::string text;
    std::string expect;
  };
  const Case cases[] = {
      {"", "e.txt:1: the file ends early: expected the number of cameras"},
      {"2 3\n",
       "e.txt:2: the file ends early: expected the number of observations"},
      {"2 x 4\n",
       "e.txt:1: expected an integer (the number of points (header)), got 'x'"},
      {"0 3 4\n" + obs,
       "e.txt:1: the number of cameras (header) = 0 is out of range"},
      {"2 3 999999\n" + obs + cams + pts,
       "e.txt:6: expected an integer (the camera index of observation 4 (of "
       "999999)), got '0.001'"},
      {"2 3 2000000000\n" + obs,
       "e.txt:6: the file ends early: expected the camera index of observation "
       "4 (of 2000000000)"},
      {header + "0 0 1.5 -2.5\n0 1 3",
       "e.txt:3: the file ends early: expected y of observation 1 (of 4)"},
      {header + "0 0 1.5 -2.5\n0 3 3 4\n",
       "e.txt:3: the point index of observation 1 (of 4) = 3 is out of range "
       "[0, 2]"},
      {header + "0 0 1.5 -2.5\n2 1 3 4\n",
       "e.txt:3: the camera index of observation 1 (of 4) = 2 is out of range "
       "[0, 1]"},
      {header + obs + "0.1\n0.2\nabc\n",
       "e.txt:8: expected a number (r3 of camera 0 (of 2)), got 'abc'"},
      {header + obs + "0.1\n0.2\nnan\n",
       "e.txt:8: r3 of camera 0 (of 2) is not finite"},
      {header + obs + cams + "1\n2\n",
       "e.txt:26: the file ends early: expected Z of point 0 (of 3)"},
      {header + obs + cams,
       "e.txt:24: the file ends early: expected X of point 0 (of 3)"},
      {good + "7\n", "e.txt:33: unexpected data after the last point: '7'"},
      {header + "0 0 1.5e -2.5\n",
       "e.txt:2: expected a number (x of observation 0 (of 4)), got '1.5e'"},
  };
  for (const Case& c : cases) {
    auto r = ParseBalProblem(c.text, "e.txt");
    ASSERT_FALSE(r.ok()) << c.expect;
    EXPECT_EQ(r.status().code(), StatusCode::kParseError);
    EXPECT_EQ(Message(r).rfind(c.expect, 0), 0u)
        << "got:      " << Message(r) << "\nexpected: " << c.expect;
  }

  // Truncating a real-sized problem anywhere gives an error naming the line.
  const std::string text = BalProblemText(MakeBal());
  for (size_t cut : {text.size() / 7, text.size() / 2,
                     text.rfind('\n', text.size() - 2) + 1}) {
    const std::string part = text.substr(0, cut);
    auto r = ParseBalProblem(part, "t.txt");
    ASSERT_FALSE(r.ok()) << cut;
    const size_t line =
        static_cast<size_t>(std::count(part.begin(), part.end(), '\n')) + 1;
    EXPECT_EQ(Message(r).rfind("t.txt:" + std::to_string(line) + ": ", 0), 0u)
        << Message(r);
  }

  test::TempDir dir("balbad");
  auto missing = ReadBalProblem(dir.Sub("absent.txt"));
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(Message(missing).find(dir.Sub("absent.txt")), std::string::npos);
  test::Spit(dir.Sub("empty.txt"), "");
  EXPECT_NE(Message(ReadBalProblem(dir.Sub("empty.txt")))
                .find("empty.txt:1: the file is empty"),
            std::string::npos);
}

TEST(BalTest, PerturbedSyntheticProblemConverges) {
  const BalProblem truth = MakeBal();
  BalProblem p = truth;
  std::mt19937_64 rng(4);
  std::normal_distribution<double> n(0.0, 1.0);
  for (auto& x : p.points) x += 0.05 * Eigen::Vector3d(n(rng), n(rng), n(rng));
  for (auto& c : p.cameras) {
    for (int k = 0; k < 3; ++k) c[k] += 0.002 * n(rng);
    for (int k = 3; k < 6; ++k) c[k] += 0.05 * n(rng);
    c[6] *= 1.02;
  }
  ASSERT_GT(BalRmsPx(p), 3.0);
  BundleAdjustmentOptions o;
  o.num_threads = 2;
  o.function_tolerance = 1e-12;
  o.parameter_tolerance = 1e-12;
  auto r = SolveBalProblem(&p, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(r->success) << r->termination;
  EXPECT_EQ(r->solver, "DENSE_SCHUR");
  EXPECT_EQ(r->num_images, 6u);
  EXPECT_EQ(r->num_points, 80u);
  EXPECT_EQ(r->num_residuals, truth.observations.size());
  EXPECT_GT(r->initial_rms_px, 3.0);
  EXPECT_LT(r->final_rms_px, 1e-6) << r->termination;
  EXPECT_NEAR(r->final_rms_px, BalRmsPx(p), 1e-12);
  EXPECT_LT(r->final_cost, 1e-9);

  // Held parameters keep their bits.
  BalProblem q = truth;
  for (auto& c : q.cameras) c[6] *= 1.05;
  o.refine_focal_length = false;
  o.refine_extra_params = false;
  r = SolveBalProblem(&q, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  for (size_t i = 0; i < q.cameras.size(); ++i) {
    EXPECT_EQ(q.cameras[i][6], truth.cameras[i][6] * 1.05);
    EXPECT_EQ(q.cameras[i][7], truth.cameras[i][7]);
    EXPECT_EQ(q.cameras[i][8], truth.cameras[i][8]);
  }
  EXPECT_LT(r->final_cost, 0.5 * r->initial_cost);

  BalProblem bad = truth;
  bad.observations[3].point = 1000;
  EXPECT_EQ(SolveBalProblem(&bad, o).status().code(),
            StatusCode::kInvalidArgument);
  o.max_iterations = -1;
  EXPECT_EQ(SolveBalProblem(&q, o).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(BalTest, SharedLadybugProblemIsSolved) {
  const std::string txt = kBalDir + "/problem-49-7776-pre.txt";
  if (!fs::exists(txt)) GTEST_SKIP() << "shared dataset absent: " << kBalDir;
  auto plain = ReadBalProblem(txt);
  ASSERT_TRUE(plain.ok()) << plain.status().message();
  auto packed = ReadBalProblem(txt + ".bz2");
  ASSERT_TRUE(packed.ok()) << packed.status().message();
  EXPECT_TRUE(SameProblem(*plain, *packed));
  BalProblem& p = *plain;
  EXPECT_EQ(p.cameras.size(), 49u);
  EXPECT_EQ(p.points.size(), 7776u);
  EXPECT_EQ(p.observations.size(), 31843u);

  BundleAdjustmentOptions o;
  o.num_threads = 2;
  auto r = SolveBalProblem(&p, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_TRUE(r->success) << r->termination;
  // Measured (Ceres 2.1, DENSE_SCHUR, 2 threads): cost 8.509125e5 -> 1.334432e4
  // (64x) in 31 iterations, RMS 7.31 -> 0.916 px.
  EXPECT_NEAR(r->initial_cost, 8.509125e5, 1.0);
  EXPECT_NEAR(r->initial_rms_px, 7.3106, 1e-3);
  EXPECT_LT(r->final_cost, r->initial_cost / 50);
  EXPECT_LT(r->final_rms_px, 1.0);
  EXPECT_NEAR(r->final_rms_px, BalRmsPx(p), 1e-12);
}

TEST(BalTest, SharedDubrovnikProblemReachesCeresPublishedCost) {
  const std::string bz = kBalDir + "/problem-16-22106-pre.txt.bz2";
  if (!fs::exists(bz)) GTEST_SKIP() << "shared dataset absent: " << kBalDir;
  auto p = ReadBalProblem(bz);
  ASSERT_TRUE(p.ok()) << p.status().message();
  EXPECT_EQ(p->observations.size(), 83718u);
  BundleAdjustmentOptions o;
  o.num_threads = 2;
  auto r = SolveBalProblem(&*p, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  // Ceres' tutorial reports 4.185660e+06 -> 1.803390e+04 for this problem;
  // measured here: the same to 7 digits, in 6 iterations, RMS 10.00 -> 0.656
  // px.
  EXPECT_NEAR(r->initial_cost, 4.185660e6, 10.0);
  EXPECT_NEAR(r->final_cost, 1.803390e4, 20.0);
  EXPECT_LT(r->final_rms_px, 0.7);
}

}  // namespace
}  // namespace percept::optim
