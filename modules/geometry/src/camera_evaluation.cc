#include "percept/core/statistics.h"
#include "percept/geometry/camera_evaluation.h"

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <map>
#include <sstream>
#include <string_view>
#include <system_error>
#include <unordered_map>
#include <utility>

#include "percept/core/atomic_file.h"
#include "percept/core/strings.h"
#include "percept/geometry/similarity.h"

namespace percept::geometry {
namespace {

// Largest |R^T R - I| entry accepted for a ground-truth rotation.
constexpr double kRotationTolerance = 1e-3;
// Automatic inlier threshold: this fraction of the median distance of the
// matched ground-truth centres to their centroid.
constexpr double kAutoThresholdFraction = 0.05;

// ---------------------------------------------------------------------------
// Text scanning with positions (1-based line and column).

struct Token {
  std::string_view text;
  int col = 1;
};

struct TextLine {
  int number = 1;
  std::vector<Token> tokens;
  int end_col = 1;  // the column just past the last character
};

struct ScannedText {
  std::vector<TextLine> lines;  // non-blank lines only
  int eof_line = 1;             // position just past the last character
  int eof_col = 1;
};

bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

ScannedText Scan(std::string_view content) {
  ScannedText out;
  int line_number = 1;
  size_t pos = 0;
  while (pos <= content.size()) {
    const size_t nl = content.find('\n', pos);
    const size_t end = nl == std::string_view::npos ? content.size() : nl;
    const std::string_view line = content.substr(pos, end - pos);
    TextLine text_line;
    text_line.number = line_number;
    text_line.end_col = static_cast<int>(line.size()) + 1;
    size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && IsSpace(line[i])) ++i;
      if (i == line.size()) break;
      const size_t start = i;
      while (i < line.size() && !IsSpace(line[i])) ++i;
      text_line.tokens.push_back(
          {line.substr(start, i - start), static_cast<int>(start) + 1});
    }
    if (!text_line.tokens.empty()) out.lines.push_back(std::move(text_line));
    out.eof_line = line_number;
    out.eof_col = static_cast<int>(line.size()) + 1;
    if (nl == std::string_view::npos) break;
    pos = nl + 1;
    ++line_number;
  }
  return out;
}

// A finite decimal number, the whole token, independent of the locale.
bool ParseDouble(std::string_view token, double* value) {
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  if (token.empty()) return false;
  const char* begin = token.data();
  const char* end = begin + token.size();
  const auto [ptr, ec] = std::from_chars(begin, end, *value);
  return ec == std::errc() && ptr == end && std::isfinite(*value);
}

std::string Quote(std::string_view token) {
  constexpr size_t kMax = 40;
  if (token.size() > kMax)
    return "'" + std::string(token.substr(0, kMax)) + "...'";
  return "'" + std::string(token) + "'";
}

Status ErrorAt(const std::string& path, int line, int col,
               const std::string& what) {
  return ParseError(path + ":" + std::to_string(line) + ":" +
                    std::to_string(col) + ": " + what);
}

