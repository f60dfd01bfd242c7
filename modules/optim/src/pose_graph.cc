// 3D pose graphs: g2o / iSAM text I/O, and the Ceres optimisation with
// robust losses or switchable constraints on loop closures.
#include "percept/optim/pose_graph.h"

#include <ceres/ceres.h>
#include <spdlog/spdlog.h>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <numeric>
#include <string_view>
#include <unordered_map>
#include <utility>

#include "ceres_common.h"
#include "percept/core/atomic_file.h"
#include "percept/core/parallel.h"
#include "percept/core/strings.h"

namespace percept::optim {

std::optional<size_t> PoseGraph::FindVertex(int64_t id) const {
  for (size_t i = 0; i < vertices.size(); ++i) {
    if (vertices[i].id == id) return i;
  }
  return std::nullopt;
}

bool IsLoopClosure(int64_t from, int64_t to) {
  // Written without overflow for the extremes of int64.
  return !((from < std::numeric_limits<int64_t>::max() && to == from + 1) ||
           (to < std::numeric_limits<int64_t>::max() && from == to + 1));
}

namespace {

constexpr double kQuaternionNormTolerance = 1e-3;

// Normalises q unless it is already unit within rounding, so that writing
// and reading a unit quaternion gives back the same doubles.
Eigen::Quaterniond NormalisedIfNeeded(const Eigen::Quaterniond& q) {
  if (std::abs(q.squaredNorm() - 1.0) > 1e-14) return q.normalized();
  return q;
}

bool IsPositiveDefinite(const Matrix6d& m) {
  if (!m.allFinite()) return false;
  const Eigen::LLT<Matrix6d> llt(m);
  return llt.info() == Eigen::Success;
}

std::string EdgeName(size_t index, const PoseGraphEdge& e) {
  return "edge " + std::to_string(index) + " (" + std::to_string(e.from) +
         " -> " + std::to_string(e.to) + ")";
}

}  // namespace

Status CheckPoseGraph(const PoseGraph& graph) {
  std::unordered_map<int64_t, size_t> index;
  for (size_t i = 0; i < graph.vertices.size(); ++i) {
    const PoseGraphVertex& v = graph.vertices[i];
    const std::string name =
        "vertex " + std::to_string(i) + " (id " + std::to_string(v.id) + ")";
    if (!index.emplace(v.id, i).second) {
      return InvalidArgument(name + ": duplicate id, also vertex " +
                             std::to_string(index[v.id]));
    }
    if (!v.world_from_node.rotation.coeffs().allFinite() ||
        !v.world_from_node.translation.allFinite()) {
      return InvalidArgument(name + ": non-finite pose");
    }
    const double n = v.world_from_node.rotation.norm();
    if (std::abs(n - 1.0) > kQuaternionNormTolerance) {
      return InvalidArgument(name + ": quaternion norm " + FormatDouble17(n) +
                             ", expected 1 within 1e-3");
    }
  }
  for (size_t i = 0; i < graph.edges.size(); ++i) {
    const PoseGraphEdge& e = graph.edges[i];
    const std::string name = EdgeName(i, e);
    if (!index.count(e.from)) {
      return InvalidArgument(name + ": unknown vertex " +
                             std::to_string(e.from));
    }
    if (!index.count(e.to)) {
      return InvalidArgument(name + ": unknown vertex " + std::to_string(e.to));
    }
    if (e.from == e.to) {
      return InvalidArgument(name + ": joins a vertex to itself");
    }
    if (!e.measurement.rotation.coeffs().allFinite() ||
        !e.measurement.translation.allFinite()) {
      return InvalidArgument(name + ": non-finite measurement");
    }
    const double n = e.measurement.rotation.norm();
    if (std::abs(n - 1.0) > kQuaternionNormTolerance) {
      return InvalidArgument(name + ": measurement quaternion norm " +
                             FormatDouble17(n) + ", expected 1 within 1e-3");
    }
    const double scale = e.information.cwiseAbs().maxCoeff();
    if (!e.information.allFinite() ||
        (e.information - e.information.transpose()).cwiseAbs().maxCoeff() >
            1e-9 * scale) {
      return InvalidArgument(
          name + ": information matrix is not finite and symmetric");
    }
    if (!IsPositiveDefinite(e.information)) {
      return InvalidArgument(name +
                             ": information matrix is not positive definite");
    }
  }
  return Status::Ok();
}

// ------------------------------------------------------------------ reading

namespace {

struct Token {
  std::string_view text;
  size_t col = 0;  // 1-based
};

// One line of the file, split at whitespace, with positions for errors.
class Line {
 public:
  Line(const std::string& path, size_t number, std::string_view text)
      : path_(path), number_(number), text_(text) {
    size_t i = 0;
    while (i < text.size()) {
      while (i < text.size() &&
             std::isspace(static_cast<unsigned char>(text[i])))
        ++i;
      if (i >= text.size()) break;
      const size_t start = i;
      while (i < text.size() &&
             !std::isspace(static_cast<unsigned char>(text[i])))
        ++i;
      tokens_.push_back({text.substr(start, i - start), start + 1});
    }
  }

