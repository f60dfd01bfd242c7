// The program behind tests/bench/landmarks.sh: dlib's 68-point shape
// predictor as the reference for percept's landmark locator, and the
// evaluation of any number of prediction folders against the ground truth.
//
//   landmarks_bench dlib AFW_DIR OUT_DIR [--model DAT]
//   landmarks_bench eval GT_DIR PRED_DIR [PRED_DIR...] --names a,b,... [--ced OUT.png]
//
// dlib: dlib::get_frontal_face_detector() (no upsampling: the crops' faces
//   span ~183 px, above the detector's 80 px window) then the shape predictor
//   (default /usr/share/dlib/shape_predictor_68_face_landmarks.dat) on every
//   NAME.jpg of AFW_DIR; writes OUT_DIR/NAME.pts (68 lines "x y", 0-based).
//   With several detections the one whose centre is nearest the crop centre
//   is used; with none, the crop protocol's landmark box (centred, side
//   256/1.4 of the crop side) is dlib's rectangle and the face is counted.
//   The time per face covers detection + prediction (decoding excluded).
// eval: per prediction folder the normalised mean error m_e of every GT_DIR
//   NAME.pts (mean point error / distance between ground-truth points 36 and
//   45); a missing or unreadable prediction counts as a failure (m_e = inf).
//   Prints "result name=... median=... mean=... fail=... count=... missing=..."
//   and, with --ced, draws the cumulative error distributions (m_e 0..0.2).
#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "percept/recognition2d/landmarks.h"
#include "percept/recognition2d/shape.h"

namespace fs = std::filesystem;
namespace r2 = percept::recognition2d;

