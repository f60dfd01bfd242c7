#include "percept/core/colmap_io.h"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <string_view>
#include <system_error>
#include <unordered_map>
#include <utility>
#include <vector>

#include "percept/core/atomic_file.h"
#include "percept/core/strings.h"

namespace percept {
namespace {

// ---------------------------------------------------------------------------
// Camera model names, including the COLMAP 3.8 models percept does not
// support, so that an error can name what the file holds.

const char* const kColmapModelNames[] = {
    "SIMPLE_PINHOLE",
    "PINHOLE",
    "SIMPLE_RADIAL",
    "RADIAL",
    "OPENCV",
    "OPENCV_FISHEYE",
    "FULL_OPENCV",
    "FOV",
    "SIMPLE_RADIAL_FISHEYE",
    "RADIAL_FISHEYE",
    "THIN_PRISM_FISHEYE",
};
constexpr int32_t kNumColmapModels = static_cast<int32_t>(
    sizeof(kColmapModelNames) / sizeof(kColmapModelNames[0]));

bool IsKnownColmapModelName(std::string_view name) {
  for (const char* n : kColmapModelNames) {
    if (name == n) return true;
  }
  return false;
}

std::string SupportedModelNames() {
  std::vector<std::string> names;
  for (const CameraModelInfo& m : CameraModels()) names.emplace_back(m.name);
  return Join(names, ", ");
}

std::string SupportedModelIds() {
  std::vector<std::string> names;
  for (const CameraModelInfo& m : CameraModels()) {
    names.push_back(std::to_string(static_cast<int32_t>(m.id)) + " " + m.name);
  }
  return Join(names, ", ");
}

std::string JoinPath(const std::string& dir, const char* file) {
  return (std::filesystem::path(dir) / file).string();
}

// ---------------------------------------------------------------------------
// Number parsing (locale independent, exact).

bool ParseDouble(std::string_view s, double* v) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const char* end = s.data() + s.size();
  const auto res = std::from_chars(s.data(), end, *v);
  return res.ec == std::errc() && res.ptr == end;
}

template <typename U>
bool ParseUnsigned(std::string_view s, U* v) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const char* end = s.data() + s.size();
  const auto res = std::from_chars(s.data(), end, *v, 10);
  return res.ec == std::errc() && res.ptr == end;
}

// ---------------------------------------------------------------------------
// Text files: lines of whitespace-separated tokens; blank lines and lines
// starting with '#' carry no data. Positions are 1-based line and column.

bool IsSpace(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsSpace(s.back())) s.remove_suffix(1);
  return s;
}

// The token as shown in a message: control and non-ASCII bytes as \xNN.
std::string Printable(std::string_view s) {
  static const char kHex[] = "0123456789abcdef";
  std::string out;
  for (char c : s) {
    const unsigned char u = static_cast<unsigned char>(c);
    if (u >= 0x20 && u < 0x7f) {
      out.push_back(c);
    } else {
      out += "\\x";
      out.push_back(kHex[u >> 4]);
      out.push_back(kHex[u & 0xf]);
    }
  }
  return out;
}

struct Token {
  std::string_view text;  // empty at the end of the line
  size_t col = 1;         // 1-based column of the first character
};

class TextReader {
 public:
  TextReader(std::string path, std::string_view data)
      : path_(std::move(path)), data_(data) {}

  // Moves to the next physical line; false at the end of the data.
  bool NextLine() {
    if (next_ >= data_.size()) return false;
    size_t end = data_.find('\n', next_);
    if (end == std::string_view::npos) end = data_.size();
    line_ = data_.substr(next_, end - next_);
    if (!line_.empty() && line_.back() == '\r') line_.remove_suffix(1);
    next_ = end + 1;
    ++line_number_;
    pos_ = 0;
    return true;
  }

  // Moves to the next line that holds data; false at the end of the data.
  bool NextDataLine() {
    while (NextLine()) {
      const std::string_view t = Trim(line_);
      if (!t.empty() && t.front() != '#') return true;
    }
    return false;
  }

  // Moves to the next line that is not a comment (it may be blank).
  bool NextNonCommentLine() {
    while (NextLine()) {
      const std::string_view t = Trim(line_);
      if (t.empty() || t.front() != '#') return true;
    }
    return false;
  }

  Token NextToken() {
    SkipSpace();
    const size_t start = pos_;
    while (pos_ < line_.size() && !IsSpace(line_[pos_])) ++pos_;
    return Token{line_.substr(start, pos_ - start), start + 1};
  }

  bool HasMoreTokens() {
    SkipSpace();
    return pos_ < line_.size();
  }

  // The rest of the line without surrounding whitespace, and its column.
  Token Rest() {
    SkipSpace();
    const size_t start = pos_;
    pos_ = line_.size();
    return Token{Trim(line_.substr(start)), start + 1};
  }

  Status Expected(const Token& tok, const std::string& what) const {
    std::string got;
    if (tok.text.empty()) {
      got = "end of line";
    } else {
      got = "'" + Printable(tok.text.substr(0, 40)) +
            (tok.text.size() > 40 ? "...'" : "'");
    }
    return ErrorAt(tok.col, "expected " + what + ", got " + got);
  }

  // Error about the line after the last one read (the file ended early).
  Status ExpectedAtEof(const std::string& what) const {
    return ParseError(path_ + ":" + std::to_string(line_number_ + 1) +
                      ":1: expected " + what + ", got end of file");
  }

