#include "percept/recognition2d/part_model.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "percept/core/atomic_file.h"
#include "json_file.h"

namespace percept::recognition2d {

using json = nlohmann::json;

Eigen::Vector2i PartModel::MaxRootSize() const {
  Eigen::Vector2i m(0, 0);
  for (const Component& c : components) {
    m.x() = std::max(m.x(), c.root.width);
    m.y() = std::max(m.y(), c.root.height);
  }
  return m;
}

int PartModel::MaxLevelOffset() const {
  int m = 0;
  for (const Component& c : components) {
    for (const Part& p : c.parts) m = std::max(m, p.level_offset);
  }
  return m;
}

namespace {

std::string FilterShape(const FeatureMap& f) {
  return std::to_string(f.width) + "x" + std::to_string(f.height);
}

// Empty when the component's cascade fits it and the model's projection.
std::string CascadeProblem(const Component& comp, int pca_dims) {
  const ComponentCascade& cc = comp.cascade;
  const size_t np = comp.parts.size();
  auto fits = [&](const PcaFilter& f, int w, int h) {
    return f.width == w && f.height == h && f.dims == pca_dims &&
           f.data.size() == static_cast<size_t>(w) * h * pca_dims;
  };
  if (!fits(cc.root, comp.root.width, comp.root.height))
    return "the PCA root filter does not match the root filter and the PCA dimension";
  if (cc.parts.size() != np) return "the cascade has " + std::to_string(cc.parts.size()) +
                                    " PCA part filters for " + std::to_string(np) + " parts";
  for (size_t i = 0; i < np; ++i) {
    if (!fits(cc.parts[i], comp.parts[i].filter.width, comp.parts[i].filter.height))
      return "PCA part filter " + std::to_string(i) + " does not match its part filter";
  }
  const size_t stages = 2 * np + 2;
  if (cc.order.size() != stages) return "the part order needs " + std::to_string(stages) + " entries";
  if (cc.thresholds.size() < 2 * stages - 1)
    return "the pruning thresholds need " + std::to_string(2 * stages - 1) + " entries";
  // Each of root and parts once among the PCA stages and once among the full ones.
  for (int half = 0; half < 2; ++half) {
    std::vector<int> seen(np + 1, 0);
    const size_t begin = half == 0 ? 1 : np + 1;
    const size_t end = half == 0 ? np + 1 : stages;
    for (size_t s = begin; s < end; ++s) {
      const int o = cc.order[s];
      if (o < -1 || o >= static_cast<int>(np)) return "part order entry " + std::to_string(s) + " is out of range";
      ++seen[static_cast<size_t>(o + 1)];
    }
    for (size_t k = half == 0 ? 1 : 0; k <= np; ++k) {
      if (seen[k] != 1) return "the part order does not place each filter exactly once";
    }
  }
  return "";
}

}  // namespace

bool PartModel::HasCascade() const {
  if (pca_dims <= 0 || pca_coeff.size() != static_cast<size_t>(kHogDims) * pca_dims) return false;
  if (components.empty()) return false;
  for (const Component& c : components) {
    if (c.cascade.empty()) return false;
    for (const Part& p : c.parts) {
      if (p.parent != -1) return false;
    }
    if (!CascadeProblem(c, pca_dims).empty()) return false;
  }
  return true;
}

Status PartModel::Check() const {
  if (sbin < 2) return InvalidArgument("part model '" + name + "': sbin " + std::to_string(sbin) + " < 2");
  if (interval < 1) return InvalidArgument("part model '" + name + "': interval must be >= 1");
  if (components.empty()) return InvalidArgument("part model '" + name + "' has no component");
  for (size_t c = 0; c < components.size(); ++c) {
    const Component& comp = components[c];
    const std::string where = "part model '" + name + "', component " + std::to_string(c);
    if (comp.root.empty() ||
        comp.root.data.size() != static_cast<size_t>(comp.root.width) * comp.root.height * kHogDims) {
      return InvalidArgument(where + ": the root filter " + FilterShape(comp.root) +
                             " is empty or its weights do not match its size");
    }
    for (size_t i = 0; i < comp.parts.size(); ++i) {
      const Part& p = comp.parts[i];
      const std::string pw = where + ", part " + std::to_string(i);
      if (p.filter.empty() ||
          p.filter.data.size() != static_cast<size_t>(p.filter.width) * p.filter.height * kHogDims) {
        return InvalidArgument(pw + ": the filter " + FilterShape(p.filter) +
                               " is empty or its weights do not match its size");
      }
      if (p.parent >= static_cast<int>(i) || p.parent < -1) {
        return InvalidArgument(pw + ": parent " + std::to_string(p.parent) +
                               " must be -1 (the root) or an earlier part");
      }
      if (p.level_offset != 0 && p.level_offset != interval) {
        return InvalidArgument(pw + ": level offset " + std::to_string(p.level_offset) +
                               " must be 0 or the interval " + std::to_string(interval));
      }
      if (!(p.deformation[0] > 0) || !(p.deformation[2] > 0) || !std::isfinite(p.deformation[1]) ||
          !std::isfinite(p.deformation[3]) || !std::isfinite(p.deformation[0]) ||
          !std::isfinite(p.deformation[2])) {
        return InvalidArgument(pw + ": the quadratic deformation weights must be finite and > 0");
      }
    }
    if (!comp.cascade.empty()) {
      if (pca_dims <= 0 || pca_coeff.size() != static_cast<size_t>(kHogDims) * pca_dims)
        return InvalidArgument(where + ": has a cascade but the model has no PCA projection (" +
                               std::to_string(kHogDims) + " x pca_dims coefficients)");
      const std::string problem = CascadeProblem(comp, pca_dims);
      if (!problem.empty()) return InvalidArgument(where + ": " + problem);
    }
  }
  return Status::Ok();
}

// ---------------------------------------------------------------- our JSON

namespace {

json FilterToJson(const FeatureMap& f) {
  return json{{"width", f.width}, {"height", f.height}, {"weights", f.data}};
}

// Reads a filter at JSON path `where`.
StatusOr<FeatureMap> FilterFromJson(const json& j, const std::string& where) {
  if (!j.is_object() || !j.contains("width") || !j.contains("height") || !j.contains("weights"))
    return ParseError(where + ": expected an object with width, height and weights");
  if (!j["width"].is_number_integer() || !j["height"].is_number_integer())
    return ParseError(where + ": width and height must be integers");
  const long long w = j["width"].get<long long>();
  const long long h = j["height"].get<long long>();
  if (w < 1 || h < 1 || w > 4096 || h > 4096)
    return ParseError(where + ": filter size " + std::to_string(w) + "x" + std::to_string(h) +
                      " is outside 1..4096");
  const json& weights = j["weights"];
  const size_t expected = static_cast<size_t>(w * h * kHogDims);
  if (!weights.is_array() || weights.size() != expected) {
    return ParseError(where + ".weights: expected " + std::to_string(expected) + " numbers (" +
                      std::to_string(w) + " x " + std::to_string(h) + " x " +
                      std::to_string(kHogDims) + "), found " +
                      (weights.is_array() ? std::to_string(weights.size()) : "no array"));
  }
  FeatureMap f(static_cast<int>(w), static_cast<int>(h));
  for (size_t i = 0; i < expected; ++i) {
    if (!weights[i].is_number())
      return ParseError(where + ".weights[" + std::to_string(i) + "]: expected a number");
    f.data[i] = weights[i].get<float>();
  }
  return f;
}

json PcaFilterToJson(const PcaFilter& f) {
  return json{{"width", f.width}, {"height", f.height}, {"dims", f.dims}, {"weights", f.data}};
}

StatusOr<PcaFilter> PcaFilterFromJson(const json& j, const std::string& where) {
  if (!j.is_object() || !j.contains("width") || !j.contains("height") || !j.contains("dims") ||
      !j.contains("weights"))
    return ParseError(where + ": expected an object with width, height, dims and weights");
  if (!j["width"].is_number_integer() || !j["height"].is_number_integer() ||
      !j["dims"].is_number_integer())
    return ParseError(where + ": width, height and dims must be integers");
  const long long w = j["width"].get<long long>();
  const long long h = j["height"].get<long long>();
  const long long d = j["dims"].get<long long>();
  if (w < 1 || h < 1 || w > 4096 || h > 4096 || d < 1 || d > kHogDims)
    return ParseError(where + ": PCA filter " + std::to_string(w) + "x" + std::to_string(h) + "x" +
                      std::to_string(d) + " is outside 1..4096 cells, 1..32 dims");
  const json& weights = j["weights"];
  const size_t expected = static_cast<size_t>(w * h * d);
  if (!weights.is_array() || weights.size() != expected)
    return ParseError(where + ".weights: expected " + std::to_string(expected) + " numbers");
  PcaFilter f;
  f.width = static_cast<int>(w);
  f.height = static_cast<int>(h);
  f.dims = static_cast<int>(d);
  f.data.resize(expected);
  for (size_t i = 0; i < expected; ++i) {
    if (!weights[i].is_number())
      return ParseError(where + ".weights[" + std::to_string(i) + "]: expected a number");
    f.data[i] = weights[i].get<float>();
  }
  return f;
}

template <typename T>
Status NumberArray(const json& j, const std::string& where, std::vector<T>* out) {
  if (!j.is_array()) return ParseError(where + ": expected an array of numbers");
  out->clear();
  for (size_t i = 0; i < j.size(); ++i) {
    if (!j[i].is_number()) return ParseError(where + "[" + std::to_string(i) + "]: expected a number");
    out->push_back(j[i].get<T>());
  }
  return Status::Ok();
}

template <typename T>
Status GetNumber(const json& j, const char* key, const std::string& where, T* out) {
  if (!j.contains(key)) return ParseError(where + ": missing \"" + key + "\"");
  if (!j[key].is_number()) return ParseError(where + "." + key + ": expected a number");
  *out = j[key].get<T>();
  return Status::Ok();
}

}  // namespace

Status WritePartModel(const PartModel& model, const std::string& path) {
  json j;
  j["format"] = "percept-part-model";
  j["version"] = 1;
  j["name"] = model.name;
  j["sbin"] = model.sbin;
  j["interval"] = model.interval;
  if (model.extra_octave) j["extra_octave"] = true;
  // JSON has no infinity: "no threshold" (-inf) is written as null.
  j["threshold"] = std::isfinite(model.threshold) ? json(model.threshold) : json(nullptr);
  if (model.pca_dims > 0) {
    j["pca_dims"] = model.pca_dims;
    j["pca_coeff"] = model.pca_coeff;
  }
  json comps = json::array();
  for (const Component& c : model.components) {
    json jc;
    jc["name"] = c.name;
    jc["bias"] = c.bias;
    jc["octave_bias"] = c.octave_bias;
    if (c.HasBoxRegression())
      jc["box_regression"] = {{"x1", c.box_regression[0]}, {"y1", c.box_regression[1]},
                              {"x2", c.box_regression[2]}, {"y2", c.box_regression[3]}};
    jc["root"] = FilterToJson(c.root);
    json parts = json::array();
    for (const Part& p : c.parts) {
      parts.push_back(json{{"name", p.name},
                           {"parent", p.parent},
                           {"anchor", {p.anchor.x(), p.anchor.y()}},
                           {"level_offset", p.level_offset},
                           {"deformation", p.deformation},
                           {"filter", FilterToJson(p.filter)}});
    }
    jc["parts"] = std::move(parts);
    if (!c.cascade.empty()) {
      json cp = json::array();
      for (const PcaFilter& f : c.cascade.parts) cp.push_back(PcaFilterToJson(f));
      // JSON has no infinity: an open threshold (-inf) is written as null.
      json thr = json::array();
      for (double t : c.cascade.thresholds) thr.push_back(std::isfinite(t) ? json(t) : json(nullptr));
      jc["cascade"] = json{{"root", PcaFilterToJson(c.cascade.root)},
                           {"parts", std::move(cp)},
                           {"thresholds", std::move(thr)},
                           {"order", c.cascade.order}};
    }
    comps.push_back(std::move(jc));
  }
  j["components"] = std::move(comps);
  return WriteFileAtomic(path, j.dump() + "\n");
}

namespace {

StatusOr<PartModel> PartModelFromJson(const json& j, const std::string& path) {
  if (!j.is_object() || j.value("format", "") != "percept-part-model")
    return ParseError(path + ": not a percept part model (expected \"format\": \"percept-part-model\")");
  if (j.value("version", 0) != 1)
    return ParseError(path + ": unsupported part-model version, expected 1");
  PartModel m;
  m.name = j.value("name", "");
  Status s = GetNumber(j, "sbin", path, &m.sbin);
  if (s.ok()) s = GetNumber(j, "interval", path, &m.interval);
  if (s.ok() && j.contains("extra_octave")) {
    if (!j["extra_octave"].is_boolean())
      s = ParseError(path + ": extra_octave: expected true or false");
    else
      m.extra_octave = j["extra_octave"].get<bool>();
  }
  if (s.ok() && j.contains("threshold") && j["threshold"].is_null()) {
    m.threshold = -std::numeric_limits<double>::infinity();
  } else if (s.ok()) {
    s = GetNumber(j, "threshold", path, &m.threshold);
  }
  if (s.ok() && j.contains("pca_dims")) {
    s = GetNumber(j, "pca_dims", path, &m.pca_dims);
    if (s.ok()) {
      if (!j.contains("pca_coeff")) return ParseError(path + ": \"pca_dims\" without \"pca_coeff\"");
      s = NumberArray(j["pca_coeff"], path + ": pca_coeff", &m.pca_coeff);
    }
  }
  if (!s.ok()) return s;
  if (!j.contains("components") || !j["components"].is_array())
    return ParseError(path + ": missing \"components\" array");
  for (size_t c = 0; c < j["components"].size(); ++c) {
    const json& jc = j["components"][c];
    const std::string where = path + ": components[" + std::to_string(c) + "]";
    Component comp;
    comp.name = jc.value("name", "");
    if (Status st = GetNumber(jc, "bias", where, &comp.bias); !st.ok()) return st;
    if (jc.contains("octave_bias")) {
      if (!jc["octave_bias"].is_array()) return ParseError(where + ".octave_bias: expected an array");
      for (const json& v : jc["octave_bias"]) {
        if (!v.is_number()) return ParseError(where + ".octave_bias: expected numbers");
        comp.octave_bias.push_back(v.get<double>());
      }
    }
    if (!jc.contains("root")) return ParseError(where + ": missing \"root\"");
    StatusOr<FeatureMap> root = FilterFromJson(jc["root"], where + ".root");
    if (!root.ok()) return root.status();
    comp.root = std::move(*root);
    if (jc.contains("parts")) {
      if (!jc["parts"].is_array()) return ParseError(where + ".parts: expected an array");
      for (size_t i = 0; i < jc["parts"].size(); ++i) {
        const json& jp = jc["parts"][i];
        const std::string pw = where + ".parts[" + std::to_string(i) + "]";
        Part p;
        p.name = jp.value("name", "");
        if (Status st = GetNumber(jp, "parent", pw, &p.parent); !st.ok()) return st;
        if (Status st = GetNumber(jp, "level_offset", pw, &p.level_offset); !st.ok()) return st;
        const json& a = jp.value("anchor", json());
        if (!a.is_array() || a.size() != 2 || !a[0].is_number_integer() || !a[1].is_number_integer())
          return ParseError(pw + ".anchor: expected [x, y] integers");
        p.anchor = {a[0].get<int>(), a[1].get<int>()};
        const json& d = jp.value("deformation", json());
        if (!d.is_array() || d.size() != 4)
          return ParseError(pw + ".deformation: expected 4 numbers [ax, bx, ay, by]");
        for (size_t k = 0; k < 4; ++k) {
          if (!d[k].is_number()) return ParseError(pw + ".deformation: expected 4 numbers");
          p.deformation[k] = d[k].get<double>();
        }
        if (!jp.contains("filter")) return ParseError(pw + ": missing \"filter\"");
        StatusOr<FeatureMap> f = FilterFromJson(jp["filter"], pw + ".filter");
        if (!f.ok()) return f.status();
        p.filter = std::move(*f);
        comp.parts.push_back(std::move(p));
      }
    }
    if (jc.contains("box_regression")) {
      const json& jb = jc["box_regression"];
      const size_t want = 2 * (comp.parts.size() + 1) + 1;
      const char* keys[4] = {"x1", "y1", "x2", "y2"};
      for (size_t k = 0; k < 4; ++k) {
        const json v = jb.is_object() ? jb.value(keys[k], json()) : json();
        if (!v.is_array() || v.size() != want || !std::all_of(v.begin(), v.end(), [](const json& e) {
              return e.is_number();
            }))
          return ParseError(where + ".box_regression." + keys[k] + ": expected " + std::to_string(want) +
                            " numbers (2 x (parts + 1) + 1)");
        comp.box_regression[k] = v.get<std::vector<double>>();
      }
    }
    if (jc.contains("cascade")) {
      const json& jk = jc["cascade"];
      const std::string cw = where + ".cascade";
      if (!jk.is_object() || !jk.contains("root") || !jk.contains("parts") ||
          !jk.contains("thresholds") || !jk.contains("order") || !jk["parts"].is_array() ||
          !jk["thresholds"].is_array())
        return ParseError(cw + ": expected an object with root, parts, thresholds and order");
      StatusOr<PcaFilter> r = PcaFilterFromJson(jk["root"], cw + ".root");
      if (!r.ok()) return r.status();
      comp.cascade.root = std::move(*r);
      for (size_t i = 0; i < jk["parts"].size(); ++i) {
        StatusOr<PcaFilter> f = PcaFilterFromJson(jk["parts"][i], cw + ".parts[" + std::to_string(i) + "]");
        if (!f.ok()) return f.status();
        comp.cascade.parts.push_back(std::move(*f));
      }
      for (const json& t : jk["thresholds"]) {
        if (t.is_null()) {
          comp.cascade.thresholds.push_back(-std::numeric_limits<double>::infinity());
        } else if (t.is_number()) {
          comp.cascade.thresholds.push_back(t.get<double>());
        } else {
          return ParseError(cw + ".thresholds: expected numbers (or null for -infinity)");
        }
      }
      if (Status st = NumberArray(jk["order"], cw + ".order", &comp.cascade.order); !st.ok()) return st;
    }
    m.components.push_back(std::move(comp));
  }
  if (Status st = m.Check(); !st.ok()) return ParseError(path + ": " + st.message());
  return m;
}

}  // namespace

StatusOr<PartModel> ReadPartModel(const std::string& path) {
  StatusOr<json> parsed = internal::ReadJsonFile(path);
  if (!parsed.ok()) return parsed.status();
  const json& j = *parsed;
  return PartModelFromJson(j, path);
}

// ---------------------------------------------------------------- OpenCV XML

namespace {

// A matrix node of the FileStorage as a filter of `rows` x (cols / 32) cells.
StatusOr<FeatureMap> FilterFromMat(const cv::Mat& m, const std::string& where) {
  if (m.empty() || m.channels() != 1 || m.cols % kHogDims != 0) {
    return ParseError(where + ": expected a matrix of (height) x (width * 32) weights, found " +
                      std::to_string(m.rows) + " x " + std::to_string(m.cols));
  }
  cv::Mat d;
  m.convertTo(d, CV_64F);
  FeatureMap f(m.cols / kHogDims, m.rows);
  for (int y = 0; y < f.height; ++y) {
    for (int x = 0; x < f.width; ++x) {
      for (int k = 0; k < kHogDims; ++k) {
        f.cell(x, y)[k] = static_cast<float>(d.at<double>(y, x * kHogDims + k));
      }
    }
  }
  return f;
}

// A sequence of numbers (a plain list, or one-row/one-column matrix).
std::vector<double> Numbers(const cv::FileNode& n);

// A matrix node as a PCA filter of `rows` x (cols / dims) cells.
StatusOr<PcaFilter> PcaFilterFromMat(const cv::Mat& m, int dims, const std::string& where) {
  if (m.empty() || m.channels() != 1 || dims < 1 || m.cols % dims != 0) {
    return ParseError(where + ": expected a matrix of (height) x (width * " + std::to_string(dims) +
                      ") weights, found " + std::to_string(m.rows) + " x " + std::to_string(m.cols));
  }
  cv::Mat d;
  m.convertTo(d, CV_64F);
  PcaFilter f;
  f.width = m.cols / dims;
  f.height = m.rows;
  f.dims = dims;
  f.data.resize(static_cast<size_t>(m.rows) * m.cols);
  for (int y = 0; y < m.rows; ++y) {
    for (int x = 0; x < m.cols; ++x) f.data[static_cast<size_t>(y) * m.cols + x] = static_cast<float>(d.at<double>(y, x));
  }
  return f;
}

std::vector<double> Numbers(const cv::FileNode& n) {
  std::vector<double> v;
  if (n.isSeq()) {
    for (const cv::FileNode& e : n) v.push_back(static_cast<double>(e));
  } else if (n.isReal() || n.isInt()) {
    v.push_back(static_cast<double>(n));
  }
  return v;
}

}  // namespace

StatusOr<PartModel> ReadOpenCvDpmModel(const std::string& path) {
  cv::FileStorage fs;
  try {
    if (!fs.open(path, cv::FileStorage::READ)) return NotFound(path + ": cannot open the model file");
  } catch (const cv::Exception& e) {
    return ParseError(path + ": not a readable OpenCV FileStorage model (truncated or corrupt?): " +
                      e.err);
  }
  try {
    auto need = [&](const char* key) -> StatusOr<cv::FileNode> {
      cv::FileNode n = fs[key];
      if (n.empty()) return ParseError(path + ": missing <" + std::string(key) + ">, expected an OpenCV dpm cascade model");
      return n;
    };
    PartModel m;
    // As OpenCV names a model's class: the file name without .xml.
    m.name = std::filesystem::path(path).stem().string();
    for (const char* key : {"SBin", "NumComponents", "NumFeatures", "Interval", "ScoreThreshold",
                            "Bias", "RootFilters", "PartFilters", "Anchor", "Deformation",
                            "NumParts"}) {
      if (StatusOr<cv::FileNode> n = need(key); !n.ok()) return n.status();
    }
    m.sbin = static_cast<int>(fs["SBin"]);
    m.interval = static_cast<int>(fs["Interval"]);
    m.threshold = static_cast<double>(fs["ScoreThreshold"]);
    const int ncomp = static_cast<int>(fs["NumComponents"]);
    const int nfeat = static_cast<int>(fs["NumFeatures"]);
    if (nfeat != kHogDims) {
      return ParseError(path + ": <NumFeatures> is " + std::to_string(nfeat) + ", expected " +
                        std::to_string(kHogDims) + " (Felzenszwalb HOG)");
    }
    const std::vector<double> bias = Numbers(fs["Bias"]);
    const std::vector<double> num_parts = Numbers(fs["NumParts"]);
    const cv::FileNode roots = fs["RootFilters"];
    const cv::FileNode parts = fs["PartFilters"];
    const cv::FileNode anchors = fs["Anchor"];
    const cv::FileNode defs = fs["Deformation"];
    const cv::FileNode loc = fs["LocationWeight"];
    if (ncomp < 1 || static_cast<int>(bias.size()) != ncomp ||
        static_cast<int>(num_parts.size()) != ncomp || static_cast<int>(roots.size()) != ncomp) {
      return ParseError(path + ": <NumComponents> is " + std::to_string(ncomp) +
                        " but <Bias>, <NumParts> and <RootFilters> have " +
                        std::to_string(bias.size()) + ", " + std::to_string(num_parts.size()) +
                        " and " + std::to_string(roots.size()) + " entries");
    }
    int pid = 0;
    for (int c = 0; c < ncomp; ++c) {
      Component comp;
      comp.name = "component " + std::to_string(c);
      comp.bias = bias[static_cast<size_t>(c)];
      cv::Mat rm;
      roots[c] >> rm;
      StatusOr<FeatureMap> root = FilterFromMat(rm, path + ": <RootFilters> entry " + std::to_string(c));
      if (!root.ok()) return root.status();
      comp.root = std::move(*root);
      if (!loc.empty() && loc.isSeq() && static_cast<int>(loc.size()) > c) {
        // Three octave weights: the part octave, the first root octave, then
        // the next four octaves (voc-release's loc_feat).
        const std::vector<double> w = Numbers(loc[c]);
        if (w.size() == 3) comp.octave_bias = {w[0], w[1], w[2], w[2], w[2], w[2]};
      }
      const int np = static_cast<int>(num_parts[static_cast<size_t>(c)]);
      for (int i = 0; i < np; ++i, ++pid) {
        const std::string where = path + ": part " + std::to_string(pid);
        if (pid >= static_cast<int>(parts.size()) || pid >= static_cast<int>(anchors.size()) ||
            pid >= static_cast<int>(defs.size())) {
          return ParseError(where + ": <PartFilters>, <Anchor> and <Deformation> have " +
                            std::to_string(parts.size()) + ", " + std::to_string(anchors.size()) +
                            " and " + std::to_string(defs.size()) +
                            " entries, fewer than <NumParts> asks for");
        }
        Part p;
        p.name = "part " + std::to_string(i);
        cv::Mat pm;
        parts[pid] >> pm;
        StatusOr<FeatureMap> f = FilterFromMat(pm, where + " <PartFilters>");
        if (!f.ok()) return f.status();
        p.filter = std::move(*f);
        const std::vector<double> a = Numbers(anchors[pid]);
        const std::vector<double> d = Numbers(defs[pid]);
        if (a.size() < 2) return ParseError(where + ": <Anchor> expected 2 numbers (x y)");
        if (d.size() != 4) return ParseError(where + ": <Deformation> expected 4 numbers (dx^2 dx dy^2 dy)");
        p.anchor = {static_cast<int>(std::lround(a[0])), static_cast<int>(std::lround(a[1]))};
        for (size_t k = 0; k < 4; ++k) p.deformation[k] = d[k];
        p.level_offset = m.interval;
        comp.parts.push_back(std::move(p));
      }
      m.components.push_back(std::move(comp));
    }
    // The cascade, when the file has all of it.
    const cv::FileNode pca = fs["PCAcoeff"];
    const cv::FileNode root_pca = fs["RootPCAFilters"];
    const cv::FileNode part_pca = fs["PartPCAFilters"];
    const cv::FileNode prun = fs["PrunThreshold"];
    const cv::FileNode order = fs["PartOrder"];
    if (!pca.empty() && !fs["PCADim"].empty() && !root_pca.empty() && !part_pca.empty() &&
        !prun.empty() && !order.empty()) {
      const int dims = static_cast<int>(fs["PCADim"]);
      cv::Mat coeff;
      pca >> coeff;
      if (dims < 1 || dims > kHogDims || coeff.rows != kHogDims || coeff.cols != dims)
        return ParseError(path + ": <PCAcoeff> is " + std::to_string(coeff.rows) + " x " +
                          std::to_string(coeff.cols) + ", expected 32 x <PCADim> (" +
                          std::to_string(dims) + ")");
      cv::Mat cd;
      coeff.convertTo(cd, CV_64F);
      m.pca_dims = dims;
      m.pca_coeff.resize(static_cast<size_t>(kHogDims) * dims);
      for (int r = 0; r < kHogDims; ++r)
        for (int c = 0; c < dims; ++c)
          m.pca_coeff[static_cast<size_t>(r) * dims + c] = static_cast<float>(cd.at<double>(r, c));
      if (static_cast<int>(root_pca.size()) != ncomp || static_cast<int>(prun.size()) != ncomp ||
          static_cast<int>(order.size()) != ncomp || static_cast<int>(part_pca.size()) != pid)
        return ParseError(path + ": <RootPCAFilters>, <PrunThreshold> and <PartOrder> need " +
                          std::to_string(ncomp) + " entries and <PartPCAFilters> " +
                          std::to_string(pid));
      int q = 0;
      for (int c = 0; c < ncomp; ++c) {
        Component& comp = m.components[static_cast<size_t>(c)];
        cv::Mat rm;
        root_pca[c] >> rm;
        StatusOr<PcaFilter> r = PcaFilterFromMat(rm, dims, path + ": <RootPCAFilters> entry " + std::to_string(c));
        if (!r.ok()) return r.status();
        comp.cascade.root = std::move(*r);
        for (size_t i = 0; i < comp.parts.size(); ++i, ++q) {
          cv::Mat pm;
          part_pca[q] >> pm;
          StatusOr<PcaFilter> f = PcaFilterFromMat(pm, dims, path + ": <PartPCAFilters> entry " + std::to_string(q));
          if (!f.ok()) return f.status();
          comp.cascade.parts.push_back(std::move(*f));
        }
        comp.cascade.thresholds = Numbers(prun[c]);
        // OpenCV numbers the root 0 and parts from 1.
        for (double o : Numbers(order[c])) comp.cascade.order.push_back(static_cast<int>(std::lround(o)) - 1);
      }
    }
    if (Status st = m.Check(); !st.ok()) return ParseError(path + ": " + st.message());
    return m;
  } catch (const cv::Exception& e) {
    return ParseError(path + ": malformed OpenCV dpm model: " + e.err);
  }
}

StatusOr<PartModel> ReadAnyPartModel(const std::string& path) {
  StatusOr<std::string> text = ReadFile(path);
  if (!text.ok()) return text.status();
  const size_t first = text->find_first_not_of(" \t\r\n");
  if (first != std::string::npos && (*text)[first] == '<') return ReadOpenCvDpmModel(path);
  if (first != std::string::npos && (*text)[first] == '{') {
    StatusOr<json> parsed = internal::ParseJsonText(*text, path);  // the file is read once
    if (!parsed.ok()) return parsed.status();
    return PartModelFromJson(*parsed, path);
  }
  return ParseError(path + ": byte " + std::to_string(first == std::string::npos ? 0 : first) +
                    ": not a part model (expected percept's JSON '{' or OpenCV's XML '<')");
}

}  // namespace percept::recognition2d