namespace {

constexpr int kPoints = 68;
constexpr double kFailure = 0.1;

std::vector<std::string> Names(const std::string& dir, const std::string& ext) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (e.is_regular_file() && e.path().extension() == ext) names.push_back(e.path().stem().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

double Median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

int RunDlib(const std::string& afw, const std::string& out, const std::string& model_path) {
  dlib::frontal_face_detector detector = dlib::get_frontal_face_detector();
  dlib::shape_predictor predictor;
  try {
    dlib::deserialize(model_path) >> predictor;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cannot read %s: %s\n", model_path.c_str(), e.what());
    return 1;
  }
  fs::create_directories(out);
  const std::vector<std::string> names = Names(afw, ".jpg");
  if (names.empty()) {
    std::fprintf(stderr, "no .jpg in %s\n", afw.c_str());
    return 1;
  }
  std::vector<double> ms;
  int fallback = 0, multiple = 0;
  bool warmed = false;
  for (const std::string& name : names) {
    const std::string path = (fs::path(afw) / (name + ".jpg")).string();
    cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR);
    if (bgr.empty()) {
      std::fprintf(stderr, "cannot read %s\n", path.c_str());
      return 1;
    }
    cv::Mat gray;
    cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
    dlib::array2d<unsigned char> img(gray.rows, gray.cols);
    for (int y = 0; y < gray.rows; ++y) {
      const unsigned char* row = gray.ptr<unsigned char>(y);
      for (int x = 0; x < gray.cols; ++x) img[y][x] = row[x];
    }
    if (!warmed) {  // one untimed run: first-touch allocations
      auto d = detector(img);
      (void)d;
      warmed = true;
    }
    const double cx = 0.5 * (gray.cols - 1), cy = 0.5 * (gray.rows - 1);
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<dlib::rectangle> dets = detector(img);
    dlib::rectangle box;
    if (dets.empty()) {
      const double side = std::max(gray.cols, gray.rows) / 1.4;
      box = dlib::rectangle(static_cast<long>(std::lround(cx - side / 2)),
                            static_cast<long>(std::lround(cy - side / 2)),
                            static_cast<long>(std::lround(cx + side / 2)),
                            static_cast<long>(std::lround(cy + side / 2)));
    } else {
      double best = std::numeric_limits<double>::infinity();
      for (const auto& d : dets) {
        const dlib::dpoint c = dlib::center(d);
        const double dist = std::hypot(c.x() - cx, c.y() - cy);
        if (dist < best) best = dist, box = d;
      }
    }
    dlib::full_object_detection shape = predictor(img, box);
    const auto t1 = std::chrono::steady_clock::now();
    if (dets.empty()) ++fallback;
    if (dets.size() > 1) ++multiple;
    ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    if (shape.num_parts() != kPoints) {
      std::fprintf(stderr, "%s: dlib returned %lu points\n", name.c_str(), shape.num_parts());
      return 1;
    }
    r2::Shape s(kPoints, 2);
    for (int i = 0; i < kPoints; ++i) {
      s(i, 0) = shape.part(i).x();
      s(i, 1) = shape.part(i).y();
    }
    const percept::Status st = r2::WritePts((fs::path(out) / (name + ".pts")).string(), s);
    if (!st.ok()) {
      std::fprintf(stderr, "%s\n", st.ToString().c_str());
      return 1;
    }
  }
  double sum = 0;
  for (double v : ms) sum += v;
  std::printf("result dlib faces=%zu no_detection=%d multiple=%d median_ms=%.3f mean_ms=%.3f\n",
              names.size(), fallback, multiple, Median(ms), sum / ms.size());
  return 0;
}

struct Method {
  std::string name;
  std::vector<double> errors;  // sorted, inf for missing
  int missing = 0;
};

void DrawCed(const std::vector<Method>& methods, const std::string& title_set, const std::string& path) {
  const int W = 900, H = 640, left = 80, right = 30, top = 50, bottom = 70;
  const int pw = W - left - right, ph = H - top - bottom;
  const double xmax = 0.2;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  auto X = [&](double e) { return left + static_cast<int>(std::lround(e / xmax * pw)); };
  auto Y = [&](double s) { return top + static_cast<int>(std::lround((1.0 - s) * ph)); };
  const auto font = cv::FONT_HERSHEY_SIMPLEX;
  // Grid and ticks.
  for (int i = 0; i <= 10; ++i) {
    const double e = xmax * i / 10.0;
    cv::line(img, {X(e), top}, {X(e), top + ph}, cv::Scalar(225, 225, 225), 1);
    cv::line(img, {X(e), top + ph}, {X(e), top + ph + 6}, cv::Scalar(0, 0, 0), 1);
    char buf[16];
    std::snprintf(buf, sizeof buf, "%.2f", e);
    int base = 0;
    const cv::Size sz = cv::getTextSize(buf, font, 0.45, 1, &base);
    cv::putText(img, buf, {X(e) - sz.width / 2, top + ph + 22}, font, 0.45, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
    const double s = i / 10.0;
    cv::line(img, {left, Y(s)}, {left + pw, Y(s)}, cv::Scalar(225, 225, 225), 1);
    cv::line(img, {left - 6, Y(s)}, {left, Y(s)}, cv::Scalar(0, 0, 0), 1);
    std::snprintf(buf, sizeof buf, "%.1f", s);
    const cv::Size sy = cv::getTextSize(buf, font, 0.45, 1, &base);
    cv::putText(img, buf, {left - 10 - sy.width, Y(s) + sy.height / 2}, font, 0.45,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  // Failure threshold.
  cv::line(img, {X(kFailure), top}, {X(kFailure), top + ph}, cv::Scalar(150, 150, 150), 1,
           cv::LINE_AA);
  cv::rectangle(img, {left, top}, {left + pw, top + ph}, cv::Scalar(0, 0, 0), 1);
  cv::putText(img, "normalised mean error m_e (inter-ocular, points 36-45)",
              {left + pw / 2 - 230, H - 20}, font, 0.55, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::Mat ylabel(30, ph, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(ylabel, "share of faces", {ph / 2 - 70, 20}, font, 0.55, cv::Scalar(0, 0, 0), 1,
              cv::LINE_AA);
  cv::Mat yrot;
  cv::rotate(ylabel, yrot, cv::ROTATE_90_COUNTERCLOCKWISE);
  yrot.copyTo(img(cv::Rect(8, top, 30, ph)));
  const std::string title = "Cumulative error distribution, " + title_set + " (" +
                            std::to_string(methods.empty() ? 0 : methods[0].errors.size()) + " faces)";
  cv::putText(img, title, {left, 32}, font, 0.65, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  const std::vector<cv::Scalar> colours = {
      {200, 90, 20}, {30, 30, 210}, {40, 160, 40}, {0, 140, 230}, {160, 40, 160}, {120, 120, 0}};
  // Curves: the empirical CDF sampled on every pixel column.
  for (size_t m = 0; m < methods.size(); ++m) {
    const auto& errs = methods[m].errors;
    const cv::Scalar c = colours[m % colours.size()];
    std::vector<cv::Point> pts;
    for (int px = 0; px <= pw; ++px) {
      const double e = xmax * px / pw;
      const size_t k = std::upper_bound(errs.begin(), errs.end(), e) - errs.begin();
      pts.emplace_back(left + px, Y(errs.empty() ? 0.0 : double(k) / errs.size()));
    }
    cv::polylines(img, pts, false, c, 2, cv::LINE_AA);
  }
  // Legend, bottom right, as wide as its longest line.
  std::vector<std::string> labels;
  int text_w = 0;
  for (const Method& m : methods) {
    size_t fail = 0;
    for (double e : m.errors) fail += e > kFailure;
    char buf[160];
    std::snprintf(buf, sizeof buf, "%s  median %.4f  fail %.1f%%", m.name.c_str(), Median(m.errors),
                  m.errors.empty() ? 0.0 : 100.0 * fail / m.errors.size());
    labels.push_back(buf);
    int base = 0;
    text_w = std::max(text_w, cv::getTextSize(buf, font, 0.48, 1, &base).width);
  }
  const int lw = 55 + text_w + 12, lh = 26 * static_cast<int>(methods.size()) + 12;
  const int lx = left + pw - lw - 12, ly = top + ph - lh - 12;
  cv::rectangle(img, {lx, ly}, {lx + lw, ly + lh}, cv::Scalar(255, 255, 255), cv::FILLED);
  cv::rectangle(img, {lx, ly}, {lx + lw, ly + lh}, cv::Scalar(0, 0, 0), 1);
  for (size_t m = 0; m < methods.size(); ++m) {
    const int y = ly + 22 + 26 * static_cast<int>(m);
    cv::line(img, {lx + 10, y - 5}, {lx + 45, y - 5}, colours[m % colours.size()], 3, cv::LINE_AA);
    cv::putText(img, labels[m], {lx + 55, y}, font, 0.48, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  if (!cv::imwrite(path, img)) std::fprintf(stderr, "cannot write %s\n", path.c_str());
}

int RunEval(const std::string& gt_dir, const std::vector<std::string>& preds,
            std::vector<std::string> names, const std::string& ced) {
  if (names.size() < preds.size()) {
    for (size_t i = names.size(); i < preds.size(); ++i) names.push_back(fs::path(preds[i]).filename().string());
  }
  const std::vector<std::string> faces = Names(gt_dir, ".pts");
  if (faces.empty()) {
    std::fprintf(stderr, "no .pts in %s\n", gt_dir.c_str());
    return 1;
  }
  std::vector<r2::Shape> truth;
  for (const std::string& f : faces) {
    auto s = r2::ReadPts((fs::path(gt_dir) / (f + ".pts")).string(), kPoints);
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", s.status().ToString().c_str());
      return 1;
    }
    truth.push_back(std::move(s).value());
  }
  std::vector<Method> methods;
  for (size_t p = 0; p < preds.size(); ++p) {
    Method m;
    m.name = names[p];
    for (size_t i = 0; i < faces.size(); ++i) {
      const std::string path = (fs::path(preds[p]) / (faces[i] + ".pts")).string();
      double e = std::numeric_limits<double>::infinity();
      if (fs::exists(path)) {
        auto s = r2::ReadPts(path, kPoints);
        if (s.ok()) e = r2::NormalisedMeanError(*s, truth[i]);
        else std::fprintf(stderr, "%s\n", s.status().ToString().c_str());
      }
      if (!std::isfinite(e)) ++m.missing;
      m.errors.push_back(e);
    }
    std::sort(m.errors.begin(), m.errors.end());
    double sum = 0;
    size_t fail = 0, finite = 0;
    for (double e : m.errors) {
      fail += e > kFailure;
      if (std::isfinite(e)) sum += e, ++finite;
    }
    std::printf("result name=%s median=%.4f mean=%.4f fail=%.4f count=%zu missing=%d p90=%.4f\n",
                m.name.c_str(), Median(m.errors), finite ? sum / finite : 0.0,
                double(fail) / m.errors.size(), m.errors.size(), m.missing,
                m.errors[std::min(m.errors.size() - 1, m.errors.size() * 9 / 10)]);
    methods.push_back(std::move(m));
  }
  if (!ced.empty()) {
    fs::path set = fs::path(gt_dir).lexically_normal();
    if (set.filename().empty()) set = set.parent_path();
    DrawCed(methods, set.filename().string(), ced);
    std::printf("ced %s\n", ced.c_str());
  }
  return 0;
}

int Usage() {
  std::fprintf(stderr,
               "usage: landmarks_bench dlib AFW_DIR OUT_DIR [--model DAT]\n"
               "       landmarks_bench eval GT_DIR PRED_DIR [PRED_DIR...] --names a,b,... [--ced OUT.png]\n");
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) return Usage();
  const std::string cmd = argv[1];
  if (cmd == "dlib") {
    std::string model = "/usr/share/dlib/shape_predictor_68_face_landmarks.dat";
    std::vector<std::string> pos;
    for (int i = 2; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--model" && i + 1 < argc) model = argv[++i];
      else pos.push_back(a);
    }
    if (pos.size() != 2) return Usage();
    return RunDlib(pos[0], pos[1], model);
  }
  if (cmd == "eval") {
    std::vector<std::string> pos, names;
    std::string ced;
    for (int i = 2; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--names" && i + 1 < argc) {
        std::stringstream ss(argv[++i]);
        std::string n;
        while (std::getline(ss, n, ',')) names.push_back(n);
      } else if (a == "--ced" && i + 1 < argc) {
        ced = argv[++i];
      } else {
        pos.push_back(a);
      }
    }
    if (pos.size() < 2) return Usage();
    return RunEval(pos[0], std::vector<std::string>(pos.begin() + 1, pos.end()), names, ced);
  }
  return Usage();
}