  Status ErrorAt(size_t col, const std::string& message) const {
    return ParseError(path_ + ":" + std::to_string(line_number_) + ":" +
                      std::to_string(col) + ": " + message);
  }

  Status ReadDouble(const char* what, double* v, Token* tok_out = nullptr) {
    const Token tok = NextToken();
    if (tok_out != nullptr) *tok_out = tok;
    if (!ParseDouble(tok.text, v)) {
      return Expected(tok, std::string(what) + " (a number)");
    }
    return Status::Ok();
  }

  // An unsigned integer in [0, max].
  template <typename U>
  Status ReadUnsigned(const char* what, U max, U* v, Token* tok_out = nullptr) {
    const Token tok = NextToken();
    if (tok_out != nullptr) *tok_out = tok;
    if (!ParseUnsigned(tok.text, v) || *v > max) {
      return Expected(tok, std::string(what) + " (an integer from 0 to " +
                               std::to_string(max) + ")");
    }
    return Status::Ok();
  }

  size_t line_number() const { return line_number_; }
  const std::string& path() const { return path_; }

 private:
  void SkipSpace() {
    while (pos_ < line_.size() && IsSpace(line_[pos_])) ++pos_;
  }

  std::string path_;
  std::string_view data_;
  size_t next_ = 0;
  std::string_view line_;
  size_t line_number_ = 0;
  size_t pos_ = 0;
};

// The largest valid value of an id type (the maximum is the invalid id).
template <typename Id>
constexpr typename Id::ValueType MaxValidId() {
  return Id::kInvalidValue - 1;
}

Status ParseCamerasText(const std::string& path, std::string_view data,
                        Reconstruction* rec) {
  TextReader in(path, data);
  std::unordered_map<uint32_t, size_t> first_line;
  while (in.NextDataLine()) {
    Camera camera;
    uint32_t id = 0;
    Token id_tok;
    PERCEPT_RETURN_IF_ERROR(
        in.ReadUnsigned("CAMERA_ID", MaxValidId<CameraId>(), &id, &id_tok));
    if (rec->cameras().Contains(CameraId(id))) {
      const auto it = first_line.find(id);
      return in.Expected(id_tok,
                         "a unique CAMERA_ID" +
                             (it == first_line.end()
                                  ? std::string(" (it is already in the model)")
                                  : " (already defined on line " +
                                        std::to_string(it->second) + ")"));
    }
    camera.id = CameraId(id);

    const Token model_tok = in.NextToken();
    const std::optional<CameraModelId> model =
        CameraModelFromName(std::string(model_tok.text));
    if (!model.has_value()) {
      if (IsKnownColmapModelName(model_tok.text)) {
        return in.ErrorAt(model_tok.col,
                          "camera model " + std::string(model_tok.text) +
                              " is not supported; expected one of " +
                              SupportedModelNames());
      }
      return in.Expected(model_tok,
                         "MODEL (one of " + SupportedModelNames() + ")");
    }
    camera.model = *model;
    const uint64_t kMax = std::numeric_limits<uint64_t>::max();
    PERCEPT_RETURN_IF_ERROR(in.ReadUnsigned("WIDTH", kMax, &camera.width));
    PERCEPT_RETURN_IF_ERROR(in.ReadUnsigned("HEIGHT", kMax, &camera.height));

    const CameraModelInfo& info = GetCameraModelInfo(camera.model);
    const size_t num_params = static_cast<size_t>(info.num_params);
    camera.params.reserve(num_params);
    while (in.HasMoreTokens()) {
      if (camera.params.size() == num_params) {
        const Token extra = in.NextToken();
        size_t count = num_params + 1;
        while (in.HasMoreTokens()) {
          in.NextToken();
          ++count;
        }
        return in.ErrorAt(extra.col, std::string("expected ") +
                                         std::to_string(num_params) +
                                         " parameters for camera model " +
                                         info.name + " (" + info.param_names +
                                         "), got " + std::to_string(count));
      }
      double v = 0.0;
      PERCEPT_RETURN_IF_ERROR(in.ReadDouble("a camera parameter", &v));
      camera.params.push_back(v);
    }
    if (camera.params.size() != num_params) {
      const Token end = in.NextToken();
      return in.ErrorAt(end.col,
                        std::string("expected ") + std::to_string(num_params) +
                            " parameters for camera model " + info.name + " (" +
                            info.param_names + "), got " +
                            std::to_string(camera.params.size()));
    }
    first_line.emplace(id, in.line_number());
    rec->cameras().Insert(camera.id, std::move(camera));
  }
  return Status::Ok();
}

// Keeps the parsed quaternion bit-exact unless it is clearly not unit length.
bool MakeRotation(double qw, double qx, double qy, double qz,
                  Eigen::Quaterniond* q) {
  *q = Eigen::Quaterniond(qw, qx, qy, qz);
  const double norm = q->norm();
  if (!std::isfinite(norm) || norm == 0.0) return false;
  if (std::abs(norm - 1.0) > 1e-6) q->normalize();
  return true;
}

