// The program behind tests/bench/parts2d.sh: percept_recognition2d's distance
// transforms and deformable-part-model detector against OpenCV.
//
//   parts2d_bench gdt THREADS REPEATS
//   parts2d_bench detect MODEL_XML THREADS REPEATS IMAGE...
//
// gdt, on 640x480 and 1920x1080:
//   - binary: a seeded random mask of 0.5% points; percept's
//     EuclideanDistanceTransform(mask, THREADS) against
//     cv::distanceTransform(DIST_L2, DIST_MASK_PRECISE, CV_32F) on the
//     complement image (OpenCV measures the distance to zero pixels), with
//     cv::setNumThreads(THREADS); prints the max abs difference.
//   - generic: DistanceTransform2D on a seeded random cost map with
//     QuadraticCost{0.05, 0.01} along x and {0.07, -0.02} along y, with and
//     without minimisers (there is no reference tool for the weighted case).
//   - brute force on a 40x30 grid: the O(n^2) minimum over all sources of
//     both transforms against ours, mismatches counted.
// detect: the model read once by ReadAnyPartModel (percept) and by
//   cv::dpm::DPMDetector::create (OpenCV, created once); every image decoded
//   once (ReadImage and cv::imread). Times cover DetectParts (pyramid
//   included) with the star cascade ("percept") and with exact inference
//   ("exact"), BuildPyramidFor alone ("pyramid"), and DPMDetector::detect on
//   a fresh clone of the image (detect converts its argument in place; the
//   clone is made outside the timing). One untimed warm-up run per tool and
//   image. Then per image the detection counts and, for every OpenCV
//   detection, its best IoU with ours (cascade and exact).
//
// Every run is printed ("run ..." lines), then the medians ("result ..."
// lines, key=value) that the script summarises.
#include <opencv2/core.hpp>
#include <opencv2/dpm.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "percept/recognition2d/detect.h"
#include "percept/recognition2d/distance_transform.h"
#include "percept/recognition2d/image.h"
#include "percept/recognition2d/part_model.h"

namespace {

namespace r2d = percept::recognition2d;

[[noreturn]] void Die(const std::string& message) {
  std::fprintf(stderr, "parts2d_bench: %s\n", message.c_str());
  std::exit(1);
}

double NowMs() {
  using Clock = std::chrono::steady_clock;
  return std::chrono::duration<double, std::milli>(Clock::now().time_since_epoch()).count();
}

double Median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Runs `body` `repeats` times (after one untimed warm-up), timing
// `body` only; `prepare` (may be empty) runs untimed before each call.
std::vector<double> TimeRuns(int repeats, const std::function<void()>& prepare,
                             const std::function<void()>& body) {
  if (prepare) prepare();
  body();
  std::vector<double> times;
  for (int i = 0; i < repeats; ++i) {
    if (prepare) prepare();
    const double t0 = NowMs();
    body();
    times.push_back(NowMs() - t0);
  }
  return times;
}

void PrintRuns(const std::string& label, const std::vector<double>& times) {
  std::printf("run %s times_ms=", label.c_str());
  for (size_t i = 0; i < times.size(); ++i) std::printf("%s%.3f", i ? "," : "", times[i]);
  std::printf("\n");
}

r2d::Mask RandomMask(int width, int height, double fraction, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  r2d::Mask mask = r2d::Mask::Zero(height, width);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      if (u(rng) < fraction) mask(y, x) = 1;
  if ((mask != 0).count() == 0) mask(height / 2, width / 2) = 1;
  return mask;
}

r2d::Grid RandomCosts(int width, int height, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 100.0f);
  r2d::Grid f(height, width);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) f(y, x) = u(rng);
  return f;
}

// d(x, y) = min over all (qx, qy) of f(qx, qy) + cost_x(x - qx) + cost_y(y - qy).
r2d::Grid BruteForceGdt(const r2d::Grid& f, r2d::QuadraticCost cx, r2d::QuadraticCost cy) {
  const int h = static_cast<int>(f.rows()), w = static_cast<int>(f.cols());
  r2d::Grid d(h, w);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      double best = std::numeric_limits<double>::infinity();
      for (int qy = 0; qy < h; ++qy)
        for (int qx = 0; qx < w; ++qx) {
          const double tx = x - qx, ty = y - qy;
          const double v = f(qy, qx) + cx.a * tx * tx + cx.b * tx + cy.a * ty * ty + cy.b * ty;
          best = std::min(best, v);
        }
      d(y, x) = static_cast<float>(best);
    }
  return d;
}

