// BAL problems: text/bzip2 reading, writing, and a Ceres solve with BAL's
// own camera model (angle-axis, f, k1, k2; the camera looks down -z).
#include "percept/optim/bal.h"

#include <bzlib.h>
#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <spdlog/spdlog.h>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>

#include "ceres_common.h"
#include "percept/core/atomic_file.h"
#include "percept/core/parallel.h"
#include "percept/core/strings.h"

namespace percept::optim {
namespace {

// ---------------------------------------------------------------- reading

StatusOr<std::string> DecompressBzip2(const std::string& data,
                                      const std::string& name) {
  std::string out;
  out.resize(std::max<size_t>(data.size() * 4, 1 << 16));
  size_t produced = 0;
  size_t consumed = 0;  // bytes of `data` used by finished streams
  while (true) {
    bz_stream s{};
    if (BZ2_bzDecompressInit(&s, 0, 0) != BZ_OK) {
      return Internal(name + ": cannot initialise the bzip2 decoder");
    }
    s.next_in = const_cast<char*>(data.data() + consumed);
    s.avail_in = static_cast<unsigned>(data.size() - consumed);
    int ret = BZ_OK;
    while (true) {
      if (produced == out.size()) out.resize(out.size() * 2);
      s.next_out = out.data() + produced;
      s.avail_out = static_cast<unsigned>(
          std::min<size_t>(out.size() - produced, 1u << 30));
      const unsigned before_out = s.avail_out;
      ret = BZ2_bzDecompress(&s);
      produced += before_out - s.avail_out;
      const size_t at = data.size() - s.avail_in;
      if (ret == BZ_STREAM_END) break;
      if (ret != BZ_OK) {
        BZ2_bzDecompressEnd(&s);
        const char* what = ret == BZ_DATA_ERROR_MAGIC
                               ? "not bzip2 data (bad stream header)"
                           : ret == BZ_MEM_ERROR
                               ? "out of memory while decompressing"
                               : "corrupt bzip2 data (checksum or block error)";
        return ParseError(name + ": " + what + " near compressed byte " +
                          std::to_string(at));
      }
      if (s.avail_in == 0 && s.avail_out > 0) {
        BZ2_bzDecompressEnd(&s);
        return ParseError(
            name + ": truncated bzip2 stream: the file ends at byte " +
            std::to_string(data.size()) + " before the end-of-stream marker");
      }
    }
    consumed = data.size() - s.avail_in;
    BZ2_bzDecompressEnd(&s);
    // Concatenated streams (as pbzip2 writes) continue; anything else after
    // the end of the stream is an error.
    if (consumed == data.size()) break;
    if (data.compare(consumed, 3, "BZh") != 0) {
      return ParseError(
          name +
          ": unexpected data after the end of the bzip2 stream, at byte " +
          std::to_string(consumed));
    }
  }
  out.resize(produced);
  return out;
}

// Whitespace-separated tokens with their line numbers.
class Tokens {
 public:
  Tokens(std::string_view text, std::string name)
      : text_(text), name_(std::move(name)) {}

  bool Next(std::string_view* token) {
    while (pos_ < text_.size()) {
      const char c = text_[pos_];
      if (c == '\n') {
        ++line_;
      } else if (c != ' ' && c != '\t' && c != '\r' && c != '\f' && c != '\v') {
        break;
      }
      ++pos_;
    }
    if (pos_ >= text_.size()) return false;
    const size_t start = pos_;
    while (pos_ < text_.size()) {
      const char c = text_[pos_];
      if (c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' ||
          c == '\v')
        break;
      ++pos_;
    }
    *token = text_.substr(start, pos_ - start);
    return true;
  }

  Status Error(const std::string& what) const {
    return ParseError(name_ + ":" + std::to_string(line_) + ": " + what);
  }

