// Point-cloud readers and writers: PLY, PCD, XYZ/TXT.
//
// Every reader works on the whole file in memory. Headers are parsed line by
// line (errors give line:col); binary bodies are described as typed columns
// (base pointer, stride, scalar type, byte order) over the file's bytes and
// converted in one pass per attribute, after every count read from the file
// has been checked against the bytes that are actually there. ASCII bodies are
// parsed into a table of doubles first and then described by the same
// columns, so the attribute mapping is written once.
#include "percept/cloud/io.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <string_view>
#include <utility>

#include "lzf.h"
#include "percept/core/atomic_file.h"
#include "percept/core/ply.h"
#include "percept/core/strings.h"

namespace percept::cloud {
namespace {

// ---------------------------------------------------------------------------
// Small helpers: file reading, error messages, tokens, numbers.

// A scratch buffer of bytes. Large ones are mapped with MAP_POPULATE: the
// pages are made present in one call instead of one page fault per 4 KiB,
// which dominates reading time on virtual machines. Not zero-filled by
// new[]; the caller writes every byte it reads.
class Buffer {
 public:
  Buffer() = default;
  explicit Buffer(size_t size) : size_(size) {
    constexpr size_t kMapAbove = size_t{1} << 18;
    if (size >= kMapAbove) {
      void* p = ::mmap(nullptr, size, PROT_READ | PROT_WRITE,
                       MAP_PRIVATE | MAP_ANONYMOUS | MAP_POPULATE, -1, 0);
      if (p != MAP_FAILED) {
        data_ = static_cast<char*>(p);
        mapped_ = true;
        return;
      }
    }
    data_ = new char[std::max<size_t>(size, 1)];
  }
  ~Buffer() { Release(); }
  Buffer(Buffer&& o) noexcept { *this = std::move(o); }
  Buffer& operator=(Buffer&& o) noexcept {
    if (this != &o) {
      Release();
      data_ = std::exchange(o.data_, nullptr);
      size_ = std::exchange(o.size_, 0);
      mapped_ = std::exchange(o.mapped_, false);
    }
    return *this;
  }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;

  char* data() const { return data_; }
  size_t size() const { return size_; }
  void Shrink(size_t size) { size_ = std::min(size_, size); }  // logical size only

 private:
  void Release() {
    if (data_ == nullptr) return;
    if (mapped_) {
      ::munmap(data_, size_);
    } else {
      delete[] data_;
    }
    data_ = nullptr;
  }
  char* data_ = nullptr;
  size_t size_ = 0;
  bool mapped_ = false;
};

// Makes the pages of a freshly allocated output array present in one call
// (as Buffer does for scratch memory). Best effort: older kernels lack
// MADV_POPULATE_WRITE and the pages then fault in as they are written.
void Prefault(void* p, size_t bytes) {
#ifdef MADV_POPULATE_WRITE
  constexpr size_t kMin = size_t{1} << 16;
  if (bytes < kMin) return;
  const auto page = static_cast<uintptr_t>(::sysconf(_SC_PAGESIZE));
  const uintptr_t begin = (reinterpret_cast<uintptr_t>(p) + page - 1) & ~(page - 1);
  const uintptr_t end = (reinterpret_cast<uintptr_t>(p) + bytes) & ~(page - 1);
  if (end > begin) ::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_POPULATE_WRITE);
#else
  (void)p;
  (void)bytes;
#endif
}

// A whole file in memory.
struct FileBytes {
  Buffer buffer;
  size_t size = 0;
  std::string_view view() const { return {buffer.data(), size}; }
};

StatusOr<FileBytes> ReadWholeFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    if (err == ENOENT) return NotFound(path + ": no such file");
    return IoError(path + ": cannot open for reading: " + std::strerror(err));
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    const int err = errno;
    ::close(fd);
    return IoError(path + ": cannot stat: " + std::strerror(err));
  }
  if (S_ISDIR(st.st_mode)) {
    ::close(fd);
    return IoError(path + ": is a folder, expected a file");
  }
  // Read the size fstat reports, then whatever follows (files that grow, or
  // report no size) in chunks.
  FileBytes file;
  const size_t expected = st.st_size > 0 ? static_cast<size_t>(st.st_size) : 0;
  file.buffer = Buffer(expected);
  std::string tail;
  char chunk[1 << 14];
  while (true) {
    const bool into_data = file.size < expected;
    const ssize_t r = into_data ? ::read(fd, file.buffer.data() + file.size, expected - file.size)
                                : ::read(fd, chunk, sizeof(chunk));
    if (r < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      return IoError(path + ": read failed: " + std::strerror(err));
    }
    if (r == 0) break;
    if (into_data) {
      file.size += static_cast<size_t>(r);
    } else {
      tail.append(chunk, static_cast<size_t>(r));
    }
  }
  ::close(fd);
  if (!tail.empty()) {  // the file grew, or fstat gave no size
    Buffer all(file.size + tail.size());
    std::memcpy(all.data(), file.buffer.data(), file.size);
    std::memcpy(all.data() + file.size, tail.data(), tail.size());
    file.buffer = std::move(all);
    file.size += tail.size();
  }
  return file;
}

Status TextError(const std::string& path, int line, int col, const std::string& what) {
  return ParseError(path + ":" + std::to_string(line) + ":" + std::to_string(col) + ": " + what);
}

Status ByteError(const std::string& path, size_t offset, size_t file_size,
                 const std::string& what) {
  return ParseError(path + ": byte " + std::to_string(offset) + ": " + what + " (file has " +
                    std::to_string(file_size) + " bytes)");
}

std::string Quote(std::string_view s) {
  constexpr size_t kMax = 40;
  std::string out = "'";
  for (char c : s.substr(0, kMax)) {
    out += (static_cast<unsigned char>(c) < 32 || static_cast<unsigned char>(c) > 126) ? '?' : c;
  }
  if (s.size() > kMax) out += "...";
  return out + "'";
}

// Lines of a text (header) with their numbers; "\n" or "\r\n" terminated.
class Lines {
 public:
  explicit Lines(std::string_view data) : data_(data) {}
  bool Next(std::string_view* line) {
    if (pos_ >= data_.size()) return false;
    size_t end = data_.find('\n', pos_);
    size_t next = end + 1;
    if (end == std::string_view::npos) end = next = data_.size();
    *line = data_.substr(pos_, end - pos_);
    if (!line->empty() && line->back() == '\r') line->remove_suffix(1);
    pos_ = next;
    ++line_;
    return true;
  }
  int line() const { return line_; }  // number of the line last returned
  size_t pos() const { return pos_; }  // offset just after it

 private:
  std::string_view data_;
  size_t pos_ = 0;
  int line_ = 0;
};

struct Token {
  std::string_view text;
  int col = 1;  // 1-based
};

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v'; }

// Splits on whitespace (and commas when `commas`).
void Split(std::string_view line, bool commas, std::vector<Token>* out) {
  out->clear();
  size_t i = 0;
  const size_t n = line.size();
  auto sep = [&](char c) { return IsSpace(c) || (commas && c == ','); };
  while (i < n) {
    while (i < n && sep(line[i])) ++i;
    if (i >= n) break;
    const size_t start = i;
    while (i < n && !sep(line[i])) ++i;
    out->push_back({line.substr(start, i - start), static_cast<int>(start) + 1});
  }
}

bool ParseDouble(std::string_view s, double* v) {
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const char* end = s.data() + s.size();
  const auto r = std::from_chars(s.data(), end, *v);
  if (r.ptr != end) return false;
  if (r.ec == std::errc()) return true;
  if (r.ec == std::errc::result_out_of_range) {  // overflow to inf, underflow to 0
    const std::string copy(s);
    *v = std::strtod(copy.c_str(), nullptr);
    return true;
  }
  return false;
}

bool ParseUint64(std::string_view s, uint64_t* v) {
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const char* end = s.data() + s.size();
  const auto r = std::from_chars(s.data(), end, *v);
  return r.ec == std::errc() && r.ptr == end;
}

bool IsDigits(std::string_view s) {
  if (s.empty()) return false;
  for (char c : s) {
    if (c < '0' || c > '9') return false;
  }
  return true;
}

// ---------------------------------------------------------------------------
// Typed columns over raw bytes.

enum class Scalar : uint8_t {
  kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kInt64, kUint64, kFloat32, kFloat64
};

size_t ScalarSize(Scalar t) {
  switch (t) {
    case Scalar::kInt8: case Scalar::kUint8: return 1;
    case Scalar::kInt16: case Scalar::kUint16: return 2;
    case Scalar::kInt32: case Scalar::kUint32: case Scalar::kFloat32: return 4;
    default: return 8;
  }
}

bool IsFloat(Scalar t) { return t == Scalar::kFloat32 || t == Scalar::kFloat64; }

template <typename T>
inline T Load(const char* p, bool swap) {
  T v;
  if (!swap) {
    std::memcpy(&v, p, sizeof(T));
  } else {
    char b[sizeof(T)];
    for (size_t k = 0; k < sizeof(T); ++k) b[k] = p[sizeof(T) - 1 - k];
    std::memcpy(&v, b, sizeof(T));
  }
  return v;
}