// Euclidean distance to the nearest nonzero mask pixel, by exhaustion.
r2d::Grid BruteForceEdt(const r2d::Mask& mask) {
  const int h = static_cast<int>(mask.rows()), w = static_cast<int>(mask.cols());
  std::vector<std::pair<int, int>> points;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (mask(y, x)) points.emplace_back(x, y);
  r2d::Grid d(h, w);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      double best = std::numeric_limits<double>::infinity();
      for (const auto& [px, py] : points) {
        const double dx = x - px, dy = y - py;
        best = std::min(best, dx * dx + dy * dy);
      }
      d(y, x) = static_cast<float>(std::sqrt(best));
    }
  return d;
}

int Mismatches(const r2d::Grid& a, const r2d::Grid& b, double* max_diff) {
  int count = 0;
  *max_diff = 0.0;
  for (Eigen::Index i = 0; i < a.size(); ++i) {
    const double x = a.data()[i], y = b.data()[i];
    const double diff = std::abs(x - y);
    *max_diff = std::max(*max_diff, diff);
    if (diff > 1e-4 * (1.0 + std::abs(y))) ++count;
  }
  return count;
}

int RunGdt(int threads, int repeats) {
  cv::setNumThreads(threads);
  std::printf("# gdt: threads=%d repeats=%d (percept THREADS, OpenCV cv::setNumThreads)\n", threads,
              repeats);
  const r2d::QuadraticCost cx{0.05, 0.01}, cy{0.07, -0.02};
  const int sizes[][2] = {{640, 480}, {1920, 1080}};
  for (const auto& s : sizes) {
    const int w = s[0], h = s[1];
    const std::string size = std::to_string(w) + "x" + std::to_string(h);
    const double mpix = w * static_cast<double>(h) / 1e6;

    // Binary case.
    const r2d::Mask mask = RandomMask(w, h, 0.005, 42);
    cv::Mat src(h, w, CV_8U);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) src.at<uint8_t>(y, x) = mask(y, x) ? 0 : 255;
    r2d::Grid ours;
    cv::Mat theirs;
    const auto t_ours = TimeRuns(repeats, {}, [&] { ours = r2d::EuclideanDistanceTransform(mask, threads); });
    const auto t_cv = TimeRuns(repeats, {}, [&] {
      cv::distanceTransform(src, theirs, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
    });
    double max_diff = 0.0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        max_diff = std::max(max_diff, std::abs(static_cast<double>(ours(y, x)) - theirs.at<float>(y, x)));
    PrintRuns("gdt binary " + size + " percept", t_ours);
    PrintRuns("gdt binary " + size + " opencv", t_cv);
    const double m_ours = Median(t_ours), m_cv = Median(t_cv);
    std::printf("result kind=edt size=%s points=%lld percept_ms=%.3f opencv_ms=%.3f ratio=%.2f "
                "max_abs_diff=%.3g ok=%s\n",
                size.c_str(), static_cast<long long>((mask != 0).count()), m_ours, m_cv, m_cv / m_ours,
                max_diff, max_diff < 1e-3 ? "yes" : "NO");

    // Generic weighted GDT.
    const r2d::Grid f = RandomCosts(w, h, 7);
    r2d::DistanceTransformResult with_arg;
    r2d::Grid out;
    const auto t_arg = TimeRuns(repeats, {}, [&] { with_arg = r2d::DistanceTransform2D(f, cx, cy); });
    const auto t_noarg = TimeRuns(repeats, {}, [&] { r2d::DistanceTransform2D(f, cx, cy, &out); });
    PrintRuns("gdt generic " + size + " percept with_minimisers", t_arg);
    PrintRuns("gdt generic " + size + " percept values_only", t_noarg);
    double diff_variants = 0.0;
    const int mism_variants = Mismatches(out, with_arg.value, &diff_variants);
    std::printf("result kind=gdt size=%s with_minimisers_ms=%.3f values_only_ms=%.3f "
                "with_minimisers_ms_per_mpix=%.3f values_only_ms_per_mpix=%.3f variant_mismatches=%d\n",
                size.c_str(), Median(t_arg), Median(t_noarg), Median(t_arg) / mpix,
                Median(t_noarg) / mpix, mism_variants);
  }

  // Brute force on a small grid.
  {
    const int w = 40, h = 30;
    const r2d::Grid f = RandomCosts(w, h, 11);
    const r2d::Mask mask = RandomMask(w, h, 0.02, 13);
    r2d::Grid brute, ours, brute_edt, ours_edt;
    const int brute_repeats = std::max(1, std::min(repeats, 5));
    const auto t_brute = TimeRuns(brute_repeats, {}, [&] { brute = BruteForceGdt(f, cx, cy); });
    const auto t_ours = TimeRuns(repeats, {}, [&] { r2d::DistanceTransform2D(f, cx, cy, &ours); });
    brute_edt = BruteForceEdt(mask);
    ours_edt = r2d::EuclideanDistanceTransform(mask, 1);
    const r2d::DistanceTransformResult with_arg = r2d::DistanceTransform2D(f, cx, cy);
    PrintRuns("gdt brute 40x30 brute_force", t_brute);
    PrintRuns("gdt brute 40x30 percept", t_ours);
    double d_gdt = 0, d_arg = 0, d_edt = 0;
    const int m_gdt = Mismatches(ours, brute, &d_gdt);
    const int m_arg = Mismatches(with_arg.value, brute, &d_arg);
    const int m_edt = Mismatches(ours_edt, brute_edt, &d_edt);
    // The minimisers must reproduce the values.
    int m_argmin = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const int qx = with_arg.arg_x(y, x), qy = with_arg.arg_y(y, x);
        if (qx < 0 || qy < 0 || qx >= w || qy >= h) {
          ++m_argmin;
          continue;
        }
        const double tx = x - qx, ty = y - qy;
        const double v = f(qy, qx) + cx.a * tx * tx + cx.b * tx + cy.a * ty * ty + cy.b * ty;
        if (std::abs(v - brute(y, x)) > 1e-4 * (1.0 + std::abs(brute(y, x)))) ++m_argmin;
      }
    std::printf("result kind=brute size=40x30 brute_ms=%.3f percept_ms=%.4f ratio=%.1f "
                "gdt_mismatches=%d gdt_with_minimisers_mismatches=%d minimiser_mismatches=%d "
                "edt_mismatches=%d max_abs_diff=%.3g cells=%d\n",
                Median(t_brute), Median(t_ours), Median(t_brute) / Median(t_ours), m_gdt, m_arg,
                m_argmin, m_edt, std::max({d_gdt, d_arg, d_edt}), w * h);
  }
  return 0;
}

