#include "percept/recognition2d/sample.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <tuple>

#include "planar.h"

namespace percept::recognition2d {
namespace {

constexpr double kNegInf = -std::numeric_limits<double>::infinity();

// One axis' kernel exp(-beta (a t^2 + b t)) = C exp(-(t + mu)^2 / (2 s2)),
// t = x - q: its variance s2, centre -mu and log of its integral.
struct AxisKernel {
  double s2, mu, log_mass;
};

AxisKernel Kernel(double a, double b, double beta) {
  AxisKernel k;
  k.s2 = 1.0 / (2.0 * beta * a);
  k.mu = b / (2.0 * a);
  // Integral of C exp(-(t + mu)^2 / (2 s2)) dt with log C = beta b^2 / (4a).
  k.log_mass = beta * b * b / (4.0 * a) + 0.5 * std::log(2.0 * M_PI * k.s2);
  return k;
}

// In-place running mean of width w (odd) along a line, edges treated as 0.
void BoxLine(std::vector<double>* line, int w, std::vector<double>* tmp) {
  const int n = static_cast<int>(line->size());
  const int h = w / 2;
  tmp->assign(static_cast<size_t>(n), 0.0);
  double sum = 0;
  for (int i = -h; i <= h && i < n; ++i) {
    if (i >= 0) sum += (*line)[static_cast<size_t>(i)];
  }
  for (int x = 0; x < n; ++x) {
    (*tmp)[static_cast<size_t>(x)] = sum / w;
    const int add = x + h + 1, drop = x - h;
    if (add < n) sum += (*line)[static_cast<size_t>(add)];
    if (drop >= 0) sum -= (*line)[static_cast<size_t>(drop)];
  }
  line->swap(*tmp);
}

// Gaussian blur (variance s2) of a line by `passes` boxes of the width whose
// variance sum comes closest, then the integer shift: out(x) = in(x + shift).
void GaussLine(std::vector<double>* line, double s2, int shift, int passes, std::vector<double>* tmp) {
  // One box of width w has variance (w^2 - 1) / 12.
  int w = static_cast<int>(std::lround(std::sqrt(12.0 * s2 / passes + 1.0)));
  if (w % 2 == 0) w += (std::sqrt(12.0 * s2 / passes + 1.0) > w) ? 1 : -1;
  w = std::max(1, w);
  if (w > 1) {
    for (int p = 0; p < passes; ++p) BoxLine(line, w, tmp);
  }
  if (shift != 0) {
    const int n = static_cast<int>(line->size());
    tmp->assign(static_cast<size_t>(n), 0.0);
    for (int x = 0; x < n; ++x) {
      const int q = x + shift;
      if (q >= 0 && q < n) (*tmp)[static_cast<size_t>(x)] = (*line)[static_cast<size_t>(q)];
    }
    line->swap(*tmp);
  }
}

}  // namespace

Grid SumProductMessage(const Grid& response, const std::array<double, 4>& def, double beta,
                       int box_passes) {
  const int h = static_cast<int>(response.rows()), w = static_cast<int>(response.cols());
  Grid out(h, w);
  if (h == 0 || w == 0) return out;
  double top = kNegInf;
  for (int i = 0; i < response.size(); ++i) top = std::max(top, static_cast<double>(response.data()[i]));
  if (!std::isfinite(top)) {
    out.setConstant(-std::numeric_limits<float>::infinity());
    return out;
  }
  const AxisKernel kx = Kernel(def[0], def[1], beta), ky = Kernel(def[2], def[3], beta);
  // exp(beta (R - top)), blurred along x then y. The kernel is centred at
  // t = x - q = -mu, i.e. q = x + mu: out(x) reads the blurred map at x + mu.
  std::vector<double> e(static_cast<size_t>(h) * w);
  for (int i = 0; i < h * w; ++i) e[static_cast<size_t>(i)] = std::exp(beta * (response.data()[i] - top));
  std::vector<double> line, tmp;
  const int sx = static_cast<int>(std::lround(kx.mu)), sy = static_cast<int>(std::lround(ky.mu));
  for (int y = 0; y < h; ++y) {
    line.assign(e.begin() + static_cast<long>(y) * w, e.begin() + static_cast<long>(y + 1) * w);
    GaussLine(&line, kx.s2, sx, box_passes, &tmp);
    std::copy(line.begin(), line.end(), e.begin() + static_cast<long>(y) * w);
  }
  for (int x = 0; x < w; ++x) {
    line.resize(static_cast<size_t>(h));
    for (int y = 0; y < h; ++y) line[static_cast<size_t>(y)] = e[static_cast<size_t>(y) * w + x];
    GaussLine(&line, ky.s2, sy, box_passes, &tmp);
    for (int y = 0; y < h; ++y) e[static_cast<size_t>(y) * w + x] = line[static_cast<size_t>(y)];
  }
  // The box filters average (unit mass): restore the kernels' integrals.
  const double log_mass = kx.log_mass + ky.log_mass;
  for (int i = 0; i < h * w; ++i) {
    const double v = e[static_cast<size_t>(i)];
    out.data()[i] = v > 0 ? static_cast<float>(top + (std::log(v) + log_mass) / beta)
                          : -std::numeric_limits<float>::infinity();
  }
  return out;
}

Grid SumProductMessageExact(const Grid& response, const std::array<double, 4>& def, double beta) {
  const int h = static_cast<int>(response.rows()), w = static_cast<int>(response.cols());
  Grid out(h, w);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      double top = kNegInf;
      std::vector<double> terms;
      for (int qy = 0; qy < h; ++qy) {
        for (int qx = 0; qx < w; ++qx) {
          const double tx = x - qx, ty = y - qy;
          const double v = beta * (response(qy, qx) - (def[0] * tx * tx + def[1] * tx + def[2] * ty * ty + def[3] * ty));
          terms.push_back(v);
          top = std::max(top, v);
        }
      }
      double sum = 0;
      for (double v : terms) sum += std::exp(v - top);
      out(y, x) = std::isfinite(top) ? static_cast<float>((top + std::log(sum)) / beta)
                                     : -std::numeric_limits<float>::infinity();
    }
  }
  return out;
}