double LoadAsDouble(const char* p, Scalar t, bool swap) {
  switch (t) {
    case Scalar::kInt8: return Load<int8_t>(p, swap);
    case Scalar::kUint8: return Load<uint8_t>(p, swap);
    case Scalar::kInt16: return Load<int16_t>(p, swap);
    case Scalar::kUint16: return Load<uint16_t>(p, swap);
    case Scalar::kInt32: return Load<int32_t>(p, swap);
    case Scalar::kUint32: return Load<uint32_t>(p, swap);
    case Scalar::kInt64: return static_cast<double>(Load<int64_t>(p, swap));
    case Scalar::kUint64: return static_cast<double>(Load<uint64_t>(p, swap));
    case Scalar::kFloat32: return Load<float>(p, swap);
    case Scalar::kFloat64: return Load<double>(p, swap);
  }
  return 0;
}

// `n` values, the i-th at base + i * stride.
struct Column {
  const char* base = nullptr;
  size_t stride = 0;
  Scalar type = Scalar::kFloat64;
  bool swap = false;  // big-endian data
};

// The points read: all `n` (rows == nullptr) or the rows listed.
struct Rows {
  size_t n = 0;
  const uint32_t* rows = nullptr;
  size_t Source(size_t i) const { return rows == nullptr ? i : rows[i]; }
};

template <typename In, typename F>
void ForEachAs(const Column& c, const Rows& r, F& f) {
  if (r.rows == nullptr) {
    const char* p = c.base;
    if (c.swap) {
      for (size_t i = 0; i < r.n; ++i, p += c.stride) f(i, static_cast<double>(Load<In>(p, true)));
    } else {
      for (size_t i = 0; i < r.n; ++i, p += c.stride) f(i, static_cast<double>(Load<In>(p, false)));
    }
    return;
  }
  for (size_t i = 0; i < r.n; ++i) {
    f(i, static_cast<double>(Load<In>(c.base + r.rows[i] * c.stride, c.swap)));
  }
}

// Calls f(i, value as double) for the value of every selected row.
template <typename F>
void ForEachValue(const Column& c, const Rows& r, F f) {
  switch (c.type) {
    case Scalar::kInt8: ForEachAs<int8_t>(c, r, f); break;
    case Scalar::kUint8: ForEachAs<uint8_t>(c, r, f); break;
    case Scalar::kInt16: ForEachAs<int16_t>(c, r, f); break;
    case Scalar::kUint16: ForEachAs<uint16_t>(c, r, f); break;
    case Scalar::kInt32: ForEachAs<int32_t>(c, r, f); break;
    case Scalar::kUint32: ForEachAs<uint32_t>(c, r, f); break;
    case Scalar::kInt64: ForEachAs<int64_t>(c, r, f); break;
    case Scalar::kUint64: ForEachAs<uint64_t>(c, r, f); break;
    case Scalar::kFloat32: ForEachAs<float>(c, r, f); break;
    case Scalar::kFloat64: ForEachAs<double>(c, r, f); break;
  }
}

uint8_t ToByte(double v, bool unit_float) {
  if (unit_float) v *= 255.0;
  if (!(v > 0)) return 0;  // also NaN
  if (v >= 255) return 255;
  return static_cast<uint8_t>(std::lround(v));
}

int ToLabel(double v) {
  if (!std::isfinite(v)) return 0;
  v = std::clamp(v, static_cast<double>(std::numeric_limits<int>::min()),
                 static_cast<double>(std::numeric_limits<int>::max()));
  return static_cast<int>(v);
}

// Which columns hold which attribute.
struct Layout {
  Column xyz[3];
  bool has_normals = false;
  Column normal[3];
  bool has_colors = false;  // three separate channels
  Column color[3];
  bool colors_unit_float = false;  // channels stored as 0..1 floats
  bool has_packed_rgb = false;     // one uint32 0x??RRGGBB (PCD rgb/rgba)
  Column rgb;
  bool rgb_is_number = false;  // the column holds the packed value as a number
  bool has_intensity = false;
  Column intensity;
  bool has_label = false;
  Column label;
};

PointSet Assemble(const Layout& l, const Rows& r) {
  PointSet ps;
  const auto cols = static_cast<Eigen::Index>(r.n);
  ps.positions.resize(3, cols);
  Prefault(ps.positions.data(), sizeof(double) * 3 * r.n);
  for (int d = 0; d < 3; ++d) {
    double* out = ps.positions.data() + d;
    ForEachValue(l.xyz[d], r, [out](size_t i, double v) { out[3 * i] = v; });
  }
  if (l.has_normals) {
    ps.normals.resize(3, cols);
    Prefault(ps.normals.data(), sizeof(float) * 3 * r.n);
    for (int d = 0; d < 3; ++d) {
      float* out = ps.normals.data() + d;
      ForEachValue(l.normal[d], r, [out](size_t i, double v) { out[3 * i] = static_cast<float>(v); });
    }
  }
  if (l.has_colors) {
    ps.colors.resize(3, cols);
    Prefault(ps.colors.data(), 3 * r.n);
    const bool unit = l.colors_unit_float;
    for (int d = 0; d < 3; ++d) {
      uint8_t* out = ps.colors.data() + d;
      ForEachValue(l.color[d], r, [out, unit](size_t i, double v) { out[3 * i] = ToByte(v, unit); });
    }
  } else if (l.has_packed_rgb) {
    ps.colors.resize(3, cols);
    Prefault(ps.colors.data(), 3 * r.n);
    uint8_t* out = ps.colors.data();
    auto put = [out](size_t i, uint32_t v) {
      out[3 * i + 0] = static_cast<uint8_t>((v >> 16) & 0xff);
      out[3 * i + 1] = static_cast<uint8_t>((v >> 8) & 0xff);
      out[3 * i + 2] = static_cast<uint8_t>(v & 0xff);
    };
    if (l.rgb_is_number) {
      ForEachValue(l.rgb, r, [&put](size_t i, double v) {
        put(i, (v >= 0 && v <= 4294967295.0) ? static_cast<uint32_t>(v) : 0u);
      });
    } else {
      for (size_t i = 0; i < r.n; ++i) {
        put(i, Load<uint32_t>(l.rgb.base + r.Source(i) * l.rgb.stride, l.rgb.swap));
      }
    }
  }
  if (l.has_intensity) {
    ps.intensities.resize(cols);
    Prefault(ps.intensities.data(), sizeof(float) * r.n);
    float* out = ps.intensities.data();
    ForEachValue(l.intensity, r, [out](size_t i, double v) { out[i] = static_cast<float>(v); });
  }
  if (l.has_label) {
    ps.labels.resize(cols);
    Prefault(ps.labels.data(), sizeof(int) * r.n);
    int* out = ps.labels.data();
    ForEachValue(l.label, r, [out](size_t i, double v) { out[i] = ToLabel(v); });
  }
  return ps;
}

// The common end of every reader: drops non-finite points (before
// converting anything else), converts to metres, picks the local origin and
// fills the common parts of `info`.
StatusOr<PointSet> Build(const std::string& path, const Layout& l, size_t n,
                         const ReadCloudOptions& options, CloudFileInfo* info) {
  info->points_in_file = n;
  if (n == 0) return ParseError(path + ": the file declares no points");
  if (n > std::numeric_limits<uint32_t>::max()) {
    return ParseError(path + ": " + std::to_string(n) + " points, at most 4294967295 are supported");
  }
  std::vector<uint8_t> bad(n, 0);
  const Rows all{n, nullptr};
  for (int d = 0; d < 3; ++d) {
    uint8_t* b = bad.data();
    ForEachValue(l.xyz[d], all, [b](size_t i, double v) { b[i] |= std::isfinite(v) ? 0 : 1; });
  }
  size_t n_finite = 0;
  for (uint8_t b : bad) n_finite += b ? 0 : 1;
  if (n_finite == 0 && options.drop_non_finite) {
    return ParseError(path + ": no finite points (all " + std::to_string(n) +
                      " points have a NaN or infinite coordinate)");
  }
  std::vector<uint32_t> keep;
  Rows rows = all;
  if (options.drop_non_finite && n_finite < n) {
    info->non_finite_dropped = n - n_finite;
    keep.reserve(n_finite);
    for (size_t i = 0; i < n; ++i) {
      if (!bad[i]) keep.push_back(static_cast<uint32_t>(i));
    }
    rows = Rows{n_finite, keep.data()};
    bad.assign(n_finite, 0);
  }
  PointSet ps = Assemble(l, rows);
  const double scale = MetresPerUnit(options.units);
  if (scale != 1.0) ps.positions *= scale;
  if (n_finite == 0) return ps;  // kept on request: no bounding box
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (Eigen::Index i = 0; i < ps.positions.cols(); ++i) {
    if (bad[static_cast<size_t>(i)]) continue;
    lo = lo.cwiseMin(ps.positions.col(i));
    hi = hi.cwiseMax(ps.positions.col(i));
  }
  const double max_abs = std::max(lo.cwiseAbs().maxCoeff(), hi.cwiseAbs().maxCoeff());
  if (max_abs > options.local_origin_threshold) {
    ps.ShiftOrigin((0.5 * (lo + hi)).array().round().matrix());
  }
  return ps;
}