Status ParseImagesText(const std::string& path, std::string_view data,
                       Reconstruction* rec) {
  TextReader in(path, data);
  std::unordered_map<uint32_t, size_t> first_line;
  while (in.NextDataLine()) {
    Image image;
    uint32_t id = 0;
    Token id_tok;
    PERCEPT_RETURN_IF_ERROR(
        in.ReadUnsigned("IMAGE_ID", MaxValidId<ImageId>(), &id, &id_tok));
    if (rec->images().Contains(ImageId(id))) {
      const auto it = first_line.find(id);
      return in.Expected(id_tok,
                         "a unique IMAGE_ID" +
                             (it == first_line.end()
                                  ? std::string(" (it is already in the model)")
                                  : " (already defined on line " +
                                        std::to_string(it->second) + ")"));
    }
    image.id = ImageId(id);

    double q[4], t[3];
    Token qw_tok;
    PERCEPT_RETURN_IF_ERROR(in.ReadDouble("QW", &q[0], &qw_tok));
    PERCEPT_RETURN_IF_ERROR(in.ReadDouble("QX", &q[1]));
    PERCEPT_RETURN_IF_ERROR(in.ReadDouble("QY", &q[2]));
    PERCEPT_RETURN_IF_ERROR(in.ReadDouble("QZ", &q[3]));
    PERCEPT_RETURN_IF_ERROR(in.ReadDouble("TX", &t[0]));
    PERCEPT_RETURN_IF_ERROR(in.ReadDouble("TY", &t[1]));
    PERCEPT_RETURN_IF_ERROR(in.ReadDouble("TZ", &t[2]));
    if (!MakeRotation(q[0], q[1], q[2], q[3], &image.cam_from_world.rotation)) {
      return in.ErrorAt(qw_tok.col,
                        "expected a nonzero, finite quaternion QW QX QY QZ");
    }
    image.cam_from_world.translation = Eigen::Vector3d(t[0], t[1], t[2]);

    uint32_t camera_id = 0;
    PERCEPT_RETURN_IF_ERROR(
        in.ReadUnsigned("CAMERA_ID", MaxValidId<CameraId>(), &camera_id));
    image.camera_id = CameraId(camera_id);
    const Token name = in.Rest();
    if (name.text.empty()) return in.Expected(name, "NAME");
    image.name = std::string(name.text);
    first_line.emplace(id, in.line_number());

    // The keypoints are on the very next line (which is empty when the image
    // has none); only comment lines may come in between.
    if (!in.NextNonCommentLine()) {
      return in.ExpectedAtEof("the POINTS2D line of image " +
                              std::to_string(id));
    }
    while (in.HasMoreTokens()) {
      Point2D p;
      PERCEPT_RETURN_IF_ERROR(in.ReadDouble("X", &p.xy.x()));
      PERCEPT_RETURN_IF_ERROR(in.ReadDouble("Y", &p.xy.y()));
      const Token tok = in.NextToken();
      uint64_t pid = 0;
      if (tok.text == "-1") {
        p.point3D_id = Point3DId::Invalid();
      } else if (ParseUnsigned(tok.text, &pid)) {
        p.point3D_id = Point3DId(pid);
      } else {
        return in.Expected(tok, "POINT3D_ID (an integer, or -1 for none)");
      }
      image.points2D.push_back(p);
    }
    rec->images().Insert(image.id, std::move(image));
  }
  return Status::Ok();
}

Status ParsePoints3DText(const std::string& path, std::string_view data,
                         Reconstruction* rec) {
  TextReader in(path, data);
  std::unordered_map<uint64_t, size_t> first_line;
  while (in.NextDataLine()) {
    Point3D point;
    uint64_t id = 0;
    Token id_tok;
    PERCEPT_RETURN_IF_ERROR(
        in.ReadUnsigned("POINT3D_ID", MaxValidId<Point3DId>(), &id, &id_tok));
    if (rec->points3D().Contains(Point3DId(id))) {
      const auto it = first_line.find(id);
      return in.Expected(id_tok,
                         "a unique POINT3D_ID" +
                             (it == first_line.end()
                                  ? std::string(" (it is already in the model)")
                                  : " (already defined on line " +
                                        std::to_string(it->second) + ")"));
    }
    point.id = Point3DId(id);
    PERCEPT_RETURN_IF_ERROR(in.ReadDouble("X", &point.xyz.x()));
    PERCEPT_RETURN_IF_ERROR(in.ReadDouble("Y", &point.xyz.y()));
    PERCEPT_RETURN_IF_ERROR(in.ReadDouble("Z", &point.xyz.z()));
    const char* const kColorNames[3] = {"R", "G", "B"};
    for (int c = 0; c < 3; ++c) {
      uint8_t v = 0;
      PERCEPT_RETURN_IF_ERROR(
          in.ReadUnsigned(kColorNames[c], static_cast<uint8_t>(255), &v));
      point.color[static_cast<size_t>(c)] = v;
    }
    PERCEPT_RETURN_IF_ERROR(in.ReadDouble("ERROR", &point.error));
    while (in.HasMoreTokens()) {
      TrackElement el;
      uint32_t image_id = 0;
      PERCEPT_RETURN_IF_ERROR(in.ReadUnsigned(
          "IMAGE_ID of a track element", MaxValidId<ImageId>(), &image_id));
      el.image_id = ImageId(image_id);
      PERCEPT_RETURN_IF_ERROR(in.ReadUnsigned(
          "POINT2D_IDX of a track element",
          std::numeric_limits<uint32_t>::max(), &el.point2D_idx));
      point.track.push_back(el);
    }
    first_line.emplace(id, in.line_number());
    rec->points3D().Insert(point.id, std::move(point));
  }
  return Status::Ok();
}