  const std::vector<Token>& tokens() const { return tokens_; }
  size_t number() const { return number_; }

  std::string Where(size_t col) const {
    return path_ + ":" + std::to_string(number_) + ":" + std::to_string(col);
  }
  size_t Col(size_t field) const {
    return field < tokens_.size() ? tokens_[field].col : text_.size() + 1;
  }
  Status Error(size_t field, const std::string& what) const {
    return ParseError(Where(Col(field)) + ": " + what);
  }

  // Field `field` (0 = the tag) as a finite double; `name` for messages.
  StatusOr<double> Double(size_t field, const std::string& name,
                          const std::string& record) const {
    if (field >= tokens_.size()) {
      return Error(field, "expected " + name + " (field " +
                              std::to_string(field) + " of " + record +
                              "), found the end of the line");
    }
    std::string_view s = tokens_[field].text;
    if (s.size() > 1 && s[0] == '+') s.remove_prefix(1);
    double v = 0;
    const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec != std::errc() || ptr != s.data() + s.size()) {
      return Error(field, "expected a number for " + name + " of " + record +
                              ", found '" + std::string(tokens_[field].text) +
                              "'");
    }
    if (!std::isfinite(v)) {
      return Error(field, "expected a finite number for " + name + " of " +
                              record + ", found '" +
                              std::string(tokens_[field].text) + "'");
    }
    return v;
  }

  StatusOr<int64_t> Id(size_t field, const std::string& name,
                       const std::string& record) const {
    if (field >= tokens_.size()) {
      return Error(field, "expected " + name + " (field " +
                              std::to_string(field) + " of " + record +
                              "), found the end of the line");
    }
    const std::string_view s = tokens_[field].text;
    int64_t v = 0;
    const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec != std::errc() || ptr != s.data() + s.size()) {
      return Error(field, "expected an integer vertex id for " + name + " of " +
                              record + ", found '" + std::string(s) + "'");
    }
    return v;
  }

  Status ExpectFieldCount(size_t count, const std::string& record) const {
    if (tokens_.size() > count) {
      return Error(count,
                   "unexpected field '" + std::string(tokens_[count].text) +
                       "': " + record + " has " + std::to_string(count - 1) +
                       " numbers after its tag");
    }
    return Status::Ok();
  }

 private:
  const std::string& path_;
  size_t number_;
  std::string_view text_;
  std::vector<Token> tokens_;
};

// Where an entity came from, for errors found after the whole file is read.
struct Origin {
  size_t line = 0;
  size_t from_col = 0, to_col = 0;
};

// Reads fields [first, first+7) as x y z qx qy qz qw.
StatusOr<Rigid3> ParseQuatPose(const Line& line, size_t first,
                               const std::string& record) {
  static const char* kNames[7] = {"x", "y", "z", "qx", "qy", "qz", "qw"};
  double v[7];
  for (size_t k = 0; k < 7; ++k) {
    PERCEPT_ASSIGN_OR_RETURN(v[k], line.Double(first + k, kNames[k], record));
  }
  const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
  const double n = q.norm();
  if (std::abs(n - 1.0) > kQuaternionNormTolerance) {
    return line.Error(first + 3, "quaternion (qx qy qz qw) has norm " +
                                     FormatDouble17(n) +
                                     "; expected a unit quaternion (norm 1 "
                                     "within 1e-3)");
  }
  return Rigid3(NormalisedIfNeeded(q), Eigen::Vector3d(v[0], v[1], v[2]));
}

// Reads fields [first, first+6) as x y z roll pitch yaw,
// R = Rz(yaw) Ry(pitch) Rx(roll).
StatusOr<Rigid3> ParseEulerPose(const Line& line, size_t first,
                                const std::string& record) {
  static const char* kNames[6] = {"x", "y", "z", "roll", "pitch", "yaw"};
  double v[6];
  for (size_t k = 0; k < 6; ++k) {
    PERCEPT_ASSIGN_OR_RETURN(v[k], line.Double(first + k, kNames[k], record));
  }
  const Eigen::Quaterniond q =
      Eigen::AngleAxisd(v[5], Eigen::Vector3d::UnitZ()) *
      Eigen::AngleAxisd(v[4], Eigen::Vector3d::UnitY()) *
      Eigen::AngleAxisd(v[3], Eigen::Vector3d::UnitX());
  return Rigid3(q.normalized(), Eigen::Vector3d(v[0], v[1], v[2]));
}