// ---------------------------------------------------------------------------
// PLY.

struct PlyProperty {
  std::string name;
  bool is_list = false;
  Scalar count_type = Scalar::kUint8;
  Scalar type = Scalar::kFloat32;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  int line = 0;
  std::vector<PlyProperty> props;
  bool HasList() const {
    return std::any_of(props.begin(), props.end(), [](const PlyProperty& p) { return p.is_list; });
  }
  size_t FixedRecordSize() const {
    size_t s = 0;
    for (const PlyProperty& p : props) s += ScalarSize(p.type);
    return s;
  }
};

bool ParsePlyType(std::string_view s, Scalar* t) {
  static const std::pair<const char*, Scalar> kTypes[] = {
      {"char", Scalar::kInt8},     {"int8", Scalar::kInt8},       {"uchar", Scalar::kUint8},
      {"uint8", Scalar::kUint8},   {"short", Scalar::kInt16},     {"int16", Scalar::kInt16},
      {"ushort", Scalar::kUint16}, {"uint16", Scalar::kUint16},   {"int", Scalar::kInt32},
      {"int32", Scalar::kInt32},   {"uint", Scalar::kUint32},     {"uint32", Scalar::kUint32},
      {"float", Scalar::kFloat32}, {"float32", Scalar::kFloat32}, {"double", Scalar::kFloat64},
      {"float64", Scalar::kFloat64}};
  for (const auto& [name, type] : kTypes) {
    if (s == name) {
      *t = type;
      return true;
    }
  }
  return false;
}

constexpr const char* kPlyTypes =
    "char, uchar, short, ushort, int, uint, float, double (or int8, uint8, int16, uint16, "
    "int32, uint32, float32, float64)";

enum class PlyEncoding { kAscii, kBinaryLittle, kBinaryBig };

// Cursor over whitespace-separated tokens of an ASCII body, tracking line:col.
class TextTokens {
 public:
  TextTokens(std::string_view data, size_t start, int line)
      : data_(data), pos_(start), line_(line), line_start_(start) {}
  bool Next(std::string_view* tok) {
    const size_t n = data_.size();
    while (pos_ < n && IsSpace(data_[pos_])) {
      if (data_[pos_] == '\n') {
        ++line_;
        line_start_ = pos_ + 1;
      }
      ++pos_;
    }
    if (pos_ >= n) return false;
    tok_line_ = line_;
    tok_col_ = static_cast<int>(pos_ - line_start_) + 1;
    const size_t start = pos_;
    while (pos_ < n && !IsSpace(data_[pos_])) ++pos_;
    *tok = data_.substr(start, pos_ - start);
    return true;
  }
  int tok_line() const { return tok_line_; }
  int tok_col() const { return tok_col_; }
  // Position just after the last token (for "the file ends" messages).
  int line() const { return line_; }
  int col() const { return static_cast<int>(pos_ - line_start_) + 1; }
  size_t remaining() const { return data_.size() - std::min(pos_, data_.size()); }

 private:
  std::string_view data_;
  size_t pos_;
  int line_;
  size_t line_start_;
  int tok_line_ = 0, tok_col_ = 0;
};

struct PlyHeader {
  PlyEncoding encoding = PlyEncoding::kAscii;
  std::string encoding_name;
  std::vector<PlyElement> elements;
  size_t body = 0;  // offset of the first body byte
  int body_line = 0;
  int end_header_line = 0;
};

StatusOr<PlyHeader> ParsePlyHeader(const std::string& path, std::string_view data) {
  PlyHeader h;
  Lines lines(data);
  std::string_view line;
  std::vector<Token> tok;
  if (!lines.Next(&line) || line != "ply") {
    return TextError(path, 1, 1,
                     "expected the PLY magic line 'ply', found " + Quote(line));
  }
  bool have_format = false;
  bool done = false;
  while (lines.Next(&line)) {
    const int ln = lines.line();
    Split(line, false, &tok);
    if (tok.empty()) continue;
    const std::string_view key = tok[0].text;
    if (key == "end_header") {
      h.body = lines.pos();
      h.body_line = ln + 1;
      h.end_header_line = ln;
      done = true;
      break;
    }
    if (key == "comment" || key == "obj_info") continue;
    if (key == "format") {
      if (tok.size() < 2) return TextError(path, ln, static_cast<int>(line.size()) + 1,
                                           "expected a format (ascii, binary_little_endian or "
                                           "binary_big_endian) after 'format'");
      const std::string_view f = tok[1].text;
      if (f == "ascii") {
        h.encoding = PlyEncoding::kAscii;
      } else if (f == "binary_little_endian") {
        h.encoding = PlyEncoding::kBinaryLittle;
      } else if (f == "binary_big_endian") {
        h.encoding = PlyEncoding::kBinaryBig;
      } else {
        return TextError(path, ln, tok[1].col,
                         "unknown PLY format " + Quote(f) +
                             ", expected ascii, binary_little_endian or binary_big_endian");
      }
      h.encoding_name = std::string(f);
      have_format = true;
      continue;
    }
    if (key == "element") {
      if (tok.size() != 3) {
        return TextError(path, ln, tok[0].col, "expected 'element NAME COUNT'");
      }
      PlyElement e;
      e.name = std::string(tok[1].text);
      e.line = ln;
      if (!ParseUint64(tok[2].text, &e.count)) {
        return TextError(path, ln, tok[2].col,
                         "expected a non-negative element count, found " + Quote(tok[2].text));
      }
      h.elements.push_back(std::move(e));
      continue;
    }
    if (key == "property") {
      if (h.elements.empty()) {
        return TextError(path, ln, tok[0].col, "expected an 'element' line before 'property'");
      }
      PlyProperty p;
      if (tok.size() >= 2 && tok[1].text == "list") {
        if (tok.size() != 5) {
          return TextError(path, ln, tok[0].col,
                           "expected 'property list COUNT_TYPE VALUE_TYPE NAME'");
        }
        p.is_list = true;
        if (!ParsePlyType(tok[2].text, &p.count_type) || IsFloat(p.count_type)) {
          return TextError(path, ln, tok[2].col,
                           "expected an integer list count type (uchar, ushort, uint, ...), "
                           "found " + Quote(tok[2].text));
        }
        if (!ParsePlyType(tok[3].text, &p.type)) {
          return TextError(path, ln, tok[3].col,
                           "unknown property type " + Quote(tok[3].text) + ", expected " +
                               kPlyTypes);
        }
        p.name = std::string(tok[4].text);
      } else {
        if (tok.size() != 3) return TextError(path, ln, tok[0].col, "expected 'property TYPE NAME'");
        if (!ParsePlyType(tok[1].text, &p.type)) {
          return TextError(path, ln, tok[1].col,
                           "unknown property type " + Quote(tok[1].text) + ", expected " +
                               kPlyTypes);
        }
        p.name = std::string(tok[2].text);
      }
      h.elements.back().props.push_back(std::move(p));
      continue;
    }
    return TextError(path, ln, tok[0].col,
                     "expected a PLY header line (format, comment, obj_info, element, property "
                     "or end_header), found " + Quote(key));
  }
  if (!done) {
    return TextError(path, lines.line() + 1, 1,
                     "expected 'end_header', the file ends first (after line " +
                         std::to_string(lines.line()) + ")");
  }
  if (!have_format) {
    return TextError(path, h.end_header_line, 1,
                     "expected a 'format' line (ascii, binary_little_endian or "
                     "binary_big_endian) before end_header");
  }
  return h;
}

int FindProp(const PlyElement& e, std::initializer_list<const char*> names) {
  for (const char* name : names) {
    for (size_t j = 0; j < e.props.size(); ++j) {
      if (!e.props[j].is_list && e.props[j].name == name) return static_cast<int>(j);
    }
  }
  return -1;
}

// Skips one binary element; `*pos` moves past it.
Status SkipBinaryElement(const std::string& path, std::string_view data, const PlyElement& e,
                         bool swap, size_t* pos) {
  const size_t size = data.size();
  if (!e.HasList()) {
    const size_t rec = e.FixedRecordSize();
    if (rec == 0 || e.count == 0) return Status::Ok();
    if (e.count > (size - *pos) / rec) {
      return ByteError(path, *pos, size,
                       "element " + e.name + " needs " + std::to_string(e.count) + " records of " +
                           std::to_string(rec) + " bytes, only " + std::to_string(size - *pos) +
                           " bytes remain");
    }
    *pos += static_cast<size_t>(e.count) * rec;
    return Status::Ok();
  }
  for (uint64_t r = 0; r < e.count; ++r) {
    for (const PlyProperty& p : e.props) {
      const size_t cs = p.is_list ? ScalarSize(p.count_type) : ScalarSize(p.type);
      if (size - *pos < cs) {
        return ByteError(path, *pos, size,
                         "expected " + std::to_string(cs) + " bytes for property " + p.name +
                             " of element " + e.name + " record " + std::to_string(r) +
                             " (of " + std::to_string(e.count) + "), the file ends first");
      }
      if (!p.is_list) {
        *pos += cs;
        continue;
      }
      const double c = LoadAsDouble(data.data() + *pos, p.count_type, swap);
      if (c < 0) {
        return ByteError(path, *pos, size,
                         "expected a non-negative list count for " + p.name + ", found " +
                             std::to_string(static_cast<int64_t>(c)));
      }
      *pos += cs;
      const auto count = static_cast<uint64_t>(c);
      const size_t vs = ScalarSize(p.type);
      if (count > (size - *pos) / vs) {
        return ByteError(path, *pos, size,
                         "expected " + std::to_string(count) + " list values of " +
                             std::to_string(vs) + " bytes for " + p.name + " of element " +
                             e.name + " record " + std::to_string(r) + ", only " +
                             std::to_string(size - *pos) + " bytes remain");
      }
      *pos += static_cast<size_t>(count) * vs;
    }
  }
  return Status::Ok();
}

