#include "lzf.h"

#include <cstring>

namespace percept::cloud {

// Format: a control byte c. c < 32: a literal run of c + 1 bytes follows.
// Otherwise a back-reference: length l = c >> 5 (7 means "7 + next byte"),
// copy l + 2 bytes from `distance` = ((c & 31) << 8) + next byte + 1 bytes
// back in the output. The copy may overlap its own output (runs).
bool LzfDecompress(const uint8_t* in, size_t in_size, uint8_t* out, size_t out_size,
                   size_t* written, std::string* error) {
  size_t ip = 0;
  size_t op = 0;
  auto fail = [&](size_t at, const std::string& what) {
    *error = "LZF data byte " + std::to_string(at) + ": " + what;
    return false;
  };
  while (ip < in_size) {
    const size_t ctrl_at = ip;
    const unsigned ctrl = in[ip++];
    if (ctrl < 32) {
      const size_t len = ctrl + 1;
      if (in_size - ip < len) {
        return fail(ctrl_at, "literal run of " + std::to_string(len) +
                                 " bytes runs past the end of the compressed data");
      }
      if (out_size - op < len) {
        return fail(ctrl_at, "literal run of " + std::to_string(len) +
                                 " bytes overflows the declared uncompressed size " +
                                 std::to_string(out_size));
      }
      std::memcpy(out + op, in + ip, len);
      ip += len;
      op += len;
      continue;
    }
    size_t len = ctrl >> 5;
    if (len == 7) {
      if (ip >= in_size) return fail(ctrl_at, "back-reference length byte missing");
      len += in[ip++];
    }
    len += 2;
    if (ip >= in_size) return fail(ctrl_at, "back-reference offset byte missing");
    const size_t distance = ((static_cast<size_t>(ctrl & 31) << 8) | in[ip++]) + 1;
    if (distance > op) {
      return fail(ctrl_at, "back-reference " + std::to_string(distance) +
                               " bytes back points before the start of the output (at " +
                               std::to_string(op) + ")");
    }
    if (out_size - op < len) {
      return fail(ctrl_at, "back-reference of " + std::to_string(len) +
                               " bytes overflows the declared uncompressed size " +
                               std::to_string(out_size));
    }
    const size_t from = op - distance;
    if (distance >= len) {
      std::memcpy(out + op, out + from, len);
    } else {
      for (size_t k = 0; k < len; ++k) out[op + k] = out[from + k];  // overlapping: a run
    }
    op += len;
  }
  *written = op;
  return true;
}

}  // namespace percept::cloud