  // `describe()` names the value for messages, e.g. "x of observation 3"; it
  // is only called on an error.
  template <typename Describe>
  Status Int(const Describe& describe, long long lo, long long hi,
             long long* value) {
    std::string_view tok;
    if (!Next(&tok))
      return Error("the file ends early: expected " + describe());
    long long v = 0;
    const auto [end, ec] =
        std::from_chars(tok.data(), tok.data() + tok.size(), v);
    if (ec != std::errc() || end != tok.data() + tok.size()) {
      return Error("expected an integer (" + describe() + "), got '" +
                   std::string(tok.substr(0, 40)) + "'");
    }
    if (v < lo || v > hi) {
      return Error(describe() + " = " + std::to_string(v) +
                   " is out of range [" + std::to_string(lo) + ", " +
                   std::to_string(hi) + "]");
    }
    *value = v;
    return Status::Ok();
  }

  template <typename Describe>
  Status Double(const Describe& describe, double* value) {
    std::string_view tok;
    if (!Next(&tok))
      return Error("the file ends early: expected " + describe());
    double v = 0;
    const auto [end, ec] =
        std::from_chars(tok.data(), tok.data() + tok.size(), v);
    if (ec != std::errc() || end != tok.data() + tok.size()) {
      return Error("expected a number (" + describe() + "), got '" +
                   std::string(tok.substr(0, 40)) + "'");
    }
    if (!std::isfinite(v))
      return Error(describe() + " is not finite: '" + std::string(tok) + "'");
    *value = v;
    return Status::Ok();
  }

 private:
  std::string_view text_;
  std::string name_;
  size_t pos_ = 0;
  int line_ = 1;
};

const char* const kCameraParamNames[9] = {"r1", "r2", "r3", "t1", "t2",
                                          "t3", "f",  "k1", "k2"};

// ---------------------------------------------------------------- solving

// BAL's reprojection residual, predicted - observed.
template <typename T>
bool BalResidual(const T* camera, const T* point, double obs_x, double obs_y,
                 T* residual) {
  T p[3];
  ceres::AngleAxisRotatePoint(camera, point, p);
  p[0] += camera[3];
  p[1] += camera[4];
  p[2] += camera[5];
  if (p[2] == T(0)) return false;
  const T x = -p[0] / p[2];
  const T y = -p[1] / p[2];
  const T r2 = x * x + y * y;
  const T scale = camera[6] * (T(1) + r2 * (camera[7] + camera[8] * r2));
  residual[0] = scale * x - T(obs_x);
  residual[1] = scale * y - T(obs_y);
  return true;
}

class BalCost {
 public:
  explicit BalCost(const Eigen::Vector2d& xy) : x_(xy.x()), y_(xy.y()) {}
  template <typename T>
  bool operator()(const T* camera, const T* point, T* residual) const {
    return BalResidual(camera, point, x_, y_, residual);
  }

