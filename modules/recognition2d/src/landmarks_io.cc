// The landmark model file: JSON ("format": "percept-landmark-model",
// "version": 1), written atomically.
#include <nlohmann/json.hpp>

#include "percept/core/atomic_file.h"
#include "json_file.h"
#include "percept/recognition2d/landmarks.h"

namespace percept::recognition2d {

using json = nlohmann::json;

namespace {

json ShapeJson(const Shape& s) {
  json a = json::array();
  for (Eigen::Index i = 0; i < s.rows(); ++i) a.push_back({s(i, 0), s(i, 1)});
  return a;
}

// Throws json exceptions on malformed content; the caller reports them.
Shape ShapeFrom(const json& a) {
  Shape s(static_cast<Eigen::Index>(a.size()), 2);
  for (size_t i = 0; i < a.size(); ++i) {
    s(static_cast<Eigen::Index>(i), 0) = a.at(i).at(0).get<double>();
    s(static_cast<Eigen::Index>(i), 1) = a.at(i).at(1).get<double>();
  }
  return s;
}

}  // namespace

Status WriteLandmarkModel(const LandmarkModel& m, const std::string& path) {
  json j;
  j["format"] = "percept-landmark-model";
  j["version"] = 1;
  j["method"] = LandmarkMethodName(m.method);
  j["points"] = m.shape.size();
  j["canvas"] = m.canvas;
  j["smoothing"] = m.smoothing;
  j["box_scale"] = m.box_scale;
  j["box_offset"] = {m.box_offset.x(), m.box_offset.y()};
  j["trained_faces"] = m.trained_faces;
  j["skipped_faces"] = m.skipped_faces;
  j["mean"] = ShapeJson(m.shape.mean);
  const Eigen::Index k = m.shape.basis.cols();
  json basis = json::array();
  for (Eigen::Index c = 0; c < k; ++c) {
    std::vector<double> col(m.shape.basis.col(c).data(), m.shape.basis.col(c).data() + m.shape.basis.rows());
    basis.push_back(col);
  }
  j["basis"] = basis;
  j["variances"] = std::vector<double>(m.shape.variances.data(), m.shape.variances.data() + k);
  json levels = json::array();
  for (const LandmarkLevel& l : m.levels) {
    json jl;
    jl["points"] = l.points;
    jl["scale"] = l.scale;
    jl["patch"] = l.patch;
    jl["iterations"] = l.iterations;
    jl["use_mrf"] = l.use_mrf;
    jl["use_shape"] = l.use_shape;
    jl["lambda"] = l.lambda;
    jl["radius"] = l.radius;
    jl["candidates"] = l.candidates;
    jl["templates"] = l.templates;
    json edges = json::array();
    for (size_t e = 0; e < l.edges.size(); ++e) {
      const Eigen::Matrix2d& c = l.offset_inv_cov[e];
      edges.push_back({{"parent", l.edges[e][0]},
                       {"child", l.edges[e][1]},
                       {"mean", {l.offset_mean[e].x(), l.offset_mean[e].y()}},
                       {"inv_cov", {c(0, 0), c(0, 1), c(1, 0), c(1, 1)}}});
    }
    jl["edges"] = edges;
    levels.push_back(jl);
  }
  j["levels"] = levels;
  return WriteFileAtomic(path, j.dump() + "\n");
}

StatusOr<LandmarkModel> ReadLandmarkModel(const std::string& path) {
  StatusOr<json> parsed = internal::ReadJsonFile(path);
  if (!parsed.ok()) return parsed.status();
  const json& j = *parsed;
  if (!j.is_object() || j.value("format", "") != "percept-landmark-model")
    return ParseError(path + ": not a percept landmark model (expected \"format\": \"percept-landmark-model\")");
  if (j.value("version", 0) != 1) return ParseError(path + ": unsupported landmark-model version, expected 1");
  LandmarkModel m;
  std::string where = "method";
  try {
    StatusOr<LandmarkMethod> method = ParseLandmarkMethod(j.at("method").get<std::string>());
    if (!method.ok()) return ParseError(path + ": method: " + method.status().message());
    m.method = *method;
    where = "canvas";
    m.canvas = j.at("canvas").get<int>();
    m.smoothing = j.at("smoothing").get<double>();
    m.box_scale = j.at("box_scale").get<double>();
    m.box_offset = {j.at("box_offset").at(0).get<double>(), j.at("box_offset").at(1).get<double>()};
    m.trained_faces = j.value("trained_faces", 0);
    m.skipped_faces = j.value("skipped_faces", 0);
    where = "mean";
    m.shape.mean = ShapeFrom(j.at("mean"));
    const int n = m.shape.size();
    if (n < 3) return ParseError(path + ": mean: expected at least 3 points");
    where = "basis";
    const json& basis = j.at("basis");
    m.shape.basis.resize(2 * n, static_cast<Eigen::Index>(basis.size()));
    for (size_t c = 0; c < basis.size(); ++c) {
      const std::vector<double> col = basis.at(c).get<std::vector<double>>();
      if (static_cast<int>(col.size()) != 2 * n)
        return ParseError(path + ": basis[" + std::to_string(c) + "]: expected " + std::to_string(2 * n) + " numbers");
      for (int r = 0; r < 2 * n; ++r) m.shape.basis(r, static_cast<Eigen::Index>(c)) = col[static_cast<size_t>(r)];
    }
    where = "variances";
    const std::vector<double> var = j.at("variances").get<std::vector<double>>();
    if (var.size() != basis.size()) return ParseError(path + ": variances: expected one per basis vector");
    m.shape.variances = Eigen::Map<const Eigen::VectorXd>(var.data(), static_cast<Eigen::Index>(var.size()));
    const json& levels = j.at("levels");
    for (size_t li = 0; li < levels.size(); ++li) {
      where = "levels[" + std::to_string(li) + "]";
      const json& jl = levels.at(li);
      LandmarkLevel l;
      l.points = jl.at("points").get<std::vector<int>>();
      l.scale = jl.at("scale").get<double>();
      if (!(l.scale > 0.05 && l.scale <= 4)) return ParseError(path + ": " + where + ".scale: expected (0.05, 4]");
      l.patch = jl.at("patch").get<int>();
      l.iterations = jl.at("iterations").get<int>();
      l.use_mrf = jl.at("use_mrf").get<bool>();
      l.use_shape = jl.at("use_shape").get<bool>();
      l.lambda = jl.at("lambda").get<double>();
      l.radius = jl.at("radius").get<std::vector<int>>();
      l.candidates = jl.at("candidates").get<std::vector<int>>();
      l.templates = jl.at("templates").get<std::vector<std::vector<float>>>();
      const size_t np = l.points.size();
      if (l.radius.size() != np || l.candidates.size() != np || l.templates.size() != np)
        return ParseError(path + ": " + where + ": radius, candidates and templates need one entry per point");
      if (l.patch < 3 || l.patch % 2 == 0) return ParseError(path + ": " + where + ".patch: expected an odd size >= 3");
      for (size_t i = 0; i < np; ++i) {
        if (l.points[i] < 0 || l.points[i] >= n)
          return ParseError(path + ": " + where + ".points[" + std::to_string(i) + "]: out of range");
        if (l.templates[i].size() != static_cast<size_t>(2 * l.patch * l.patch))
          return ParseError(path + ": " + where + ".templates[" + std::to_string(i) + "]: expected " +
                            std::to_string(2 * l.patch * l.patch) + " numbers");
      }
      for (const json& e : jl.at("edges")) {
        const int p = e.at("parent").get<int>(), c = e.at("child").get<int>();
        if (p < 0 || c < 0 || p >= static_cast<int>(np) || c >= static_cast<int>(np))
          return ParseError(path + ": " + where + ".edges: a node index is out of range");
        l.edges.push_back({p, c});
        l.offset_mean.emplace_back(e.at("mean").at(0).get<double>(), e.at("mean").at(1).get<double>());
        Eigen::Matrix2d ic;
        ic << e.at("inv_cov").at(0).get<double>(), e.at("inv_cov").at(1).get<double>(),
            e.at("inv_cov").at(2).get<double>(), e.at("inv_cov").at(3).get<double>();
        l.offset_inv_cov.push_back(ic);
      }
      if (l.use_mrf && l.edges.size() + 1 != np)
        return ParseError(path + ": " + where + ".edges: a tree over " + std::to_string(np) + " points needs " +
                          std::to_string(np - 1) + " edges");
      m.levels.push_back(std::move(l));
    }
  } catch (const json::exception& e) {
    return ParseError(path + ": " + where + ": malformed landmark model: " + e.what());
  }
  if (m.levels.empty()) return ParseError(path + ": levels: expected at least one level");
  return m;
}

}  // namespace percept::recognition2d