Status SkipAsciiElement(const std::string& path, const PlyElement& e, TextTokens* t) {
  std::string_view tok;
  for (uint64_t r = 0; r < e.count; ++r) {
    for (const PlyProperty& p : e.props) {
      if (!t->Next(&tok)) {
        return TextError(path, t->line(), t->col(),
                         "expected property " + p.name + " of element " + e.name + " record " +
                             std::to_string(r) + " (of " + std::to_string(e.count) +
                             "), the file ends first");
      }
      if (!p.is_list) continue;
      uint64_t count = 0;
      if (!ParseUint64(tok, &count)) {
        return TextError(path, t->tok_line(), t->tok_col(),
                         "expected a list count for " + p.name + " of element " + e.name +
                             ", found " + Quote(tok));
      }
      for (uint64_t k = 0; k < count; ++k) {
        if (!t->Next(&tok)) {
          return TextError(path, t->line(), t->col(),
                           "expected " + std::to_string(count) + " list values for " + p.name +
                               " of element " + e.name + ", the file ends first");
        }
      }
    }
  }
  return Status::Ok();
}

StatusOr<PointSet> ReadPly(const std::string& path, std::string_view data,
                            const ReadCloudOptions& options, CloudFileInfo* info) {
  PERCEPT_ASSIGN_OR_RETURN(PlyHeader h, ParsePlyHeader(path, data));
  info->format = "ply " + h.encoding_name;
  int vi = -1;
  for (size_t k = 0; k < h.elements.size(); ++k) {
    if (h.elements[k].name == "vertex") {
      vi = static_cast<int>(k);
      break;
    }
  }
  if (vi < 0) {
    std::vector<std::string> names;
    for (const PlyElement& e : h.elements) names.push_back(e.name);
    return TextError(path, h.end_header_line, 1,
                     "expected an 'element vertex' in the header, found " +
                         (names.empty() ? std::string("no elements") : "elements " + Join(names, ", ")));
  }
  const PlyElement& v = h.elements[static_cast<size_t>(vi)];
  for (const PlyProperty& p : v.props) info->fields.push_back(p.name);
  int ixyz[3] = {FindProp(v, {"x"}), FindProp(v, {"y"}), FindProp(v, {"z"})};
  for (int d = 0; d < 3; ++d) {
    if (ixyz[d] < 0) {
      return TextError(path, v.line, 1,
                       std::string("expected a scalar property ") + "xyz"[d] +
                           " in element vertex, found properties " +
                           (info->fields.empty() ? std::string("(none)") : Join(info->fields, " ")));
    }
  }
  const int inorm[3] = {FindProp(v, {"nx", "normal_x"}), FindProp(v, {"ny", "normal_y"}),
                        FindProp(v, {"nz", "normal_z"})};
  const int icol[3] = {FindProp(v, {"red", "diffuse_red"}), FindProp(v, {"green", "diffuse_green"}),
                       FindProp(v, {"blue", "diffuse_blue"})};
  const int iint = FindProp(v, {"intensity", "scalar_intensity"});
  const int ilab = FindProp(v, {"label", "scalar_label"});

  const size_t n_total = data.size();
  const bool swap = h.encoding == PlyEncoding::kBinaryBig;
  // Where each vertex property's values are: columns into the file (binary,
  // fixed-size records) or into `table` (ASCII, or records with lists).
  std::vector<Column> cols(v.props.size());
  std::vector<double> table;
  const auto n = static_cast<size_t>(v.count);

  if (h.encoding != PlyEncoding::kAscii) {
    size_t pos = h.body;
    for (int k = 0; k < vi; ++k) {
      PERCEPT_RETURN_IF_ERROR(SkipBinaryElement(path, data, h.elements[static_cast<size_t>(k)],
                                                swap, &pos));
    }
    if (!v.HasList()) {
      const size_t rec = v.FixedRecordSize();
      if (v.count > (n_total - pos) / rec) {
        return ByteError(path, pos, n_total,
                         "expected " + std::to_string(v.count) + " vertex records of " +
                             std::to_string(rec) + " bytes (" +
                             (v.count <= std::numeric_limits<uint64_t>::max() / rec
                                  ? std::to_string(v.count * rec)
                                  : std::string("too many")) +
                             " bytes), only " + std::to_string(n_total - pos) +
                             " bytes remain");
      }
      size_t off = 0;
      for (size_t j = 0; j < v.props.size(); ++j) {
        cols[j] = {data.data() + pos + off, rec, v.props[j].type, swap};
        off += ScalarSize(v.props[j].type);
      }
    } else {
      // Records of varying size: convert to a table while walking them.
      const size_t width = v.props.size();
      const size_t min_rec = std::max<size_t>(1, [&] {
        size_t s = 0;
        for (const PlyProperty& p : v.props) s += ScalarSize(p.is_list ? p.count_type : p.type);
        return s;
      }());
      if (v.count > (n_total - pos) / min_rec) {
        return ByteError(path, pos, n_total,
                         "expected " + std::to_string(v.count) + " vertex records of at least " +
                             std::to_string(min_rec) + " bytes, only " +
                             std::to_string(n_total - pos) + " bytes remain");
      }
      table.assign(n * width, 0.0);
      for (size_t r = 0; r < n; ++r) {
        for (size_t j = 0; j < width; ++j) {
          const PlyProperty& p = v.props[j];
          const size_t cs = ScalarSize(p.is_list ? p.count_type : p.type);
          if (n_total - pos < cs) {
            return ByteError(path, pos, n_total,
                             "expected " + std::to_string(cs) + " bytes for property " + p.name +
                                 " of vertex " + std::to_string(r) + " (of " +
                                 std::to_string(n) + "), the file ends first");
          }
          const double val = LoadAsDouble(data.data() + pos, p.is_list ? p.count_type : p.type, swap);
          pos += cs;
          if (!p.is_list) {
            table[r * width + j] = val;
            continue;
          }
          const size_t vs = ScalarSize(p.type);
          if (val < 0 || static_cast<uint64_t>(val) > (n_total - pos) / vs) {
            return ByteError(path, pos - cs, n_total,
                             "list " + p.name + " of vertex " + std::to_string(r) +
                                 " declares " + std::to_string(static_cast<int64_t>(val)) +
                                 " values of " + std::to_string(vs) + " bytes, only " +
                                 std::to_string(n_total - pos) + " bytes remain");
          }
          pos += static_cast<size_t>(val) * vs;
        }
      }
      for (size_t j = 0; j < width; ++j) {
        cols[j] = {reinterpret_cast<const char*>(table.data() + j), width * sizeof(double),
                   Scalar::kFloat64, false};
      }
    }
  } else {
    TextTokens t(data, h.body, h.body_line);
    for (int k = 0; k < vi; ++k) {
      PERCEPT_RETURN_IF_ERROR(SkipAsciiElement(path, h.elements[static_cast<size_t>(k)], &t));
    }
    const size_t width = v.props.size();
    // Each value takes at least one character and one separator.
    if (v.count > (t.remaining() + 1) / (2 * width)) {
      return TextError(path, t.line(), t.col(),
                       "element vertex declares " + std::to_string(v.count) + " records of " +
                           std::to_string(width) + " values, but only " +
                           std::to_string(t.remaining()) + " bytes follow");
    }
    table.assign(n * width, 0.0);
    std::string_view tok;
    for (size_t r = 0; r < n; ++r) {
      for (size_t j = 0; j < width; ++j) {
        const PlyProperty& p = v.props[j];
        if (!t.Next(&tok)) {
          return TextError(path, t.line(), t.col(),
                           "expected property " + p.name + " of vertex " + std::to_string(r) +
                               " (of " + std::to_string(n) + "), the file ends first");
        }
        if (p.is_list) {
          uint64_t count = 0;
          if (!ParseUint64(tok, &count)) {
            return TextError(path, t.tok_line(), t.tok_col(),
                             "expected a list count for " + p.name + ", found " + Quote(tok));
          }
          for (uint64_t c = 0; c < count; ++c) {
            if (!t.Next(&tok)) {
              return TextError(path, t.line(), t.col(),
                               "expected " + std::to_string(count) + " values for list " +
                                   p.name + ", the file ends first");
            }
          }
          continue;
        }
        double val = 0;
        if (!ParseDouble(tok, &val)) {
          return TextError(path, t.tok_line(), t.tok_col(),
                           "expected a number for property " + p.name + " of vertex " +
                               std::to_string(r) + ", found " + Quote(tok));
        }
        table[r * width + j] = val;
      }
    }
    for (size_t j = 0; j < width; ++j) {
      cols[j] = {reinterpret_cast<const char*>(table.data() + j), width * sizeof(double),
                 Scalar::kFloat64, false};
    }
  }

  Layout l;
  for (int d = 0; d < 3; ++d) l.xyz[d] = cols[static_cast<size_t>(ixyz[d])];
  if (inorm[0] >= 0 && inorm[1] >= 0 && inorm[2] >= 0) {
    l.has_normals = true;
    for (int d = 0; d < 3; ++d) l.normal[d] = cols[static_cast<size_t>(inorm[d])];
  }
  if (icol[0] >= 0 && icol[1] >= 0 && icol[2] >= 0) {
    l.has_colors = true;
    l.colors_unit_float = IsFloat(v.props[static_cast<size_t>(icol[0])].type);
    for (int d = 0; d < 3; ++d) l.color[d] = cols[static_cast<size_t>(icol[d])];
  }
  if (iint >= 0) {
    l.has_intensity = true;
    l.intensity = cols[static_cast<size_t>(iint)];
  }
  if (ilab >= 0) {
    l.has_label = true;
    l.label = cols[static_cast<size_t>(ilab)];
  }
  info->width = static_cast<int>(std::min<size_t>(n, std::numeric_limits<int>::max()));
  info->height = 1;
  return Build(path, l, n, options, info);
}

