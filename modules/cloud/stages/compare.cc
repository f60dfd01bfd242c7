// compare: a test cloud and a reference -> deviations/ (conformity control):
// the test is aligned to the reference by ICP (unless align: false; refined
// with a Tukey kernel so that defects do not bias the alignment), then
// each test point gets its signed deviation along the reference's normal.
// Writes deviations.ply (coloured blue-green-red; the `intensity` property
// holds the deviation in metres), histogram.png, stats.json and the
// alignment transform.txt.
#include <cmath>
#include <algorithm>
#include <cstdio>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "cloud_stages_internal.h"
#include "percept/cloud/compare.h"
#include "percept/cloud/io.h"
#include "percept/cloud/kdtree.h"
#include "percept/cloud/registration.h"
#include "percept/cloud/segment.h"
#include "percept/core/atomic_file.h"

namespace percept::stages {
namespace {

using nlohmann::json;
using pipeline::ParamSpec;

// The final Tukey scale of the robust alignment (see Run) in standard
// deviations of the scan noise (4.685: 95% efficiency under Gaussian noise).
constexpr double kTukeySigmas = 4.685;
// Points sampled, and neighbours per local plane, for LocalNoise.
constexpr int kNoiseSamples = 2000;
constexpr int kNoiseNeighbours = 10;

// The robust standard deviation (1.4826 MAD) of points about the least-squares
// plane of their neighbours, over an even sample of the cloud: the scan's
// noise (plus what curvature adds at its sampling density).
double LocalNoise(const PointSet& points) {
  if (points.size() < static_cast<size_t>(kNoiseNeighbours)) return 0;
  const cloud::KdTree tree(points.positions);
  const size_t step = std::max<size_t>(1, points.size() / kNoiseSamples);
  std::vector<double> dist;
  std::vector<int> nn;
  std::vector<double> d2;
  for (size_t i = 0; i < points.size(); i += step) {
    const Eigen::Vector3d p = points.positions.col(static_cast<Eigen::Index>(i));
    if (!p.allFinite()) continue;
    tree.Knn(p, kNoiseNeighbours, &nn, &d2);
    StatusOr<cloud::Plane> plane = cloud::FitPlane(points.positions, nn);
    if (plane.ok()) dist.push_back(std::abs(plane->SignedDistance(p)));
  }
  if (dist.empty()) return 0;
  std::nth_element(dist.begin(), dist.begin() + static_cast<long>(dist.size() / 2), dist.end());
  return 1.4826 * dist[dist.size() / 2];
}

std::string Mm(double metres) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.3g mm", metres * 1000);
  return buf;
}

// A bar chart of the deviations in [lo, hi], with the axis labelled in mm.
Status WriteHistogram(const std::string& path, const Eigen::VectorXd& dev, double lo, double hi,
                      int bins, const cloud::DeviationStats& stats) {
  std::vector<size_t> counts(static_cast<size_t>(bins), 0);
  for (Eigen::Index i = 0; i < dev.size(); ++i) {
    if (!std::isfinite(dev(i))) continue;
    const double t = (dev(i) - lo) / (hi - lo);
    const int b = std::clamp(static_cast<int>(std::floor(t * bins)), 0, bins - 1);
    ++counts[static_cast<size_t>(b)];
  }
  const size_t peak = std::max<size_t>(1, *std::max_element(counts.begin(), counts.end()));
  const int w = 800, h = 400, left = 60, right = 20, top = 40, bottom = 50;
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  const double bw = static_cast<double>(w - left - right) / bins;
  for (int b = 0; b < bins; ++b) {
    const int bar = static_cast<int>(std::lround(static_cast<double>(counts[static_cast<size_t>(b)]) /
                                                 static_cast<double>(peak) * (h - top - bottom)));
    const double centre = lo + (b + 0.5) * (hi - lo) / bins;
    const double t = std::clamp(stats.is_signed ? centre / std::max(std::abs(lo), std::abs(hi))
                                                : centre / hi,
                                -1.0, 1.0);
    const cv::Scalar colour(255 * std::max(0.0, -t), 255 * (1 - std::abs(t)), 255 * std::max(0.0, t));
    cv::rectangle(img, cv::Point(left + static_cast<int>(b * bw), h - bottom - bar),
                  cv::Point(left + static_cast<int>((b + 1) * bw) - 1, h - bottom), colour,
                  cv::FILLED);
  }
  cv::line(img, {left, h - bottom}, {w - right, h - bottom}, cv::Scalar(0, 0, 0));
  const auto text = [&](const std::string& s, int x, int y) {
    cv::putText(img, s, {x, y}, cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  };
  text(Mm(lo), left - 20, h - bottom + 20);
  text(Mm(hi), w - right - 60, h - bottom + 20);
  if (stats.is_signed && lo < 0 && hi > 0) {
    const int zero = left + static_cast<int>((0 - lo) / (hi - lo) * (w - left - right));
    cv::line(img, {zero, top}, {zero, h - bottom}, cv::Scalar(120, 120, 120));
    text("0", zero - 4, h - bottom + 20);
  }
  text("deviation (" + std::string(stats.is_signed ? "signed, along the reference normal" : "unsigned") +
           "): median |d| " + Mm(stats.median_abs) + ", p95 " + Mm(stats.p95_abs) + ", max " +
           Mm(stats.max_abs) + ", " + std::to_string(stats.points) + " points",
       left - 40, top - 15);
  std::vector<uchar> png;
  if (!cv::imencode(".png", img, png)) return IoError(path + ": cannot encode the histogram PNG");
  return WriteFileAtomic(path, std::string(png.begin(), png.end()));
}

Status Run(pipeline::StageContext& ctx) {
  const json& p = ctx.params();
  PERCEPT_ASSIGN_OR_RETURN(PointSet test, ReadCloudInput(ctx, "cloud"));
  PERCEPT_ASSIGN_OR_RETURN(PointSet reference, ReadCloudInput(ctx, "reference"));
  PERCEPT_RETURN_IF_ERROR(EnsureNormals(&reference, ctx.threads()));
  auto& m = ctx.metrics();
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  if (p["align"].get<bool>()) {
    cloud::IcpOptions icp;
    icp.method = cloud::IcpMethod::kPointToPlane;
    icp.max_correspondence_distance = p["max_distance"];
    if (icp.max_correspondence_distance <= 0) {
      // A twentieth of the reference's extent: conformity control starts close.
      Eigen::Vector3d lo = reference.positions.rowwise().minCoeff();
      Eigen::Vector3d hi = reference.positions.rowwise().maxCoeff();
      icp.max_correspondence_distance = (hi - lo).norm() / 20;
    }
    icp.max_iterations = 60;
    icp.threads = ctx.threads();
    icp.cancelled = [&ctx] { return ctx.Cancelled(); };
    PERCEPT_ASSIGN_OR_RETURN(cloud::RegistrationResult r,
                             cloud::Icp(test, reference, Eigen::Matrix4d::Identity(), icp));
    if (!r.success) {
      return FailedPrecondition("compare: aligning the test cloud to the reference failed: " +
                                r.failure + " (set align: false if they are already aligned)");
    }
    // A defect must not pull the alignment towards itself. A kernel scaled
    // from the residuals alone stays in the biased fit (the defect, partly
    // absorbed, looks like ordinary spread), so the Tukey scale is halved
    // pass by pass from max_distance / 3 down to 4.685 times the scans' own
    // noise (the spread of each cloud about its local planes), which does
    // not depend on the alignment: whatever deviates well beyond the noise
    // stops counting for the alignment.
    const double noise = std::hypot(LocalNoise(test), LocalNoise(reference));
    const double floor = std::max(kTukeySigmas * noise, 1e-6);
    m["scan_noise_m"] = noise;
    for (double scale = icp.max_correspondence_distance / 3; scale >= floor; scale /= 2) {
      cloud::IcpOptions robust = icp;
      robust.kernel = cloud::RobustKernel::kTukey;
      robust.kernel_scale = scale;
      PERCEPT_ASSIGN_OR_RETURN(cloud::RegistrationResult next,
                               cloud::Icp(test, reference, r.transformation, robust));
      if (!next.success) break;
      r = next;
      m["alignment_tukey_scale"] = scale;
    }
    t = r.transformation;
    m["alignment"] = {{"fitness", r.fitness}, {"inlier_rmse", r.inlier_rmse},
                      {"iterations", r.iterations}, {"max_distance", icp.max_correspondence_distance}};
    test = TransformedCloud(test, t);
  }
  cloud::DeviationOptions d;
  d.max_distance = p["outside_distance"];
  d.threads = ctx.threads();
  bool is_signed = false;
  PERCEPT_ASSIGN_OR_RETURN(Eigen::VectorXd dev, cloud::Deviations(test, reference, d, &is_signed));
  const cloud::DeviationStats s = cloud::SummariseDeviations(dev, is_signed);
  if (s.points == 0) {
    return FailedPrecondition("compare: no test point lies within outside_distance of the reference");
  }
  double range = p["color_range"];
  if (range <= 0) range = std::max(s.p95_abs, 1e-9);

  const std::string dir = ctx.output_dir() + "/deviations";
  PERCEPT_RETURN_IF_ERROR(MakeDirs(dir));
  PointSet coloured = test;
  coloured.colors = cloud::DeviationColors(dev, range, is_signed);
  coloured.intensities = dev.cast<float>();
  PERCEPT_RETURN_IF_ERROR(cloud::WriteCloud(dir + "/deviations.ply", coloured));
  const double lo = is_signed ? -std::max(std::abs(s.min), std::abs(s.max)) : 0.0;
  const double hi = is_signed ? -lo : std::max(s.max_abs, 1e-9);
  PERCEPT_RETURN_IF_ERROR(WriteHistogram(dir + "/histogram.png", dev, lo == hi ? -1e-9 : lo,
                                         lo == hi ? 1e-9 : hi, static_cast<int>(p["histogram_bins"]), s));
  PERCEPT_RETURN_IF_ERROR(cloud::WriteTransform(dir + "/transform.txt", t,
                                                "test -> reference alignment used for the deviations"));
  const json stats = {{"points", s.points},         {"outside", s.outside},
                      {"signed", s.is_signed},      {"mean_m", s.mean},
                      {"rms_m", s.rms},             {"median_abs_m", s.median_abs},
                      {"p95_abs_m", s.p95_abs},     {"max_abs_m", s.max_abs},
                      {"min_m", s.min},             {"max_m", s.max},
                      {"color_range_m", range}};
  PERCEPT_RETURN_IF_ERROR(WriteFileAtomic(dir + "/stats.json", stats.dump(2) + "\n"));
  ctx.AddOutput("deviations", "deviations");
  m["deviations"] = stats;
  spdlog::info("compare: {} points, median |d| {}, p95 {}, max {} ({} outside)", s.points,
               Mm(s.median_abs), Mm(s.p95_abs), Mm(s.max_abs), s.outside);
  return Status::Ok();
}

}  // namespace

pipeline::StageDef CompareStage() {
  pipeline::StageDef def;
  def.type = "compare";
  def.module = "cloud";
  def.version = 1;
  def.summary = "Conformity control: aligns a test cloud to a reference, maps per-point deviations";
  def.params = {
      ParamSpec::String("reference", "").Doc("entry whose cloud is the reference (required)"),
      ParamSpec::Bool("align", true).Doc("align the test to the reference by point-to-plane ICP first"),
      ParamSpec::Double("max_distance", 0).Range(0, 1e6).Doc(
          "ICP correspondence distance in metres; 0: the reference's diagonal / 20"),
      ParamSpec::Double("outside_distance", 0).Range(0, 1e6).Doc(
          "test points farther than this from the reference are outside it (NaN, not counted); "
          "0: no limit"),
      ParamSpec::Double("color_range", 0).Range(0, 1e6).Doc(
          "deviation (metres) mapped to full red/blue; 0: the 95th percentile of |d|"),
      ParamSpec::Int("histogram_bins", 50).Range(2, 1000).Doc("bars in histogram.png"),
  };
  def.inputs = {{"cloud", true, "the test cloud"},
                {"cloud", true, "the reference cloud", "reference", "reference"}};
  def.outputs = {{"deviations",
                  "deviations/: deviations.ply (coloured; intensity = deviation in m), "
                  "histogram.png, stats.json, transform.txt"}};
  def.run = Run;
  def.validate = [](const json& p) {
    std::vector<std::pair<std::string, std::string>> errors;
    if (!p["reference"].is_string() || p["reference"].get<std::string>().empty()) {
      errors.emplace_back("reference", "name the entry (its `id:`) whose cloud is the reference");
    }
    return errors;
  };
  return def;
}

}  // namespace percept::stages