// Reads the 21 upper-triangular entries starting at `first` into an upper
// triangular matrix.
StatusOr<Matrix6d> ParseUpperTriangle(const Line& line, size_t first,
                                      const std::string& record,
                                      const char* letter) {
  Matrix6d m = Matrix6d::Zero();
  size_t field = first;
  for (int r = 0; r < 6; ++r) {
    for (int c = r; c < 6; ++c, ++field) {
      const std::string name = std::string("information entry ") + letter +
                               std::to_string(r + 1) + std::to_string(c + 1);
      PERCEPT_ASSIGN_OR_RETURN(m(r, c), line.Double(field, name, record));
    }
  }
  return m;
}

Matrix6d Symmetrised(const Matrix6d& upper) {
  Matrix6d m = upper;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < r; ++c) m(r, c) = upper(c, r);
  }
  return m;
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front())))
    s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back())))
    s.remove_suffix(1);
  return s;
}

constexpr std::string_view kLabelPrefix = "# label:";

}  // namespace

StatusOr<PoseGraph> ReadPoseGraph(const std::string& path,
                                  const ReadPoseGraphOptions& options) {
  PERCEPT_ASSIGN_OR_RETURN(const std::string text, ReadFile(path));
  PoseGraph graph;
  std::vector<Origin> vertex_origin, edge_origin;
  std::unordered_map<int64_t, size_t> vertex_index;
  struct Fix {
    int64_t id;
    size_t line, col;
  };
  std::vector<Fix> fixes;
  std::string pending_label;

  size_t pos = 0, number = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    std::string_view raw(text.data() + pos, end - pos);
    pos = end + 1;
    ++number;
    if (!raw.empty() && raw.back() == '\r') raw.remove_suffix(1);
    const std::string_view trimmed = Trim(raw);
    if (trimmed.empty()) continue;
    if (trimmed.front() == '#') {
      if (trimmed.substr(0, kLabelPrefix.size()) == kLabelPrefix) {
        pending_label = std::string(Trim(trimmed.substr(kLabelPrefix.size())));
      }
      continue;
    }
    const Line line(path, number, raw);
    const std::string tag(line.tokens()[0].text);
    std::string label;
    std::swap(label, pending_label);  // a label applies to the next record

    if (tag == "VERTEX_SE3:QUAT" || tag == "VERTEX3") {
      const bool quat = tag == "VERTEX_SE3:QUAT";
      PoseGraphVertex v;
      PERCEPT_ASSIGN_OR_RETURN(v.id, line.Id(1, "id", tag));
      if (quat) {
        PERCEPT_ASSIGN_OR_RETURN(v.world_from_node,
                                 ParseQuatPose(line, 2, tag));
        PERCEPT_RETURN_IF_ERROR(line.ExpectFieldCount(9, tag));
      } else {
        PERCEPT_ASSIGN_OR_RETURN(v.world_from_node,
                                 ParseEulerPose(line, 2, tag));
        PERCEPT_RETURN_IF_ERROR(line.ExpectFieldCount(8, tag));
      }
      const auto [it, inserted] =
          vertex_index.emplace(v.id, graph.vertices.size());
      if (!inserted) {
        return line.Error(
            1, "duplicate vertex id " + std::to_string(v.id) +
                   " (first defined on line " +
                   std::to_string(vertex_origin[it->second].line) + ")");
      }
      graph.vertices.push_back(v);
      vertex_origin.push_back({line.number(), line.Col(1), line.Col(1)});
    } else if (tag == "EDGE_SE3:QUAT" || tag == "EDGE3") {
      const bool quat = tag == "EDGE_SE3:QUAT";
      PoseGraphEdge e;
      PERCEPT_ASSIGN_OR_RETURN(e.from, line.Id(1, "from id", tag));
      PERCEPT_ASSIGN_OR_RETURN(e.to, line.Id(2, "to id", tag));
      if (e.from == e.to) {
        return line.Error(2, "edge joins vertex " + std::to_string(e.from) +
                                 " to itself; expected two different ids");
      }
      const size_t info_field = quat ? 10 : 9;
      if (quat) {
        PERCEPT_ASSIGN_OR_RETURN(e.measurement, ParseQuatPose(line, 3, tag));
      } else {
        PERCEPT_ASSIGN_OR_RETURN(e.measurement, ParseEulerPose(line, 3, tag));
      }
      const bool sqrt_info = !quat && options.edge3_information ==
                                          Edge3Information::kSqrtInformation;
      PERCEPT_ASSIGN_OR_RETURN(
          const Matrix6d upper,
          ParseUpperTriangle(line, info_field, tag, sqrt_info ? "R" : "I"));
      PERCEPT_RETURN_IF_ERROR(line.ExpectFieldCount(info_field + 21, tag));
      e.information =
          sqrt_info ? Matrix6d(upper.transpose() * upper) : Symmetrised(upper);
      if (!IsPositiveDefinite(e.information)) {
        return line.Error(
            info_field,
            sqrt_info ? "the square-root information matrix (21 upper-"
                        "triangular entries) is singular; expected R with a "
                        "non-zero diagonal"
                      : "the information matrix (21 upper-triangular "
                        "entries) is not positive definite");
      }
      e.loop_closure = IsLoopClosure(e.from, e.to);
      e.label = std::move(label);
      graph.edges.push_back(std::move(e));
      edge_origin.push_back({line.number(), line.Col(1), line.Col(2)});
    } else if (tag == "FIX") {
      if (line.tokens().size() < 2) {
        return line.Error(1, "expected at least one vertex id after FIX");
      }
      for (size_t f = 1; f < line.tokens().size(); ++f) {
        PERCEPT_ASSIGN_OR_RETURN(const int64_t id, line.Id(f, "id", tag));
        fixes.push_back({id, line.number(), line.Col(f)});
      }
    } else {
      return line.Error(0, "unsupported record '" + tag +
                               "'; expected VERTEX_SE3:QUAT, EDGE_SE3:QUAT, "
                               "FIX, VERTEX3 or EDGE3");
    }
  }

  auto where = [&](size_t line, size_t col) {
    return path + ":" + std::to_string(line) + ":" + std::to_string(col);
  };
  if (graph.vertices.empty() && graph.edges.empty()) {
    return ParseError(path +
                      ": no pose-graph records; expected VERTEX_SE3:QUAT / "
                      "EDGE_SE3:QUAT or VERTEX3 / EDGE3 lines");
  }

  if (graph.vertices.empty()) {
    // Initial poses by chaining odometry i -> i+1.
    std::map<int64_t, size_t> first_mention;  // id -> edge index
    std::map<std::pair<int64_t, int64_t>, size_t> by_pair;
    for (size_t i = 0; i < graph.edges.size(); ++i) {
      const PoseGraphEdge& e = graph.edges[i];
      first_mention.emplace(e.from, i);
      first_mention.emplace(e.to, i);
      by_pair.emplace(std::make_pair(e.from, e.to), i);
    }
    const int64_t first_id = first_mention.begin()->first;
    graph.vertices.push_back({first_id, Rigid3(), false});
    vertex_index[first_id] = 0;
    for (auto it = std::next(first_mention.begin()); it != first_mention.end();
         ++it) {
      const int64_t id = it->first;
      const PoseGraphVertex& prev = graph.vertices.back();
      Rigid3 pose;
      auto forward = by_pair.find({prev.id, id});
      auto backward = by_pair.find({id, prev.id});
      if (id == prev.id + 1 && forward != by_pair.end()) {
        pose = prev.world_from_node * graph.edges[forward->second].measurement;
      } else if (id == prev.id + 1 && backward != by_pair.end()) {
        pose = prev.world_from_node *
               graph.edges[backward->second].measurement.Inverse();
      } else {
        const Origin& o = edge_origin[it->second];
        const bool is_from = graph.edges[it->second].from == id;
        return ParseError(
            where(o.line, is_from ? o.from_col : o.to_col) +
            ": the file has no vertex lines, so initial poses come from "
            "chaining odometry edges i -> i+1, but vertex " +
            std::to_string(id) + " has no edge to or from vertex " +
            std::to_string(id - 1) +
            "; expected consecutive ids joined by odometry edges (or vertex "
            "lines)");
      }
      pose.rotation.normalize();
      vertex_index[id] = graph.vertices.size();
      graph.vertices.push_back({id, pose, false});
    }
  } else {
    for (size_t i = 0; i < graph.edges.size(); ++i) {
      const PoseGraphEdge& e = graph.edges[i];
      const Origin& o = edge_origin[i];
      if (!vertex_index.count(e.from)) {
        return ParseError(
            where(o.line, o.from_col) + ": edge from unknown vertex " +
            std::to_string(e.from) + "; expected the id of a VERTEX line");
      }
      if (!vertex_index.count(e.to)) {
        return ParseError(where(o.line, o.to_col) +
                          ": edge to unknown vertex " + std::to_string(e.to) +
                          "; expected the id of a VERTEX line");
      }
    }
  }
  for (const Fix& f : fixes) {
    auto it = vertex_index.find(f.id);
    if (it == vertex_index.end()) {
      return ParseError(where(f.line, f.col) + ": FIX names unknown vertex " +
                        std::to_string(f.id) + "; expected the id of a vertex");
    }
    graph.vertices[it->second].fixed = true;
  }
  return graph;
}