// ---------------------------------------------------------------------------
// PCD.

struct PcdField {
  std::string name;
  size_t size = 4;
  char type = 'F';
  size_t count = 1;
  size_t offset = 0;  // within a point-major record
  Scalar scalar = Scalar::kFloat32;
};

StatusOr<PointSet> ReadPcd(const std::string& path, std::string_view data,
                            const ReadCloudOptions& options, CloudFileInfo* info) {
  Lines lines(data);
  std::string_view line;
  std::vector<Token> tok;
  std::vector<PcdField> fields;
  int fields_line = 0, size_line = 0, type_line = 0, count_line = 0, points_line = 0;
  std::vector<Token> size_tok, type_tok, count_tok;
  uint64_t width = 0, height = 1, points = 0;
  bool have_width = false, have_points = false;
  std::string mode;
  int data_line = 0;
  bool done = false;
  auto expect_uint = [&](const Token& t, int ln, uint64_t* out) -> Status {
    if (!ParseUint64(t.text, out)) {
      return TextError(path, ln, t.col, "expected a non-negative integer, found " + Quote(t.text));
    }
    return Status::Ok();
  };
  while (lines.Next(&line)) {
    const int ln = lines.line();
    Split(line, false, &tok);
    if (tok.empty() || tok[0].text[0] == '#') continue;
    const std::string key = ToLower(std::string(tok[0].text));
    auto need_args = [&](size_t k) -> Status {
      if (tok.size() < k + 1) {
        return TextError(path, ln, static_cast<int>(line.size()) + 1,
                         "expected " + std::to_string(k) + " value(s) after " +
                             std::string(tok[0].text));
      }
      return Status::Ok();
    };
    if (key == "version") continue;
    if (key == "fields" || key == "columns") {
      PERCEPT_RETURN_IF_ERROR(need_args(1));
      fields_line = ln;
      fields.clear();
      for (size_t k = 1; k < tok.size(); ++k) {
        PcdField f;
        f.name = std::string(tok[k].text);
        fields.push_back(f);
      }
    } else if (key == "size") {
      PERCEPT_RETURN_IF_ERROR(need_args(1));
      size_line = ln;
      size_tok.assign(tok.begin() + 1, tok.end());
    } else if (key == "type") {
      PERCEPT_RETURN_IF_ERROR(need_args(1));
      type_line = ln;
      type_tok.assign(tok.begin() + 1, tok.end());
    } else if (key == "count") {
      PERCEPT_RETURN_IF_ERROR(need_args(1));
      count_line = ln;
      count_tok.assign(tok.begin() + 1, tok.end());
    } else if (key == "width") {
      PERCEPT_RETURN_IF_ERROR(need_args(1));
      PERCEPT_RETURN_IF_ERROR(expect_uint(tok[1], ln, &width));
      have_width = true;
    } else if (key == "height") {
      PERCEPT_RETURN_IF_ERROR(need_args(1));
      PERCEPT_RETURN_IF_ERROR(expect_uint(tok[1], ln, &height));
    } else if (key == "points") {
      PERCEPT_RETURN_IF_ERROR(need_args(1));
      PERCEPT_RETURN_IF_ERROR(expect_uint(tok[1], ln, &points));
      have_points = true;
      points_line = ln;
    } else if (key == "viewpoint") {
      PERCEPT_RETURN_IF_ERROR(need_args(7));
      static const double kIdentity[7] = {0, 0, 0, 1, 0, 0, 0};
      for (size_t k = 1; k <= 7; ++k) {
        double val = 0;
        if (!ParseDouble(tok[k].text, &val)) {
          return TextError(path, ln, tok[k].col,
                           "expected a number (VIEWPOINT tx ty tz qw qx qy qz), found " +
                               Quote(tok[k].text));
        }
        if (val != kIdentity[k - 1]) info->has_viewpoint = true;
      }
    } else if (key == "data") {
      PERCEPT_RETURN_IF_ERROR(need_args(1));
      mode = ToLower(std::string(tok[1].text));
      if (mode != "ascii" && mode != "binary" && mode != "binary_compressed") {
        return TextError(path, ln, tok[1].col,
                         "unknown PCD DATA " + Quote(tok[1].text) +
                             ", expected ascii, binary or binary_compressed");
      }
      data_line = ln;
      done = true;
      break;
    } else {
      return TextError(path, ln, tok[0].col,
                       "expected a PCD header line (VERSION, FIELDS, SIZE, TYPE, COUNT, WIDTH, "
                       "HEIGHT, VIEWPOINT, POINTS or DATA), found " + Quote(tok[0].text));
    }
  }
  if (!done) {
    return TextError(path, lines.line() + 1, 1,
                     "expected a DATA line (ascii, binary or binary_compressed), the header "
                     "ends first (after line " + std::to_string(lines.line()) + ")");
  }
  info->format = "pcd " + mode;
  if (fields.empty()) {
    return TextError(path, data_line, 1, "expected a FIELDS line before DATA");
  }
  for (const PcdField& f : fields) info->fields.push_back(f.name);
  const std::string nf = std::to_string(fields.size());
  if (size_tok.size() != fields.size()) {
    return TextError(path, size_line ? size_line : data_line, 1,
                     size_line ? "expected " + nf + " SIZE values (one per field), found " +
                                     std::to_string(size_tok.size())
                               : "expected a SIZE line before DATA");
  }
  if (type_tok.size() != fields.size()) {
    return TextError(path, type_line ? type_line : data_line, 1,
                     type_line ? "expected " + nf + " TYPE values (one per field), found " +
                                     std::to_string(type_tok.size())
                               : "expected a TYPE line before DATA");
  }
  if (count_line && count_tok.size() != fields.size()) {
    return TextError(path, count_line, 1,
                     "expected " + nf + " COUNT values (one per field), found " +
                         std::to_string(count_tok.size()));
  }
  size_t record = 0;
  size_t values_per_point = 0;
  for (size_t k = 0; k < fields.size(); ++k) {
    PcdField& f = fields[k];
    uint64_t s = 0;
    PERCEPT_RETURN_IF_ERROR(expect_uint(size_tok[k], size_line, &s));
    const std::string_view t = type_tok[k].text;
    if (t.size() != 1 || (t[0] != 'F' && t[0] != 'U' && t[0] != 'I')) {
      return TextError(path, type_line, type_tok[k].col,
                       "expected a TYPE of F, U or I for field " + f.name + ", found " + Quote(t));
    }
    f.type = t[0];
    f.size = static_cast<size_t>(s);
    bool ok = true;
    switch (f.type) {
      case 'F':
        ok = s == 4 || s == 8;
        f.scalar = s == 4 ? Scalar::kFloat32 : Scalar::kFloat64;
        break;
      case 'U':
        ok = s == 1 || s == 2 || s == 4 || s == 8;
        f.scalar = s == 1 ? Scalar::kUint8 : s == 2 ? Scalar::kUint16 : s == 4 ? Scalar::kUint32
                                                                               : Scalar::kUint64;
        break;
      default:
        ok = s == 1 || s == 2 || s == 4 || s == 8;
        f.scalar = s == 1 ? Scalar::kInt8 : s == 2 ? Scalar::kInt16 : s == 4 ? Scalar::kInt32
                                                                             : Scalar::kInt64;
    }
    if (!ok) {
      return TextError(path, size_line, size_tok[k].col,
                       "expected a SIZE of " + std::string(f.type == 'F' ? "4 or 8" : "1, 2, 4 or 8") +
                           " for field " + f.name + " of TYPE " + f.type + ", found " +
                           std::to_string(s));
    }
    if (count_line) {
      uint64_t c = 0;
      PERCEPT_RETURN_IF_ERROR(expect_uint(count_tok[k], count_line, &c));
      if (c > (1u << 20)) {
        return TextError(path, count_line, count_tok[k].col,
                         "expected a COUNT of at most 1048576 for field " + f.name + ", found " +
                             std::to_string(c));
      }
      f.count = c == 0 ? 1 : static_cast<size_t>(c);  // PCL treats 0 as 1
    }
    f.offset = record;
    record += f.size * f.count;
    values_per_point += f.count;
  }
  if (!have_width) {
    if (!have_points) return TextError(path, data_line, 1, "expected WIDTH or POINTS before DATA");
    width = points;
    height = 1;
  }
  if (height != 0 && width > std::numeric_limits<uint64_t>::max() / height) {
    return TextError(path, data_line, 1, "WIDTH x HEIGHT overflows");
  }
  if (!have_points) {
    points = width * height;
  } else if (points != width * height) {
    return TextError(path, points_line, 1,
                     "expected POINTS = WIDTH x HEIGHT = " + std::to_string(width) + " x " +
                         std::to_string(height) + " = " + std::to_string(width * height) +
                         ", found " + std::to_string(points));
  }
  info->width = static_cast<int>(std::min<uint64_t>(width, std::numeric_limits<int>::max()));
  info->height = static_cast<int>(std::min<uint64_t>(height, std::numeric_limits<int>::max()));

  auto find = [&](const char* name) -> int {
    for (size_t k = 0; k < fields.size(); ++k) {
      if (fields[k].name == name && fields[k].count == 1) return static_cast<int>(k);
    }
    return -1;
  };
  const int ixyz[3] = {find("x"), find("y"), find("z")};
  for (int d = 0; d < 3; ++d) {
    if (ixyz[d] < 0) {
      return TextError(path, fields_line, 1,
                       std::string("expected a field ") + "xyz"[d] + " (COUNT 1) in FIELDS, found " +
                           Join(info->fields, " "));
    }
  }
  const int inorm[3] = {find("normal_x"), find("normal_y"), find("normal_z")};
  int irgb = find("rgb");
  if (irgb < 0) irgb = find("rgba");
  if (irgb >= 0 && fields[static_cast<size_t>(irgb)].size != 4) irgb = -1;  // not a packed colour
  const int iint = find("intensity");
  const int ilab = find("label");

  if (points == 0) return ParseError(path + ": POINTS is 0, the file declares no points");
  const size_t body = lines.pos();
  const size_t total = data.size();
  const auto n = static_cast<size_t>(points);
  std::vector<Column> cols(fields.size());
  std::vector<double> table;
  Buffer inflated;  // not zero-filled: LZF writes every byte
  bool rgb_is_number = false;

  if (mode == "binary") {
    if (points > (total - body) / record) {
      return ByteError(path, body, total,
                       "expected " + std::to_string(points) + " points of " +
                           std::to_string(record) + " bytes, only " +
                           std::to_string(total - body) + " bytes follow the header");
    }
    for (size_t k = 0; k < fields.size(); ++k) {
      cols[k] = {data.data() + body + fields[k].offset, record, fields[k].scalar, false};
    }
  } else if (mode == "binary_compressed") {
    if (total - body < 8) {
      return ByteError(path, body, total,
                       "expected 8 bytes (uint32 compressed size, uint32 uncompressed size), "
                       "the file ends first");
    }
    uint32_t csize = 0, usize = 0;
    std::memcpy(&csize, data.data() + body, 4);
    std::memcpy(&usize, data.data() + body + 4, 4);
    const size_t cstart = body + 8;
    if (csize > total - cstart) {
      return ByteError(path, cstart, total,
                       "expected " + std::to_string(csize) + " bytes of LZF data, only " +
                           std::to_string(total - cstart) + " bytes remain");
    }
    if (points > usize / record || static_cast<uint64_t>(points) * record != usize) {
      return ByteError(path, body + 4, total,
                       "expected an uncompressed size of POINTS x point size = " +
                           std::to_string(points) + " x " + std::to_string(record) +
                           " bytes, found " + std::to_string(usize));
    }
    if (usize > LzfMaxDecompressedSize(csize)) {
      return ByteError(path, body + 4, total,
                       "uncompressed size " + std::to_string(usize) + " cannot come from " +
                           std::to_string(csize) + " bytes of LZF data");
    }
    inflated = Buffer(usize);
    size_t written = 0;
    std::string err;
    if (!LzfDecompress(reinterpret_cast<const uint8_t*>(data.data() + cstart), csize,
                       reinterpret_cast<uint8_t*>(inflated.data()), usize, &written, &err)) {
      return ByteError(path, cstart, total, "corrupt LZF data (" + err + ")");
    }
    if (written != usize) {
      return ByteError(path, cstart, total,
                       "LZF data decompress to " + std::to_string(written) + " bytes, expected " +
                           std::to_string(usize));
    }
    // Field-major: all values of field 0, then of field 1, ...
    const char* base = inflated.data();
    for (size_t k = 0; k < fields.size(); ++k) {
      cols[k] = {base + n * fields[k].offset, fields[k].size * fields[k].count, fields[k].scalar,
                 false};
    }
  } else {  // ascii
    TextTokens t(data, body, data_line + 1);
    if (points > (t.remaining() + 1) / (2 * values_per_point)) {
      return TextError(path, data_line + 1, 1,
                       "expected " + std::to_string(points) + " points of " +
                           std::to_string(values_per_point) + " values, but only " +
                           std::to_string(t.remaining()) + " bytes follow the header");
    }
    table.assign(n * values_per_point, 0.0);
    std::string_view s;
    double* out = table.data();
    for (size_t r = 0; r < n; ++r) {
      for (const PcdField& f : fields) {
        const bool packed = (f.name == "rgb" || f.name == "rgba") && f.size == 4 && f.count == 1;
        for (size_t c = 0; c < f.count; ++c) {
          if (!t.Next(&s)) {
            return TextError(path, t.line(), t.col(),
                             "expected field " + f.name + " of point " + std::to_string(r) +
                                 " (of " + std::to_string(n) + "), the file ends first");
          }
          double val = 0;
          if (packed && (f.type != 'F' || IsDigits(s))) {
            // PCL writes packed colours as unsigned integers, whatever the TYPE.
            uint64_t u = 0;
            if (!ParseUint64(s, &u) || u > 0xffffffffu) {
              return TextError(path, t.tok_line(), t.tok_col(),
                               "expected a packed colour (uint32) for field " + f.name +
                                   ", found " + Quote(s));
            }
            val = static_cast<double>(u);
          } else if (!ParseDouble(s, &val)) {
            return TextError(path, t.tok_line(), t.tok_col(),
                             "expected a number for field " + f.name + " of point " +
                                 std::to_string(r) + ", found " + Quote(s));
          } else if (packed) {  // a float whose bits are the colour
            const float fv = static_cast<float>(val);
            uint32_t u = 0;
            std::memcpy(&u, &fv, 4);
            val = static_cast<double>(u);
          }
          *out++ = val;
        }
      }
    }
    size_t col = 0;
    for (size_t k = 0; k < fields.size(); ++k) {
      cols[k] = {reinterpret_cast<const char*>(table.data() + col),
                 values_per_point * sizeof(double), Scalar::kFloat64, false};
      col += fields[k].count;
    }
    rgb_is_number = true;
  }

  Layout l;
  for (int d = 0; d < 3; ++d) l.xyz[d] = cols[static_cast<size_t>(ixyz[d])];
  if (inorm[0] >= 0 && inorm[1] >= 0 && inorm[2] >= 0) {
    l.has_normals = true;
    for (int d = 0; d < 3; ++d) l.normal[d] = cols[static_cast<size_t>(inorm[d])];
  }
  if (irgb >= 0) {
    l.has_packed_rgb = true;
    l.rgb = cols[static_cast<size_t>(irgb)];
    l.rgb_is_number = rgb_is_number;
  }
  if (iint >= 0) {
    l.has_intensity = true;
    l.intensity = cols[static_cast<size_t>(iint)];
  }
  if (ilab >= 0) {
    l.has_label = true;
    l.label = cols[static_cast<size_t>(ilab)];
  }
  return Build(path, l, n, options, info);
}

