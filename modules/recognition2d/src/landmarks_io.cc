// The landmark model file: JSON ("format": "percept-landmark-model",
// "version": 4), written atomically. Version 2 added the regression stages,
// whose matrices are base64 float32 (json_file.h), version 3 the local ones,
// version 4 a local stage's pull to the shape model ("pull", one share per
// point); older files still load.
#include <algorithm>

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

json LevelJson(const LandmarkLevel& l) {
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
  return jl;
}

// One level from its JSON (json exceptions propagate to the caller); `at`
// names the file and the level in errors; n is the model's point count.
Status LevelFrom(const json& jl, int n, const std::string& at, LandmarkLevel* out) {
  out->points = jl.at("points").get<std::vector<int>>();
  out->scale = jl.at("scale").get<double>();
  if (!(out->scale > 0.05 && out->scale <= 4)) return ParseError(at + ".scale: expected (0.05, 4]");
  out->patch = jl.at("patch").get<int>();
  out->iterations = jl.at("iterations").get<int>();
  out->use_mrf = jl.at("use_mrf").get<bool>();
  out->use_shape = jl.at("use_shape").get<bool>();
  out->lambda = jl.at("lambda").get<double>();
  out->radius = jl.at("radius").get<std::vector<int>>();
  out->candidates = jl.at("candidates").get<std::vector<int>>();
  out->templates = jl.at("templates").get<std::vector<std::vector<float>>>();
  const size_t np = out->points.size();
  if (out->radius.size() != np || out->candidates.size() != np || out->templates.size() != np)
    return ParseError(at + ": radius, candidates and templates need one entry per point");
  if (out->patch < 3 || out->patch % 2 == 0) return ParseError(at + ".patch: expected an odd size >= 3");
  for (size_t i = 0; i < np; ++i) {
    if (out->points[i] < 0 || out->points[i] >= n)
      return ParseError(at + ".points[" + std::to_string(i) + "]: out of range");
    if (out->templates[i].size() != static_cast<size_t>(2 * out->patch * out->patch))
      return ParseError(at + ".templates[" + std::to_string(i) + "]: expected " +
                        std::to_string(2 * out->patch * out->patch) + " numbers");
  }
  for (const json& e : jl.at("edges")) {
    const int p = e.at("parent").get<int>(), c = e.at("child").get<int>();
    if (p < 0 || c < 0 || p >= static_cast<int>(np) || c >= static_cast<int>(np))
      return ParseError(at + ".edges: a node index is out of range");
    out->edges.push_back({p, c});
    out->offset_mean.emplace_back(e.at("mean").at(0).get<double>(), e.at("mean").at(1).get<double>());
    Eigen::Matrix2d ic;
    ic << e.at("inv_cov").at(0).get<double>(), e.at("inv_cov").at(1).get<double>(),
        e.at("inv_cov").at(2).get<double>(), e.at("inv_cov").at(3).get<double>();
    out->offset_inv_cov.push_back(ic);
  }
  if (out->use_mrf && out->edges.size() + 1 != np)
    return ParseError(at + ".edges: a tree over " + std::to_string(np) + " points needs " +
                      std::to_string(np - 1) + " edges");
  return Status::Ok();
}

}  // namespace

Status WriteLandmarkModel(const LandmarkModel& m, const std::string& path) {
  json j;
  j["format"] = "percept-landmark-model";
  j["version"] = 4;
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
  for (const LandmarkLevel& l : m.levels) levels.push_back(LevelJson(l));
  j["levels"] = levels;
  json regression = json::array();
  for (const RegressionStage& r : m.regression) {
    const Eigen::MatrixXf& w = r.weights;  // column-major: one column per output
    json stage = {{"cells", r.cells},
                  {"cell", r.cell},
                  {"bins", r.bins},
                  {"ridge", r.ridge},
                  {"local", r.local},
                  {"features", w.rows()},
                  {"weights", internal::EncodeFloats(w.data(), w.size())},
                  {"feature_mean", internal::EncodeFloats(r.feature_mean.data(), r.feature_mean.size())},
                  {"bias", internal::EncodeFloats(r.bias.data(), r.bias.size())}};
    if (r.pull.size() > 0) stage["pull"] = std::vector<float>(r.pull.data(), r.pull.data() + r.pull.size());
    regression.push_back(std::move(stage));
  }
  j["regression"] = regression;
  if (!m.scoring.templates.empty()) j["scoring"] = LevelJson(m.scoring);
  json starts = json::array();
  for (const Shape& st : m.starts) starts.push_back(ShapeJson(st));
  j["starts"] = starts;
  return WriteFileAtomic(path, j.dump() + "\n");
}