// ---------------------------------------------------------------------------
// Binary files: little-endian fields. Errors give the byte offset of the
// field, what was expected there and the file size.

class BinaryReader {
 public:
  BinaryReader(std::string path, std::string_view data)
      : path_(std::move(path)), data_(data) {}

  size_t offset() const { return offset_; }
  size_t remaining() const { return data_.size() - offset_; }
  bool AtEnd() const { return offset_ == data_.size(); }

  // What is being read, for messages ("image 3", "point record 17").
  void SetRecord(std::string record) { record_ = std::move(record); }

  Status ErrorAt(size_t at, const std::string& message) const {
    return ParseError(path_ + ": byte " + std::to_string(at) + ": " + message +
                      " (file has " + std::to_string(data_.size()) + " bytes)");
  }

  Status Need(size_t n, const char* field) const {
    if (remaining() >= n) return Status::Ok();
    return ErrorAt(
        offset_, "expected " + std::to_string(n) + " bytes for " + field +
                     Of() + ", got " +
                     (remaining() == 0 ? std::string("end of file")
                                       : "only " + std::to_string(remaining()) +
                                             " before the end of file"));
  }

  // Checks that `count` items of at least `item_size` bytes can follow.
  Status NeedCount(uint64_t count, size_t item_size, size_t count_offset,
                   const char* items) const {
    if (count <= remaining() / item_size) return Status::Ok();
    return ErrorAt(count_offset,
                   "expected a count of " + std::string(items) + Of() +
                       " that fits in the " + std::to_string(remaining()) +
                       " bytes that follow (at least " +
                       std::to_string(item_size) + " bytes each), got " +
                       std::to_string(count) +
                       ": the file is truncated or the count is corrupt");
  }

  // Unchecked reads; call Need() first.
  uint64_t LoadLE(int n) {
    uint64_t v = 0;
    for (int i = n - 1; i >= 0; --i) {
      v = (v << 8) |
          static_cast<unsigned char>(data_[offset_ + static_cast<size_t>(i)]);
    }
    offset_ += static_cast<size_t>(n);
    return v;
  }
  uint8_t U8() { return static_cast<uint8_t>(LoadLE(1)); }
  uint32_t U32() { return static_cast<uint32_t>(LoadLE(4)); }
  uint64_t U64() { return LoadLE(8); }
  int32_t I32() {
    const uint32_t u = U32();
    int32_t v;
    std::memcpy(&v, &u, sizeof(v));
    return v;
  }
  double F64() {
    const uint64_t u = U64();
    double v;
    std::memcpy(&v, &u, sizeof(v));
    return v;
  }

  Status ReadU8(const char* field, uint8_t* v) {
    PERCEPT_RETURN_IF_ERROR(Need(1, field));
    *v = U8();
    return Status::Ok();
  }
  Status ReadU32(const char* field, uint32_t* v) {
    PERCEPT_RETURN_IF_ERROR(Need(4, field));
    *v = U32();
    return Status::Ok();
  }
  Status ReadI32(const char* field, int32_t* v) {
    PERCEPT_RETURN_IF_ERROR(Need(4, field));
    *v = I32();
    return Status::Ok();
  }
  Status ReadU64(const char* field, uint64_t* v) {
    PERCEPT_RETURN_IF_ERROR(Need(8, field));
    *v = U64();
    return Status::Ok();
  }
  Status ReadF64(const char* field, double* v) {
    PERCEPT_RETURN_IF_ERROR(Need(8, field));
    *v = F64();
    return Status::Ok();
  }

  // A string ending with '\0' (not included).
  Status ReadCString(const char* field, std::string* s) {
    const size_t end = data_.find('\0', offset_);
    if (end == std::string_view::npos) {
      return ErrorAt(offset_, "expected " + std::string(field) + Of() +
                                  " ending with a '\\0' byte, got end of file");
    }
    s->assign(data_.data() + offset_, end - offset_);
    offset_ = end + 1;
    return Status::Ok();
  }

  Status ExpectEnd(const char* after) const {
    if (AtEnd()) return Status::Ok();
    return ErrorAt(offset_, "expected end of file after " + std::string(after) +
                                ", got " + std::to_string(remaining()) +
                                " more bytes");
  }

 private:
  std::string Of() const { return record_.empty() ? "" : " of " + record_; }

  std::string path_;
  std::string_view data_;
  size_t offset_ = 0;
  std::string record_;
};

std::string Nth(uint64_t i) { return "record " + std::to_string(i + 1); }

// Sizes of the smallest possible records, to reject absurd counts before
// allocating anything.
constexpr size_t kMinCameraBytes = 4 + 4 + 8 + 8 + 3 * 8;
constexpr size_t kMinImageBytes = 4 + 7 * 8 + 4 + 1 + 8;
constexpr size_t kMinPointBytes = 8 + 3 * 8 + 3 + 8 + 8;
constexpr size_t kPoint2DBytes = 8 + 8 + 8;
constexpr size_t kTrackElementBytes = 4 + 4;