// "folder/file.jpg" from a path.
std::string BaseName(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  if (slash == std::string::npos || slash == 0) return path;
  const size_t prev = path.find_last_of('/', slash - 1);
  return path.substr(prev == std::string::npos ? 0 : prev + 1);
}

// Best IoU of each OpenCV detection with ours; counts at IoU >= 0.8 / 0.5.
std::string MatchIoUs(const std::vector<cv::dpm::DPMDetector::ObjectDetection>& theirs,
                      const std::vector<r2d::Detection>& ours, int* m80, int* m50) {
  std::string ious;
  *m80 = *m50 = 0;
  for (const auto& o : theirs) {
    const r2d::Box b{static_cast<double>(o.rect.x), static_cast<double>(o.rect.y),
                     static_cast<double>(o.rect.x + o.rect.width),
                     static_cast<double>(o.rect.y + o.rect.height)};
    double best = 0.0;
    for (const auto& d : ours) best = std::max(best, r2d::IoU(d.box, b));
    if (best >= 0.8) ++*m80;
    if (best >= 0.5) ++*m50;
    char buf[32];
    std::snprintf(buf, sizeof buf, "%s%.3f", ious.empty() ? "" : ",", best);
    ious += buf;
  }
  return ious.empty() ? "-" : ious;
}

