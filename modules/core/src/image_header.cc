#include "percept/core/image_header.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <fstream>
#include <vector>

#include "percept/core/strings.h"

namespace percept {
namespace {

class Reader {
 public:
  Reader(std::string path, std::vector<uint8_t> data) : path_(std::move(path)), data_(std::move(data)) {}
  size_t size() const { return data_.size(); }
  bool Has(size_t off, size_t n) const { return off + n <= data_.size(); }
  uint8_t U8(size_t off) const { return data_[off]; }
  uint32_t Be16(size_t off) const { return (uint32_t(data_[off]) << 8) | data_[off + 1]; }
  uint32_t Be32(size_t off) const { return (Be16(off) << 16) | Be16(off + 2); }
  uint32_t Le16(size_t off) const { return (uint32_t(data_[off + 1]) << 8) | data_[off]; }
  uint32_t Le32(size_t off) const { return (Le16(off + 2) << 16) | Le16(off); }
  Status Error(size_t off, const std::string& what) const {
    return ParseError(path_ + ": byte " + std::to_string(off) + ": " + what);
  }
  const std::vector<uint8_t>& data() const { return data_; }

 private:
  std::string path_;
  std::vector<uint8_t> data_;
};

StatusOr<ImageHeader> ParseJpeg(const Reader& r) {
  size_t off = 2;
  while (true) {
    if (!r.Has(off, 4)) {
      return r.Error(std::min(off, r.size()), "file ends before the JPEG frame header (SOF)");
    }
    if (r.U8(off) != 0xFF) return r.Error(off, "expected a JPEG marker (0xFF)");
    uint8_t marker = r.U8(off + 1);
    while (marker == 0xFF && r.Has(off + 1, 2)) {  // fill bytes
      ++off;
      marker = r.U8(off + 1);
    }
    if (marker == 0xD8 || (marker >= 0xD0 && marker <= 0xD7) || marker == 0x01) {
      off += 2;
      continue;
    }
    if (marker == 0xD9 || marker == 0xDA) {
      return r.Error(off, "reached image data before the JPEG frame header (SOF)");
    }
    if (!r.Has(off, 4)) {  // fill bytes ran up to the end of the file
      return r.Error(r.size(), "file ends before the JPEG frame header (SOF)");
    }
    const uint32_t len = r.Be16(off + 2);
    if (len < 2) return r.Error(off + 2, "JPEG segment length below 2");
    const bool sof = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 &&
                     marker != 0xCC;
    if (sof) {
      if (!r.Has(off + 4, 6)) return r.Error(off + 4, "file ends inside the JPEG frame header");
      ImageHeader h;
      h.format = "jpeg";
      h.height = r.Be16(off + 5);
      h.width = r.Be16(off + 7);
      h.channels = r.U8(off + 9);
      if (h.width == 0 || h.height == 0) return r.Error(off + 5, "JPEG frame of size zero");
      // A complete JPEG ends with EOI (FF D9). Entropy-coded data cannot hold
      // FF D9, so its absence near the end means the file was truncated.
      const auto& d = r.data();
      const size_t from = d.size() > 4096 ? d.size() - 4096 : 0;
      bool eoi = false;
      for (size_t i = d.size() - 1; i > from; --i) {
        if (d[i] == 0xD9 && d[i - 1] == 0xFF) {
          eoi = true;
          break;
        }
      }
      if (!eoi) return r.Error(d.size(), "JPEG has no end-of-image marker: the file is truncated");
      return h;
    }
    off += 2 + len;
  }
}

StatusOr<ImageHeader> ParsePng(const Reader& r) {
  if (!r.Has(8, 25)) return r.Error(r.size(), "file ends inside the PNG header");
  if (r.Be32(8) != 13 || std::memcmp(r.data().data() + 12, "IHDR", 4) != 0) {
    return r.Error(12, "expected the PNG IHDR chunk");
  }
  ImageHeader h;
  h.format = "png";
  h.width = r.Be32(16);
  h.height = r.Be32(20);
  const uint8_t color = r.U8(25);
  h.channels = color == 0 ? 1 : color == 2 ? 3 : color == 3 ? 3 : color == 4 ? 2 : color == 6 ? 4 : 0;
  if (h.channels == 0) return r.Error(25, "unknown PNG colour type " + std::to_string(color));
  if (h.width == 0 || h.height == 0) return r.Error(16, "PNG of size zero");
  const auto& d = r.data();
  if (d.size() < 45 || std::memcmp(d.data() + d.size() - 8, "IEND", 4) != 0) {
    return r.Error(d.size(), "PNG has no IEND chunk at its end: the file is truncated");
  }
  return h;
}

StatusOr<ImageHeader> ParseBmp(const Reader& r) {
  if (!r.Has(0, 30)) return r.Error(r.size(), "file ends inside the BMP header");
  ImageHeader h;
  h.format = "bmp";
  h.width = r.Le32(18);
  const int32_t height = static_cast<int32_t>(r.Le32(22));
  h.height = static_cast<uint32_t>(height < 0 ? -height : height);
  h.channels = static_cast<int>(r.Le16(28)) / 8;
  if (h.width == 0 || h.height == 0) return r.Error(18, "BMP of size zero");
  return h;
}

StatusOr<ImageHeader> ParsePnm(const Reader& r) {
  const auto& d = r.data();
  size_t off = 2;
  std::vector<uint32_t> values;
  const int needed = (d[1] == '1' || d[1] == '4') ? 2 : 3;
  while (static_cast<int>(values.size()) < needed) {
    while (off < d.size() && (std::isspace(d[off]) || d[off] == '#')) {
      if (d[off] == '#') {
        while (off < d.size() && d[off] != '\n') ++off;
      } else {
        ++off;
      }
    }
    if (off >= d.size()) return r.Error(off, "file ends inside the PNM header");
    if (!std::isdigit(d[off])) return r.Error(off, "expected a number in the PNM header");
    uint64_t v = 0;
    while (off < d.size() && std::isdigit(d[off])) v = v * 10 + (d[off++] - '0');
    values.push_back(static_cast<uint32_t>(v));
  }
  ImageHeader h;
  h.format = "pnm";
  h.width = values[0];
  h.height = values[1];
  h.channels = (d[1] == '3' || d[1] == '6') ? 3 : 1;
  if (h.width == 0 || h.height == 0) return r.Error(2, "PNM of size zero");
  return h;
}

StatusOr<ImageHeader> ParseTiff(const Reader& r) {
  const bool le = r.U8(0) == 'I';
  auto u16 = [&](size_t o) { return le ? r.Le16(o) : r.Be16(o); };
  auto u32 = [&](size_t o) { return le ? r.Le32(o) : r.Be32(o); };
  if (!r.Has(0, 8)) return r.Error(r.size(), "file ends inside the TIFF header");
  const size_t ifd = u32(4);
  if (!r.Has(ifd, 2)) return r.Error(4, "TIFF directory offset past the end of the file");
  const uint32_t n = u16(ifd);
  ImageHeader h;
  h.format = "tiff";
  h.channels = 1;
  for (uint32_t i = 0; i < n; ++i) {
    const size_t e = ifd + 2 + 12 * i;
    if (!r.Has(e, 12)) return r.Error(e, "file ends inside the TIFF directory");
    const uint32_t tag = u16(e), type = u16(e + 2);
    const uint32_t value = type == 3 ? u16(e + 8) : u32(e + 8);
    if (tag == 256) h.width = value;
    if (tag == 257) h.height = value;
    if (tag == 277) h.channels = static_cast<int>(value);
  }
  if (h.width == 0 || h.height == 0) return r.Error(ifd, "TIFF directory without image size");
  return h;
}

}  // namespace

bool HasImageExtension(const std::string& path) {
  static const char* kExt[] = {".jpg", ".jpeg", ".png", ".bmp", ".pgm", ".ppm", ".pbm",
                               ".pnm", ".tif", ".tiff"};
  const std::string lower = ToLower(path);
  for (const char* e : kExt) {
    if (EndsWith(lower, e)) return true;
  }
  return false;
}

StatusOr<ImageHeader> ReadImageHeader(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    if (errno == ENOENT) return NotFound(path + ": no such file");
    return IoError(path + ": cannot open for reading: " + std::strerror(errno));
  }
  std::vector<uint8_t> data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return IoError(path + ": read failed");
  Reader r(path, std::move(data));
  if (r.size() == 0) return r.Error(0, "empty file, expected an image");
  if (r.Has(0, 3) && r.U8(0) == 0xFF && r.U8(1) == 0xD8 && r.U8(2) == 0xFF) return ParseJpeg(r);
  if (r.Has(0, 8) && std::memcmp(r.data().data(), "\x89PNG\r\n\x1a\n", 8) == 0) return ParsePng(r);
  if (r.Has(0, 2) && r.U8(0) == 'B' && r.U8(1) == 'M') return ParseBmp(r);
  if (r.Has(0, 3) && r.U8(0) == 'P' && r.U8(1) >= '1' && r.U8(1) <= '6') return ParsePnm(r);
  if (r.Has(0, 4) && ((r.U8(0) == 'I' && r.U8(1) == 'I' && r.U8(2) == 42 && r.U8(3) == 0) ||
                      (r.U8(0) == 'M' && r.U8(1) == 'M' && r.U8(2) == 0 && r.U8(3) == 42))) {
    return ParseTiff(r);
  }
  return r.Error(0, "not a JPEG, PNG, BMP, PNM or TIFF image (unknown signature)");
}

}  // namespace percept