Status ParseCamerasBinary(const std::string& path, std::string_view data,
                          Reconstruction* rec) {
  BinaryReader in(path, data);
  uint64_t count = 0;
  PERCEPT_RETURN_IF_ERROR(in.ReadU64("the number of cameras", &count));
  PERCEPT_RETURN_IF_ERROR(in.NeedCount(count, kMinCameraBytes, 0, "cameras"));
  std::unordered_map<uint32_t, size_t> first_offset;
  for (uint64_t i = 0; i < count; ++i) {
    in.SetRecord("camera " + Nth(i));
    Camera camera;
    const size_t id_offset = in.offset();
    uint32_t id = 0;
    PERCEPT_RETURN_IF_ERROR(in.ReadU32("camera_id", &id));
    if (!CameraId(id).IsValid() || rec->cameras().Contains(CameraId(id))) {
      const auto it = first_offset.find(id);
      return in.ErrorAt(id_offset,
                        "expected a unique, valid camera_id, got " +
                            std::to_string(id) +
                            (it == first_offset.end()
                                 ? std::string()
                                 : " again (first at byte " +
                                       std::to_string(it->second) + ")"));
    }
    camera.id = CameraId(id);
    in.SetRecord("camera " + std::to_string(id));
    const size_t model_offset = in.offset();
    int32_t model_id = 0;
    PERCEPT_RETURN_IF_ERROR(in.ReadI32("model_id", &model_id));
    const std::optional<CameraModelId> model =
        CameraModelFromColmapId(model_id);
    if (!model.has_value()) {
      std::string what = "camera model id " + std::to_string(model_id);
      if (model_id >= 0 && model_id < kNumColmapModels) {
        what += " (" + std::string(kColmapModelNames[model_id]) +
                ") is not supported";
      } else {
        what += " is unknown";
      }
      return in.ErrorAt(model_offset,
                        what + "; expected one of " + SupportedModelIds());
    }
    camera.model = *model;
    PERCEPT_RETURN_IF_ERROR(in.ReadU64("width", &camera.width));
    PERCEPT_RETURN_IF_ERROR(in.ReadU64("height", &camera.height));
    const CameraModelInfo& info = GetCameraModelInfo(camera.model);
    const std::string params_field = std::to_string(info.num_params) + " " +
                                     info.name + " parameters (" +
                                     info.param_names + ")";
    PERCEPT_RETURN_IF_ERROR(in.Need(static_cast<size_t>(info.num_params) * 8,
                                    params_field.c_str()));
    camera.params.resize(static_cast<size_t>(info.num_params));
    for (double& p : camera.params) p = in.F64();
    first_offset.emplace(id, id_offset);
    rec->cameras().Insert(camera.id, std::move(camera));
  }
  return in.ExpectEnd("the last camera");
}

Status ParseImagesBinary(const std::string& path, std::string_view data,
                         Reconstruction* rec) {
  BinaryReader in(path, data);
  uint64_t count = 0;
  PERCEPT_RETURN_IF_ERROR(in.ReadU64("the number of images", &count));
  PERCEPT_RETURN_IF_ERROR(in.NeedCount(count, kMinImageBytes, 0, "images"));
  std::unordered_map<uint32_t, size_t> first_offset;
  for (uint64_t i = 0; i < count; ++i) {
    in.SetRecord("image " + Nth(i));
    Image image;
    const size_t id_offset = in.offset();
    uint32_t id = 0;
    PERCEPT_RETURN_IF_ERROR(in.ReadU32("image_id", &id));
    if (!ImageId(id).IsValid() || rec->images().Contains(ImageId(id))) {
      const auto it = first_offset.find(id);
      return in.ErrorAt(id_offset,
                        "expected a unique, valid image_id, got " +
                            std::to_string(id) +
                            (it == first_offset.end()
                                 ? std::string()
                                 : " again (first at byte " +
                                       std::to_string(it->second) + ")"));
    }
    image.id = ImageId(id);
    in.SetRecord("image " + std::to_string(id));
    const size_t q_offset = in.offset();
    double q[4], t[3];
    PERCEPT_RETURN_IF_ERROR(in.ReadF64("qw", &q[0]));
    PERCEPT_RETURN_IF_ERROR(in.ReadF64("qx", &q[1]));
    PERCEPT_RETURN_IF_ERROR(in.ReadF64("qy", &q[2]));
    PERCEPT_RETURN_IF_ERROR(in.ReadF64("qz", &q[3]));
    PERCEPT_RETURN_IF_ERROR(in.ReadF64("tx", &t[0]));
    PERCEPT_RETURN_IF_ERROR(in.ReadF64("ty", &t[1]));
    PERCEPT_RETURN_IF_ERROR(in.ReadF64("tz", &t[2]));
    if (!MakeRotation(q[0], q[1], q[2], q[3], &image.cam_from_world.rotation)) {
      return in.ErrorAt(q_offset,
                        "expected a nonzero, finite quaternion qw qx qy qz "
                        "of image " +
                            std::to_string(id));
    }
    image.cam_from_world.translation = Eigen::Vector3d(t[0], t[1], t[2]);
    uint32_t camera_id = 0;
    PERCEPT_RETURN_IF_ERROR(in.ReadU32("camera_id", &camera_id));
    image.camera_id = CameraId(camera_id);
    PERCEPT_RETURN_IF_ERROR(in.ReadCString("the name", &image.name));
    const size_t count_offset = in.offset();
    uint64_t num_points2D = 0;
    PERCEPT_RETURN_IF_ERROR(in.ReadU64("num_points2D", &num_points2D));
    PERCEPT_RETURN_IF_ERROR(
        in.NeedCount(num_points2D, kPoint2DBytes, count_offset, "points2D"));
    image.points2D.resize(static_cast<size_t>(num_points2D));
    for (Point2D& p : image.points2D) {
      p.xy.x() = in.F64();
      p.xy.y() = in.F64();
      p.point3D_id = Point3DId(in.U64());
    }
    first_offset.emplace(id, id_offset);
    rec->images().Insert(image.id, std::move(image));
  }
  return in.ExpectEnd("the last image");
}