std::string FormatNumber(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// Checks that R is a rotation (up to kRotationTolerance) and returns the
// nearest exact rotation as a quaternion.
Status ToRotation(const Eigen::Matrix3d& r, const std::string& path, int line,
                  int col, const std::string& what, Eigen::Quaterniond* q) {
  const double orthogonality =
      (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double det = r.determinant();
  if (!(orthogonality <= kRotationTolerance) || !(det > 0.0)) {
    return ErrorAt(path, line, col,
                   what + " is not a rotation matrix: max |R^T R - I| = " +
                       FormatNumber(orthogonality) + " (tolerance " +
                       FormatNumber(kRotationTolerance) +
                       "), det(R) = " + FormatNumber(det) + " (expected +1)");
  }
  *q = Eigen::Quaterniond(NearestRotation(r)).normalized();
  return Status::Ok();
}

// ---------------------------------------------------------------------------
// Strecha .camera files.

struct StrechaRow {
  const char* what;
  int count;
};

constexpr StrechaRow kStrechaRows[] = {
    {"row 1 of K", 3},           {"row 2 of K", 3},
    {"row 3 of K", 3},           {"the radial distortion (d1 d2 d3)", 3},
    {"row 1 of R", 3},           {"row 2 of R", 3},
    {"row 3 of R", 3},           {"the camera centre t", 3},
    {"the image size (w h)", 2},
};
constexpr size_t kStrechaNumRows =
    sizeof(kStrechaRows) / sizeof(kStrechaRows[0]);
constexpr size_t kStrechaFirstRowOfR = 4;
constexpr size_t kStrechaCentreRow = 7;

std::string Plural(int n, const char* word) {
  return std::to_string(n) + " " + word + (n == 1 ? "" : "s");
}

StatusOr<Rigid3> ParseStrechaCamera(const std::string& path,
                                    std::string_view content) {
  const ScannedText text = Scan(content);
  double values[kStrechaNumRows][3] = {};
  for (size_t row = 0; row < kStrechaNumRows; ++row) {
    const StrechaRow& spec = kStrechaRows[row];
    const std::string expected =
        "expected " + Plural(spec.count, "number") + " for " + spec.what;
    if (row >= text.lines.size()) {
      return ErrorAt(path, text.eof_line, text.eof_col,
                     "unexpected end of file: " + expected + " (line " +
                         std::to_string(row + 1) +
                         " of the 9-line .camera format)");
    }
    const TextLine& line = text.lines[row];
    const int n = static_cast<int>(line.tokens.size());
    for (int i = 0; i < std::min(n, spec.count); ++i) {
      if (!ParseDouble(line.tokens[i].text, &values[row][i])) {
        return ErrorAt(path, line.number, line.tokens[i].col,
                       "expected a number for " + std::string(spec.what) +
                           ", found " + Quote(line.tokens[i].text));
      }
    }
    if (n < spec.count) {
      return ErrorAt(path, line.number, line.end_col,
                     expected + ", found " + std::to_string(n));
    }
    if (n > spec.count) {
      return ErrorAt(path, line.number, line.tokens[spec.count].col,
                     expected + ", found " + std::to_string(n) + " (extra " +
                         Quote(line.tokens[spec.count].text) + ")");
    }
  }
  if (text.lines.size() > kStrechaNumRows) {
    const TextLine& extra = text.lines[kStrechaNumRows];
    return ErrorAt(path, extra.number, extra.tokens[0].col,
                   "expected the end of the file after the image size (a "
                   ".camera file has 9 "
                   "lines), found " +
                       Quote(extra.tokens[0].text));
  }

  Eigen::Matrix3d world_from_cam;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c)
      world_from_cam(r, c) = values[kStrechaFirstRowOfR + r][c];
  }
  const Eigen::Vector3d centre(values[kStrechaCentreRow][0],
                               values[kStrechaCentreRow][1],
                               values[kStrechaCentreRow][2]);
  const TextLine& r_line = text.lines[kStrechaFirstRowOfR];
  Eigen::Quaterniond world_from_cam_q;
  PERCEPT_RETURN_IF_ERROR(
      ToRotation(world_from_cam, path, r_line.number, r_line.tokens[0].col,
                 "R (camera-to-world, lines 5-7)", &world_from_cam_q));
  // R maps camera to world and t is the centre: x_cam = R^T (X - t).
  const Eigen::Quaterniond cam_from_world_q = world_from_cam_q.conjugate();
  return Rigid3(cam_from_world_q, -(cam_from_world_q * centre));
}

// ---------------------------------------------------------------------------
// Middlebury *_par.txt.

constexpr int kMiddleburyNumbers = 21;  // K 3x3, R 3x3, t 3

std::string MiddleburyFieldName(int i) {  // i in [0, 21)
  static const char* const kRowCol[] = {"11", "12", "13", "21", "22",
                                        "23", "31", "32", "33"};
  if (i < 9) return std::string("k") + kRowCol[i] + " of K";
  if (i < 18) return std::string("r") + kRowCol[i - 9] + " of R";
  return "t" + std::to_string(i - 17) + " of t";
}

}  // namespace