// ------------------------------------------------------------------ writing

Status WritePoseGraph(const std::string& path, const PoseGraph& graph) {
  PERCEPT_RETURN_IF_ERROR(CheckPoseGraph(graph));
  std::string out;
  out.reserve(graph.vertices.size() * 160 + graph.edges.size() * 600);
  auto append_pose = [&out](const Rigid3& p) {
    const Eigen::Quaterniond& q = p.rotation;
    for (double v : {p.translation.x(), p.translation.y(), p.translation.z(),
                     q.x(), q.y(), q.z(), q.w()}) {
      out += ' ';
      out += FormatDouble17(v);
    }
  };
  for (const PoseGraphVertex& v : graph.vertices) {
    out += "VERTEX_SE3:QUAT " + std::to_string(v.id);
    append_pose(v.world_from_node);
    out += '\n';
  }
  for (const PoseGraphVertex& v : graph.vertices) {
    if (v.fixed) out += "FIX " + std::to_string(v.id) + "\n";
  }
  for (const PoseGraphEdge& e : graph.edges) {
    if (!e.label.empty()) {
      std::string label = e.label;
      std::replace(label.begin(), label.end(), '\n', ' ');
      std::replace(label.begin(), label.end(), '\r', ' ');
      out += std::string(kLabelPrefix) + " " + std::string(Trim(label)) + "\n";
    }
    out +=
        "EDGE_SE3:QUAT " + std::to_string(e.from) + " " + std::to_string(e.to);
    append_pose(e.measurement);
    for (int r = 0; r < 6; ++r) {
      for (int c = r; c < 6; ++c) {
        out += ' ';
        out += FormatDouble17(e.information(r, c));
      }
    }
    out += '\n';
  }
  return WriteFileAtomic(path, out);
}

