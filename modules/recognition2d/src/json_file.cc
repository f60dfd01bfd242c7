#include "json_file.h"

#include <array>

namespace percept::recognition2d::internal {

namespace {

constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "model files store little-endian floats: add a byte swap for this platform"
#endif

}  // namespace

std::string EncodeFloats(const float* data, size_t n) {
  const auto* bytes = reinterpret_cast<const unsigned char*>(data);
  const size_t len = n * sizeof(float);
  std::string out;
  out.reserve((len + 2) / 3 * 4);
  for (size_t i = 0; i < len; i += 3) {
    const unsigned v = (unsigned(bytes[i]) << 16) | (i + 1 < len ? unsigned(bytes[i + 1]) << 8 : 0u) |
                       (i + 2 < len ? unsigned(bytes[i + 2]) : 0u);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += i + 1 < len ? kAlphabet[(v >> 6) & 63] : '=';
    out += i + 2 < len ? kAlphabet[v & 63] : '=';
  }
  return out;
}

bool DecodeFloats(const std::string& text, size_t n, float* out) {
  const size_t len = n * sizeof(float);
  if (text.size() != (len + 2) / 3 * 4) return false;
  const size_t pad = (3 - len % 3) % 3;  // '=' ends the last group, nowhere else
  std::array<int, 256> value;
  value.fill(-1);
  for (int k = 0; k < 64; ++k) value[static_cast<unsigned char>(kAlphabet[k])] = k;
  auto* bytes = reinterpret_cast<unsigned char*>(out);
  size_t b = 0;
  for (size_t i = 0; i < text.size(); i += 4) {
    unsigned v = 0;
    for (size_t k = 0; k < 4; ++k) {
      const size_t at = i + k;
      int d = value[static_cast<unsigned char>(text[at])];
      if (at >= text.size() - pad) {
        if (text[at] != '=') return false;
        d = 0;
      } else if (d < 0) {
        return false;
      }
      v = (v << 6) | static_cast<unsigned>(d);
    }
    for (int k = 0; k < 3 && b < len; ++k) bytes[b++] = static_cast<unsigned char>((v >> (16 - 8 * k)) & 255);
  }
  return b == len;
}

}  // namespace percept::recognition2d::internal