 private:
  double x_, y_;
};

}  // namespace

bool BalProject(const std::array<double, 9>& camera,
                const Eigen::Vector3d& point, Eigen::Vector2d* pixel) {
  double r[2];
  if (!BalResidual(camera.data(), point.data(), 0.0, 0.0, r)) return false;
  *pixel = Eigen::Vector2d(r[0], r[1]);
  return true;
}

double BalRmsPx(const BalProblem& problem) {
  double sum = 0;
  size_t n = 0;
  for (const BalObservation& o : problem.observations) {
    Eigen::Vector2d px;
    if (!BalProject(problem.cameras[o.camera], problem.points[o.point], &px))
      continue;
    sum += (px - o.xy).squaredNorm();
    ++n;
  }
  return n == 0 ? 0.0 : std::sqrt(sum / static_cast<double>(n));
}

StatusOr<BalProblem> ParseBalProblem(std::string_view text,
                                     const std::string& name) {
  Tokens tok(text, name);
  const long long max_count = std::numeric_limits<int>::max();
  long long nc = 0, np = 0, no = 0;
  PERCEPT_RETURN_IF_ERROR(
      tok.Int([] { return std::string("the number of cameras (header)"); }, 1,
              max_count, &nc));
  PERCEPT_RETURN_IF_ERROR(
      tok.Int([] { return std::string("the number of points (header)"); }, 1,
              max_count, &np));
  PERCEPT_RETURN_IF_ERROR(
      tok.Int([] { return std::string("the number of observations (header)"); },
              1, max_count, &no));
  // A header promising more than the file can hold (an observation takes at
  // least 8 bytes, "0 0 0 0\n", a camera 18, a point 6) is reported where
  // the data runs out; storage grows with what is read, never with what the
  // header claims.
  BalProblem p;
  const size_t budget = text.size() / 6 + 1;
  p.observations.reserve(std::min<size_t>(static_cast<size_t>(no), budget));
  p.cameras.reserve(std::min<size_t>(static_cast<size_t>(nc), budget));
  p.points.reserve(std::min<size_t>(static_cast<size_t>(np), budget));
  for (long long i = 0; i < no; ++i) {
    BalObservation& o = p.observations.emplace_back();
    auto of = [i, no](const char* what) {
      return [=] {
        return std::string(what) + " of observation " + std::to_string(i) +
               " (of " + std::to_string(no) + ")";
      };
    };
    long long c = 0, q = 0;
    PERCEPT_RETURN_IF_ERROR(tok.Int(of("the camera index"), 0, nc - 1, &c));
    PERCEPT_RETURN_IF_ERROR(tok.Int(of("the point index"), 0, np - 1, &q));
    PERCEPT_RETURN_IF_ERROR(tok.Double(of("x"), &o.xy.x()));
    PERCEPT_RETURN_IF_ERROR(tok.Double(of("y"), &o.xy.y()));
    o.camera = static_cast<int>(c);
    o.point = static_cast<int>(q);
  }
  for (long long i = 0; i < nc; ++i) {
    p.cameras.emplace_back();
    for (int k = 0; k < 9; ++k) {
      auto describe = [=] {
        return std::string(kCameraParamNames[k]) + " of camera " +
               std::to_string(i) + " (of " + std::to_string(nc) + ")";
      };
      PERCEPT_RETURN_IF_ERROR(
          tok.Double(describe, &p.cameras.back()[static_cast<size_t>(k)]));
    }
  }
  for (long long i = 0; i < np; ++i) {
    p.points.emplace_back();
    for (int k = 0; k < 3; ++k) {
      auto describe = [=] {
        return std::string(1, "XYZ"[k]) + " of point " + std::to_string(i) +
               " (of " + std::to_string(np) + ")";
      };
      PERCEPT_RETURN_IF_ERROR(tok.Double(describe, &p.points.back()[k]));
    }
  }
  std::string_view extra;
  if (tok.Next(&extra)) {
    return tok.Error("unexpected data after the last point: '" +
                     std::string(extra.substr(0, 40)) + "'");
  }
  return p;
}

StatusOr<BalProblem> ReadBalProblem(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(std::string data, ReadFile(path));
  if (data.compare(0, 3, "BZh") == 0) {
    PERCEPT_ASSIGN_OR_RETURN(data, DecompressBzip2(data, path));
  } else if (EndsWith(path, ".bz2")) {
    return ParseError(
        path +
        ": not bzip2 data (no 'BZh' header) although the name ends in .bz2");
  }
  if (data.empty())
    return ParseError(path + ":1: the file is empty; expected a BAL header");
  return ParseBalProblem(data, path);
}

std::string BalProblemText(const BalProblem& p) {
  std::string out;
  out.reserve(p.observations.size() * 48 + p.cameras.size() * 9 * 25 +
              p.points.size() * 3 * 25);
  out += std::to_string(p.cameras.size()) + " " +
         std::to_string(p.points.size()) + " " +
         std::to_string(p.observations.size()) + "\n";
  for (const BalObservation& o : p.observations) {
    out += std::to_string(o.camera) + " " + std::to_string(o.point) + " " +
           FormatDouble17(o.xy.x()) + " " + FormatDouble17(o.xy.y()) + "\n";
  }
  for (const auto& c : p.cameras) {
    for (double v : c) out += FormatDouble17(v) + "\n";
  }
  for (const Eigen::Vector3d& x : p.points) {
    for (int k = 0; k < 3; ++k) out += FormatDouble17(x[k]) + "\n";
  }
  return out;
}

Status WriteBalProblem(const BalProblem& problem, const std::string& path) {
  return WriteFileAtomic(path, BalProblemText(problem));
}

StatusOr<BundleAdjustmentReport> SolveBalProblem(
    BalProblem* p, const BundleAdjustmentOptions& options) {
  if (p == nullptr) return InvalidArgument("BAL: no problem given");
  PERCEPT_RETURN_IF_ERROR(options.Check());
  if (p->observations.empty())
    return FailedPrecondition("BAL: the problem has no observations");
  for (size_t i = 0; i < p->observations.size(); ++i) {
    const BalObservation& o = p->observations[i];
    if (o.camera < 0 || static_cast<size_t>(o.camera) >= p->cameras.size() ||
        o.point < 0 || static_cast<size_t>(o.point) >= p->points.size()) {
      return InvalidArgument("BAL: observation " + std::to_string(i) +
                             " names camera " + std::to_string(o.camera) +
                             " / point " + std::to_string(o.point) +
                             ", out of range");
    }
  }

  ceres::Problem problem;
  // Owned here until the first residual block hands it to the problem.
  std::unique_ptr<ceres::LossFunction> loss_owner(
      internal::MakeLoss(options.loss, options.loss_scale));
  ceres::LossFunction* loss = loss_owner.get();
  std::vector<bool> camera_used(p->cameras.size(), false),
      point_used(p->points.size(), false);
  BundleAdjustmentReport report;
  for (const BalObservation& o : p->observations) {
    Eigen::Vector2d px;
    if (!BalProject(p->cameras[o.camera], p->points[o.point], &px) ||
        !px.allFinite()) {
      ++report.num_skipped_behind;
      continue;
    }
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<BalCost, 2, 9, 3>(new BalCost(o.xy)),
        loss, p->cameras[o.camera].data(), p->points[o.point].data());
    loss_owner
        .release();  // the problem owns it now (releasing again is a no-op)
    camera_used[o.camera] = true;
    point_used[o.point] = true;
    ++report.num_residuals;
  }
  if (report.num_residuals == 0) {
    return FailedPrecondition(
        "BAL: no observation can be projected (all at P.z == 0)");
  }
  // Camera parameters held fixed: 0-5 extrinsics, 6 focal length, 7-8 k1 k2.
  std::vector<int> held;
  for (int k = 0; k < 9; ++k) {
    const bool refine = k < 6 ? options.refine_extrinsics
                              : (k == 6 ? options.refine_focal_length
                                        : options.refine_extra_params);
    if (!refine) held.push_back(k);
  }
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  bool cameras_free = false;
  for (size_t i = 0; i < p->cameras.size(); ++i) {
    if (!camera_used[i]) continue;
    ++report.num_images;
    double* c = p->cameras[i].data();
    if (held.size() == 9) {
      problem.SetParameterBlockConstant(c);
      continue;
    }
    if (!held.empty())
      problem.SetManifold(c, new ceres::SubsetManifold(9, held));
    ordering->AddElementToGroup(c, 1);
    cameras_free = true;
  }
  for (size_t j = 0; j < p->points.size(); ++j) {
    if (!point_used[j]) continue;
    ++report.num_points;
    ordering->AddElementToGroup(p->points[j].data(), 0);
  }

  const internal::SolverChoice choice =
      internal::ChooseSolver(options.solver, report.num_images, cameras_free);
  const int threads = ResolveThreads(options.num_threads, report.num_residuals);
  internal::ProgressCallback callback("BAL", options.cancelled);
  ceres::Solver::Options so =
      internal::MakeSolverOptions(options, choice, threads, &callback);
  if (cameras_free) so.linear_solver_ordering = ordering;
  std::string why;
  if (!so.IsValid(&why)) return Internal("BAL: Ceres options: " + why);

  report.solver = choice.name;
  report.num_threads = threads;
  report.initial_rms_px = BalRmsPx(*p);
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  if (callback.was_cancelled()) return Cancelled("BAL solve interrupted");
  internal::FillReport(summary, &report);
  report.final_rms_px = BalRmsPx(*p);
  spdlog::debug("BAL: cost {:.6e} -> {:.6e}, {} iterations, {:.3f} s, {}",
                report.initial_cost, report.final_cost, report.iterations,
                report.time_s, report.solver);
  return report;
}

}  // namespace percept::optim