// ------------------------------------------------------------- optimisation

const char* LoopClosureRobustnessName(LoopClosureRobustness r) {
  switch (r) {
    case LoopClosureRobustness::kNone:
      return "none";
    case LoopClosureRobustness::kHuber:
      return "huber";
    case LoopClosureRobustness::kCauchy:
      return "cauchy";
    case LoopClosureRobustness::kSwitchable:
      return "switchable";
  }
  return "?";
}

std::optional<LoopClosureRobustness> LoopClosureRobustnessFromName(
    const std::string& name) {
  for (auto r :
       {LoopClosureRobustness::kNone, LoopClosureRobustness::kHuber,
        LoopClosureRobustness::kCauchy, LoopClosureRobustness::kSwitchable}) {
    if (name == LoopClosureRobustnessName(r)) return r;
  }
  return std::nullopt;
}

Status PoseGraphOptions::Check() const {
  if (max_iterations < 0) {
    return InvalidArgument("pose graph: max_iterations must be >= 0, got " +
                           std::to_string(max_iterations));
  }
  if (num_threads < 0) {
    return InvalidArgument(
        "pose graph: num_threads must be >= 0 (0 = all "
        "cores), got " +
        std::to_string(num_threads));
  }
  const std::pair<const char*, double> tolerances[] = {
      {"function_tolerance", function_tolerance},
      {"gradient_tolerance", gradient_tolerance},
      {"parameter_tolerance", parameter_tolerance}};
  for (const auto& [name, value] : tolerances) {
    if (!std::isfinite(value) || value < 0) {
      return InvalidArgument(std::string("pose graph: ") + name +
                             " must be finite and >= 0, got " +
                             FormatDouble17(value));
    }
  }
  if (!std::isfinite(loss_scale) || !(loss_scale > 0)) {
    return InvalidArgument(
        "pose graph: loss_scale must be finite and > 0, got " +
        FormatDouble17(loss_scale));
  }
  if (!std::isfinite(switch_prior_sigma) || !(switch_prior_sigma > 0)) {
    return InvalidArgument(
        "pose graph: switch_prior_sigma must be finite and > 0, got " +
        FormatDouble17(switch_prior_sigma));
  }
  switch (loop_closure_robustness) {
    case LoopClosureRobustness::kNone:
    case LoopClosureRobustness::kHuber:
    case LoopClosureRobustness::kCauchy:
    case LoopClosureRobustness::kSwitchable:
      return Status::Ok();
  }
  return InvalidArgument(
      "pose graph: loop_closure_robustness out of range; expected none, "
      "huber, cauchy or switchable");
}