StatusOr<std::vector<Detection>> SamplePosterior(const PartModel& model, const FeaturePyramid& pyramid,
                                                 const SampleOptions& options) {
  if (!(options.beta > 0)) return InvalidArgument("posterior sampling needs beta > 0");
  for (const Component& c : model.components) {
    for (const Part& p : c.parts) {
      if (p.parent != -1) return InvalidArgument("posterior sampling supports star models only (part '" + p.name + "' has a part as parent)");
    }
  }
  const int nlevels = static_cast<int>(pyramid.levels.size());
  std::vector<internal::PlanarFeatures> planar(static_cast<size_t>(nlevels));
  for (int l = 0; l < nlevels; ++l) planar[static_cast<size_t>(l)] = internal::ToPlanar(pyramid.levels[static_cast<size_t>(l)].features);
  const double beta = options.beta;
  // Root marginals of every (component, level): root response + part
  // messages at the anchors + bias.
  struct Cell {
    int comp, level, x, y;
    double score;
  };
  std::vector<Cell> cells;
  std::map<std::pair<int, int>, std::vector<Grid>> part_responses;  // (comp, level) -> per part
  const int first = model.MaxLevelOffset() > 0 ? pyramid.interval : 0;
  for (int c = 0; c < static_cast<int>(model.components.size()); ++c) {
    const Component& comp = model.components[static_cast<size_t>(c)];
    for (int l = first; l < nlevels; ++l) {
      Grid root;
      internal::Correlate(planar[static_cast<size_t>(l)], comp.root, &root);
      if (root.size() == 0) continue;
      std::vector<Grid> responses(comp.parts.size()), messages(comp.parts.size());
      bool ok = true;
      for (size_t i = 0; i < comp.parts.size() && ok; ++i) {
        const int pl = l - comp.parts[i].level_offset;
        if (pl < 0) {
          ok = false;
          break;
        }
        internal::Correlate(planar[static_cast<size_t>(pl)], comp.parts[i].filter, &responses[i]);
        ok = responses[i].size() > 0;
        if (ok) messages[i] = SumProductMessage(responses[i], comp.parts[i].deformation, beta, options.box_passes);
      }
      if (!ok) continue;
      const int octave = l / std::max(1, pyramid.interval);
      const double bias = comp.bias + (octave < static_cast<int>(comp.octave_bias.size()) ? comp.octave_bias[static_cast<size_t>(octave)] : 0.0);
      for (int y = 0; y < root.rows(); ++y) {
        for (int x = 0; x < root.cols(); ++x) {
          double s = root(y, x) + bias;
          for (size_t i = 0; i < comp.parts.size() && std::isfinite(s); ++i) {
            const Eigen::Vector2i a = PartAnchor(comp.parts[i], x, y, pyramid.pad_x, pyramid.pad_y);
            const Grid& m = messages[i];
            s = (a.x() >= 0 && a.y() >= 0 && a.x() < m.cols() && a.y() < m.rows()) ? s + m(a.y(), a.x()) : kNegInf;
          }
          if (std::isfinite(s)) cells.push_back({c, l, x, y, s});
        }
      }
      part_responses[{c, l}] = std::move(responses);
    }
  }
  std::vector<Detection> out;
  if (cells.empty() || options.samples <= 0) return out;
  double top = kNegInf;
  for (const Cell& c : cells) top = std::max(top, c.score);
  std::vector<double> weights(cells.size());
  for (size_t i = 0; i < cells.size(); ++i) weights[i] = std::exp(beta * (cells[i].score - top));
  std::mt19937_64 rng(options.seed);
  std::discrete_distribution<size_t> pick(weights.begin(), weights.end());
  std::set<size_t> taken;
  const size_t want = std::min(static_cast<size_t>(options.samples), cells.size());
  for (int tries = 0; taken.size() < want && tries < 50 * options.samples; ++tries) {
    const size_t k = pick(rng);
    if (!taken.insert(k).second) continue;
    const Cell& cell = cells[k];
    const Component& comp = model.components[static_cast<size_t>(cell.comp)];
    Detection d;
    d.score = cell.score;
    d.component = cell.comp;
    d.level = cell.level;
    d.box = PyramidCellBox(pyramid, cell.level, cell.x, cell.y, comp.root.width, comp.root.height);
    const std::vector<Grid>& responses = part_responses[{cell.comp, cell.level}];
    for (size_t i = 0; i < comp.parts.size(); ++i) {
      // The part given the root: exp(beta (R(q) - def(anchor - q))) over the
      // part's map.
      const Part& part = comp.parts[i];
      const Grid& r = responses[i];
      const Eigen::Vector2i a = PartAnchor(part, cell.x, cell.y, pyramid.pad_x, pyramid.pad_y);
      std::vector<double> lw(static_cast<size_t>(r.size()));
      double ltop = kNegInf;
      for (int qy = 0; qy < r.rows(); ++qy) {
        for (int qx = 0; qx < r.cols(); ++qx) {
          const double tx = a.x() - qx, ty = a.y() - qy;
          const double v = beta * (r(qy, qx) - part.DeformationCost(tx, ty));
          lw[static_cast<size_t>(qy * r.cols() + qx)] = v;
          ltop = std::max(ltop, v);
        }
      }
      for (double& v : lw) v = std::exp(v - ltop);
      std::discrete_distribution<size_t> q(lw.begin(), lw.end());
      const size_t qi = q(rng);
      const int qx = static_cast<int>(qi % static_cast<size_t>(r.cols())), qy = static_cast<int>(qi / static_cast<size_t>(r.cols()));
      PartPlacement pp;
      pp.box = PyramidCellBox(pyramid, cell.level - part.level_offset, qx, qy, part.filter.width, part.filter.height);
      const double tx = a.x() - qx, ty = a.y() - qy;
      pp.score = r(qy, qx) - part.DeformationCost(tx, ty);
      d.parts.push_back(pp);
    }
    out.push_back(std::move(d));
  }
  std::sort(out.begin(), out.end(), [](const Detection& a, const Detection& b) { return a.score > b.score; });
  return out;
}

}  // namespace percept::recognition2d
