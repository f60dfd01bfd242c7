#include "ncc_search.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

namespace percept::recognition2d::internal {

// The face image in the canonical frame: grey, smoothed, as x and y
// gradients. `pose` maps canonical to image coordinates.

void WarpedGradients(const cv::Mat& grey, const Similarity& pose, int size, double sigma, cv::Mat* gx,
                     cv::Mat* gy) {
  const cv::Matx23d m(pose.a, -pose.b, pose.tx, pose.b, pose.a, pose.ty);
  cv::Mat warped;
  cv::warpAffine(grey, warped, m, cv::Size(size, size), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                 cv::BORDER_REPLICATE);
  cv::Mat f;
  warped.convertTo(f, CV_32F);
  if (sigma > 0) cv::GaussianBlur(f, f, cv::Size(0, 0), sigma);
  cv::Sobel(f, *gx, CV_32F, 1, 0, 1);
  cv::Sobel(f, *gy, CV_32F, 0, 1, 1);
}

Canvas MakeCanvas(const cv::Mat& grey, const Similarity& pose, int size, double sigma) {
  Canvas c;
  WarpedGradients(grey, pose, size, sigma, &c.gx, &c.gy);
  cv::Mat sx, sqx, sy, sqy;
  cv::integral(c.gx, sx, sqx, CV_64F, CV_64F);
  cv::integral(c.gy, sy, sqy, CV_64F, CV_64F);
  c.sum = sx + sy;
  c.sqsum = sqx + sqy;
  return c;
}

// Sum over the side x side box with top-left (x, y) of an integral image.
namespace {

inline double BoxSum(const cv::Mat& integral, int x, int y, int side) {
  return integral.at<double>(y + side, x + side) - integral.at<double>(y, x + side) -
         integral.at<double>(y + side, x) + integral.at<double>(y, x);
}

}  // namespace

// The zero-mean, unit-norm gradient patch centred at (u, v); false when it
// leaves the canvas or is flat.
bool Patch(const Canvas& c, int u, int v, int side, float* out) {
  const int h = side / 2;
  if (u - h < 0 || v - h < 0 || u + h >= c.gx.cols || v + h >= c.gx.rows) return false;
  const int n = side * side;
  float* px = out;
  float* py = out + n;
  double sum = 0;
  for (int y = 0; y < side; ++y) {
    const float* gx = c.gx.ptr<float>(v - h + y) + (u - h);
    const float* gy = c.gy.ptr<float>(v - h + y) + (u - h);
    for (int x = 0; x < side; ++x) {
      px[y * side + x] = gx[x];
      py[y * side + x] = gy[x];
      sum += gx[x] + gy[x];
    }
  }
  const float mean = static_cast<float>(sum / (2 * n));
  double sq = 0;
  for (int i = 0; i < 2 * n; ++i) {
    out[i] -= mean;
    sq += static_cast<double>(out[i]) * out[i];
  }
  if (sq <= 1e-12) return false;
  const float inv = static_cast<float>(1.0 / std::sqrt(sq));
  for (int i = 0; i < 2 * n; ++i) out[i] *= inv;
  return true;
}


// NCC of the template over the window of radius r around (cu, cv); the k
// best local maxima (sub-pixel by a parabola through the neighbours).
std::vector<Candidate> Search(const Canvas& c, const std::vector<float>& tmpl, int side, int cu,
                              int cv, int r, int k) {
  const int w = 2 * r + 1;
  const int h = side / 2;
  const int n = side * side;
  std::vector<float> resp(static_cast<size_t>(w) * w, -2.f);
  // The window's patches, clipped to the canvas: the correlations of both
  // gradient channels with the zero-mean template, over the patch energy
  // about its mean (Pearson correlation of the 2 side^2 samples).
  const int x0 = std::max(0, cu - r - h), y0 = std::max(0, cv - r - h);
  const int x1 = std::min(c.gx.cols, cu + r + h + 1), y1 = std::min(c.gx.rows, cv + r + h + 1);
  if (x1 - x0 >= side && y1 - y0 >= side) {
    const cv::Rect roi(x0, y0, x1 - x0, y1 - y0);
    const cv::Mat tx(side, side, CV_32F, const_cast<float*>(tmpl.data()));
    const cv::Mat ty(side, side, CV_32F, const_cast<float*>(tmpl.data()) + n);
    cv::Mat cx, cy;
    cv::matchTemplate(c.gx(roi), tx, cx, cv::TM_CCORR);
    cv::matchTemplate(c.gy(roi), ty, cy, cv::TM_CCORR);
    for (int yy = 0; yy < cx.rows; ++yy) {
      for (int xx = 0; xx < cx.cols; ++xx) {
        // Patch centre (x0 + xx + h, y0 + yy + h) in the window's frame.
        const int dx = x0 + xx + h - cu, dy = y0 + yy + h - cv;
        if (dx < -r || dx > r || dy < -r || dy > r) continue;
        const double s1 = BoxSum(c.sum, x0 + xx, y0 + yy, side);
        const double s2 = BoxSum(c.sqsum, x0 + xx, y0 + yy, side);
        const double energy = s2 - s1 * s1 / (2.0 * n);
        if (energy <= 1e-9) continue;
        resp[static_cast<size_t>((dy + r) * w + (dx + r))] =
            static_cast<float>((cx.at<float>(yy, xx) + cy.at<float>(yy, xx)) / std::sqrt(energy));
      }
    }
  }
  auto at = [&](int x, int y) {
    if (x < 0 || y < 0 || x >= w || y >= w) return -2.f;
    return resp[static_cast<size_t>(y * w + x)];
  };
  std::vector<Candidate> maxima;
  for (int y = 0; y < w; ++y) {
    for (int x = 0; x < w; ++x) {
      const float v = at(x, y);
      if (v <= -2.f) continue;
      bool is_max = true;
      for (int j = -1; j <= 1 && is_max; ++j)
        for (int i = -1; i <= 1; ++i)
          if ((i || j) && at(x + i, y + j) > v) {
            is_max = false;
            break;
          }
      if (!is_max) continue;
      double sx = 0, sy = 0;
      const float l = at(x - 1, y), rr = at(x + 1, y), u = at(x, y - 1), d = at(x, y + 1);
      if (l > -2.f && rr > -2.f) {
        const double den = l - 2.0 * v + rr;
        if (den < 0) sx = std::clamp(0.5 * (l - rr) / den, -0.5, 0.5);
      }
      if (u > -2.f && d > -2.f) {
        const double den = u - 2.0 * v + d;
        if (den < 0) sy = std::clamp(0.5 * (u - d) / den, -0.5, 0.5);
      }
      maxima.push_back({Eigen::Vector2d(cu + x - r + sx, cv + y - r + sy), v});
    }
  }
  std::sort(maxima.begin(), maxima.end(), [](const Candidate& a, const Candidate& b) { return a.ncc > b.ncc; });
  if (static_cast<int>(maxima.size()) > k) maxima.resize(static_cast<size_t>(k));
  if (maxima.empty()) maxima.push_back({Eigen::Vector2d(cu, cv), 0.0});  // flat or off-canvas: stay
  return maxima;
}

}  // namespace percept::recognition2d::internal