namespace {

// Whitened error of one edge: sqrt_info * [t; 2 vec(q)] of
// meas^-1 * (T_a^-1 T_b), with q taken with w >= 0.
class EdgeError {
 public:
  EdgeError(const Rigid3& measurement, const Matrix6d& sqrt_information)
      : meas_inv_(measurement.Inverse()), sqrt_information_(sqrt_information) {}

  template <typename T>
  void Evaluate(const T* qa, const T* ta, const T* qb, const T* tb,
                T* r) const {
    using Quat = Eigen::Quaternion<T>;
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Quat> q_a(qa), q_b(qb);
    const Eigen::Map<const Vec3> t_a(ta), t_b(tb);
    const Quat qa_inv = q_a.conjugate();
    const Quat q_ab = qa_inv * q_b;
    const Vec3 t_ab = qa_inv * (t_b - t_a);
    const Quat qm_inv = meas_inv_.rotation.template cast<T>();
    Quat q_err = qm_inv * q_ab;
    const Vec3 t_err = qm_inv * t_ab + meas_inv_.translation.template cast<T>();
    if (q_err.w() < T(0)) q_err.coeffs() = -q_err.coeffs();
    Eigen::Matrix<T, 6, 1> e;
    e.template head<3>() = t_err;
    e.template tail<3>() = T(2) * q_err.vec();
    Eigen::Map<Eigen::Matrix<T, 6, 1>> res(r);
    res = sqrt_information_.template cast<T>() * e;
  }

 private:
  Rigid3 meas_inv_;
  Matrix6d sqrt_information_;
};

struct EdgeCost {
  explicit EdgeCost(EdgeError e) : error(std::move(e)) {}
  template <typename T>
  bool operator()(const T* qa, const T* ta, const T* qb, const T* tb,
                  T* r) const {
    error.Evaluate(qa, ta, qb, tb, r);
    return true;
  }
  EdgeError error;
};

struct SwitchedEdgeCost {
  explicit SwitchedEdgeCost(EdgeError e) : error(std::move(e)) {}
  template <typename T>
  bool operator()(const T* qa, const T* ta, const T* qb, const T* tb,
                  const T* s, T* r) const {
    error.Evaluate(qa, ta, qb, tb, r);
    for (int k = 0; k < 6; ++k) r[k] *= s[0];
    return true;
  }
  EdgeError error;
};

// (1 - s) / sigma.
class SwitchPrior : public ceres::SizedCostFunction<1, 1> {
 public:
  explicit SwitchPrior(double sigma) : inv_sigma_(1.0 / sigma) {}
  bool Evaluate(double const* const* p, double* r,
                double** jac) const override {
    r[0] = (1.0 - p[0][0]) * inv_sigma_;
    if (jac != nullptr && jac[0] != nullptr) jac[0][0] = -inv_sigma_;
    return true;
  }

 private:
  double inv_sigma_;
};

Matrix6d SqrtInformation(const Matrix6d& information) {
  const Eigen::LLT<Matrix6d> llt(information);
  return llt.matrixU();  // U^T U = information
}

double WhitenedResidual(const EdgeError& error, const Rigid3& a,
                        const Rigid3& b) {
  const Eigen::Quaterniond qa = a.rotation.normalized(),
                           qb = b.rotation.normalized();
  double r[6];
  error.Evaluate(qa.coeffs().data(), a.translation.data(), qb.coeffs().data(),
                 b.translation.data(), r);
  return Eigen::Map<Eigen::Matrix<double, 6, 1>>(r).norm();
}

// Union-find over vertex indices.
class Components {
 public:
  explicit Components(size_t n) : parent_(n) {
    std::iota(parent_.begin(), parent_.end(), size_t{0});
  }
  size_t Find(size_t i) {
    while (parent_[i] != i) i = parent_[i] = parent_[parent_[i]];
    return i;
  }
  void Join(size_t a, size_t b) { parent_[Find(a)] = Find(b); }

 private:
  std::vector<size_t> parent_;
};

}  // namespace