// ---------------------------------------------------------------------------
// XYZ / TXT.

enum class XyzRole { kSkip, kX, kY, kZ, kNx, kNy, kNz, kR, kG, kB, kIntensity, kLabel };

XyzRole RoleForName(std::string name) {
  name = ToLower(std::move(name));
  if (name == "x") return XyzRole::kX;
  if (name == "y") return XyzRole::kY;
  if (name == "z") return XyzRole::kZ;
  if (name == "nx" || name == "normal_x") return XyzRole::kNx;
  if (name == "ny" || name == "normal_y") return XyzRole::kNy;
  if (name == "nz" || name == "normal_z") return XyzRole::kNz;
  if (name == "r" || name == "red") return XyzRole::kR;
  if (name == "g" || name == "green") return XyzRole::kG;
  if (name == "b" || name == "blue") return XyzRole::kB;
  if (name == "i" || name == "intensity" || name == "scalar_intensity") return XyzRole::kIntensity;
  if (name == "label" || name == "class" || name == "classification" || name == "scalar_label") {
    return XyzRole::kLabel;
  }
  return XyzRole::kSkip;
}

StatusOr<PointSet> ReadXyz(const std::string& path, std::string_view data,
                            const ReadCloudOptions& options, CloudFileInfo* info) {
  info->format = "xyz";
  Lines lines(data);
  std::string_view line;
  std::vector<Token> tok;
  std::vector<std::string> header;  // column names, when the file names them
  int header_line = 0;
  bool header_commented = false;
  size_t ncols = 0;
  int first_data_line = 0;
  bool first_content = true;
  std::vector<double> table;
  table.reserve(std::min<size_t>(data.size() / 2, size_t{1} << 26));
  size_t rows = 0;
  while (lines.Next(&line)) {
    const int ln = lines.line();
    size_t p = 0;
    while (p < line.size() && IsSpace(line[p])) ++p;
    if (p == line.size()) continue;
    const bool comment = line[p] == '#' || line.compare(p, 2, "//") == 0;
    if (comment) {
      // "# x y z ..." before the data names the columns.
      if (rows == 0) {
        const size_t skip = line[p] == '#' ? 1 : 2;
        Split(line.substr(p + skip), true, &tok);
        if (tok.size() >= 3 && ToLower(std::string(tok[0].text)) == "x" &&
            ToLower(std::string(tok[1].text)) == "y" &&
            ToLower(std::string(tok[2].text)) == "z") {
          header.clear();
          for (const Token& t : tok) header.emplace_back(t.text);
          header_line = ln;
          header_commented = true;
        }
      }
      continue;
    }
    Split(line, true, &tok);
    if (first_content) {
      first_content = false;
      double v = 0;
      uint64_t count = 0;
      if (tok.size() == 1 && ParseUint64(tok[0].text, &count)) continue;  // PTS point count
      if (!ParseDouble(tok[0].text, &v)) {  // a header line naming the columns
        header.clear();
        for (const Token& t : tok) header.emplace_back(t.text);
        header_line = ln;
        header_commented = false;
        continue;
      }
    }
    if (rows == 0) {
      ncols = tok.size();
      first_data_line = ln;
      if (ncols < 3) {
        return TextError(path, ln, tok.back().col,
                         "expected at least 3 columns (x y z), found " + std::to_string(ncols));
      }
      if (!header.empty() && !header_commented && header.size() != ncols) {
        return TextError(path, ln, 1,
                         "expected " + std::to_string(header.size()) +
                             " columns as named on line " + std::to_string(header_line) +
                             ", found " + std::to_string(ncols));
      }
    } else if (tok.size() != ncols) {
      return TextError(path, ln, tok.size() > ncols ? tok[ncols].col : static_cast<int>(line.size()) + 1,
                       "expected " + std::to_string(ncols) + " columns (as on line " +
                           std::to_string(first_data_line) + "), found " +
                           std::to_string(tok.size()));
    }
    for (const Token& t : tok) {
      double v = 0;
      if (!ParseDouble(t.text, &v)) {
        return TextError(path, ln, t.col, "expected a number, found " + Quote(t.text));
      }
      table.push_back(v);
    }
    ++rows;
  }
  if (rows == 0) {
    return ParseError(path + ": expected lines of x y z values, found " +
                      (data.empty() ? std::string("an empty file") : std::string("no data lines")));
  }
  if (header_commented && header.size() != ncols) header.clear();  // a plain comment

  std::vector<XyzRole> roles(ncols, XyzRole::kSkip);
  std::vector<std::string> names(ncols);
  auto column_all = [&](size_t c, auto pred) {
    for (size_t r = 0; r < rows; ++r) {
      if (!pred(table[r * ncols + c])) return false;
    }
    return true;
  };
  auto integral = [](double v) { return std::isfinite(v) && v == std::floor(v); };
  auto byte = [](double v) { return v >= 0 && v <= 255 && v == std::floor(v); };
  if (!header.empty()) {
    for (size_t c = 0; c < ncols; ++c) {
      names[c] = header[c];
      roles[c] = RoleForName(header[c]);
    }
  } else {
    roles[0] = XyzRole::kX;
    roles[1] = XyzRole::kY;
    roles[2] = XyzRole::kZ;
    if (ncols == 4) {
      roles[3] = column_all(3, integral) ? XyzRole::kLabel : XyzRole::kIntensity;
    } else if (ncols == 6) {
      const bool rgb = column_all(3, byte) && column_all(4, byte) && column_all(5, byte);
      roles[3] = rgb ? XyzRole::kR : XyzRole::kNx;
      roles[4] = rgb ? XyzRole::kG : XyzRole::kNy;
      roles[5] = rgb ? XyzRole::kB : XyzRole::kNz;
    } else if (ncols == 7) {
      if (column_all(4, byte) && column_all(5, byte) && column_all(6, byte)) {
        roles[3] = XyzRole::kIntensity;
        roles[4] = XyzRole::kR;
        roles[5] = XyzRole::kG;
        roles[6] = XyzRole::kB;
      }
    }
    static const char* kNames[] = {"",  "x",   "y",     "z",    "nx",        "ny",
                                   "nz", "red", "green", "blue", "intensity", "label"};
    for (size_t c = 0; c < ncols; ++c) {
      names[c] = roles[c] == XyzRole::kSkip ? "column" + std::to_string(c + 1)
                                            : kNames[static_cast<int>(roles[c])];
    }
  }
  info->fields = names;
  int where[12];
  std::fill(std::begin(where), std::end(where), -1);
  for (size_t c = 0; c < ncols; ++c) {
    int& w = where[static_cast<int>(roles[c])];
    if (roles[c] != XyzRole::kSkip && w < 0) w = static_cast<int>(c);
  }
  auto col = [&](XyzRole r) {
    const int c = where[static_cast<int>(r)];
    return Column{reinterpret_cast<const char*>(table.data() + c), ncols * sizeof(double),
                  Scalar::kFloat64, false};
  };
  auto has = [&](XyzRole r) { return where[static_cast<int>(r)] >= 0; };
  for (XyzRole r : {XyzRole::kX, XyzRole::kY, XyzRole::kZ}) {
    if (!has(r)) {
      return TextError(path, header_line, 1,
                       "expected columns named x, y and z in the header, found " +
                           Join(header, " "));
    }
  }
  Layout l;
  l.xyz[0] = col(XyzRole::kX);
  l.xyz[1] = col(XyzRole::kY);
  l.xyz[2] = col(XyzRole::kZ);
  if (has(XyzRole::kNx) && has(XyzRole::kNy) && has(XyzRole::kNz)) {
    l.has_normals = true;
    l.normal[0] = col(XyzRole::kNx);
    l.normal[1] = col(XyzRole::kNy);
    l.normal[2] = col(XyzRole::kNz);
  }
  if (has(XyzRole::kR) && has(XyzRole::kG) && has(XyzRole::kB)) {
    l.has_colors = true;
    l.color[0] = col(XyzRole::kR);
    l.color[1] = col(XyzRole::kG);
    l.color[2] = col(XyzRole::kB);
  }
  if (has(XyzRole::kIntensity)) {
    l.has_intensity = true;
    l.intensity = col(XyzRole::kIntensity);
  }
  if (has(XyzRole::kLabel)) {
    l.has_label = true;
    l.label = col(XyzRole::kLabel);
  }
  info->width = static_cast<int>(std::min<size_t>(rows, std::numeric_limits<int>::max()));
  info->height = 1;
  return Build(path, l, rows, options, info);
}