StatusOr<std::vector<NamedPose>> ReadStrechaCameras(const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::exists(dir, ec)) {
    return NotFound(
        dir +
        ": no such folder (expected a folder of Strecha NAME.camera files)");
  }
  if (!fs::is_directory(dir, ec)) {
    return InvalidArgument(
        dir + ": is a file, expected a folder of Strecha NAME.camera files");
  }
  std::vector<std::string> files;
  fs::directory_iterator it(dir, ec);
  if (ec) return IoError(dir + ": cannot list folder: " + ec.message());
  for (const fs::directory_entry& entry : it) {
    const std::string name = entry.path().filename().string();
    if (!EndsWith(name, ".camera") ||
        name.size() == std::string(".camera").size())
      continue;
    if (!entry.is_regular_file(ec)) continue;
    files.push_back(name);
  }
  if (files.empty()) {
    return NotFound(dir +
                    ": no .camera files in this folder (expected Strecha "
                    "NAME.camera files, "
                    "e.g. 0000.jpg.camera)");
  }
  std::sort(files.begin(), files.end());

  std::vector<NamedPose> poses;
  poses.reserve(files.size());
  for (const std::string& file : files) {
    const std::string path = (fs::path(dir) / file).string();
    PERCEPT_ASSIGN_OR_RETURN(const std::string content, ReadFile(path));
    PERCEPT_ASSIGN_OR_RETURN(Rigid3 cam_from_world,
                             ParseStrechaCamera(path, content));
    NamedPose pose;
    pose.name = file.substr(0, file.size() - std::string(".camera").size());
    pose.cam_from_world = cam_from_world;
    poses.push_back(std::move(pose));
  }
  return poses;
}

StatusOr<std::vector<NamedPose>> ReadMiddleburyPar(const std::string& path) {
  PERCEPT_ASSIGN_OR_RETURN(const std::string content, ReadFile(path));
  const ScannedText text = Scan(content);
  if (text.lines.empty()) {
    return ErrorAt(path, text.eof_line, text.eof_col,
                   "expected the number of cameras on the first line, found an "
                   "empty file");
  }
  const TextLine& header = text.lines[0];
  const Token& count_token = header.tokens[0];
  long long count = -1;
  {
    const char* begin = count_token.text.data();
    const char* end = begin + count_token.text.size();
    const auto [ptr, ec] = std::from_chars(begin, end, count);
    if (ec != std::errc() || ptr != end || count < 0) {
      return ErrorAt(
          path, header.number, count_token.col,
          "expected the number of cameras (an integer >= 0), found " +
              Quote(count_token.text));
    }
  }
  if (header.tokens.size() > 1) {
    return ErrorAt(path, header.number, header.tokens[1].col,
                   "expected only the number of cameras on line " +
                       std::to_string(header.number) + ", found " +
                       Quote(header.tokens[1].text));
  }

  std::vector<NamedPose> poses;
  for (size_t l = 1; l < text.lines.size(); ++l) {
    const TextLine& line = text.lines[l];
    if (static_cast<long long>(poses.size()) == count) {
      return ErrorAt(path, line.number, line.tokens[0].col,
                     "line " + std::to_string(header.number) + " says " +
                         std::to_string(count) +
                         " cameras, but here is another line (" +
                         Quote(line.tokens[0].text) +
                         "); fix the count or remove the line");
    }
    double values[kMiddleburyNumbers] = {};
    const int n = static_cast<int>(line.tokens.size()) - 1;
    for (int i = 0; i < std::min(n, kMiddleburyNumbers); ++i) {
      const Token& token = line.tokens[i + 1];
      if (!ParseDouble(token.text, &values[i])) {
        return ErrorAt(path, line.number, token.col,
                       "expected a number for " + MiddleburyFieldName(i) +
                           ", found " + Quote(token.text));
      }
    }
    const std::string expected =
        "expected the image name and 21 numbers (K 3x3, R 3x3, t 3, row-major)";
    if (n < kMiddleburyNumbers) {
      return ErrorAt(path, line.number, line.end_col,
                     expected + ", found " + std::to_string(std::max(0, n)) +
                         " numbers after " + Quote(line.tokens[0].text));
    }
    if (n > kMiddleburyNumbers) {
      const Token& extra = line.tokens[kMiddleburyNumbers + 1];
      return ErrorAt(path, line.number, extra.col,
                     expected + ", found " + std::to_string(n) +
                         " numbers (extra " + Quote(extra.text) + ")");
    }
    Eigen::Matrix3d rotation;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) rotation(r, c) = values[9 + 3 * r + c];
    }
    Eigen::Quaterniond q;
    PERCEPT_RETURN_IF_ERROR(
        ToRotation(rotation, path, line.number, line.tokens[10].col,
                   "R (world-to-camera, fields 11-19)", &q));
    NamedPose pose;
    pose.name = std::string(line.tokens[0].text);
    pose.cam_from_world =
        Rigid3(q, Eigen::Vector3d(values[18], values[19], values[20]));
    poses.push_back(std::move(pose));
  }
  if (static_cast<long long>(poses.size()) < count) {
    return ErrorAt(path, text.eof_line, text.eof_col,
                   "unexpected end of file: line " +
                       std::to_string(header.number) + " says " +
                       std::to_string(count) + " cameras, found " +
                       std::to_string(poses.size()));
  }
  return poses;
}