StatusOr<LandmarkModel> ReadLandmarkModel(const std::string& path) {
  StatusOr<json> parsed = internal::ReadJsonFile(path);
  if (!parsed.ok()) return parsed.status();
  const json& j = *parsed;
  if (!j.is_object() || j.value("format", "") != "percept-landmark-model")
    return ParseError(path + ": not a percept landmark model (expected \"format\": \"percept-landmark-model\")");
  const int version = j.value("version", 0);
  if (version < 1 || version > 4)
    return ParseError(path + ": unsupported landmark-model version " + std::to_string(version) + ", expected 1 to 4");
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
      LandmarkLevel l;
      PERCEPT_RETURN_IF_ERROR(LevelFrom(levels.at(li), n, path + ": " + where, &l));
      m.levels.push_back(std::move(l));
    }
    const json regression = j.value("regression", json::array());
    for (size_t ri = 0; ri < regression.size(); ++ri) {
      where = "regression[" + std::to_string(ri) + "]";
      const json& jr = regression.at(ri);
      RegressionStage r;
      r.cells = jr.at("cells").get<int>();
      r.cell = jr.at("cell").get<int>();
      r.bins = jr.at("bins").get<int>();
      r.ridge = jr.value("ridge", 0.0);
      if (r.cells < 1 || r.cells > 8 || r.cell < 1 || r.cell > 64 || r.bins < 2 || r.bins > 36)
        return ParseError(path + ": " + where + ": cells (1-8), cell (1-64 px) or bins (2-36) out of range");
      r.local = jr.value("local", false);
      // A global stage's weights read every point's histograms, a local one's a point's.
      const long per_point = static_cast<long>(r.cells) * r.cells * r.bins, all = n * per_point;
      const long features = jr.at("features").get<long>();
      if (features != (r.local ? per_point : all))
        return ParseError(path + ": " + where + ".features: expected " + std::to_string(r.local ? per_point : all) +
                          (r.local ? " (cells^2 x bins, a local stage)" : " (points x cells^2 x bins)"));
      r.weights.resize(features, 2 * n);
      r.feature_mean.resize(all);
      r.bias.resize(2 * n);
      auto decode = [&](const char* key, Eigen::Index count, float* out) {
        return internal::DecodeFloats(jr.at(key).get<std::string>(), static_cast<size_t>(count), out);
      };
      if (!decode("weights", r.weights.size(), r.weights.data()) ||
          !decode("feature_mean", all, r.feature_mean.data()) || !decode("bias", 2 * n, r.bias.data()))
        return ParseError(path + ": " + where +
                          ": weights, feature_mean or bias is not base64 of the expected number of floats");
      if (jr.contains("pull")) {
        const std::vector<float> pull = jr.at("pull").get<std::vector<float>>();
        if (static_cast<int>(pull.size()) != n || !r.local ||
            std::any_of(pull.begin(), pull.end(), [](float v) { return !(v >= 0.0f && v <= 1.0f); }))
          return ParseError(path + ": " + where + ".pull: expected " + std::to_string(n) +
                            " shares in [0, 1], on a local stage");
        r.pull = Eigen::Map<const Eigen::VectorXf>(pull.data(), n);
      }
      m.regression.push_back(std::move(r));
    }
    if (j.contains("scoring")) {
      where = "scoring";
      PERCEPT_RETURN_IF_ERROR(LevelFrom(j.at("scoring"), n, path + ": scoring", &m.scoring));
    }
    where = "starts";
    for (const json& st : j.value("starts", json::array())) {
      m.starts.push_back(ShapeFrom(st));
      if (m.starts.back().rows() != n) return ParseError(path + ": starts: expected " + std::to_string(n) + " points per shape");
    }
  } catch (const json::exception& e) {
    return ParseError(path + ": " + where + ": malformed landmark model: " + e.what());
  }
  if (m.levels.empty() && m.regression.empty())
    return ParseError(path + ": levels: expected at least one level or regression stage");
  return m;
}

}  // namespace percept::recognition2d