// ---------------------------------------------------------------------------
// Writers.

// Shortest round-trip decimal of a float or double ("nan" for NaN).
template <typename T>
void AppendNumber(std::string* out, T v) {
  static_assert(std::is_floating_point_v<T>);
  if (std::isnan(v)) {
    *out += "nan";
    return;
  }
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  out->append(buf, r.ptr);
}

template <typename T>
void Put(char** p, T v) {
  std::memcpy(*p, &v, sizeof(T));
  *p += sizeof(T);
}

uint32_t PackRgb(const PointSet& ps, Eigen::Index i) {
  return (static_cast<uint32_t>(ps.colors(0, i)) << 16) |
         (static_cast<uint32_t>(ps.colors(1, i)) << 8) | static_cast<uint32_t>(ps.colors(2, i));
}

// PCD positions are float32 up to this magnitude (metres, or the units
// written): float32 then keeps better than 1 mm.
constexpr double kPcdFloat32Limit = 1e4;

std::string PcdBytes(const PointSet& ps, double scale, bool binary) {
  const size_t n = ps.size();
  const bool labels_signed = ps.HasLabels() && ps.labels.size() > 0 && ps.labels.minCoeff() < 0;
  // float32 x y z, as PCL's point types expect, unless a coordinate is so
  // large that float32 would lose millimetres: then float64.
  double extent = 0;
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector3d w = ps.World(k) * scale;
    if (w.allFinite()) extent = std::max(extent, w.cwiseAbs().maxCoeff());
  }
  const bool wide = extent > kPcdFloat32Limit;
  std::string fields = "x y z", sizes = wide ? "8 8 8" : "4 4 4", types = "F F F",
              counts = "1 1 1";
  size_t record = wide ? 24 : 12;
  auto add = [&](const char* name, const char* size, const char* type, size_t bytes) {
    fields += std::string(" ") + name;
    sizes += std::string(" ") + size;
    types += std::string(" ") + type;
    counts += " 1";
    record += bytes;
  };
  if (ps.HasNormals()) {
    add("normal_x", "4", "F", 4);
    add("normal_y", "4", "F", 4);
    add("normal_z", "4", "F", 4);
  }
  if (ps.HasColors()) add("rgb", "4", "U", 4);
  if (ps.HasIntensities()) add("intensity", "4", "F", 4);
  if (ps.HasLabels()) add("label", "4", labels_signed ? "I" : "U", 4);
  std::string out = "# .PCD v0.7 - Point Cloud Data file format (written by percept)\nVERSION 0.7\n";
  out += "FIELDS " + fields + "\nSIZE " + sizes + "\nTYPE " + types + "\nCOUNT " + counts + "\n";
  out += "WIDTH " + std::to_string(n) + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " +
         std::to_string(n) + "\nDATA " + (binary ? "binary" : "ascii") + "\n";
  if (binary) {
    const size_t head = out.size();
    out.resize(head + n * record);
    char* p = &out[head];
    for (size_t k = 0; k < n; ++k) {
      const auto i = static_cast<Eigen::Index>(k);
      const Eigen::Vector3d w = ps.World(k) * scale;
      for (int d = 0; d < 3; ++d) {
        if (wide) {
          Put(&p, w[d]);
        } else {
          Put(&p, static_cast<float>(w[d]));
        }
      }
      if (ps.HasNormals()) for (int d = 0; d < 3; ++d) Put(&p, ps.normals(d, i));
      if (ps.HasColors()) Put(&p, PackRgb(ps, i));
      if (ps.HasIntensities()) Put(&p, ps.intensities(i));
      if (ps.HasLabels()) Put(&p, static_cast<int32_t>(ps.labels(i)));
    }
    return out;
  }
  out.reserve(out.size() + n * 40);
  for (size_t k = 0; k < n; ++k) {
    const auto i = static_cast<Eigen::Index>(k);
    const Eigen::Vector3d w = ps.World(k) * scale;
    for (int d = 0; d < 3; ++d) {
      if (d) out += ' ';
      if (wide) {
        AppendNumber(&out, w[d]);
      } else {
        AppendNumber(&out, static_cast<float>(w[d]));
      }
    }
    if (ps.HasNormals()) {
      for (int d = 0; d < 3; ++d) {
        out += ' ';
        AppendNumber(&out, ps.normals(d, i));
      }
    }
    if (ps.HasColors()) out += ' ' + std::to_string(PackRgb(ps, i));
    if (ps.HasIntensities()) {
      out += ' ';
      AppendNumber(&out, ps.intensities(i));
    }
    if (ps.HasLabels()) out += ' ' + std::to_string(ps.labels(i));
    out += '\n';
  }
  return out;
}