std::vector<NamedPose> PosesFromReconstruction(const Reconstruction& rec) {
  std::vector<NamedPose> poses;
  poses.reserve(rec.images().size());
  for (const Image& image : rec.images()) {
    NamedPose pose;
    pose.name = image.name;
    pose.cam_from_world = image.cam_from_world;
    poses.push_back(std::move(pose));
  }
  return poses;
}

namespace {


ErrorStats Stats(const std::vector<double>& v) {
  ErrorStats stats;
  if (v.empty()) return stats;
  stats.median = Median(v);
  double sum = 0.0;
  for (const double x : v) {
    sum += x;
    stats.max = std::max(stats.max, x);
  }
  stats.mean = sum / static_cast<double>(v.size());
  return stats;
}

StatusOr<std::unordered_map<std::string, size_t>> IndexByName(
    const std::vector<NamedPose>& poses, const char* side) {
  std::unordered_map<std::string, size_t> index;
  for (size_t i = 0; i < poses.size(); ++i) {
    if (!index.emplace(poses[i].name, i).second) {
      return InvalidArgument(std::string("duplicate image name ") +
                             Quote(poses[i].name) + " in the " + side +
                             " cameras; names must be unique");
    }
  }
  return index;
}

// The file name without folders and extension: "images/0000.JPG" -> "0000".
std::string Stem(const std::string& name) {
  return std::filesystem::path(name).stem().string();
}

std::string Examples(const std::vector<std::string>& names) {
  constexpr size_t kMaxExamples = 3;
  if (names.empty()) return "none";
  std::vector<std::string> quoted;
  for (size_t i = 0; i < names.size() && i < kMaxExamples; ++i)
    quoted.push_back(Quote(names[i]));
  std::string text = Join(quoted, ", ");
  if (names.size() > kMaxExamples)
    text += ", ... (" + std::to_string(names.size()) + " in all)";
  return text;
}

Status TooFewMatches(const std::vector<NamedPose>& estimated,
                     const std::vector<NamedPose>& ground_truth,
                     const std::unordered_map<std::string, size_t>& est_index,
                     const std::unordered_map<std::string, size_t>& gt_index,
                     size_t num_matched) {
  std::vector<std::string> est_only, gt_only;
  for (const NamedPose& p : estimated) {
    if (!gt_index.count(p.name)) est_only.push_back(p.name);
  }
  for (const NamedPose& p : ground_truth) {
    if (!est_index.count(p.name)) gt_only.push_back(p.name);
  }
  std::string message =
      "camera evaluation needs at least 3 images whose names are in both the "
      "estimate and the ground truth, but only " +
      std::to_string(num_matched) + " of " + std::to_string(estimated.size()) +
      " estimated and " + std::to_string(ground_truth.size()) +
      " ground-truth names match. Estimated names not in the ground truth: " +
      Examples(est_only) +
      "; ground-truth names not in the estimate: " + Examples(gt_only);
  // The common mistake: same images, different folder prefix or extension.
  std::map<std::string, int> gt_stems;
  for (const NamedPose& p : ground_truth) ++gt_stems[Stem(p.name)];
  size_t stem_matches = 0;
  for (const NamedPose& p : estimated)
    stem_matches += gt_stems.count(Stem(p.name)) ? 1 : 0;
  if (stem_matches >= 3) {
    message += ". " + std::to_string(stem_matches) +
               " names would match ignoring folders and extensions: names are "
               "compared "
               "exactly, so rename the images or the ground-truth files";
  } else if (!est_only.empty() && !gt_only.empty()) {
    const std::string closest = ClosestMatch(est_only[0], gt_only);
    if (!closest.empty()) {
      message += ". Did you mean " + Quote(closest) + " for " +
                 Quote(est_only[0]) + "?";
    }
  }
  return FailedPrecondition(message);
}

// A small rotation w of the aligned centres about the inliers' centroid moves
// centre i by w x q_i (q_i: the ground-truth centre relative to that
// centroid), so least squares on the residuals has the normal matrix
// J = sum (|q_i|^2 I - q_i q_i^T) for w, decoupled from the translation (q
// is centred) and to first order from the scale (q_i . (w x q_i) = 0), and
// Cov(w) = sigma^2 J^-1.
void AlignmentRotationSigma(const std::vector<Eigen::Vector3d>& gt_centres,
                            const std::vector<ImageEvaluation>& images, CameraEvaluation* eval) {
  std::vector<Eigen::Vector3d> q;
  double sum_r2 = 0;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < images.size(); ++i) {
    if (!images[i].inlier) continue;
    q.push_back(gt_centres[i]);
    centroid += gt_centres[i];
    sum_r2 += images[i].center_residual.squaredNorm();
  }
  if (q.size() < 3) return;
  centroid /= static_cast<double>(q.size());
  Eigen::Matrix3d j = Eigen::Matrix3d::Zero();
  for (Eigen::Vector3d& v : q) {
    v -= centroid;
    j += v.squaredNorm() * Eigen::Matrix3d::Identity() - v * v.transpose();
  }
  const double sigma2 = sum_r2 / std::max(1.0, 3.0 * static_cast<double>(q.size()) - 7.0);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(j);
  const double smallest = eig.eigenvalues()(0);  // ascending: the weakest axis first
  if (!(smallest > 0)) return;                    // collinear: unbounded
  eval->alignment_rotation_sigma_deg = std::sqrt(sigma2 / smallest) * 180.0 / M_PI;
  eval->alignment_rotation_sigma_axis = eig.eigenvectors().col(0);
}

}  // namespace