Status ParsePoints3DBinary(const std::string& path, std::string_view data,
                           Reconstruction* rec) {
  BinaryReader in(path, data);
  uint64_t count = 0;
  PERCEPT_RETURN_IF_ERROR(in.ReadU64("the number of points", &count));
  PERCEPT_RETURN_IF_ERROR(in.NeedCount(count, kMinPointBytes, 0, "points"));
  std::unordered_map<uint64_t, size_t> first_offset;
  for (uint64_t i = 0; i < count; ++i) {
    in.SetRecord("point " + Nth(i));
    Point3D point;
    const size_t id_offset = in.offset();
    uint64_t id = 0;
    PERCEPT_RETURN_IF_ERROR(in.ReadU64("point3D_id", &id));
    if (!Point3DId(id).IsValid() || rec->points3D().Contains(Point3DId(id))) {
      const auto it = first_offset.find(id);
      return in.ErrorAt(id_offset,
                        "expected a unique, valid point3D_id, got " +
                            std::to_string(id) +
                            (it == first_offset.end()
                                 ? std::string()
                                 : " again (first at byte " +
                                       std::to_string(it->second) + ")"));
    }
    point.id = Point3DId(id);
    in.SetRecord("point " + std::to_string(id));
    PERCEPT_RETURN_IF_ERROR(in.ReadF64("x", &point.xyz.x()));
    PERCEPT_RETURN_IF_ERROR(in.ReadF64("y", &point.xyz.y()));
    PERCEPT_RETURN_IF_ERROR(in.ReadF64("z", &point.xyz.z()));
    PERCEPT_RETURN_IF_ERROR(in.ReadU8("r", &point.color[0]));
    PERCEPT_RETURN_IF_ERROR(in.ReadU8("g", &point.color[1]));
    PERCEPT_RETURN_IF_ERROR(in.ReadU8("b", &point.color[2]));
    PERCEPT_RETURN_IF_ERROR(in.ReadF64("error", &point.error));
    const size_t count_offset = in.offset();
    uint64_t track_length = 0;
    PERCEPT_RETURN_IF_ERROR(in.ReadU64("track_length", &track_length));
    PERCEPT_RETURN_IF_ERROR(in.NeedCount(track_length, kTrackElementBytes,
                                         count_offset, "track elements"));
    point.track.resize(static_cast<size_t>(track_length));
    for (TrackElement& el : point.track) {
      el.image_id = ImageId(in.U32());
      el.point2D_idx = in.U32();
    }
    first_offset.emplace(id, id_offset);
    rec->points3D().Insert(point.id, std::move(point));
  }
  return in.ExpectEnd("the last point");
}

// ---------------------------------------------------------------------------
// Writers.

void AppendLE(std::string* out, uint64_t v, int n) {
  for (int i = 0; i < n; ++i) {
    out->push_back(static_cast<char>(static_cast<unsigned char>(v & 0xFFu)));
    v >>= 8;
  }
}
void AppendU8(std::string* out, uint8_t v) { AppendLE(out, v, 1); }
void AppendU32(std::string* out, uint32_t v) { AppendLE(out, v, 4); }
void AppendU64(std::string* out, uint64_t v) { AppendLE(out, v, 8); }
void AppendI32(std::string* out, int32_t v) {
  uint32_t u;
  std::memcpy(&u, &v, sizeof(u));
  AppendU32(out, u);
}
void AppendF64(std::string* out, double v) {
  uint64_t u;
  std::memcpy(&u, &v, sizeof(u));
  AppendU64(out, u);
}

// Appends " " + value, or just value at the start of a line.
void AppendField(std::string* line, const std::string& value) {
  if (!line->empty() && line->back() != '\n') line->push_back(' ');
  line->append(value);
}

// Checks what the writers cannot represent, so that a written model always
// reads back.
Status CheckWritable(const Reconstruction& rec, ColmapFormat format) {
  for (const Camera& camera : rec.cameras()) {
    if (!CameraModelFromColmapId(static_cast<int32_t>(camera.model))) {
      return InvalidArgument(
          "camera " + std::to_string(camera.id.value()) +
          " has an unknown model id " +
          std::to_string(static_cast<int32_t>(camera.model)));
    }
    PERCEPT_RETURN_IF_ERROR(camera.Check().WithContext(
        "camera " + std::to_string(camera.id.value())));
  }
  for (const Image& image : rec.images()) {
    const std::string which = "image " + std::to_string(image.id.value());
    if (format == ColmapFormat::kBinary) {
      if (image.name.find('\0') != std::string::npos) {
        return InvalidArgument(which + ": the name contains a '\\0' byte");
      }
    } else {
      if (image.name.empty() || Trim(image.name) != image.name ||
          image.name.find_first_of("\n\r") != std::string::npos) {
        return InvalidArgument(which + ": the name '" + image.name +
                               "' cannot be written as COLMAP text (empty, "
                               "surrounding whitespace or a line break)");
      }
    }
  }
  return Status::Ok();
}