StatusOr<double> WhitenedEdgeResidual(const PoseGraph& graph,
                                      const PoseGraphEdge& edge) {
  const std::optional<size_t> a = graph.FindVertex(edge.from);
  const std::optional<size_t> b = graph.FindVertex(edge.to);
  if (!a || !b) {
    return InvalidArgument("edge " + std::to_string(edge.from) + " -> " +
                           std::to_string(edge.to) + ": unknown vertex");
  }
  const EdgeError error(edge.measurement, SqrtInformation(edge.information));
  return WhitenedResidual(error, graph.vertices[*a].world_from_node,
                          graph.vertices[*b].world_from_node);
}

StatusOr<PoseGraphSummary> OptimizePoseGraph(PoseGraph* graph,
                                             const PoseGraphOptions& options) {
  if (graph == nullptr) return InvalidArgument("pose graph: null graph");
  PERCEPT_RETURN_IF_ERROR(options.Check());
  PERCEPT_RETURN_IF_ERROR(CheckPoseGraph(*graph).WithContext("pose graph"));
  if (graph->edges.empty()) {
    return FailedPrecondition("pose graph: no edges, nothing to optimise");
  }
  const size_t n = graph->vertices.size();
  std::unordered_map<int64_t, size_t> index;
  for (size_t i = 0; i < n; ++i) index[graph->vertices[i].id] = i;

  // Gauge and connectivity: every connected component needs an anchor.
  std::vector<bool> anchor(n, false);
  bool any_fixed = false;
  for (size_t i = 0; i < n; ++i) {
    anchor[i] = graph->vertices[i].fixed;
    any_fixed = any_fixed || anchor[i];
  }
  if (!any_fixed) anchor[0] = true;
  Components components(n);
  for (const PoseGraphEdge& e : graph->edges) {
    components.Join(index[e.from], index[e.to]);
  }
  std::map<size_t, size_t> component_size;
  std::map<size_t, bool> component_anchored;
  for (size_t i = 0; i < n; ++i) {
    const size_t root = components.Find(i);
    ++component_size[root];
    component_anchored[root] = component_anchored[root] || anchor[i];
  }
  size_t unanchored = 0;
  std::optional<size_t> example;
  for (size_t i = 0; i < n; ++i) {
    const size_t root = components.Find(i);
    if (!component_anchored[root]) {
      if (!example) example = i;
      if (root == i) ++unanchored;
    }
  }
  if (unanchored > 0) {
    const size_t root = components.Find(*example);
    return FailedPrecondition(
        "pose graph is disconnected: " + std::to_string(component_size.size()) +
        " connected components, " + std::to_string(unanchored) +
        " of them without a fixed vertex (e.g. the " +
        std::to_string(component_size[root]) + " vertices with vertex " +
        std::to_string(graph->vertices[*example].id) +
        "); connect them with edges or fix one vertex in each");
  }

  PoseGraphSummary summary;
  summary.num_vertices = n;
  summary.num_edges = graph->edges.size();
  for (size_t i = 0; i < n; ++i) {
    if (anchor[i]) summary.fixed_vertices.push_back(graph->vertices[i].id);
  }

  std::vector<std::array<double, 4>> quats(n);
  std::vector<std::array<double, 3>> trans(n);
  for (size_t i = 0; i < n; ++i) {
    const Rigid3& p = graph->vertices[i].world_from_node;
    const Eigen::Quaterniond q = p.rotation.normalized();
    quats[i] = {q.x(), q.y(), q.z(), q.w()};
    trans[i] = {p.translation.x(), p.translation.y(), p.translation.z()};
  }

  const LoopClosureRobustness robustness = options.loop_closure_robustness;
  ceres::Problem problem;
  ceres::Manifold* quaternion_manifold = new ceres::EigenQuaternionManifold;
  ceres::LossFunction* loss = nullptr;
  if (robustness == LoopClosureRobustness::kHuber) {
    loss = new ceres::HuberLoss(options.loss_scale);
  } else if (robustness == LoopClosureRobustness::kCauchy) {
    loss = new ceres::CauchyLoss(options.loss_scale);
  }
  std::unique_ptr<ceres::LossFunction> unused_loss(loss);  // if never added
  bool loss_used = false;
  std::vector<double> switches;
  std::vector<size_t> loop_edges;
  for (size_t k = 0; k < graph->edges.size(); ++k) {
    if (graph->edges[k].loop_closure) loop_edges.push_back(k);
  }
  switches.assign(loop_edges.size(), 1.0);  // stable storage from here on

  size_t next_loop = 0;
  for (size_t k = 0; k < graph->edges.size(); ++k) {
    const PoseGraphEdge& e = graph->edges[k];
    const size_t a = index[e.from], b = index[e.to];
    EdgeError error(e.measurement, SqrtInformation(e.information));
    if (e.loop_closure && robustness == LoopClosureRobustness::kSwitchable) {
      double* s = &switches[next_loop++];
      problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<SwitchedEdgeCost, 6, 4, 3, 4, 3, 1>(
              new SwitchedEdgeCost(std::move(error))),
          nullptr, quats[a].data(), trans[a].data(), quats[b].data(),
          trans[b].data(), s);
      problem.AddResidualBlock(new SwitchPrior(options.switch_prior_sigma),
                               nullptr, s);
      problem.SetParameterLowerBound(s, 0, 0.0);
      problem.SetParameterUpperBound(s, 0, 1.0);
    } else {
      ceres::LossFunction* edge_loss = e.loop_closure ? loss : nullptr;
      if (edge_loss != nullptr && !loss_used) {
        loss_used = true;
        unused_loss.release();  // the problem owns it now
      }
      problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<EdgeCost, 6, 4, 3, 4, 3>(
              new EdgeCost(std::move(error))),
          edge_loss, quats[a].data(), trans[a].data(), quats[b].data(),
          trans[b].data());
      if (e.loop_closure) ++next_loop;
    }
  }
  for (size_t i = 0; i < n; ++i) {
    if (!problem.HasParameterBlock(quats[i].data())) continue;
    problem.SetManifold(quats[i].data(), quaternion_manifold);
    if (anchor[i]) {
      problem.SetParameterBlockConstant(quats[i].data());
      problem.SetParameterBlockConstant(trans[i].data());
    }
  }
  // (There is at least one edge, so the problem now owns the manifold.)

  const internal::SolverChoice choice = internal::ChooseSolver(
      BundleAdjustmentOptions::Solver::kAuto, n, /*schur=*/false);
  summary.solver = choice.name;
  summary.num_threads =
      ResolveThreads(options.num_threads, graph->edges.size());
  internal::ProgressCallback callback("pose graph", options.cancelled);
  const ceres::Solver::Options solver_options =
      internal::MakeSolverOptions(options, choice, summary.num_threads, &callback);

  ceres::Solver::Summary ceres_summary;
  ceres::Solve(solver_options, &problem, &ceres_summary);

  for (size_t i = 0; i < n; ++i) {
    Eigen::Quaterniond q(quats[i][3], quats[i][0], quats[i][1], quats[i][2]);
    Rigid3& p = graph->vertices[i].world_from_node;
    if (!anchor[i]) {
      p.rotation = q.normalized();
      p.translation = Eigen::Vector3d(trans[i][0], trans[i][1], trans[i][2]);
    }
  }
  if (callback.was_cancelled()) {
    return Cancelled("pose graph optimisation cancelled after " +
                     std::to_string(ceres_summary.iterations.size()) +
                     " iterations");
  }

  summary.initial_cost = ceres_summary.initial_cost;
  summary.final_cost = ceres_summary.final_cost;
  summary.iterations =
      ceres_summary.iterations.empty()
          ? 0
          : static_cast<int>(ceres_summary.iterations.size()) - 1;
  summary.time_s = ceres_summary.total_time_in_seconds;
  summary.converged = ceres_summary.termination_type == ceres::CONVERGENCE;
  summary.usable = ceres_summary.IsSolutionUsable();
  summary.termination = ceres_summary.message;

  for (size_t l = 0; l < loop_edges.size(); ++l) {
    const PoseGraphEdge& e = graph->edges[loop_edges[l]];
    LoopClosureReport report;
    report.edge = loop_edges[l];
    report.from = e.from;
    report.to = e.to;
    report.residual = WhitenedResidual(
        EdgeError(e.measurement, SqrtInformation(e.information)),
        graph->vertices[index[e.from]].world_from_node,
        graph->vertices[index[e.to]].world_from_node);
    if (robustness == LoopClosureRobustness::kSwitchable) {
      report.weight = switches[l];
      report.rejected = switches[l] < 0.5;
    } else if (loss != nullptr) {
      double rho[3];
      loss->Evaluate(report.residual * report.residual, rho);
      report.weight = rho[1];
      report.rejected = report.residual > 3.0 * options.loss_scale;
    }
    summary.num_rejected += report.rejected ? 1 : 0;
    summary.loop_closures.push_back(report);
  }
  spdlog::debug(
      "pose graph: {} vertices, {} edges, cost {:.6e} -> {:.6e} in {} "
      "iterations ({:.3f} s), {} of {} loop closures rejected: {}",
      n, graph->edges.size(), summary.initial_cost, summary.final_cost,
      summary.iterations, summary.time_s, summary.num_rejected,
      loop_edges.size(), summary.termination);
  return summary;
}

}  // namespace percept::optim