StatusOr<CameraEvaluation> EvaluateCameras(
    const std::vector<NamedPose>& estimated,
    const std::vector<NamedPose>& ground_truth,
    const CameraEvaluationOptions& options) {
  if (!(std::isfinite(options.max_center_error) &&
        options.max_center_error >= 0.0)) {
    return InvalidArgument(
        "CameraEvaluationOptions.max_center_error must be >= 0 (0 = "
        "automatic), got " +
        FormatNumber(options.max_center_error));
  }
  PERCEPT_ASSIGN_OR_RETURN(const auto est_index,
                           IndexByName(estimated, "estimated"));
  PERCEPT_ASSIGN_OR_RETURN(const auto gt_index,
                           IndexByName(ground_truth, "ground-truth"));

  CameraEvaluation eval;
  eval.num_ground_truth = ground_truth.size();
  eval.num_estimated = estimated.size();

  // Matched pairs in ground-truth order.
  std::vector<std::pair<size_t, size_t>> matches;  // (gt, est)
  for (size_t g = 0; g < ground_truth.size(); ++g) {
    const auto it = est_index.find(ground_truth[g].name);
    if (it == est_index.end()) {
      eval.missing.push_back(ground_truth[g].name);
    } else {
      matches.emplace_back(g, it->second);
    }
  }
  eval.num_matched = matches.size();
  if (matches.size() < 3) {
    return TooFewMatches(estimated, ground_truth, est_index, gt_index,
                         matches.size());
  }

  std::vector<Eigen::Vector3d> est_centres, gt_centres;
  for (const auto& [g, e] : matches) {
    gt_centres.push_back(ground_truth[g].cam_from_world.Center());
    est_centres.push_back(estimated[e].cam_from_world.Center());
  }

  double threshold = options.max_center_error;
  if (threshold == 0.0) {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& c : gt_centres) centroid += c;
    centroid /= static_cast<double>(gt_centres.size());
    std::vector<double> distances;
    for (const Eigen::Vector3d& c : gt_centres)
      distances.push_back((c - centroid).norm());
    threshold = kAutoThresholdFraction * Median(distances);
    if (!(threshold > 0.0)) {
      return FailedPrecondition(
          "camera evaluation: the matched ground-truth camera centres (nearly) "
          "all coincide, so "
          "no automatic inlier threshold can be derived; set max_center_error");
    }
  }
  eval.threshold = threshold;

  RobustSim3Options robust;
  robust.max_error = threshold;
  robust.estimate_scale = true;
  robust.ransac.seed = options.seed;
  StatusOr<RobustSim3Result> alignment =
      EstimateSim3Robust(est_centres, gt_centres, robust);
  if (!alignment.ok()) {
    return alignment.status().WithContext(
        "aligning the " + std::to_string(matches.size()) +
        " matched estimated camera centres to the ground truth");
  }
  eval.gt_from_estimated = alignment->sim3;

  std::vector<double> center_errors, rotation_errors;
  Eigen::Matrix3d world_error_sum = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < matches.size(); ++i) {
    const NamedPose& gt = ground_truth[matches[i].first];
    const NamedPose& est = estimated[matches[i].second];
    ImageEvaluation image;
    image.name = gt.name;
    image.center_residual = gt_centres[i] - eval.gt_from_estimated * est_centres[i];
    image.center_error = image.center_residual.norm();
    const Rigid3 aligned =
        eval.gt_from_estimated.TransformPose(est.cam_from_world);
    image.rotation_error_deg = RotationAngleDeg(gt.cam_from_world.rotation *
                                                aligned.rotation.conjugate());
    world_error_sum += (gt.cam_from_world.rotation.conjugate() * aligned.rotation)
                           .toRotationMatrix();
    image.inlier = image.center_error <= threshold;
    eval.num_inliers += image.inlier ? 1 : 0;
    center_errors.push_back(image.center_error);
    rotation_errors.push_back(image.rotation_error_deg);
    eval.images.push_back(std::move(image));
  }
  eval.center_error = Stats(center_errors);
  eval.rotation_error = Stats(rotation_errors);
  eval.shared_rotation_deg =
      RotationAngleDeg(Eigen::Quaterniond(NearestRotation(world_error_sum)));
  AlignmentRotationSigma(gt_centres, eval.images, &eval);

  std::vector<double> relative_errors;
  for (size_t i = 0; i < matches.size(); ++i) {
    for (size_t j = i + 1; j < matches.size(); ++j) {
      const auto relative = [&](const NamedPose& a, const NamedPose& b) {
        return a.cam_from_world.rotation * b.cam_from_world.rotation.conjugate();
      };
      const Eigen::Quaterniond est = relative(estimated[matches[i].second],
                                              estimated[matches[j].second]);
      const Eigen::Quaterniond gt = relative(ground_truth[matches[i].first],
                                             ground_truth[matches[j].first]);
      relative_errors.push_back(RotationAngleDeg(gt * est.conjugate()));
    }
  }
  eval.relative_rotation_error = Stats(relative_errors);
  return eval;
}

}  // namespace percept::geometry