Status ReadWith(const std::string& path, Reconstruction* rec,
                Status (*parse)(const std::string&, std::string_view,
                                Reconstruction*)) {
  PERCEPT_ASSIGN_OR_RETURN(const std::string data, ReadFile(path));
  return parse(path, data, rec);
}

}  // namespace

// ---------------------------------------------------------------------------
// Public API.

Status ReadCamerasText(const std::string& path, Reconstruction* rec) {
  return ReadWith(path, rec, ParseCamerasText);
}
Status ReadImagesText(const std::string& path, Reconstruction* rec) {
  return ReadWith(path, rec, ParseImagesText);
}
Status ReadPoints3DText(const std::string& path, Reconstruction* rec) {
  return ReadWith(path, rec, ParsePoints3DText);
}
Status ReadCamerasBinary(const std::string& path, Reconstruction* rec) {
  return ReadWith(path, rec, ParseCamerasBinary);
}
Status ReadImagesBinary(const std::string& path, Reconstruction* rec) {
  return ReadWith(path, rec, ParseImagesBinary);
}
Status ReadPoints3DBinary(const std::string& path, Reconstruction* rec) {
  return ReadWith(path, rec, ParsePoints3DBinary);
}

std::string CamerasText(const Reconstruction& rec) {
  std::string out;
  out += "# Camera list with one line of data per camera:\n";
  out += "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
  out += "# Number of cameras: " + std::to_string(rec.cameras().size()) + "\n";
  for (const Camera& camera : rec.cameras()) {
    std::string line = std::to_string(camera.id.value());
    AppendField(&line, GetCameraModelInfo(camera.model).name);
    AppendField(&line, std::to_string(camera.width));
    AppendField(&line, std::to_string(camera.height));
    for (double p : camera.params) AppendField(&line, FormatDouble17(p));
    out += line;
    out += '\n';
  }
  return out;
}

std::string ImagesText(const Reconstruction& rec) {
  std::string out;
  out += "# Image list with two lines of data per image:\n";
  out += "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n";
  out += "#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
  out += "# Number of images: " + std::to_string(rec.images().size()) +
         ", mean observations per image: " +
         FormatDouble17(rec.MeanObservationsPerImage()) + "\n";
  for (const Image& image : rec.images()) {
    const Eigen::Quaterniond& q = image.cam_from_world.rotation;
    const Eigen::Vector3d& t = image.cam_from_world.translation;
    std::string line = std::to_string(image.id.value());
    for (double v : {q.w(), q.x(), q.y(), q.z(), t.x(), t.y(), t.z()}) {
      AppendField(&line, FormatDouble17(v));
    }
    AppendField(&line, std::to_string(image.camera_id.value()));
    AppendField(&line, image.name);
    line += '\n';
    for (const Point2D& p : image.points2D) {
      AppendField(&line, FormatDouble17(p.xy.x()));
      AppendField(&line, FormatDouble17(p.xy.y()));
      AppendField(&line, p.point3D_id.IsValid()
                             ? std::to_string(p.point3D_id.value())
                             : std::string("-1"));
    }
    line += '\n';
    out += line;
  }
  return out;
}

std::string Points3DText(const Reconstruction& rec) {
  std::string out;
  out += "# 3D point list with one line of data per point:\n";
  out +=
      "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, "
      "POINT2D_IDX)\n";
  out += "# Number of points: " + std::to_string(rec.points3D().size()) +
         ", mean track length: " + FormatDouble17(rec.MeanTrackLength()) + "\n";
  for (const Point3D& point : rec.points3D()) {
    std::string line = std::to_string(point.id.value());
    for (int k = 0; k < 3; ++k)
      AppendField(&line, FormatDouble17(point.xyz[k]));
    for (uint8_t c : point.color) AppendField(&line, std::to_string(int{c}));
    AppendField(&line, FormatDouble17(point.error));
    for (const TrackElement& el : point.track) {
      AppendField(&line, std::to_string(el.image_id.value()));
      AppendField(&line, std::to_string(el.point2D_idx));
    }
    line += '\n';
    out += line;
  }
  return out;
}

std::string CamerasBinary(const Reconstruction& rec) {
  std::string out;
  AppendU64(&out, rec.cameras().size());
  for (const Camera& camera : rec.cameras()) {
    AppendU32(&out, camera.id.value());
    AppendI32(&out, static_cast<int32_t>(camera.model));
    AppendU64(&out, camera.width);
    AppendU64(&out, camera.height);
    for (double p : camera.params) AppendF64(&out, p);
  }
  return out;
}