int RunDetect(const std::string& model_path, int threads, int repeats,
              const std::vector<std::string>& images) {
  cv::setNumThreads(threads);
  auto model_or = r2d::ReadAnyPartModel(model_path);
  if (!model_or.ok()) Die(model_or.status().ToString());
  const r2d::PartModel model = std::move(model_or).value();
  cv::Ptr<cv::dpm::DPMDetector> detector = cv::dpm::DPMDetector::create({model_path});
  if (detector.empty() || detector->getClassCount() == 0) Die("OpenCV could not load " + model_path);
  r2d::DetectOptions exact;
  exact.threads = threads;
  exact.inference = r2d::Inference::kExact;
  r2d::DetectOptions cascade = exact;
  cascade.inference = r2d::Inference::kCascade;
  std::printf("# detect: model=%s components=%zu threshold=%g cascade=%d threads=%d repeats=%d\n",
              model_path.c_str(), model.components.size(), model.threshold,
              model.HasCascade() ? 1 : 0, threads, repeats);

  int total_cv = 0, matched80 = 0, matched50 = 0, exact80 = 0, exact50 = 0;
  std::vector<double> ratios, exact_ratios;
  double sum_ours = 0, sum_exact = 0, sum_cv = 0, sum_pyr = 0;
  for (const std::string& path : images) {
    auto image_or = r2d::ReadImage(path);
    if (!image_or.ok()) Die(image_or.status().ToString());
    const r2d::Image image = std::move(image_or).value();
    const cv::Mat mat = cv::imread(path, cv::IMREAD_COLOR);
    if (mat.empty()) Die("cv::imread failed on " + path);
    const std::string name = BaseName(path);

    std::vector<r2d::Detection> ours, ours_exact;
    const auto t_ours = TimeRuns(repeats, {}, [&] { ours = r2d::DetectParts(model, image, cascade); });
    const auto t_exact =
        TimeRuns(repeats, {}, [&] { ours_exact = r2d::DetectParts(model, image, exact); });
    r2d::FeaturePyramid pyramid;
    const auto t_pyr =
        TimeRuns(repeats, {}, [&] { pyramid = r2d::BuildPyramidFor(model, image, threads); });
    cv::Mat work;
    std::vector<cv::dpm::DPMDetector::ObjectDetection> theirs;
    const auto t_cv = TimeRuns(repeats, [&] { work = mat.clone(); theirs.clear(); },
                               [&] { detector->detect(work, theirs); });
    PrintRuns("detect " + name + " percept cascade", t_ours);
    PrintRuns("detect " + name + " percept exact", t_exact);
    PrintRuns("detect " + name + " percept pyramid only", t_pyr);
    PrintRuns("detect " + name + " opencv", t_cv);

    int m80, m50, e80, e50;
    const std::string ious = MatchIoUs(theirs, ours, &m80, &m50);
    const std::string exact_ious = MatchIoUs(theirs, ours_exact, &e80, &e50);
    total_cv += static_cast<int>(theirs.size());
    matched80 += m80;
    matched50 += m50;
    exact80 += e80;
    exact50 += e50;
    const double m_ours = Median(t_ours), m_exact = Median(t_exact), m_cv = Median(t_cv),
                 m_pyr = Median(t_pyr);
    sum_ours += m_ours;
    sum_exact += m_exact;
    sum_cv += m_cv;
    sum_pyr += m_pyr;
    ratios.push_back(m_cv / m_ours);
    exact_ratios.push_back(m_cv / m_exact);
    std::printf("result kind=detect image=%s size=%dx%d percept_ms=%.1f exact_ms=%.1f pyramid_ms=%.1f "
                "opencv_ms=%.1f ratio=%.2f exact_ratio=%.2f percept_dets=%zu exact_dets=%zu "
                "opencv_dets=%zu iou80=%d iou50=%d best_iou=%s exact_iou80=%d exact_best_iou=%s\n",
                name.c_str(), image.width, image.height, m_ours, m_exact, m_pyr, m_cv, m_cv / m_ours,
                m_cv / m_exact, ours.size(), ours_exact.size(), theirs.size(), m80, m50,
                ious.c_str(), e80, exact_ious.c_str());
    for (size_t i = 0; i < theirs.size(); ++i) {
      const auto& o = theirs[i];
      std::printf("  opencv det %zu: rect=[%d,%d %dx%d] score=%.3f\n", i, o.rect.x, o.rect.y,
                  o.rect.width, o.rect.height, o.score);
    }
    for (size_t i = 0; i < ours.size(); ++i) {
      const auto& d = ours[i];
      std::printf("  percept cascade det %zu: box=[%.0f,%.0f %.0fx%.0f] score=%.3f component=%d\n", i,
                  d.box.x1, d.box.y1, d.box.width(), d.box.height(), d.score, d.component);
    }
    for (size_t i = 0; i < ours_exact.size(); ++i) {
      const auto& d = ours_exact[i];
      std::printf("  percept exact det %zu: box=[%.0f,%.0f %.0fx%.0f] score=%.3f component=%d\n", i,
                  d.box.x1, d.box.y1, d.box.width(), d.box.height(), d.score, d.component);
    }
  }
  const int n = static_cast<int>(images.size());
  std::printf("result kind=detect_total images=%d percept_mean_ms=%.1f exact_mean_ms=%.1f "
              "pyramid_mean_ms=%.1f opencv_mean_ms=%.1f ratio_of_sums=%.2f median_ratio=%.2f "
              "exact_ratio_of_sums=%.2f exact_median_ratio=%.2f opencv_dets=%d iou80=%d iou50=%d "
              "share80=%.3f share50=%.3f exact_iou80=%d exact_iou50=%d\n",
              n, sum_ours / n, sum_exact / n, sum_pyr / n, sum_cv / n, sum_cv / sum_ours,
              Median(ratios), sum_cv / sum_exact, Median(exact_ratios), total_cv, matched80,
              matched50, total_cv ? matched80 / static_cast<double>(total_cv) : 0.0,
              total_cv ? matched50 / static_cast<double>(total_cv) : 0.0, exact80, exact50);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string usage =
      "usage: parts2d_bench gdt THREADS REPEATS | detect MODEL_XML THREADS REPEATS IMAGE...";
  if (argc < 2) Die(usage);
  const std::string command = argv[1];
  if (command == "gdt" && argc == 4) return RunGdt(std::atoi(argv[2]), std::atoi(argv[3]));
  if (command == "detect" && argc >= 6) {
    std::vector<std::string> images(argv + 5, argv + argc);
    return RunDetect(argv[2], std::atoi(argv[3]), std::atoi(argv[4]), images);
  }
  Die(usage);
}