std::string XyzBytes(const PointSet& ps, double scale, char sep) {
  std::string out = "# x";
  auto name = [&](const char* s) {
    out += sep;
    out += s;
  };
  name("y");
  name("z");
  if (ps.HasNormals()) { name("nx"); name("ny"); name("nz"); }
  if (ps.HasColors()) { name("red"); name("green"); name("blue"); }
  if (ps.HasIntensities()) name("intensity");
  if (ps.HasLabels()) name("label");
  out += '\n';
  out.reserve(out.size() + ps.size() * 40);
  for (size_t k = 0; k < ps.size(); ++k) {
    const auto i = static_cast<Eigen::Index>(k);
    const Eigen::Vector3d w = ps.World(k) * scale;
    for (int d = 0; d < 3; ++d) {
      if (d) out += sep;
      AppendNumber(&out, w[d]);
    }
    if (ps.HasNormals()) {
      for (int d = 0; d < 3; ++d) {
        out += sep;
        AppendNumber(&out, ps.normals(d, i));
      }
    }
    if (ps.HasColors()) {
      for (int d = 0; d < 3; ++d) {
        out += sep;
        out += std::to_string(ps.colors(d, i));
      }
    }
    if (ps.HasIntensities()) {
      out += sep;
      AppendNumber(&out, ps.intensities(i));
    }
    if (ps.HasLabels()) {
      out += sep;
      out += std::to_string(ps.labels(i));
    }
    out += '\n';
  }
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------
// Public API.

StatusOr<Units> UnitsFromName(const std::string& name) {
  const std::string n = ToLower(name);
  if (n == "m" || n == "metre" || n == "metres" || n == "meter" || n == "meters") {
    return Units::kMetres;
  }
  if (n == "cm" || n == "centimetre" || n == "centimetres" || n == "centimeter" ||
      n == "centimeters") {
    return Units::kCentimetres;
  }
  if (n == "mm" || n == "millimetre" || n == "millimetres" || n == "millimeter" ||
      n == "millimeters") {
    return Units::kMillimetres;
  }
  return InvalidArgument("unknown units " + Quote(name) + ", expected m, cm or mm");
}

const char* UnitsName(Units units) {
  switch (units) {
    case Units::kMetres: return "m";
    case Units::kCentimetres: return "cm";
    case Units::kMillimetres: return "mm";
  }
  return "m";
}

double MetresPerUnit(Units units) {
  switch (units) {
    case Units::kMetres: return 1.0;
    case Units::kCentimetres: return 0.01;
    case Units::kMillimetres: return 0.001;
  }
  return 1.0;
}

StatusOr<CloudFormat> FormatForPath(const std::string& path, CloudFormat requested) {
  if (requested != CloudFormat::kAuto) return requested;
  const std::string ext = ToLower(std::filesystem::path(path).extension().string());
  if (ext == ".ply") return CloudFormat::kPly;
  if (ext == ".pcd") return CloudFormat::kPcd;
  if (ext == ".xyz" || ext == ".txt" || ext == ".pts" || ext == ".csv") return CloudFormat::kXyz;
  return InvalidArgument(path + ": " +
                         (ext.empty() ? std::string("no file extension")
                                      : "unknown point-cloud extension " + Quote(ext)) +
                         ", expected .ply, .pcd, .xyz, .txt, .pts or .csv (or name the format)");
}

StatusOr<PointSet> ReadCloud(const std::string& path, const ReadCloudOptions& options,
                             CloudFileInfo* info) {
  CloudFileInfo local;
  CloudFileInfo* out = info != nullptr ? info : &local;
  *out = CloudFileInfo();
  PERCEPT_ASSIGN_OR_RETURN(const CloudFormat format, FormatForPath(path, options.format));
  PERCEPT_ASSIGN_OR_RETURN(const FileBytes file, ReadWholeFile(path));
  const std::string_view data = file.view();
  static const char* kExpect[] = {"", "a PLY header ('ply')", "a PCD header",
                                  "lines of x y z values"};
  if (data.empty()) {
    return ParseError(path + ": the file is empty (0 bytes), expected " +
                      kExpect[static_cast<int>(format)]);
  }
  switch (format) {
    case CloudFormat::kPly: return ReadPly(path, data, options, out);
    case CloudFormat::kPcd: return ReadPcd(path, data, options, out);
    default: return ReadXyz(path, data, options, out);
  }
}

Status WriteCloud(const std::string& path, const PointSet& points,
                  const WriteCloudOptions& options) {
  PERCEPT_ASSIGN_OR_RETURN(const CloudFormat format, FormatForPath(path, options.format));
  const Status check = points.Check();
  if (!check.ok()) return InvalidArgument(path + ": cannot write: " + check.message());
  const double scale = 1.0 / MetresPerUnit(options.units);
  std::string bytes;
  switch (format) {
    case CloudFormat::kPly: {
      const std::vector<std::string> comments = {std::string("units ") + UnitsName(options.units)};
      if (scale == 1.0) {
        bytes = PointSetToPly(points, options.binary, comments);
      } else {
        PointSet scaled = points;
        scaled.positions *= scale;
        scaled.origin *= scale;
        bytes = PointSetToPly(scaled, options.binary, comments);
      }
      break;
    }
    case CloudFormat::kPcd:
      bytes = PcdBytes(points, scale, options.binary);
      break;
    default: {
      const bool csv = ToLower(std::filesystem::path(path).extension().string()) == ".csv";
      bytes = XyzBytes(points, scale, csv ? ',' : ' ');
      break;
    }
  }
  return WriteFileAtomic(path, bytes);
}

}  // namespace percept::cloud