std::string ImagesBinary(const Reconstruction& rec) {
  std::string out;
  size_t bytes = 8;
  for (const Image& image : rec.images()) {
    bytes += kMinImageBytes + image.name.size() +
             kPoint2DBytes * image.points2D.size();
  }
  out.reserve(bytes);
  AppendU64(&out, rec.images().size());
  for (const Image& image : rec.images()) {
    const Eigen::Quaterniond& q = image.cam_from_world.rotation;
    const Eigen::Vector3d& t = image.cam_from_world.translation;
    AppendU32(&out, image.id.value());
    for (double v : {q.w(), q.x(), q.y(), q.z(), t.x(), t.y(), t.z()}) {
      AppendF64(&out, v);
    }
    AppendU32(&out, image.camera_id.value());
    out.append(image.name);
    out.push_back('\0');
    AppendU64(&out, image.points2D.size());
    for (const Point2D& p : image.points2D) {
      AppendF64(&out, p.xy.x());
      AppendF64(&out, p.xy.y());
      AppendU64(&out, p.point3D_id.value());
    }
  }
  return out;
}

std::string Points3DBinary(const Reconstruction& rec) {
  std::string out;
  size_t bytes = 8;
  for (const Point3D& point : rec.points3D()) {
    bytes += kMinPointBytes + kTrackElementBytes * point.track.size();
  }
  out.reserve(bytes);
  AppendU64(&out, rec.points3D().size());
  for (const Point3D& point : rec.points3D()) {
    AppendU64(&out, point.id.value());
    for (int k = 0; k < 3; ++k) AppendF64(&out, point.xyz[k]);
    for (uint8_t c : point.color) AppendU8(&out, c);
    AppendF64(&out, point.error);
    AppendU64(&out, point.track.size());
    for (const TrackElement& el : point.track) {
      AppendU32(&out, el.image_id.value());
      AppendU32(&out, el.point2D_idx);
    }
  }
  return out;
}

StatusOr<Reconstruction> ReadColmapModel(const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    return NotFound(dir + ": no such folder (expected a COLMAP model folder)");
  }
  const char* const kBinary[] = {"cameras.bin", "images.bin", "points3D.bin"};
  const char* const kText[] = {"cameras.txt", "images.txt", "points3D.txt"};
  auto all_exist = [&](const char* const* names) {
    for (int i = 0; i < 3; ++i) {
      if (!fs::is_regular_file(JoinPath(dir, names[i]), ec)) return false;
    }
    return true;
  };
  if (all_exist(kBinary)) return ReadColmapModel(dir, ColmapFormat::kBinary);
  if (all_exist(kText)) return ReadColmapModel(dir, ColmapFormat::kText);
  std::vector<std::string> present;
  for (const char* const* names : {kBinary, kText}) {
    for (int i = 0; i < 3; ++i) {
      if (fs::is_regular_file(JoinPath(dir, names[i]), ec)) {
        present.emplace_back(names[i]);
      }
    }
  }
  return NotFound(
      dir +
      ": no COLMAP model: expected cameras.bin, images.bin and points3D.bin, "
      "or cameras.txt, images.txt and points3D.txt" +
      (present.empty() ? std::string(", found none of them")
                       : ", found only " + Join(present, ", ")));
}

StatusOr<Reconstruction> ReadColmapModel(const std::string& dir,
                                         ColmapFormat format) {
  Reconstruction rec;
  if (format == ColmapFormat::kBinary) {
    PERCEPT_RETURN_IF_ERROR(
        ReadCamerasBinary(JoinPath(dir, "cameras.bin"), &rec));
    PERCEPT_RETURN_IF_ERROR(
        ReadImagesBinary(JoinPath(dir, "images.bin"), &rec));
    PERCEPT_RETURN_IF_ERROR(
        ReadPoints3DBinary(JoinPath(dir, "points3D.bin"), &rec));
  } else {
    PERCEPT_RETURN_IF_ERROR(
        ReadCamerasText(JoinPath(dir, "cameras.txt"), &rec));
    PERCEPT_RETURN_IF_ERROR(ReadImagesText(JoinPath(dir, "images.txt"), &rec));
    PERCEPT_RETURN_IF_ERROR(
        ReadPoints3DText(JoinPath(dir, "points3D.txt"), &rec));
  }
  const Status check = rec.Check();
  if (!check.ok())
    return check.WithContext(dir + ": inconsistent COLMAP model");
  return rec;
}

Status WriteColmapModel(const Reconstruction& rec, const std::string& dir,
                        ColmapFormat format) {
  PERCEPT_RETURN_IF_ERROR(
      CheckWritable(rec, format)
          .WithContext("cannot write a COLMAP model to " + dir));
  PERCEPT_RETURN_IF_ERROR(MakeDirs(dir));
  if (format == ColmapFormat::kBinary) {
    PERCEPT_RETURN_IF_ERROR(
        WriteFileAtomic(JoinPath(dir, "cameras.bin"), CamerasBinary(rec)));
    PERCEPT_RETURN_IF_ERROR(
        WriteFileAtomic(JoinPath(dir, "images.bin"), ImagesBinary(rec)));
    return WriteFileAtomic(JoinPath(dir, "points3D.bin"), Points3DBinary(rec));
  }
  PERCEPT_RETURN_IF_ERROR(
      WriteFileAtomic(JoinPath(dir, "cameras.txt"), CamerasText(rec)));
  PERCEPT_RETURN_IF_ERROR(
      WriteFileAtomic(JoinPath(dir, "images.txt"), ImagesText(rec)));
  return WriteFileAtomic(JoinPath(dir, "points3D.txt"), Points3DText(rec));
}

}  // namespace percept
